//! The paper's motor case (Sec. 4.1), closed loop in pure simulation at 100 kHz.
//!
//! Plant: `servolab_plant::Motor` with the true `J = 3.2964e-4`, `B = 2.7312e-4` and the
//! disturbance `15 sin(2 pi f t)` N m, f = 10 Hz (case 1) and 80 Hz (case 2). Feedback:
//! velocity PI `Kp = 2`, `Ki = 0.8` on the true velocity, set-point 100 rad/s (the paper
//! gives none). Compensation `c` subtracted from the PI output: none (PI alone), the
//! conventional DOB (`J_DOB = 2e-4`, first-order `Q` at 100 Hz), or the proposed adaptive
//! open-loop observer with the paper's settings. The figure of merit is the RMS of the
//! velocity error `100 - w` after 0.5 s (sampled at the control ticks).
//!
//! Run with `cargo test -p servolab-control --release --test paper_motor -- --nocapture`
//! to see the numbers.

use servolab_control::dob::{Dob, DobConfig, QOrder};
use servolab_control::observer::{AdaptationSign, MotorObserver, MotorObserverConfig, MotorOutput};
use servolab_control::pi::{VelocityPi, VelocityPiConfig};
use servolab_plant::{Disturbance, Motor, MotorParams, Plant};

const PERIOD_S: f64 = 1e-5;
const SETPOINT_RAD_S: f64 = 100.0;
const SETTLE_S: f64 = 0.5;
const END_S: f64 = 1.0;
const KP: f64 = 2.0;
const KI: f64 = 0.8;
const AMPLITUDE_NM: f64 = 15.0;

#[derive(Debug, Clone, Copy)]
enum Scheme {
    PiOnly,
    Dob,
    Proposed(MotorObserverConfig),
}

#[derive(Debug, Clone, Copy)]
struct Outcome {
    rms_rad_s: f64,
    max_abs_rad_s: f64,
    final_gains: [f64; 3],
    /// Fraction of the evaluated ticks with `Gamma_p` on its upper bound.
    gamma_p_at_max: f64,
}

fn run(scheme: Scheme, freq_hz: f64) -> Outcome {
    let mut plant = Motor::new(
        MotorParams::paper(),
        Disturbance::sine(AMPLITUDE_NM, freq_hz),
        1,
    )
    .unwrap();
    let mut pi = VelocityPi::new(VelocityPiConfig {
        kp_nm_s_per_rad: KP,
        ki_nm_per_rad: KI,
        torque_limit_nm: f64::INFINITY,
        period_s: PERIOD_S,
    })
    .unwrap();
    let mut dob = Dob::new(DobConfig {
        nominal_inertia_kg_m2: 2e-4,
        nominal_viscous_nm_s_per_rad: 0.0,
        bandwidth_hz: 100.0,
        order: QOrder::First,
        period_s: PERIOD_S,
    })
    .unwrap();
    let mut obs = match scheme {
        Scheme::Proposed(cfg) => Some(MotorObserver::new(cfg).unwrap()),
        _ => None,
    };
    if let Some(o) = obs.as_mut() {
        o.reset(0.0, 0.0);
    }

    let ticks = (END_S / PERIOD_S).round() as u64;
    let first_eval = (SETTLE_S / PERIOD_S).round() as u64;
    let (mut sum_sq, mut n, mut max_abs, mut at_max) = (0.0, 0u64, 0.0_f64, 0u64);
    let mut tau_prev_nm = 0.0;
    for k in 0..ticks {
        let w = plant.velocity_rad_s();
        let th = plant.position_rad();
        let err = SETPOINT_RAD_S - w;
        if k >= first_eval {
            sum_sq += err * err;
            n += 1;
            max_abs = max_abs.max(err.abs());
        }
        let u = pi.step(SETPOINT_RAD_S, w);
        let c = match scheme {
            Scheme::PiOnly => 0.0,
            Scheme::Dob => dob.step(w, tau_prev_nm),
            Scheme::Proposed(_) => {
                let o = obs.as_mut().unwrap();
                let out = o.step(th, w, u).unwrap();
                if k >= first_eval && o.gains()[0] >= o.config().gamma_max[0] {
                    at_max += 1;
                }
                out.compensation_nm
            }
        };
        let tau = u - c;
        plant.advance(PERIOD_S, &[tau]);
        tau_prev_nm = tau;
    }
    assert_eq!(plant.non_finite_inputs(), 0);
    Outcome {
        rms_rad_s: (sum_sq / n as f64).sqrt(),
        max_abs_rad_s: max_abs,
        final_gains: obs.map(|o| o.gains()).unwrap_or([0.0; 3]),
        gamma_p_at_max: at_max as f64 / n as f64,
    }
}

