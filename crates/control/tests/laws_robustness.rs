//! Robustness of every law in this file's scope under arbitrary inputs (proptest): no
//! panic, outputs always finite and within their limits, whatever mix of ordinary,
//! huge-but-finite and non-finite inputs arrives.

use proptest::prelude::*;
use servolab_control::cascade::{Cascade, CascadeConfig};
use servolab_control::dob::{Dob, DobConfig, QOrder};
use servolab_control::eso::{Eso, EsoConfig};
use servolab_control::filter::VelocityEstimator;
use servolab_control::friction::{FrictionCompConfig, FrictionCompMode, FrictionCompensator};
use servolab_control::pi::{VelocityPi, VelocityPiConfig};
use servolab_plant::LuGreParams;

/// Mostly ordinary values, some huge finite ones, some non-finite.
fn any_input() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1e3..1e3f64,
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(f64::MAX), -1e200..1e200f64],
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ]
}

fn inputs(width: usize) -> impl Strategy<Value = Vec<Vec<f64>>> {
    prop::collection::vec(prop::collection::vec(any_input(), width), 1..200)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The PI output is finite and within its limit for any input sequence.
    #[test]
    fn pi_output_finite_and_limited(seq in inputs(2)) {
        let mut pi = VelocityPi::new(VelocityPiConfig {
            kp_nm_s_per_rad: 2.0, ki_nm_per_rad: 50.0, torque_limit_nm: 3.0, period_s: 1e-3,
        }).unwrap();
        for x in seq {
            let u = pi.step(x[0], x[1]);
            prop_assert!(u.is_finite() && u.abs() <= 3.0);
            prop_assert!(pi.integral_nm().is_finite());
        }
    }

    /// The cascade output (torque, velocity estimate, velocity command) is finite and the
    /// torque within its limit, also with no velocity limit.
    #[test]
    fn cascade_output_finite_and_limited(seq in inputs(3)) {
        let cfg = CascadeConfig::from_bandwidths(0.1, 6.0, 30.0, 150.0, 50.0, 1e-3);
        let mut c = Cascade::new(cfg).unwrap();
        for x in seq {
            let o = c.step(x[0], x[1], x[2]);
            prop_assert!(o.torque_nm.is_finite() && o.torque_nm.abs() <= 50.0);
            prop_assert!(o.velocity_est_rad_s.is_finite());
            prop_assert!(o.velocity_cmd_rad_s.is_finite());
        }
    }

    /// The DOB and ESO estimates stay finite.
    #[test]
    fn observers_output_finite(seq in inputs(2)) {
        let mut dobs = [QOrder::First, QOrder::Second].map(|order| Dob::new(DobConfig {
            nominal_inertia_kg_m2: 2e-4,
            nominal_viscous_nm_s_per_rad: 1e-4,
            bandwidth_hz: 100.0,
            order,
            period_s: 1e-4,
        }).unwrap());
        let mut eso = Eso::new(EsoConfig {
            b0_per_kg_m2: 10.0, observer_bandwidth_hz: 60.0, period_s: 1e-3,
        }).unwrap();
        let mut vel = VelocityEstimator::new(150.0, 1e-3).unwrap();
        for x in seq {
            for dob in &mut dobs {
                prop_assert!(dob.step(x[0], x[1]).is_finite());
            }
            let o = eso.step(x[0], x[1]);
            prop_assert!(o.pos_rad.is_finite() && o.vel_rad_s.is_finite());
            prop_assert!(o.disturbance_nm.is_finite());
            prop_assert!(vel.update(x[0]).is_finite());
        }
    }

    /// The friction compensation stays finite and below the largest friction the model
    /// can produce at the velocities seen, reflected: bounded by `N (Fs + sigma1 * 2 Fs /
    /// (sigma0 T) + sigma2 N |v|)`.
    #[test]
    fn friction_output_finite(seq in inputs(2)) {
        for mode in [FrictionCompMode::FeedForward, FrictionCompMode::Observer] {
            let p = LuGreParams::paper_joint1();
            let mut fc = FrictionCompensator::new(FrictionCompConfig {
                lugre: p, gear_ratio: 50.0, mode, period_s: 1e-3,
            }).unwrap();
            for x in &seq {
                let out = fc.step(x[0], x[1]);
                prop_assert!(out.is_finite());
                let v = match mode {
                    FrictionCompMode::FeedForward => x[0],
                    FrictionCompMode::Observer => x[1],
                };
                if v.is_finite() && v.abs() < 1e6 {
                    let bound = 50.0 * (p.stiction_nm
                        + p.sigma1_nm_s_per_rad * 2.0 * p.stiction_nm / (p.sigma0_nm_per_rad * 1e-3)
                        + p.sigma2_nm_s_per_rad * 50.0 * v.abs());
                    prop_assert!(out.abs() <= bound * (1.0 + 1e-12), "{} > {}", out, bound);
                }
            }
        }
    }
}
