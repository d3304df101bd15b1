//! Two-link arm: mass matrix, Coriolis structure, energy, golden dynamics, kinematics.

use servolab_plant::{
    ArmParams, Disturbance, DriveParams, Elbow, KinematicsError, LinkParams, LuGreParams, Plant,
    Stribeck, TwoLinkArm,
};
use std::f64::consts::PI;

/// Simple parameter set for hand derivations: two uniform-length-1 links with point
/// masses of 1 kg at their midpoints, no rotational inertia, direct drive, no rotor.
fn point_mass_arm() -> ArmParams {
    let link = LinkParams {
        length_m: 1.0,
        mass_kg: 1.0,
        com_m: 0.5,
        inertia_kg_m2: 0.0,
    };
    let drive = DriveParams {
        gear_ratio: 1.0,
        rotor_inertia_kg_m2: 0.0,
        friction: None,
    };
    ArmParams {
        links: [link, link],
        drives: [drive, drive],
    }
}

fn grid(n: usize, lo: f64, hi: f64) -> impl Iterator<Item = f64> + Clone {
    (0..=n).map(move |i| lo + (hi - lo) * i as f64 / n as f64)
}

/// M(q) is symmetric positive definite at every q of a 25 x 25 grid, for the paper arm
/// and the point-mass arm (2x2 SPD <=> M11 > 0 and det > 0).
#[test]
fn mass_matrix_is_spd_over_grid() {
    for p in [ArmParams::paper(), point_mass_arm()] {
        for q1 in grid(24, -PI, PI) {
            for q2 in grid(24, -PI, PI) {
                let m = p.mass_matrix([q1, q2]);
                assert_eq!(m[0][1], m[1][0], "symmetric at {q1},{q2}");
                let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
                assert!(m[0][0] > 0.0 && det > 0.0, "SPD at {q1},{q2}: {m:?}");
            }
        }
    }
}

/// The reflected rotor inertia N^2 Jr appears on the diagonal, and only there.
#[test]
fn rotor_inertia_is_reflected_on_the_diagonal() {
    let with = ArmParams::paper();
    let mut without = with;
    without.drives[0].rotor_inertia_kg_m2 = 0.0;
    without.drives[1].rotor_inertia_kg_m2 = 0.0;
    let q = [0.3, 1.1];
    let (a, b) = (with.mass_matrix(q), without.mass_matrix(q));
    assert!((a[0][0] - b[0][0] - 2500.0 * 0.67e-4).abs() < 1e-15);
    assert!((a[1][1] - b[1][1] - 2500.0 * 0.42e-4).abs() < 1e-15);
    assert_eq!(a[0][1], b[0][1]);
}

/// M' - 2C is skew-symmetric: M' from a central finite difference along q', compared
/// with C + C^T (M' = C + C^T <=> M' - 2C skew). Tolerance ~ sqrt(step).
#[test]
fn m_dot_minus_2c_is_skew() {
    let p = ArmParams::paper();
    let eps = 1e-6;
    for q2 in grid(12, -PI, PI) {
        for qd in [[1.0, 0.0], [0.0, 1.0], [2.0, -3.0], [-0.7, 0.4]] {
            let q = [0.4, q2];
            let plus = p.mass_matrix([q[0] + eps * qd[0], q[1] + eps * qd[1]]);
            let minus = p.mass_matrix([q[0] - eps * qd[0], q[1] - eps * qd[1]]);
            let c = p.coriolis_matrix(q, qd);
            for i in 0..2 {
                for j in 0..2 {
                    let mdot = (plus[i][j] - minus[i][j]) / (2.0 * eps);
                    let n_ij = mdot - 2.0 * c[i][j];
                    let n_ji = {
                        let mdot_ji = (plus[j][i] - minus[j][i]) / (2.0 * eps);
                        mdot_ji - 2.0 * c[j][i]
                    };
                    assert!(
                        (n_ij + n_ji).abs() < eps.sqrt() * 1e-2,
                        "N + N^T at ({i},{j}) q2 = {q2}, qd = {qd:?}: {}",
                        n_ij + n_ji
                    );
                }
            }
        }
    }
}