/// Analytic steady-state RMS of the velocity error under PI alone:
/// `|w| = A / |j w J + B + Kp + Ki / (j w)|`, RMS = `|w| / sqrt 2`.
fn pi_only_analytic_rms(freq_hz: f64) -> f64 {
    let p = MotorParams::paper();
    let om = 2.0 * std::f64::consts::PI * freq_hz;
    let re = p.viscous_nm_s_per_rad + KP;
    let im = om * p.inertia_kg_m2 - KI / om;
    AMPLITUDE_NM / (re * re + im * im).sqrt() / std::f64::consts::SQRT_2
}

fn proposed(edit: impl Fn(&mut MotorObserverConfig)) -> Scheme {
    let mut cfg = MotorObserverConfig::paper();
    edit(&mut cfg);
    Scheme::Proposed(cfg)
}

/// The headline claim of Sec. 4.1: the proposed observer beats the conventional DOB at
/// both disturbance frequencies, here by at least 10x in velocity-error RMS, and its
/// proportional gain rides the upper bound of the projection box. The PI-alone run is
/// checked against its analytic RMS so the harness itself is known to be right.
#[test]
fn proposed_beats_dob_by_10x_at_10_and_80_hz() {
    for f in [10.0, 80.0] {
        let pi = run(Scheme::PiOnly, f);
        let dob = run(Scheme::Dob, f);
        let prop = run(proposed(|_| {}), f);
        eprintln!(
            "f = {f} Hz: PI {:.4} (analytic {:.4}), DOB {:.4}, proposed {:.5} rad/s RMS \
             (max {:.5}); gains {:?}, Gamma_p at max {:.1} % of ticks",
            pi.rms_rad_s,
            pi_only_analytic_rms(f),
            dob.rms_rad_s,
            prop.rms_rad_s,
            prop.max_abs_rad_s,
            prop.final_gains,
            100.0 * prop.gamma_p_at_max
        );
        let analytic = pi_only_analytic_rms(f);
        assert!(
            (pi.rms_rad_s - analytic).abs() < 0.01 * analytic,
            "PI alone at {f} Hz: {} vs analytic {analytic}",
            pi.rms_rad_s
        );
        assert!(
            dob.rms_rad_s < pi.rms_rad_s,
            "DOB must improve on PI at {f} Hz"
        );
        assert!(
            10.0 * prop.rms_rad_s < dob.rms_rad_s,
            "proposed {} vs DOB {} at {f} Hz: not 10x better",
            prop.rms_rad_s,
            dob.rms_rad_s
        );
        assert!(
            prop.gamma_p_at_max > 0.9,
            "Gamma_p should ride its upper bound, was there {:.1} % of the time",
            100.0 * prop.gamma_p_at_max
        );
    }
}

/// The comparison studies of the seed notes: with the paper's printed minus sign the
/// observer still works (better than the DOB) but worse than with the corrected sign
/// (the gains are driven to their lower bounds); with `y = theta` instead of `y = w` the
/// observer is worse than the conventional DOB.
#[test]
fn paper_sign_is_worse_and_position_output_loses_to_dob() {
    for f in [10.0, 80.0] {
        let dob = run(Scheme::Dob, f);
        let corrected = run(proposed(|_| {}), f);
        let paper_sign = run(
            proposed(|c| c.law.adaptation_sign = AdaptationSign::Paper),
            f,
        );
        let position = run(
            proposed(|c| {
                c.output = MotorOutput::Position;
            }),
            f,
        );
        let fixed = run(proposed(|c| c.law.adaptive = false), f);
        eprintln!(
            "f = {f} Hz: corrected {:.5}, paper sign {:.5} (gains {:?}), fixed at init {:.5}, \
             y = position {:.4} (gains {:?}), DOB {:.4} rad/s RMS",
            corrected.rms_rad_s,
            paper_sign.rms_rad_s,
            paper_sign.final_gains,
            fixed.rms_rad_s,
            position.rms_rad_s,
            position.final_gains,
            dob.rms_rad_s
        );
        assert!(
            paper_sign.rms_rad_s > corrected.rms_rad_s,
            "paper sign should be worse at {f} Hz"
        );
        assert!(
            paper_sign.rms_rad_s < dob.rms_rad_s,
            "paper sign should still work at {f} Hz"
        );
        let cfg = MotorObserverConfig::paper();
        let span = cfg.gamma_max[0] - cfg.gamma_min[0];
        assert!(
            paper_sign.final_gains[0] < cfg.gamma_min[0] + 0.01 * span,
            "paper sign should drive Gamma_p to its lower bound, got {:?}",
            paper_sign.final_gains
        );
        assert!(
            position.rms_rad_s > dob.rms_rad_s,
            "y = position should lose to the DOB at {f} Hz"
        );
    }
}
