//! LuGre friction compensation: steady state, reflection through the gear, modes,
//! closed-loop effect, input checks.

mod laws_support;

use laws_support::Inertia;
use servolab_control::ControlError;
use servolab_control::cascade::{Cascade, CascadeConfig};
use servolab_control::friction::{FrictionCompConfig, FrictionCompMode, FrictionCompensator};
use servolab_plant::{LuGre, LuGreParams};

const T: f64 = 1e-3;
const N: f64 = 50.0;

fn cfg(lugre: LuGreParams, mode: FrictionCompMode) -> FrictionCompConfig {
    FrictionCompConfig {
        lugre,
        gear_ratio: N,
        mode,
        period_s: T,
    }
}

/// At constant joint velocity the compensation converges to the LuGre steady state
/// reflected through the gear, `N * F_ss(N v)`, in both modes and both directions,
/// including the Stribeck region; it pushes in the direction of motion.
#[test]
fn steady_state_equals_reflected_lugre_steady_state() {
    for params in [LuGreParams::paper_joint1(), LuGreParams::paper_joint2()] {
        for mode in [FrictionCompMode::FeedForward, FrictionCompMode::Observer] {
            for v in [0.02, -0.02, 0.3, -1.5] {
                let mut fc = FrictionCompensator::new(cfg(params, mode)).unwrap();
                let mut out = 0.0;
                for _ in 0..20_000 {
                    out = fc.step(v, v);
                }
                let expect = N * params.steady_state_nm(N * v);
                assert!(
                    (out - expect).abs() < 1e-9 * expect.abs(),
                    "{mode:?} v={v}: {out} vs {expect}"
                );
                assert!(out * v > 0.0, "compensation must push along the motion");
            }
        }
    }
}

/// Step by step the compensator is `N * LuGre(N v)` of the plant crate's model, for an
/// arbitrary velocity history (the same model and reflection as the plant).
#[test]
fn compensation_is_the_plant_lugre_reflected_through_the_gear() {
    let params = LuGreParams::paper_joint1();
    let mut fc = FrictionCompensator::new(cfg(params, FrictionCompMode::FeedForward)).unwrap();
    let mut reference = LuGre::new(params);
    for k in 0..3000 {
        let v = 0.4 * (f64::from(k) * T * 3.0).sin() + if k > 1500 { 0.05 } else { 0.0 };
        let got = fc.step(v, f64::NAN);
        let want = N * reference.step(N * v, T);
        assert_eq!(got, want, "step {k}");
    }
    assert_eq!(
        fc.non_finite_inputs(),
        0,
        "the unused measured velocity is ignored"
    );
}

/// The mode picks the velocity: feed-forward follows the desired one, the observer the
/// measured one.
#[test]
fn mode_selects_the_driving_velocity() {
    let params = LuGreParams::paper_joint2();
    let mut ff = FrictionCompensator::new(cfg(params, FrictionCompMode::FeedForward)).unwrap();
    let mut obs = FrictionCompensator::new(cfg(params, FrictionCompMode::Observer)).unwrap();
    let (mut a, mut b) = (0.0, 0.0);
    for _ in 0..20_000 {
        a = ff.step(0.5, -0.5);
        b = obs.step(0.5, -0.5);
    }
    assert!(a > 0.0 && b < 0.0, "{a} {b}");
    assert!((a + b).abs() < 1e-9 * a, "symmetric model: {a} vs {b}");
}

/// Closed loop on an inertia with the "true" friction equal to the identified one: a
/// cascade without velocity integral lags on a ramp because of friction; adding the
/// feed-forward compensation removes the steady-state error.
#[test]
fn feed_forward_compensation_removes_friction_lag_on_a_ramp() {
    let params = LuGreParams::paper_joint1();
    let j = 0.15;
    let mut cc = CascadeConfig::from_bandwidths(j, 6.0, 30.0, 150.0, 200.0, T);
    cc.ki_vel_nm_per_rad = 0.0;
    let v = 0.2;
    let run = |compensate: bool| {
        let mut cascade = Cascade::new(cc).unwrap();
        let mut fc = FrictionCompensator::new(cfg(params, FrictionCompMode::FeedForward)).unwrap();
        let mut true_friction = LuGre::new(params);
        let mut plant = Inertia::new(j, 0.0);
        let mut e = 0.0;
        for k in 0..20_000 {
            let q_ref = v * f64::from(k) * T;
            let u = cascade.step(q_ref, v, plant.q_rad).torque_nm;
            let ff = if compensate {
                fc.step(v, f64::NAN)
            } else {
                0.0
            };
            let friction = N * true_friction.step(N * plant.w_rad_s, T);
            e = q_ref - plant.q_rad;
            plant.step(u + ff - friction, T);
        }
        e
    };
    let lag = run(false);
    let compensated = run(true);
    assert!(
        lag > 1e-3,
        "friction must make the uncompensated loop lag: {lag}"
    );
    assert!(compensated.abs() < 1e-6, "compensated error {compensated}");
}

/// A non-finite driving velocity holds the last output and is counted.
#[test]
fn non_finite_driving_velocity_holds_last_output() {
    let mut fc =
        FrictionCompensator::new(cfg(LuGreParams::paper_joint1(), FrictionCompMode::Observer))
            .unwrap();
    let last = fc.step(0.0, 0.3);
    let z = fc.bristle_rad();
    assert_eq!(fc.step(0.0, f64::NAN), last);
    assert_eq!(fc.bristle_rad(), z);
    assert_eq!(fc.non_finite_inputs(), 1);
    fc.reset();
    assert_eq!(fc.bristle_rad(), 0.0);
    assert_eq!(fc.output_nm(), 0.0);
}

/// Every field is checked; the error names it (`lugre` for a LuGre sub-field, which
/// the message then names).
#[test]
fn constructor_rejects_bad_parameters_naming_the_field() {
    let good = cfg(LuGreParams::paper_joint1(), FrictionCompMode::FeedForward);
    let mut bad_lugre = good;
    bad_lugre.lugre.sigma0_nm_per_rad = -1.0;
    let mut bad_stiction = good;
    bad_stiction.lugre.stiction_nm = f64::NAN;
    let mut zero_gear = good;
    zero_gear.gear_ratio = 0.0;
    let mut nan_gear = good;
    nan_gear.gear_ratio = f64::NAN;
    let mut zero_period = good;
    zero_period.period_s = 0.0;
    for (c, field, sub) in [
        (bad_lugre, "lugre", "sigma0_nm_per_rad"),
        (bad_stiction, "lugre", "stiction_nm"),
        (zero_gear, "gear_ratio", ""),
        (nan_gear, "gear_ratio", ""),
        (zero_period, "period_s", ""),
    ] {
        match FrictionCompensator::new(c) {
            Err(ControlError::InvalidParameter { field: f, problem }) => {
                assert_eq!(f, field);
                assert!(problem.contains(sub), "{problem}");
            }
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
}
