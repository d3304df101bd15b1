//! Properties of the projection (Eq. 19) as the observers apply it.

use proptest::prelude::*;
use servolab_control::observer::{
    AdaptationSign, AdaptiveLawConfig, ArmObserver, ArmObserverConfig, GammaType, MotorObserver,
    MotorObserverConfig, MotorOutput, projection_step,
};
use servolab_plant::ArmParams;

fn gamma_type() -> impl Strategy<Value = GammaType> {
    prop_oneof![
        Just(GammaType::P),
        Just(GammaType::Pi),
        Just(GammaType::Pid)
    ]
}

fn sign() -> impl Strategy<Value = AdaptationSign> {
    prop_oneof![Just(AdaptationSign::Corrected), Just(AdaptationSign::Paper)]
}

/// A box entry `(min, init, max)` with `min <= init <= max`.
fn entry() -> impl Strategy<Value = (f64, f64, f64)> {
    (-100.0..100.0f64, 0.0..50.0f64, 0.0..1.0f64)
        .prop_map(|(lo, width, frac)| (lo, lo + frac * width, lo + width))
}

/// Inputs spanning many magnitudes and both signs.
fn input() -> impl Strategy<Value = f64> {
    (-1.0..1.0f64, -6i32..4).prop_map(|(m, e)| m * 10f64.powi(e))
}

fn in_box(g: f64, lo: f64, hi: f64) -> bool {
    lo <= g && g <= hi
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever the measurements and feedback, the motor observer's gains never leave
    /// `[gamma_min, gamma_max]`, inactive entries stay exactly 0, and outputs stay finite.
    #[test]
    fn motor_gains_stay_in_box(
        boxes in proptest::array::uniform3(entry()),
        gt in gamma_type(),
        sg in sign(),
        pos_out in any::<bool>(),
        eta in 0.0..1e4f64,
        inputs in proptest::collection::vec((input(), input(), input()), 1..300),
    ) {
        let cfg = MotorObserverConfig {
            gamma_min: boxes.map(|b| b.0),
            gamma_init: boxes.map(|b| b.1),
            gamma_max: boxes.map(|b| b.2),
            output: if pos_out { MotorOutput::Position } else { MotorOutput::Velocity },
            law: AdaptiveLawConfig {
                gamma_type: gt,
                adaptation_rate: eta,
                adaptation_sign: sg,
                ..MotorObserverConfig::paper().law
            },
            ..MotorObserverConfig::paper()
        };
        let mut obs = MotorObserver::new(cfg).unwrap();
        let active = gt.active();
        for (p, v, u) in inputs {
            let out = obs.step(p, v, u).unwrap();
            prop_assert!(out.compensation_nm.is_finite());
            let g = obs.gains();
            for i in 0..3 {
                if active[i] {
                    prop_assert!(in_box(g[i], cfg.gamma_min[i], cfg.gamma_max[i]), "{:?}", g);
                } else {
                    prop_assert_eq!(g[i], 0.0);
                }
            }
        }
    }

    /// Same for the arm observer, per joint.
    #[test]
    fn arm_gains_stay_in_box(
        b0 in proptest::array::uniform3(entry()),
        b1 in proptest::array::uniform3(entry()),
        gt in gamma_type(),
        sg in sign(),
        eta in 0.0..1e4f64,
        inputs in proptest::collection::vec(
            (input(), input(), input(), input(), input(), input()), 1..200),
    ) {
        let cfg = ArmObserverConfig {
            gamma_min: [b0.map(|b| b.0), b1.map(|b| b.0)],
            gamma_init: [b0.map(|b| b.1), b1.map(|b| b.1)],
            gamma_max: [b0.map(|b| b.2), b1.map(|b| b.2)],
            law: AdaptiveLawConfig {
                gamma_type: gt,
                adaptation_rate: eta,
                adaptation_sign: sg,
                ..ArmObserverConfig::paper(ArmParams::paper()).law
            },
            ..ArmObserverConfig::paper(ArmParams::paper())
        };
        let mut obs = ArmObserver::new(cfg).unwrap();
        let active = gt.active();
        for (q1, q2, v1, v2, u1, u2) in inputs {
            let out = obs.step([q1, q2], [v1, v2], [u1, u2]).unwrap();
            prop_assert!(out.compensation_nm.iter().all(|c| c.is_finite()));
            let g = obs.gains();
            for j in 0..2 {
                for i in 0..3 {
                    if active[i] {
                        prop_assert!(
                            in_box(g[j][i], cfg.gamma_min[j][i], cfg.gamma_max[j][i]),
                            "{:?}", g);
                    } else {
                        prop_assert_eq!(g[j][i], 0.0);
                    }
                }
            }
        }
    }

    /// Inside the box the projection leaves the forward-Euler update unchanged.
    #[test]
    fn interior_update_unchanged(lo in -100.0..0.0f64, hi in 1.0..100.0f64,
                                 frac in 0.01..0.99f64, rate in -1e3..1e3f64) {
        let g = lo + frac * (hi - lo);
        let t = 1e-6;
        let raw = g + t * rate;
        prop_assume!(lo < raw && raw < hi);
        prop_assert_eq!(projection_step(g, rate, t, lo, hi), raw);
    }

    /// The projection step never leaves the box, for any start inside it and any rate.
    #[test]
    fn projection_step_stays_in_box(lo in -100.0..0.0f64, hi in 0.0..100.0f64,
                                    frac in 0.0..=1.0f64, rate in input(), t in 1e-6..1.0f64) {
        let g = lo + frac * (hi - lo);
        let next = projection_step(g, rate * 1e6, t, lo, hi);
        prop_assert!(in_box(next, lo, hi));
    }
}

