//! Properties of the two-joint adaptive open-loop observer (`ArmObserver`).

use servolab_control::ControlError;
use servolab_control::observer::{AdaptiveLawConfig, ArmObserver, ArmObserverConfig, GammaType};
use servolab_plant::{ArmParams, Disturbance, Plant, TwoLinkArm};

const T: f64 = 1e-3;

fn nominal() -> ArmParams {
    ArmParams::paper().without_friction()
}

/// Apply joint-side torques to the plant (which takes motor-shaft torques).
fn advance_joint(plant: &mut TwoLinkArm, tau_joint_nm: [f64; 2]) {
    let n = [
        plant.params().drives[0].gear_ratio,
        plant.params().drives[1].gear_ratio,
    ];
    plant.advance(T, &[tau_joint_nm[0] / n[0], tau_joint_nm[1] / n[1]]);
}

/// A PD joint controller tracking a slow two-joint sine around an elbow-bent pose.
fn pd(t: f64, q: [f64; 2], qd: [f64; 2]) -> [f64; 2] {
    let r = [
        0.3 * (2.0 * std::f64::consts::PI * 0.5 * t).sin(),
        1.0 + 0.4 * (2.0 * std::f64::consts::PI * 0.7 * t).cos(),
    ];
    [
        100.0 * (r[0] - q[0]) - 8.0 * qd[0],
        50.0 * (r[1] - q[1]) - 4.0 * qd[1],
    ]
}

/// The paper's arm settings validate and give the paper's per-joint
/// `P = [[88.571, 50], [50, 107.143]]`.
#[test]
fn paper_config_gives_paper_p() {
    let obs = ArmObserver::new(ArmObserverConfig::paper(nominal())).unwrap();
    let p = obs.p_matrix();
    let want = [[620.0 / 7.0, 50.0], [50.0, 750.0 / 7.0]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((p[i][j] - want[i][j]).abs() < 1e-10, "{p:?}");
        }
    }
    assert_eq!(obs.gains(), [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]);
}

/// With no model mismatch (frictionless plant equal to the nominal arm, one RK4 step per
/// period like the observer's own model) and no disturbance, the error state stays zero
/// while the arm moves under a PD controller, with adaptation and robust term on.
#[test]
fn exact_nominal_plant_keeps_error_zero() {
    let cfg = ArmObserverConfig::paper(nominal());
    let mut obs = ArmObserver::new(cfg).unwrap();
    let mut plant = TwoLinkArm::new(nominal(), [Disturbance::None; 2], 1).unwrap();
    plant.set_state([0.1, 0.9], [0.0, 0.0]);
    obs.reset(plant.q_rad(), plant.qd_rad_s());
    let mut worst: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for k in 0..5000 {
        let (q, qd) = (plant.q_rad(), plant.qd_rad_s());
        let u = pd(f64::from(k) * T, q, qd);
        let out = obs.step(q, qd, u).unwrap();
        for v in out.error_rad.iter().chain(&out.error_rad_s) {
            worst = worst.max(v.abs());
        }
        moved = moved.max(qd[0].abs()).max(qd[1].abs());
        advance_joint(
            &mut plant,
            [u[0] - out.compensation_nm[0], u[1] - out.compensation_nm[1]],
        );
    }
    assert!(moved > 0.5, "the arm must move: {moved}");
    assert!(worst < 1e-9, "error left zero: {worst}");
    assert_eq!(plant.non_finite_inputs(), 0);
}