/// Golden forward dynamics, hand-derived for the point-mass arm (l = 1 m, m = 1 kg at
/// the link midpoints, lc = 0.5 m, no inertia, direct drive).
///
/// Lagrange: the masses sit at p1 = lc (c1, s1) and p2 = l1 (c1, s1) + lc (c12, s12), so
/// T = 1/2 m lc^2 q1'^2 + 1/2 m [l1^2 q1'^2 + lc^2 (q1'+q2')^2 + 2 l1 lc c2 q1' (q1'+q2')]
/// gives M11 = 0.25 + 1 + 0.25 + 2 (0.5) c2 = 1.5 + c2, M12 = 0.25 + 0.5 c2, M22 = 0.25,
/// and the velocity terms dT/dq2 = -l1 lc s2 q1' (q1'+q2') = -h q1'(q1'+q2') with
/// h = 0.5 s2, giving the Coriolis vector [-h (2 q1' q2' + q2'^2), h q1'^2].
///
/// Case A: q = (0.3, pi/2), q' = (1, 2), tau = (1, 0.5). c2 = 0, h = 0.5:
///   M = [[1.5, 0.25], [0.25, 0.25]], det = 0.3125,
///   tau - C q' = (1 + 0.5 (4 + 4), 0.5 - 0.5) = (5, 0),
///   q'' = [[0.25, -0.25], [-0.25, 1.5]] (5, 0) / 0.3125 = (4, -4).
/// Case B: q = (-1.2, 0), q' = (3, -1), tau = (1, 0.5). c2 = 1, h = 0:
///   M = [[2.5, 0.75], [0.75, 0.25]], det = 0.0625,
///   q'' = [[0.25, -0.75], [-0.75, 2.5]] (1, 0.5) / 0.0625 = (-2, 8).
#[test]
fn golden_forward_dynamics_point_masses() {
    let p = point_mass_arm();
    let a = p.forward_dynamics([0.3, PI / 2.0], [1.0, 2.0], [1.0, 0.5]);
    assert!(
        (a[0] - 4.0).abs() < 1e-12 && (a[1] + 4.0).abs() < 1e-12,
        "{a:?}"
    );
    let b = p.forward_dynamics([-1.2, 0.0], [3.0, -1.0], [1.0, 0.5]);
    assert!(
        (b[0] + 2.0).abs() < 1e-12 && (b[1] - 8.0).abs() < 1e-12,
        "{b:?}"
    );
}

/// With zero torque, no friction and no disturbance the kinetic energy is conserved:
/// relative drift over 10 s of 1 ms ticks at the default sub-steps stays below 1e-6.
/// (Fails if C is inconsistent with M or the integrator is wrong.)
#[test]
fn energy_conserved_without_torque_or_friction() {
    let p = ArmParams::paper().without_friction();
    let mut arm = TwoLinkArm::new(p, [Disturbance::None; 2], TwoLinkArm::DEFAULT_SUBSTEPS).unwrap();
    arm.set_state([0.2, -0.5], [3.0, -5.0]);
    let e0 = p.kinetic_energy_j(arm.q_rad(), arm.qd_rad_s());
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        arm.advance(1e-3, &[0.0, 0.0]);
        let e = p.kinetic_energy_j(arm.q_rad(), arm.qd_rad_s());
        worst = worst.max(((e - e0) / e0).abs());
    }
    assert!((arm.time_s() - 10.0).abs() < 1e-9);
    // The motion really is nonlinear: the elbow has turned through many radians.
    assert!(arm.q_rad()[1].abs() > 5.0, "q2 = {}", arm.q_rad()[1]);
    assert!(worst < 1e-6, "relative energy drift {worst:e}");
}