/// When the gains never reach the box, its size does not matter: observers with boxes
/// `+-1e9` and `+-1e12` follow identical trajectories (projection inactive = plain law).
#[test]
fn interior_trajectory_independent_of_box() {
    let mk = |bound: f64| {
        MotorObserver::new(MotorObserverConfig {
            gamma_min: [-bound, -bound, 0.0],
            gamma_max: [bound, bound, 0.0],
            gamma_init: [20.0, 10.0, 0.0],
            ..MotorObserverConfig::paper()
        })
        .unwrap()
    };
    let (mut a, mut b) = (mk(1e9), mk(1e12));
    for k in 0..5000 {
        let x = f64::from(k) * 1e-3;
        let (p, v, u) = (
            1e-3 * x.sin(),
            0.1 * (3.0 * x).cos(),
            1e-3 * (7.0 * x).sin(),
        );
        assert_eq!(a.step(p, v, u), b.step(p, v, u));
        assert_eq!(a.gains(), b.gains());
    }
    assert_ne!(a.gains(), [20.0, 10.0, 0.0], "the gains must have moved");
}

/// Pushed persistently outward (a constant positive velocity error makes
/// `(B_r^T P x_e) e' > 0`), `Gamma_p` reaches its upper bound and then rides it exactly,
/// step after step; with the paper's sign the same excitation drives it to the lower bound.
#[test]
fn gains_ride_the_bound_when_pushed() {
    for (sign, want_max) in [
        (AdaptationSign::Corrected, true),
        (AdaptationSign::Paper, false),
    ] {
        let cfg = MotorObserverConfig {
            gamma_init: [30.0, 20.0, 0.0],
            law: AdaptiveLawConfig {
                adaptation_sign: sign,
                robust_term: false,
                ..MotorObserverConfig::paper().law
            },
            ..MotorObserverConfig::paper()
        };
        let bound = if want_max {
            cfg.gamma_max[0]
        } else {
            cfg.gamma_min[0]
        };
        let mut obs = MotorObserver::new(cfg).unwrap();
        let mut reached = None;
        for k in 0..20_000 {
            // Measure the nominal state shifted by +0.5 rad/s in velocity and +1e-4 rad in
            // position: x_e = [1e-4, 0.5], both entries of s E_p positive.
            let (pn, vn) = obs.nominal_state();
            obs.step(pn + 1e-4, vn + 0.5, 0.0).unwrap();
            let g = obs.gains()[0];
            assert!(in_box(g, cfg.gamma_min[0], cfg.gamma_max[0]));
            if g == bound && reached.is_none() {
                reached = Some(k);
            }
            if reached.is_some() {
                assert_eq!(g, bound, "left the bound at step {k}");
            }
        }
        assert!(reached.is_some(), "{sign:?}: never reached {bound}");
    }
}