/// With zero gains and the robust term alone, a small step disturbance on the arm at rest
/// drives each joint's error along `x_e' = A_k x_e + [0; b]`, `b = M(q0)^-1 d`: the term
/// `u_rc = -M_r(q) (K1 e + K2 e')` places the error dynamics at `A_k` (complex poles
/// `-0.35 +- 0.61i` for the paper's `K1 = -0.5`, `K2 = -0.7`). With the opposite sign of
/// `u_rc` the error would diverge.
#[test]
fn step_disturbance_error_follows_a_k() {
    let d = [2e-3, -1e-3];
    let cfg = ArmObserverConfig {
        gamma_init: [[0.0; 3]; 2],
        gamma_min: [[0.0; 3]; 2],
        gamma_max: [[0.0; 3]; 2],
        law: AdaptiveLawConfig {
            gamma_type: GammaType::P,
            adaptive: false,
            ..ArmObserverConfig::paper(nominal()).law
        },
        ..ArmObserverConfig::paper(nominal())
    };
    let q0 = [0.2, 1.2];
    let mut plant = TwoLinkArm::new(
        nominal(),
        [
            Disturbance::Step {
                amplitude_nm: d[0],
                start_s: 0.0,
            },
            Disturbance::Step {
                amplitude_nm: d[1],
                start_s: 0.0,
            },
        ],
        1,
    )
    .unwrap();
    plant.set_state(q0, [0.0; 2]);
    let mut obs = ArmObserver::new(cfg).unwrap();
    obs.reset(q0, [0.0; 2]);
    let m = nominal().mass_matrix(q0);
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let b = [
        (m[1][1] * d[0] - m[0][1] * d[1]) / det,
        (m[0][0] * d[1] - m[1][0] * d[0]) / det,
    ];
    // Reference: x' = A_k x + [0; b] per joint, fine RK4 (10 sub-steps per tick).
    let (a21, a22) = (cfg.law.a_k_lower_row[0], cfg.law.a_k_lower_row[1]);
    let mut x = [[0.0; 2]; 2];
    let scale = b[0].abs().max(b[1].abs()) / a21.abs();
    let mut peak: f64 = 0.0;
    for _ in 0..20_000 {
        let out = obs.step(plant.q_rad(), plant.qd_rad_s(), [0.0; 2]).unwrap();
        for (j, xj) in x.iter().enumerate() {
            assert!(
                (out.error_rad[j] - xj[0]).abs() < 0.01 * scale,
                "joint {j}: e {} vs A_k {}",
                out.error_rad[j],
                xj[0]
            );
            assert!((out.error_rad_s[j] - xj[1]).abs() < 0.01 * scale);
            peak = peak.max(out.error_rad[j].abs());
        }
        advance_joint(
            &mut plant,
            [-out.compensation_nm[0], -out.compensation_nm[1]],
        );
        for (j, xj) in x.iter_mut().enumerate() {
            let f = |s: [f64; 2]| [s[1], a21 * s[0] + a22 * s[1] + b[j]];
            let h = T / 10.0;
            for _ in 0..10 {
                let k1 = f(*xj);
                let k2 = f([xj[0] + h / 2.0 * k1[0], xj[1] + h / 2.0 * k1[1]]);
                let k3 = f([xj[0] + h / 2.0 * k2[0], xj[1] + h / 2.0 * k2[1]]);
                let k4 = f([xj[0] + h * k3[0], xj[1] + h * k3[1]]);
                for i in 0..2 {
                    xj[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
        }
    }
    // After 20 s the errors have settled at the A_k steady state b / (-a21).
    assert!(peak > 0.5 * scale, "the disturbance must excite the error");
    for j in 0..2 {
        assert!((x[j][0] - b[j] / -a21).abs() < 1e-3 * scale);
    }
}

/// The observer's purpose on the arm: against a plant with the paper's LuGre friction
/// (which the frictionless nominal model lacks), the adaptive observer keeps the plant
/// close to the nominal model: the RMS of `q - q_r` is several times smaller than with
/// the compensation switched off (same feedback, `c` not applied).
#[test]
fn friction_mismatch_is_compensated() {
    let run = |apply: bool| {
        let mut obs = ArmObserver::new(ArmObserverConfig::paper(nominal())).unwrap();
        let mut plant = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
        plant.set_state([0.0, 1.0], [0.0; 2]);
        obs.reset(plant.q_rad(), plant.qd_rad_s());
        let (mut sum_sq, mut n) = (0.0, 0);
        for k in 0..6000 {
            let (q, qd) = (plant.q_rad(), plant.qd_rad_s());
            let u = pd(f64::from(k) * T, q, qd);
            let out = obs.step(q, qd, u).unwrap();
            if k >= 1000 {
                sum_sq += out.error_rad[0].powi(2) + out.error_rad[1].powi(2);
                n += 1;
            }
            let c = if apply { out.compensation_nm } else { [0.0; 2] };
            advance_joint(&mut plant, [u[0] - c[0], u[1] - c[1]]);
        }
        ((sum_sq / f64::from(n)).sqrt(), obs.gains())
    };
    let (off, _) = run(false);
    let (on, gains) = run(true);
    eprintln!("|q - q_r| RMS: observer off {off:.3e} rad, on {on:.3e} rad; gains {gains:?}");
    assert!(on < off / 5.0, "on {on} vs off {off}");
}

/// A non-finite input is reported, naming it, and leaves the state unchanged.
#[test]
fn non_finite_input_rejected_state_unchanged() {
    let mut a = ArmObserver::new(ArmObserverConfig::paper(nominal())).unwrap();
    a.step([0.1, 0.2], [0.3, 0.4], [1.0, 2.0]).unwrap();
    let b = a.clone();
    for (q, qd, u, name) in [
        ([f64::NAN, 0.0], [0.0; 2], [0.0; 2], "q_meas_rad"),
        ([0.0; 2], [0.0, f64::INFINITY], [0.0; 2], "qd_meas_rad_s"),
        ([0.0; 2], [0.0; 2], [f64::NAN, 0.0], "u_nm"),
    ] {
        assert_eq!(a.step(q, qd, u), Err(ControlError::NonFiniteInput(name)));
    }
    assert_eq!(a, b);
}

/// `reset` is bumpless: measuring the reset state gives zero errors and zero compensation.
#[test]
fn reset_is_bumpless() {
    let mut obs = ArmObserver::new(ArmObserverConfig::paper(nominal())).unwrap();
    for k in 0..100 {
        obs.step([0.01 * f64::from(k), 0.5], [1.0, -1.0], [3.0, 1.0])
            .unwrap();
    }
    obs.reset([0.4, -0.8], [2.0, 1.0]);
    let out = obs.step([0.4, -0.8], [2.0, 1.0], [0.0; 2]).unwrap();
    assert_eq!(out.compensation_nm, [0.0; 2]);
    assert_eq!(obs.gains(), [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]);
}

/// The compensation terms follow their definitions on one step from a known error:
/// `u_hat_d,j = Gamma_j . [e_j, T e_j, e_j']` and `u_rc = -M_r(q) (K1 e + K2 e')`.
#[test]
fn compensation_terms_match_the_definition() {
    let cfg = ArmObserverConfig {
        law: AdaptiveLawConfig {
            adaptive: false,
            ..ArmObserverConfig::paper(nominal()).law
        },
        ..ArmObserverConfig::paper(nominal())
    };
    let mut obs = ArmObserver::new(cfg).unwrap();
    obs.reset([0.0; 2], [0.0; 2]);
    let (e, ed) = ([1e-3, -2e-3], [0.05, 0.02]);
    let out = obs.step(e, ed, [0.0; 2]).unwrap();
    let m = nominal().mass_matrix(e);
    let v = [-0.5 * e[0] - 0.7 * ed[0], -0.5 * e[1] - 0.7 * ed[1]];
    for j in 0..2 {
        let g = cfg.gamma_init[j];
        let u_hat = g[0] * e[j] + g[1] * T * e[j] + g[2] * ed[j];
        let u_rc = -(m[j][0] * v[0] + m[j][1] * v[1]);
        assert!((out.u_hat_d_nm[j] - u_hat).abs() < 1e-14, "{out:?}");
        assert!((out.u_rc_nm[j] - u_rc).abs() < 1e-14, "{out:?}");
        assert_eq!(out.compensation_nm[j], out.u_hat_d_nm[j] + out.u_rc_nm[j]);
    }
}

/// One adaptation step follows `Gamma_j' = eta s_j E_j`, `s = M_r(q)^-1 (p12 e + p22 e')`.
#[test]
fn one_adaptation_step_matches_the_law() {
    let cfg = ArmObserverConfig {
        gamma_min: [[-1e9; 3]; 2],
        gamma_max: [[1e9; 3]; 2],
        ..ArmObserverConfig::paper(nominal())
    };
    let mut obs = ArmObserver::new(cfg).unwrap();
    obs.reset([0.0; 2], [0.0; 2]);
    let (e, ed) = ([1e-3, -2e-3], [0.05, 0.02]);
    obs.step(e, ed, [0.0; 2]).unwrap();
    let m = nominal().mass_matrix(e);
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let w = [
        50.0 * e[0] + 750.0 / 7.0 * ed[0],
        50.0 * e[1] + 750.0 / 7.0 * ed[1],
    ];
    let s = [
        (m[1][1] * w[0] - m[0][1] * w[1]) / det,
        (m[0][0] * w[1] - m[1][0] * w[0]) / det,
    ];
    let g = obs.gains();
    for j in 0..2 {
        let big_e = [e[j], T * e[j], ed[j]];
        for i in 0..3 {
            let want = cfg.gamma_init[j][i] + T * cfg.law.adaptation_rate * s[j] * big_e[i];
            assert!((g[j][i] - want).abs() < 1e-9, "{g:?}");
        }
    }
}

/// `validate` names the offending field.
#[test]
fn validate_names_fields() {
    let base = ArmObserverConfig::paper(nominal());
    let mut bad_nominal = nominal();
    bad_nominal.links[1].mass_kg = -1.0;
    let mut bad_init = base;
    bad_init.gamma_init[1][2] = 100.0;
    let cases = [
        (
            ArmObserverConfig {
                period_s: -1.0,
                ..base
            },
            "period_s",
        ),
        (
            ArmObserverConfig {
                nominal: bad_nominal,
                ..base
            },
            "nominal",
        ),
        (bad_init, "gamma_init[1][2]"),
        (
            ArmObserverConfig {
                law: AdaptiveLawConfig {
                    adaptation_rate: f64::NAN,
                    ..base.law
                },
                ..base
            },
            "adaptation_rate",
        ),
        (
            ArmObserverConfig {
                law: AdaptiveLawConfig {
                    a_k_lower_row: [-0.5, 0.7],
                    ..base.law
                },
                ..base
            },
            "a_k_lower_row",
        ),
        (
            ArmObserverConfig {
                law: AdaptiveLawConfig {
                    q_lyapunov: [[50.0, 60.0], [60.0, 50.0]],
                    ..base.law
                },
                ..base
            },
            "q_lyapunov",
        ),
    ];
    for (cfg, want) in cases {
        match ArmObserver::new(cfg) {
            Err(ControlError::InvalidParameter { field, .. }) => assert_eq!(field, want),
            other => panic!("{want}: expected InvalidParameter, got {other:?}"),
        }
    }
}

/// Seed notes section 3: at 1 kHz with the paper's `Gamma_d2 = 40`, a direct-drive joint 2
/// is far past the sampled-loop limit `g T / J < 2`, while the `N = 50` transmission
/// brings it well inside.
#[test]
fn sampled_loop_ratio_direct_drive_vs_geared() {
    let geared = ArmObserverConfig::paper(nominal());
    let r = geared.sampled_loop_ratios([0.0; 2]);
    assert!(r[0] < 0.5 && r[1] < 0.5, "{r:?}");
    let mut direct = nominal();
    for d in direct.drives.iter_mut() {
        d.gear_ratio = 1.0;
    }
    let dd = ArmObserverConfig::paper(direct);
    let j = dd.min_effective_inertia_kg_m2();
    assert!(j[1] > 4e-3 && j[1] < 5e-3, "{j:?}");
    let r = dd.sampled_loop_ratios([0.0; 2]);
    assert!(r[1] > 8.0, "{r:?}");
}
