//! Velocity PI: anti-windup, zero steady-state error, bumpless gain changes, input checks.

mod laws_support;

use laws_support::Inertia;
use servolab_control::ControlError;
use servolab_control::pi::{VelocityPi, VelocityPiConfig};

const T: f64 = 1e-3;

/// A field name and a way to spoil that field.
type Spoil<C> = (&'static str, fn(&mut C));

fn cfg() -> VelocityPiConfig {
    VelocityPiConfig {
        kp_nm_s_per_rad: 0.5,
        ki_nm_per_rad: 10.0,
        torque_limit_nm: 1.0,
        period_s: T,
    }
}

/// A PI without anti-windup (same discretisation), to show the scenario discriminates.
fn naive_overshoot(w_ref: f64, j: f64, b: f64, steps: usize) -> f64 {
    let c = cfg();
    let mut plant = Inertia::new(j, b);
    let mut integral = 0.0;
    let mut peak: f64 = 0.0;
    for _ in 0..steps {
        let e = w_ref - plant.w_rad_s;
        integral += c.ki_nm_per_rad * T * e;
        let u = (c.kp_nm_s_per_rad * e + integral).clamp(-c.torque_limit_nm, c.torque_limit_nm);
        plant.step(u, T);
        peak = peak.max(plant.w_rad_s);
    }
    peak / w_ref - 1.0
}

/// While the output is saturated and the error keeps pushing it out, the integrator does
/// not grow; it never exceeds the limit; and after the long saturated climb the response
/// overshoots by less than 2 % (a wound-up PI overshoots by far more in the same run).
#[test]
fn integrator_does_not_wind_up_and_recovers_without_big_overshoot() {
    let (j, b, w_ref) = (0.01, 0.01, 50.0);
    let mut pi = VelocityPi::new(cfg()).unwrap();
    let mut plant = Inertia::new(j, b);
    let mut saturated_steps = 0;
    let mut peak: f64 = 0.0;
    let mut prev_integral = pi.integral_nm();
    for _ in 0..6000 {
        let u = pi.step(w_ref, plant.w_rad_s);
        assert!(u.abs() <= 1.0 + 1e-15);
        assert!(
            pi.integral_nm().abs() <= 1.0 + 1e-15,
            "integrator {}",
            pi.integral_nm()
        );
        if pi.saturated() {
            saturated_steps += 1;
            assert!(
                pi.integral_nm() <= prev_integral + 1e-15,
                "integrator grew while saturated"
            );
        }
        prev_integral = pi.integral_nm();
        plant.step(u, T);
        peak = peak.max(plant.w_rad_s);
    }
    assert!(
        saturated_steps > 500,
        "scenario must saturate for a long time: {saturated_steps}"
    );
    let overshoot = peak / w_ref - 1.0;
    assert!(overshoot < 0.02, "overshoot {overshoot}");
    let naive = naive_overshoot(w_ref, j, b, 6000);
    assert!(
        naive > 5.0 * overshoot.max(0.01),
        "naive PI overshoot {naive} should be large"
    );
    assert!((plant.w_rad_s - w_ref).abs() < 1e-6);
}

/// On a first-order plant with a constant load, the integral action removes the
/// steady-state error, and the integrator then holds exactly the torque the load needs.
#[test]
fn zero_steady_state_error_on_first_order_plant_with_load() {
    let (j, b, load, w_ref) = (0.01, 0.02, -0.3, 8.0);
    let mut pi = VelocityPi::new(cfg()).unwrap();
    let mut plant = Inertia::new(j, b);
    for _ in 0..20_000 {
        let u = pi.step(w_ref, plant.w_rad_s);
        plant.step(u + load, T);
    }
    let e = w_ref - plant.w_rad_s;
    assert!(e.abs() < 1e-9, "steady-state error {e}");
    assert!((pi.integral_nm() - (b * w_ref - load)).abs() < 1e-8);
}

/// Changing the gains at steady state does not move the output (integrator in N m).
#[test]
fn gain_change_is_bumpless() {
    let (j, b, w_ref) = (0.01, 0.02, 8.0);
    let mut pi = VelocityPi::new(cfg()).unwrap();
    let mut plant = Inertia::new(j, b);
    let mut u = 0.0;
    for _ in 0..20_000 {
        u = pi.step(w_ref, plant.w_rad_s);
        plant.step(u, T);
    }
    pi.set_gains(0.9, 25.0).unwrap();
    let u_after = pi.step(w_ref, plant.w_rad_s);
    assert!((u_after - u).abs() < 1e-9, "{u} -> {u_after}");
    assert!(matches!(
        pi.set_gains(-1.0, 1.0),
        Err(ControlError::InvalidParameter {
            field: "kp_nm_s_per_rad",
            ..
        })
    ));
}

/// `step_within` keeps the output inside the head-room passed and its anti-windup acts
/// at that bound, not at the nominal limit.
#[test]
fn step_within_respects_headroom_and_stops_integrating_there() {
    let mut pi = VelocityPi::new(cfg()).unwrap();
    let mut last_integral = 0.0;
    for k in 0..1000 {
        let u = pi.step_within(100.0, 0.0, -1.0, 0.25);
        assert!((-1.0..=0.25).contains(&u));
        if k > 0 {
            assert!(pi.integral_nm() <= last_integral + 1e-15);
        }
        last_integral = pi.integral_nm();
    }
    assert!(pi.saturated());
    // Crossed bounds are rejected like a bad input.
    let held = pi.output_nm();
    assert_eq!(pi.step_within(1.0, 0.0, 0.5, -0.5), held);
    assert_eq!(pi.non_finite_inputs(), 1);
}

/// A non-finite input holds the last output and the state, and is counted.
#[test]
fn non_finite_input_is_held_and_counted() {
    let mut pi = VelocityPi::new(cfg()).unwrap();
    let u = pi.step(1.0, 0.2);
    let i = pi.integral_nm();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(pi.step(bad, 0.0), u);
        assert_eq!(pi.step(0.0, bad), u);
    }
    assert_eq!(pi.integral_nm(), i);
    assert_eq!(pi.non_finite_inputs(), 6);
    pi.reset();
    assert_eq!(pi.non_finite_inputs(), 0);
    assert_eq!(pi.integral_nm(), 0.0);
}

/// Every field is checked: NaN, negative, zero period; the error names the field.
#[test]
fn constructor_rejects_bad_parameters_naming_the_field() {
    let good = cfg();
    let cases: [Spoil<VelocityPiConfig>; 7] = [
        ("kp_nm_s_per_rad", |c| c.kp_nm_s_per_rad = f64::NAN),
        ("kp_nm_s_per_rad", |c| c.kp_nm_s_per_rad = -0.1),
        ("ki_nm_per_rad", |c| c.ki_nm_per_rad = -1.0),
        ("torque_limit_nm", |c| c.torque_limit_nm = 0.0),
        ("torque_limit_nm", |c| c.torque_limit_nm = f64::NAN),
        ("period_s", |c| c.period_s = 0.0),
        ("period_s", |c| c.period_s = f64::NAN),
    ];
    for (field, spoil) in cases {
        let mut c = good;
        spoil(&mut c);
        match VelocityPi::new(c) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
    let mut unlimited = good;
    unlimited.torque_limit_nm = f64::INFINITY;
    assert!(
        VelocityPi::new(unlimited).is_ok(),
        "infinity means no limit"
    );
}