/// The plant's internal dynamics agree with `forward_dynamics`: from rest with a
/// constant torque and no friction, q(t) ~ q0 + a t^2 / 2 for small t.
#[test]
fn plant_matches_forward_dynamics_for_small_t() {
    let p = ArmParams::paper().without_friction();
    let mut arm = TwoLinkArm::new(p, [Disturbance::None; 2], 4).unwrap();
    arm.set_state([0.1, 0.7], [0.0, 0.0]);
    let tau_motor = [0.3, -0.2];
    let a = p.forward_dynamics([0.1, 0.7], [0.0, 0.0], [50.0 * 0.3, 50.0 * -0.2]);
    let dt = 1e-4;
    arm.advance(dt, &tau_motor);
    let q0 = [0.1, 0.7];
    for i in 0..2 {
        let expected = q0[i] + 0.5 * a[i] * dt * dt;
        // Third-order terms (the jerk from the changing M(q)) are ~dt times smaller.
        let scale = (0.5 * a[i] * dt * dt).abs();
        assert!(
            (arm.q_rad()[i] - expected).abs() < 1e-4 * scale,
            "axis {i}: {} vs {expected}",
            arm.q_rad()[i]
        );
        assert!((arm.qd_rad_s()[i] - a[i] * dt).abs() < 1e-4 * (a[i] * dt).abs());
        assert!((arm.motor_angle_rad(i) - 50.0 * arm.q_rad()[i]).abs() < 1e-15);
    }
}

