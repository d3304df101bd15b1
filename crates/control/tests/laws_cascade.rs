//! Position/velocity cascade: ramp tracking, bumpless reset, anti-windup, input checks.

mod laws_support;

use laws_support::Inertia;
use servolab_control::ControlError;
use servolab_control::cascade::{Cascade, CascadeConfig};

const T: f64 = 1e-3;

/// A field name and a way to spoil that field.
type Spoil<C> = (&'static str, fn(&mut C));
const J: f64 = 0.105; // joint-2 rotor reflected through N = 50 (seed notes, section 3)

fn arm_cfg() -> CascadeConfig {
    CascadeConfig::from_bandwidths(J, 6.0, 30.0, 150.0, 95.0, T)
}

/// Run the cascade on `plant` along `q_ref(t) = q0 + v t` for `steps`, with an external
/// torque `load_nm`; returns the last position error.
fn run_ramp(
    c: &mut Cascade,
    plant: &mut Inertia,
    q0: f64,
    v: f64,
    load_nm: f64,
    steps: u32,
) -> f64 {
    let mut e = 0.0;
    for k in 0..steps {
        let t = f64::from(k) * T;
        let q_ref = q0 + v * t;
        let out = c.step(q_ref, v, plant.q_rad);
        e = q_ref - plant.q_rad;
        plant.step(out.torque_nm + load_nm, T);
    }
    e
}

/// With velocity feed-forward and a P position loop, a ramp on a pure inertia is
/// tracked with zero steady-state error; the velocity estimate converges to the slope.
#[test]
fn ramp_on_pure_inertia_has_zero_steady_state_error() {
    let mut c = Cascade::new(arm_cfg()).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let e = run_ramp(&mut c, &mut plant, 0.0, 0.8, 0.0, 4000);
    assert!(e.abs() < 1e-9, "steady-state ramp error {e} rad");
    let out = c.output();
    assert!((out.velocity_est_rad_s - 0.8).abs() < 1e-8);
    assert!(!out.saturated);
}

/// The same holds with viscous friction and a constant load: the velocity integrator
/// takes the torque, the position error still goes to zero.
#[test]
fn ramp_with_viscous_friction_and_load_has_zero_steady_state_error() {
    let mut c = Cascade::new(arm_cfg()).unwrap();
    let mut plant = Inertia::new(J, 0.3);
    let e = run_ramp(&mut c, &mut plant, 0.0, -0.5, 2.0, 6000);
    assert!(e.abs() < 1e-9, "steady-state ramp error {e} rad");
    // Torque balance: u + load - B v = 0.
    let expect = 0.3 * -0.5 - 2.0;
    assert!((c.velocity_integral_nm() - expect).abs() < 1e-6);
}

/// Without the velocity feed-forward the P loop has the classical velocity error
/// `v / Kp_pos`: the feed-forward is what removes it (guards the ramp test's meaning).
#[test]
fn without_feed_forward_a_ramp_lags_by_v_over_kp() {
    let cfg = arm_cfg();
    let mut c = Cascade::new(cfg).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let mut e = 0.0;
    for k in 0..4000 {
        let q_ref = 0.8 * f64::from(k) * T;
        let out = c.step(q_ref, 0.0, plant.q_rad);
        e = q_ref - plant.q_rad;
        plant.step(out.torque_nm, T);
    }
    // The lag is set at the sample instant before the last step; allow that offset.
    let lag = 0.8 / cfg.kp_pos_per_s;
    assert!((e - lag).abs() < 1e-3 * lag + 0.8 * T, "{e} vs {lag}");
}

/// Reset at a re-zeroed encoder is bumpless: the first step on the new angle at rest
/// gives zero torque (without the reset, the velocity estimator would see a huge jump).
#[test]
fn reset_is_bumpless_after_re_homing() {
    let mut c = Cascade::new(arm_cfg()).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    run_ramp(&mut c, &mut plant, 0.0, 0.0, 0.0, 100);
    let rehomed = plant.q_rad + 12.0;
    let mut without = c.clone();
    c.reset(rehomed);
    let out = c.step(rehomed, 0.0, rehomed);
    assert_eq!(out.torque_nm, 0.0);
    assert_eq!(out.velocity_est_rad_s, 0.0);
    let spike = without.step(rehomed, 0.0, rehomed);
    assert!(
        spike.torque_nm.abs() > 1.0,
        "the scenario must produce a spike without reset"
    );
}

/// `reset_moving` hands over a moving, loaded axis without a torque jump.
#[test]
fn reset_moving_continues_the_torque() {
    let mut c = Cascade::new(arm_cfg()).unwrap();
    let mut plant = Inertia::new(J, 0.3);
    let (v, load) = (0.4, 1.5);
    run_ramp(&mut c, &mut plant, 0.0, v, load, 5000);
    let torque = c.output().torque_nm;
    let mut fresh = Cascade::new(arm_cfg()).unwrap();
    fresh.reset_moving(plant.q_rad, plant.w_rad_s, torque);
    let q_ref = plant.q_rad + v * T;
    plant.step(torque + load, T);
    let out = fresh.step(q_ref, v, plant.q_rad);
    assert!(
        (out.torque_nm - torque).abs() < 1e-6 * torque.abs(),
        "{} vs {torque}",
        out.torque_nm
    );
}

/// With a position integrator and a velocity limit, a large step drives the velocity
/// command into its clamp; the position integrator does not grow while clamped, and
/// the move ends with a small overshoot.
#[test]
fn position_integrator_does_not_wind_up_on_velocity_clamp() {
    let mut cfg = arm_cfg();
    cfg.ki_pos_per_s2 = cfg.kp_pos_per_s * cfg.kp_pos_per_s / 8.0;
    cfg.velocity_limit_rad_s = 0.5;
    let mut c = Cascade::new(cfg).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let target = 2.0;
    let mut clamped_steps = 0;
    let mut peak: f64 = 0.0;
    for _ in 0..8000 {
        let before = c.position_integral_rad_s();
        let out = c.step(target, 0.0, plant.q_rad);
        if (out.velocity_cmd_rad_s.abs() - 0.5).abs() < 1e-12 {
            clamped_steps += 1;
            assert!(
                c.position_integral_rad_s() <= before + 1e-15,
                "integrator grew while clamped"
            );
        }
        plant.step(out.torque_nm, T);
        peak = peak.max(plant.q_rad);
    }
    assert!(
        clamped_steps > 2000,
        "scenario must clamp for a long time: {clamped_steps}"
    );
    let overshoot = (peak - target) / target;
    assert!(overshoot < 0.02, "overshoot {overshoot}");
    assert!((plant.q_rad - target).abs() < 1e-6);
}

/// The torque never exceeds the limit and `saturated` reports it.
#[test]
fn torque_is_limited_and_saturation_reported() {
    let mut cfg = arm_cfg();
    cfg.torque_limit_nm = 0.5;
    let mut c = Cascade::new(cfg).unwrap();
    let out = c.step(1.0, 0.0, 0.0);
    assert_eq!(out.torque_nm, 0.5);
    assert!(out.saturated);
}

/// A non-finite reference or angle holds the last torque and is counted.
#[test]
fn non_finite_input_holds_last_torque() {
    let mut c = Cascade::new(arm_cfg()).unwrap();
    let good = c.step(0.01, 0.0, 0.0);
    for (r, v, m) in [
        (f64::NAN, 0.0, 0.0),
        (0.0, f64::INFINITY, 0.0),
        (0.0, 0.0, f64::NAN),
    ] {
        let out = c.step(r, v, m);
        assert_eq!(out.torque_nm, good.torque_nm);
        assert!(out.velocity_est_rad_s.is_finite());
    }
    assert_eq!(c.non_finite_inputs(), 3);
}

/// `from_bandwidths` follows its documented rule.
#[test]
fn from_bandwidths_follows_the_documented_rule() {
    let c = arm_cfg();
    let w_v = 2.0 * std::f64::consts::PI * 30.0;
    assert!((c.kp_vel_nm_s_per_rad - w_v * J).abs() < 1e-12);
    assert!((c.ki_vel_nm_per_rad - w_v * J * w_v / 4.0).abs() < 1e-9);
    assert!((c.kp_pos_per_s - 2.0 * std::f64::consts::PI * 6.0).abs() < 1e-12);
    assert_eq!(c.ki_pos_per_s2, 0.0);
}

/// Every field is checked; the error names it.
#[test]
fn constructor_rejects_bad_parameters_naming_the_field() {
    let good = arm_cfg();
    let cases: [Spoil<CascadeConfig>; 10] = [
        ("kp_pos_per_s", |c| c.kp_pos_per_s = f64::NAN),
        ("ki_pos_per_s2", |c| c.ki_pos_per_s2 = -1.0),
        ("kp_vel_nm_s_per_rad", |c| c.kp_vel_nm_s_per_rad = -1.0),
        ("ki_vel_nm_per_rad", |c| c.ki_vel_nm_per_rad = f64::INFINITY),
        ("velocity_filter_hz", |c| c.velocity_filter_hz = 0.0),
        ("velocity_filter_hz", |c| c.velocity_filter_hz = 700.0),
        ("velocity_limit_rad_s", |c| c.velocity_limit_rad_s = -2.0),
        ("torque_limit_nm", |c| c.torque_limit_nm = f64::NAN),
        ("period_s", |c| c.period_s = 0.0),
        ("period_s", |c| c.period_s = -1e-3),
    ];
    for (field, spoil) in cases {
        let mut c = good;
        spoil(&mut c);
        match Cascade::new(c) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
}
