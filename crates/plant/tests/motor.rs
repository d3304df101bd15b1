//! Motor plant: analytic responses, disturbance timing, input handling.

use servolab_plant::{Disturbance, Motor, MotorParams, Plant};
use std::f64::consts::PI;

/// From rest under a constant torque, `J w' = tau - B w` has the analytic solution
/// `w(t) = tau/B (1 - exp(-t/T))`, `theta(t) = tau/B (t - T (1 - exp(-t/T)))`, `T = J/B`.
/// Matched to 1e-10 relative at 10 us ticks with the default sub-steps, over 2 s.
#[test]
fn constant_torque_matches_analytic_response() {
    let p = MotorParams::paper();
    let (j, b) = (p.inertia_kg_m2, p.viscous_nm_s_per_rad);
    let tau = 0.02;
    let mut m = Motor::new(p, Disturbance::None, Motor::DEFAULT_SUBSTEPS).unwrap();
    let dt = 1e-5;
    let tc = j / b;
    for k in 1..=200_000u32 {
        m.advance(dt, &[tau]);
        if k % 20_000 == 0 {
            let t = f64::from(k) * dt;
            let w = tau / b * (1.0 - (-t / tc).exp());
            let th = tau / b * (t - tc * (1.0 - (-t / tc).exp()));
            assert!(
                (m.velocity_rad_s() - w).abs() < 1e-10 * w,
                "t {t}: w {} vs {w}",
                m.velocity_rad_s()
            );
            assert!((m.position_rad() - th).abs() < 1e-10 * th, "t {t}: theta");
            assert!((m.time_s() - t).abs() < 1e-9);
        }
    }
}

/// A sine disturbance `A sin(w t)` alone drives `J v' = -B v + A sin(w t)` from rest:
/// `v(t) = A / (B^2 + J^2 w^2) (B sin wt - J w cos wt + J w exp(-B t / J))`.
/// Matching it at 80 Hz checks the disturbance is evaluated at the RK4 stage times
/// (holding it per tick would be off by ~1e-2 relative).
#[test]
fn sine_disturbance_response_matches_analytic() {
    let p = MotorParams::paper();
    let (j, b) = (p.inertia_kg_m2, p.viscous_nm_s_per_rad);
    let (a, f) = (15.0, 80.0);
    let w = 2.0 * PI * f;
    let mut m = Motor::new(p, Disturbance::sine(a, f), Motor::DEFAULT_SUBSTEPS).unwrap();
    let dt = 1e-5;
    let mut worst: f64 = 0.0;
    let peak = a / (b * b + j * j * w * w).sqrt();
    for k in 1..=50_000u32 {
        m.advance(dt, &[0.0]);
        let t = f64::from(k) * dt;
        let v = a / (b * b + j * j * w * w)
            * (b * (w * t).sin() - j * w * (w * t).cos() + j * w * (-b * t / j).exp());
        worst = worst.max((m.velocity_rad_s() - v).abs() / peak);
        assert!((m.disturbance_torque_nm(0) - a * (w * t).sin()).abs() < 1e-9);
    }
    assert!(worst < 1e-9, "worst relative error {worst:e}");
}

/// The same disturbance at 1 ms ticks with 4 sub-steps also stays accurate (the sub-step
/// count is what buys accuracy), and fewer sub-steps are measurably worse.
#[test]
fn substeps_buy_accuracy() {
    let p = MotorParams::paper();
    let err = |substeps: u32| {
        let mut m = Motor::new(p, Disturbance::sine(1.0, 80.0), substeps).unwrap();
        let mut fine = Motor::new(p, Disturbance::sine(1.0, 80.0), 64).unwrap();
        for _ in 0..100 {
            m.advance(1e-3, &[0.01]);
            fine.advance(1e-3, &[0.01]);
        }
        (m.velocity_rad_s() - fine.velocity_rad_s()).abs()
    };
    let (e1, e4) = (err(1), err(4));
    assert!(e4 < e1 / 50.0, "1 sub-step {e1:e}, 4 sub-steps {e4:e}");
}

/// Non-finite torque is applied as zero and counted; bad dt is ignored and counted.
#[test]
fn non_finite_input_is_reported() {
    let mut m = Motor::new(MotorParams::paper(), Disturbance::None, 1).unwrap();
    m.set_state(1.0, 2.0);
    m.advance(1e-5, &[f64::NAN]);
    m.advance(0.0, &[1.0]);
    m.advance(f64::NAN, &[1.0]);
    assert_eq!(m.non_finite_inputs(), 3);
    assert!(m.velocity_rad_s().is_finite() && m.velocity_rad_s() < 2.0);
    assert!((m.time_s() - 1e-5).abs() < 1e-18);
    assert_eq!(m.gear_ratio(0), 1.0);
    assert_eq!(m.motor_angle_rad(0), m.joint_position_rad(0));
}
