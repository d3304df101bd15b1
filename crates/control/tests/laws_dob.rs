//! Conventional DOB: exact constant-disturbance estimate, discrete sensitivity against
//! the continuous one and against a simulated sine response, input checks.

mod laws_support;

use std::f64::consts::PI;

use laws_support::{Inertia, amplitude_at};
use servolab_control::ControlError;
use servolab_control::dob::{Dob, DobConfig, QOrder};
use servolab_control::pi::{VelocityPi, VelocityPiConfig};

/// A field name and a way to spoil that field.
type Spoil<C> = (&'static str, fn(&mut C));

// The paper's motor (Sec. 4.1).
const J: f64 = 3.2964e-4;
const B: f64 = 2.7312e-4;

fn cfg(order: QOrder, period_s: f64) -> DobConfig {
    DobConfig {
        nominal_inertia_kg_m2: J,
        nominal_viscous_nm_s_per_rad: 0.0,
        bandwidth_hz: 100.0,
        order,
        period_s,
    }
}

/// Open loop on the exact nominal plant (pure inertia): a constant disturbance is
/// estimated exactly in steady state whatever the torque and motion, for both Q orders.
#[test]
fn constant_disturbance_is_estimated_exactly_whatever_the_motion() {
    let t = 1e-4;
    for order in [QOrder::First, QOrder::Second] {
        let mut dob = Dob::new(cfg(order, t)).unwrap();
        let mut plant = Inertia::new(J, 0.0);
        let d = 0.37;
        let mut tau_prev = 0.0;
        let mut d_hat = 0.0;
        for k in 0..3000 {
            d_hat = dob.step(plant.w_rad_s, tau_prev);
            // An arbitrary torque programme: steps and a sine.
            let tk = f64::from(k) * t;
            let tau = 0.2 * (2.0 * PI * 7.0 * tk).sin() + if k % 700 < 350 { 0.1 } else { -0.25 };
            plant.step(tau + d, t);
            tau_prev = tau;
        }
        assert!(
            (d_hat - d).abs() < 1e-9 * d,
            "{order:?}: d_hat {d_hat} vs {d}"
        );
    }
}

/// Closed loop (velocity PI + DOB, `tau = sat(u - d_hat)`) on the paper's motor with a
/// viscous term modelled in the DOB and the paper's mismatched J_DOB = 2e-4: after a
/// load step the estimate equals the load exactly and the velocity error vanishes
/// (inertia mismatch does not matter at constant velocity).
#[test]
fn closed_loop_constant_disturbance_estimated_exactly_in_steady_state() {
    let t = 1e-4;
    for order in [QOrder::First, QOrder::Second] {
        let mut c = cfg(order, t);
        c.nominal_inertia_kg_m2 = 2e-4;
        c.nominal_viscous_nm_s_per_rad = B;
        let mut dob = Dob::new(c).unwrap();
        let mut pi = VelocityPi::new(VelocityPiConfig {
            // The paper's Kp; Ki raised from 0.8 so the PI zero (200 rad/s instead of
            // 0.4 rad/s) lets the test reach steady state in a fraction of a second.
            kp_nm_s_per_rad: 2.0,
            ki_nm_per_rad: 400.0,
            torque_limit_nm: 20.0,
            period_s: t,
        })
        .unwrap();
        let mut plant = Inertia::new(J, B);
        let (w_ref, load) = (100.0, -1.2);
        let mut tau_prev = 0.0;
        let mut d_hat = 0.0;
        for k in 0..30_000 {
            d_hat = dob.step(plant.w_rad_s, tau_prev);
            let u = pi.step(w_ref, plant.w_rad_s);
            let tau = (u - d_hat).clamp(-20.0, 20.0);
            let d = if k >= 5000 { load } else { 0.0 };
            plant.step(tau + d, t);
            tau_prev = tau;
        }
        assert!(
            (d_hat - load).abs() < 1e-9,
            "{order:?}: d_hat {d_hat} vs {load}"
        );
        assert!(
            (plant.w_rad_s - w_ref).abs() < 1e-9,
            "{order:?}: w {}",
            plant.w_rad_s
        );
    }
}

/// Continuous sensitivity |1 - Q(jw)|.
fn continuous_sensitivity(order: QOrder, f_hz: f64, fq_hz: f64) -> f64 {
    let (w, wq) = (2.0 * PI * f_hz, 2.0 * PI * fq_hz);
    match order {
        // s / (s + wq)
        QOrder::First => w / w.hypot(wq),
        // (s^2 + sqrt2 wq s) / (s^2 + sqrt2 wq s + wq^2)
        QOrder::Second => {
            let k = std::f64::consts::SQRT_2 * wq * w;
            (w * w).hypot(k) / (wq * wq - w * w).hypot(k)
        }
    }
}

/// At 100 kHz the discrete sensitivity at 10 Hz and 80 Hz matches the continuous
/// `|s / (s + w_q)|` (and the second-order analogue) within 1 %.
#[test]
fn discrete_sensitivity_matches_continuous_at_100_khz() {
    for order in [QOrder::First, QOrder::Second] {
        let dob = Dob::new(cfg(order, 1e-5)).unwrap();
        for f in [10.0, 80.0] {
            let s_d = dob.sensitivity_at(f);
            let s_c = continuous_sensitivity(order, f, 100.0);
            assert!(
                (s_d / s_c - 1.0).abs() < 0.01,
                "{order:?} {f} Hz: {s_d} vs {s_c}"
            );
        }
        // Sanity: the DOB attenuates low frequencies and passes high ones.
        assert!(dob.sensitivity_at(1.0) < 0.02);
        assert!((dob.sensitivity_at(10_000.0) - 1.0).abs() < 0.05);
    }
}

/// Amplitude ratio of the residual `r - d_hat` to `r` (r = per-period mean of the
/// disturbance, what the DOB sees on the nominal plant) in an open-loop simulation with
/// a sine disturbance at `f_hz`, sampled every `t`.
fn simulated_sensitivity(order: QOrder, t: f64, f_hz: f64) -> (f64, f64) {
    let mut dob = Dob::new(cfg(order, t)).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let w = 2.0 * PI * f_hz;
    let amp = 2.0;
    let settle = (0.1 / t) as usize;
    let n = (1.0 / t) as usize;
    let mut resid_mean = Vec::with_capacity(n);
    let mut resid_sample = Vec::with_capacity(n);
    let mut times = Vec::with_capacity(n);
    let mut t_prev = 0.0;
    for k in 1..=(settle + n) {
        let tk = k as f64 * t;
        // Exact: J dw = integral of d over the period (no input torque).
        let impulse = amp * ((w * t_prev).cos() - (w * tk).cos()) / w;
        plant.w_rad_s += impulse / J;
        let d_hat = dob.step(plant.w_rad_s, 0.0);
        if k > settle {
            resid_mean.push(impulse / t - d_hat);
            resid_sample.push(amp * (w * tk).sin() - d_hat);
            times.push(tk);
        }
        t_prev = tk;
    }
    // Amplitude of the per-period mean of a sine: amp sinc(wT/2).
    let x = 0.5 * w * t;
    let mean_amp = amp * x.sin() / x;
    (
        amplitude_at(&resid_mean, &times, w) / mean_amp,
        amplitude_at(&resid_sample, &times, w) / amp,
    )
}

/// `sensitivity_at` is the gain a simulated sine disturbance actually sees: exactly
/// (0.1 %) against the per-period mean the DOB can know, at 100 kHz and at 2 kHz (where
/// the discrete value differs from the continuous one); and within 1 % against the
/// sampled disturbance at 100 kHz.
#[test]
fn sensitivity_at_agrees_with_simulated_sine_response() {
    for order in [QOrder::First, QOrder::Second] {
        for (t, f) in [(1e-5, 10.0), (1e-5, 80.0), (5e-4, 10.0), (5e-4, 80.0)] {
            let dob = Dob::new(cfg(order, t)).unwrap();
            let predicted = dob.sensitivity_at(f);
            let (vs_mean, vs_sample) = simulated_sensitivity(order, t, f);
            assert!(
                (vs_mean / predicted - 1.0).abs() < 1e-3,
                "{order:?} T={t} f={f}: simulated {vs_mean} vs predicted {predicted}"
            );
            if t == 1e-5 {
                assert!(
                    (vs_sample / predicted - 1.0).abs() < 0.01,
                    "{vs_sample} vs {predicted}"
                );
            }
        }
    }
    // At 2 kHz the discrete sensitivity is measurably not the continuous one, so the
    // comparison above checks the discrete filter, not a continuous formula.
    let dob = Dob::new(cfg(QOrder::Second, 5e-4)).unwrap();
    let s_c = continuous_sensitivity(QOrder::Second, 80.0, 100.0);
    assert!((dob.sensitivity_at(80.0) / s_c - 1.0).abs() > 0.01);
}

/// `reset(w)` is the zero-disturbance steady state at velocity `w`: with the holding
/// torque `B_n w` applied, the estimate stays 0.
#[test]
fn reset_is_the_zero_disturbance_steady_state() {
    for order in [QOrder::First, QOrder::Second] {
        let mut c = cfg(order, 1e-4);
        c.nominal_viscous_nm_s_per_rad = B;
        let mut dob = Dob::new(c).unwrap();
        dob.reset(150.0);
        for _ in 0..100 {
            let d_hat = dob.step(150.0, B * 150.0);
            assert!(d_hat.abs() < 1e-10, "{order:?}: {d_hat}");
        }
    }
}

/// A non-finite input holds the last estimate and is counted.
#[test]
fn non_finite_input_holds_last_estimate() {
    let mut dob = Dob::new(cfg(QOrder::First, 1e-4)).unwrap();
    dob.step(1.0, 0.0);
    let last = dob.step(1.1, 0.01);
    assert_eq!(dob.step(f64::NAN, 0.0), last);
    assert_eq!(dob.step(1.2, f64::INFINITY), last);
    assert_eq!(dob.non_finite_inputs(), 2);
    assert!(dob.step(1.2, 0.0).is_finite());
}

/// Every field is checked; the error names it.
#[test]
fn constructor_rejects_bad_parameters_naming_the_field() {
    let good = cfg(QOrder::First, 1e-4);
    let cases: [Spoil<DobConfig>; 8] = [
        ("nominal_inertia_kg_m2", |c| c.nominal_inertia_kg_m2 = 0.0),
        ("nominal_inertia_kg_m2", |c| {
            c.nominal_inertia_kg_m2 = f64::NAN
        }),
        ("nominal_viscous_nm_s_per_rad", |c| {
            c.nominal_viscous_nm_s_per_rad = -1e-3
        }),
        ("bandwidth_hz", |c| c.bandwidth_hz = -100.0),
        ("bandwidth_hz", |c| c.bandwidth_hz = 6000.0),
        ("bandwidth_hz", |c| c.bandwidth_hz = f64::NAN),
        ("period_s", |c| c.period_s = 0.0),
        ("period_s", |c| c.period_s = f64::INFINITY),
    ];
    for (field, spoil) in cases {
        let mut c = good;
        spoil(&mut c);
        match Dob::new(c) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
}