/// FK(IK(p)) == p over a grid of the reachable annulus, for both elbows, and the
/// elbow choice fixes the sign of q2.
#[test]
fn fk_of_ik_round_trips_over_workspace() {
    let p = ArmParams::paper();
    let (rmin, rmax) = p.reach_m();
    let mut checked = 0;
    for r in grid(20, rmin, rmax) {
        for th in grid(36, -PI, PI) {
            let target = [r * th.cos(), r * th.sin()];
            for elbow in [Elbow::Up, Elbow::Down] {
                let q = p.inverse_kinematics(target, elbow).unwrap();
                let back = p.forward_kinematics(q);
                assert!(
                    (back[0] - target[0]).abs() < 1e-12 && (back[1] - target[1]).abs() < 1e-12,
                    "{target:?} -> {q:?} -> {back:?}"
                );
                match elbow {
                    Elbow::Up => assert!(q[1] <= 0.0),
                    Elbow::Down => assert!(q[1] >= 0.0),
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 21 * 37 * 2);
}

/// IK(FK(q)) == q for joint angles in (-pi, pi) with the elbow of q2 (grid offset
/// from the q2 = 0 singularity, where the elbow angle is ill-conditioned: a 1e-16
/// radius error moves q2 by 1e-8).
#[test]
fn ik_of_fk_recovers_joint_angles() {
    let p = ArmParams::paper();
    for q1 in grid(10, -3.0, 3.0) {
        for q2 in grid(10, -2.95, 3.05) {
            let q = p
                .inverse_kinematics(p.forward_kinematics([q1, q2]), Elbow::of(q2))
                .unwrap();
            assert!(
                (q[0] - q1).abs() < 1e-9 && (q[1] - q2).abs() < 1e-9,
                "{q1},{q2} -> {q:?}"
            );
        }
    }
}

/// Unreachable targets (too far, too close, non-finite) are errors, never NaN angles.
#[test]
fn unreachable_targets_are_errors() {
    let p = ArmParams::paper();
    for target in [
        [0.41, 0.0],
        [0.0, -1.0],
        [0.05, 0.0],
        [0.0, 0.0],
        [1e300, 1e300],
    ] {
        for elbow in [Elbow::Up, Elbow::Down] {
            match p.inverse_kinematics(target, elbow) {
                Err(KinematicsError::Unreachable { .. }) => {}
                other => panic!("{target:?}: {other:?}"),
            }
        }
    }
    for target in [[f64::NAN, 0.1], [0.1, f64::INFINITY]] {
        assert_eq!(
            p.inverse_kinematics(target, Elbow::Up),
            Err(KinematicsError::NonFinite)
        );
    }
}

/// The Jacobian matches a central finite difference of the forward kinematics.
#[test]
fn jacobian_matches_finite_difference() {
    let p = ArmParams::paper();
    let eps = 1e-6;
    for q in [[0.0, 0.0], [0.3, 1.2], [-2.0, -0.4]] {
        let j = p.jacobian(q);
        for col in 0..2 {
            let mut qp = q;
            let mut qm = q;
            qp[col] += eps;
            qm[col] -= eps;
            let (fp, fm) = (p.forward_kinematics(qp), p.forward_kinematics(qm));
            for row in 0..2 {
                let fd = (fp[row] - fm[row]) / (2.0 * eps);
                assert!((fd - j[row][col]).abs() < 1e-8, "{q:?} [{row}][{col}]");
            }
        }
    }
}

/// Torques that alternate in sign over a run (motor side, N m).
fn torque_profile(t: f64) -> [f64; 2] {
    [
        0.4 * (2.0 * PI * 1.5 * t).sin(),
        -0.2 * (2.0 * PI * 2.5 * t).cos(),
    ]
}

fn run_arm(params: ArmParams, substeps: u32, seconds: f64) -> TwoLinkArm {
    let mut arm = TwoLinkArm::new(params, [Disturbance::None; 2], substeps).unwrap();
    arm.set_state([0.3, 0.8], [0.0, 0.0]);
    let ticks = (seconds * 1000.0).round() as usize;
    for k in 0..ticks {
        arm.advance(1e-3, &torque_profile(k as f64 * 1e-3));
    }
    arm
}

/// With the paper's friction, halving the sub-step converges: successive differences
/// of the joint state after 1 s shrink (at least first order), and the default
/// sub-step is within 1e-5 rad of a 64-sub-step reference.
#[test]
fn arm_with_paper_friction_converges_when_step_halved() {
    let p = ArmParams::paper();
    let runs: Vec<TwoLinkArm> = [4, 8, 16, 32, 64]
        .iter()
        .map(|&n| run_arm(p, n, 1.0))
        .collect();
    let diff = |a: &TwoLinkArm, b: &TwoLinkArm| {
        (0..2)
            .map(|i| (a.q_rad()[i] - b.q_rad()[i]).abs())
            .fold(0.0, f64::max)
    };
    let d: Vec<f64> = runs.windows(2).map(|w| diff(&w[0], &w[1])).collect();
    for w in d.windows(2) {
        assert!(w[1] < 0.45 * w[0], "differences {d:?}");
    }
    assert!(diff(&runs[0], &runs[4]) < 5e-6, "differences {d:?}");
    // The friction really acted (the run is not frictionless).
    let free = run_arm(p.without_friction(), 4, 1.0);
    assert!(diff(&runs[0], &free) > 1e-3);
}

/// A stiff LuGre set (sigma0 = 1e5 N m/rad on the motor shaft, the classic
/// Canudas de Wit values) stays finite and bounded at the default sub-step: |z| within
/// Fs/sigma0, joint speeds below what the torques could give without friction.
#[test]
fn stiff_friction_stays_finite_and_bounded() {
    let stiff = LuGreParams {
        sigma0_nm_per_rad: 1e5,
        sigma1_nm_s_per_rad: 316.0,
        sigma2_nm_s_per_rad: 0.004,
        coulomb_nm: 0.1,
        stiction_nm: 0.15,
        stribeck: Stribeck::Gaussian {
            velocity_rad_s: 0.01,
        },
    };
    let mut p = ArmParams::paper();
    p.drives[0].friction = Some(stiff);
    p.drives[1].friction = Some(stiff);
    let mut arm = TwoLinkArm::new(p, [Disturbance::None; 2], TwoLinkArm::DEFAULT_SUBSTEPS).unwrap();
    arm.set_state([0.3, 0.8], [0.0, 0.0]);
    let zmax = stiff.stiction_nm / stiff.sigma0_nm_per_rad;
    let mut stuck_moved: f64 = 0.0;
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        // First second: below breakaway (|tau| < Fc), then well above it.
        let gain = if t < 1.0 { 0.2 } else { 1.0 };
        let tau = torque_profile(t).map(|x| gain * x);
        arm.advance(1e-3, &tau);
        for i in 0..2 {
            assert!(arm.q_rad()[i].is_finite() && arm.qd_rad_s()[i].is_finite());
            assert!(arm.bristle_z_rad(i).abs() <= zmax * (1.0 + 1e-12));
            assert!(
                arm.qd_rad_s()[i].abs() < 20.0,
                "t {t}: {:?}",
                arm.qd_rad_s()
            );
            assert!(arm.friction_torque_nm(i).is_finite());
        }
        if t < 1.0 {
            stuck_moved = stuck_moved.max((arm.q_rad()[0] - 0.3).abs());
        }
    }
    assert_eq!(arm.non_finite_inputs(), 0);
    // Below breakaway the joint only deflects by the pre-sliding amount (micro-radians).
    assert!(stuck_moved < 1e-4, "moved {stuck_moved} rad while stuck");
    // Above breakaway it slides.
    assert!((arm.q_rad()[0] - 0.3).abs() > 1e-2);
}

/// Non-finite torques are applied as zero and counted; the state stays finite.
#[test]
fn non_finite_torque_is_reported_not_propagated() {
    let mut arm = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
    arm.advance(1e-3, &[f64::NAN, 0.1]);
    arm.advance(f64::INFINITY, &[0.0, 0.0]);
    assert_eq!(arm.non_finite_inputs(), 2);
    assert!(arm.q_rad().iter().all(|v| v.is_finite()));
    assert!((arm.time_s() - 1e-3).abs() < 1e-18);
}

/// A sine disturbance acts at the joint: a frictionless arm at rest, no torque,
/// starts moving and the disturbance is reported.
#[test]
fn disturbance_acts_at_the_joint() {
    let p = ArmParams::paper().without_friction();
    let mut arm = TwoLinkArm::new(
        p,
        [
            Disturbance::None,
            Disturbance::Step {
                amplitude_nm: 0.5,
                start_s: 0.0,
            },
        ],
        4,
    )
    .unwrap();
    arm.set_state([0.0, 1.0], [0.0, 0.0]);
    arm.advance(1e-4, &[0.0, 0.0]);
    let a = p.forward_dynamics([0.0, 1.0], [0.0, 0.0], [0.0, 0.5]);
    assert!((arm.qd_rad_s()[1] - a[1] * 1e-4).abs() < 1e-6 * (a[1] * 1e-4).abs());
    assert_eq!(arm.disturbance_torque_nm(1), 0.5);
    assert_eq!(arm.disturbance_torque_nm(0), 0.0);
}

/// Absurd but finite inputs (1e300 N m, a 1e-300 s tick, a 1e6 s tick) neither panic nor
/// leave a non-finite state; a step that would overflow is rejected and counted.
#[test]
fn extreme_finite_inputs_do_not_poison_the_state() {
    let mut arm = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
    arm.set_state([0.3, 0.8], [0.1, -0.1]);
    arm.advance(1e-3, &[1e300, -1e300]);
    arm.advance(1e-300, &[0.1, 0.1]);
    arm.advance(1e6, &[0.1, 0.1]);
    for i in 0..2 {
        assert!(arm.q_rad()[i].is_finite() && arm.qd_rad_s()[i].is_finite());
        assert!(arm.bristle_z_rad(i).is_finite());
        assert!(arm.friction_torque_nm(i).is_finite());
    }
}
