//! Properties of the single-axis adaptive open-loop observer (`MotorObserver`).

use servolab_control::ControlError;
use servolab_control::observer::{
    AdaptationSign, AdaptiveLawConfig, GammaType, MotorObserver, MotorObserverConfig, MotorOutput,
};
use servolab_plant::{Disturbance, Motor, MotorParams, Plant};

/// A config safe at 10 kHz on a plant with inertia `J_n` (gains well inside `g T / J < 2`).
fn slow_config() -> MotorObserverConfig {
    MotorObserverConfig {
        period_s: 1e-4,
        gamma_init: [0.1, 0.05, 0.0],
        gamma_min: [0.1, 0.05, 0.0],
        gamma_max: [1.0, 0.5, 0.0],
        ..MotorObserverConfig::paper()
    }
}

/// Deterministic pseudo-random sequence in [-1, 1) (xorshift), for excitation.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// The paper's configuration validates and its `P` is the paper's `[[10.6, 1], [1, 0.3]]`.
#[test]
fn paper_config_gives_paper_p() {
    let obs = MotorObserver::new(MotorObserverConfig::paper()).unwrap();
    let p = obs.p_matrix();
    let want = [[10.6, 1.0], [1.0, 0.3]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((p[i][j] - want[i][j]).abs() < 1e-12, "{p:?}");
        }
    }
    assert_eq!(obs.gains(), [10.0, 5.0, 0.0]);
}

/// With no model mismatch and no disturbance, the error state stays at zero: the plant,
/// integrated exactly like the observer's nominal model (exact ZOH of `J w' = tau - B w`),
/// receives `u - c` with `c = 0`, so it follows the nominal model. Checked with the
/// adaptive law, robust term and all three gain entries active, under a PI-like feedback
/// plus a random excitation.
#[test]
fn exact_nominal_plant_keeps_error_zero() {
    let cfg = MotorObserverConfig {
        gamma_init: [0.5, 0.2, 1e-6],
        gamma_min: [0.1, 0.05, 0.0],
        gamma_max: [1.0, 0.5, 1e-5],
        law: AdaptiveLawConfig {
            gamma_type: GammaType::Pid,
            ..slow_config().law
        },
        ..slow_config()
    };
    let (j, b, t) = (
        cfg.nominal_inertia_kg_m2,
        cfg.nominal_viscous_nm_s_per_rad,
        cfg.period_s,
    );
    // Independent exact ZOH of the plant (closed form, no series).
    let lam = b / j;
    let a = (-lam * t).exp();
    let step_plant = |th: f64, w: f64, tau: f64| {
        let w_inf = tau / b;
        let w1 = w_inf + (w - w_inf) * a;
        let th1 = th + w_inf * t + (w - w_inf) * (1.0 - a) / lam;
        (th1, w1)
    };
    let mut obs = MotorObserver::new(cfg).unwrap();
    let (mut th, mut w) = (0.3, -2.0);
    obs.reset(th, w);
    let mut rng = Rng(42);
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        let u = 0.01 * (5.0 - w) + 1e-3 * rng.next();
        let out = obs.step(th, w, u).unwrap();
        worst = worst
            .max(out.error_pos_rad.abs())
            .max(out.error_vel_rad_s.abs() * t);
        (th, w) = step_plant(th, w, u - out.compensation_nm);
    }
    assert!(worst < 1e-10, "error left zero: {worst}");
    // And against the plant crate's RK4 motor with the nominal parameters.
    let mut plant = Motor::new(
        MotorParams {
            inertia_kg_m2: j,
            viscous_nm_s_per_rad: b,
        },
        Disturbance::None,
        1,
    )
    .unwrap();
    plant.set_state(0.3, -2.0);
    obs.reset(0.3, -2.0);
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        let (th, w) = (plant.position_rad(), plant.velocity_rad_s());
        let u = 0.01 * (5.0 - w) + 1e-3 * rng.next();
        let out = obs.step(th, w, u).unwrap();
        worst = worst.max(out.error_vel_rad_s.abs());
        plant.advance(t, &[u - out.compensation_nm]);
    }
    assert!(worst < 1e-8, "error vs RK4 plant: {worst}");
}

/// Analytic step response of `x' = A_k x + [0; b]`, `x(0) = 0`, for real distinct
/// eigenvalues of `A_k = [[0, 1], [-k1, -k2]]`: returns `(e, e')`.
fn ak_step_response(k1: f64, k2: f64, b: f64, t: f64) -> (f64, f64) {
    let disc = (k2 * k2 - 4.0 * k1).sqrt();
    let (l1, l2) = ((-k2 + disc) / 2.0, (-k2 - disc) / 2.0);
    let e_inf = b / k1;
    let e = e_inf * (1.0 - (l2 * (l1 * t).exp() - l1 * (l2 * t).exp()) / (l2 - l1));
    let ed = -e_inf * (l1 * l2) * ((l1 * t).exp() - (l2 * t).exp()) / (l2 - l1);
    (e, ed)
}

/// With zero gains, the robust term alone and a pure-inertia plant equal to the nominal
/// one, a step disturbance `d` drives the error exactly along `x_e' = A_k x_e + [0; d/J]`:
/// the robust term places the error dynamics at `A_k` (the paper's Eq. 7/23), and its sign
/// is right (a wrong sign would make them unstable).
#[test]
fn step_disturbance_error_follows_a_k() {
    let d_nm = 0.02;
    let cfg = MotorObserverConfig {
        period_s: 1e-4,
        nominal_viscous_nm_s_per_rad: 0.0,
        gamma_init: [0.0; 3],
        gamma_min: [0.0; 3],
        gamma_max: [0.0; 3],
        law: AdaptiveLawConfig {
            gamma_type: GammaType::P,
            adaptive: false,
            ..MotorObserverConfig::paper().law
        },
        ..MotorObserverConfig::paper()
    };
    let j = cfg.nominal_inertia_kg_m2;
    let mut plant = Motor::new(
        MotorParams {
            inertia_kg_m2: j,
            viscous_nm_s_per_rad: 0.0,
        },
        Disturbance::Step {
            amplitude_nm: d_nm,
            start_s: 0.0,
        },
        1,
    )
    .unwrap();
    let mut obs = MotorObserver::new(cfg).unwrap();
    obs.reset(0.0, 0.0);
    let (k1, k2) = (2.0, 10.0);
    let e_inf = d_nm / j / k1;
    for k in 0..100_000 {
        let t = k as f64 * cfg.period_s;
        let out = obs
            .step(plant.position_rad(), plant.velocity_rad_s(), 0.0)
            .unwrap();
        let (e, ed) = ak_step_response(k1, k2, d_nm / j, t);
        assert!(
            (out.error_pos_rad - e).abs() < 2e-3 * e_inf,
            "t = {t}: e = {} vs A_k {e}",
            out.error_pos_rad
        );
        assert!(
            (out.error_vel_rad_s - ed).abs() < 2e-3 * e_inf * 10.0,
            "t = {t}: e' = {} vs A_k {ed}",
            out.error_vel_rad_s
        );
        plant.advance(cfg.period_s, &[-out.compensation_nm]);
    }
}

/// With the adaptive law on and a step disturbance on a plant with an inertia error
/// (+20 %), the gains stay in the box, `Gamma_i` adapts up to its bound (the law keeps
/// raising it while a position error remains), and then the OUTPUT error (y = w: the
/// velocity error) converges to zero while the position error settles to a constant.
/// (With the paper's `eta = 10` the same happens, but `Gamma_i` creeps up over tens of
/// seconds and the errors decay as slowly; a large `eta` keeps the test short.)
#[test]
fn step_disturbance_output_error_converges_adaptive() {
    let cfg = MotorObserverConfig {
        gamma_max: [1.0, 50.0, 0.0],
        law: AdaptiveLawConfig {
            adaptation_rate: 1e4,
            ..slow_config().law
        },
        ..slow_config()
    };
    let mut plant = Motor::new(
        MotorParams {
            inertia_kg_m2: 1.2 * cfg.nominal_inertia_kg_m2,
            viscous_nm_s_per_rad: cfg.nominal_viscous_nm_s_per_rad,
        },
        Disturbance::Step {
            amplitude_nm: 0.05,
            start_s: 0.01,
        },
        1,
    )
    .unwrap();
    let mut obs = MotorObserver::new(cfg).unwrap();
    obs.reset(0.0, 0.0);
    let mut peak_ev: f64 = 0.0;
    let mut last = Default::default();
    let mut e_at_4s = 0.0;
    for k in 0..50_000 {
        let w = plant.velocity_rad_s();
        let u = 0.02 * (10.0 - w); // a P speed loop, so u is not trivial
        let out = obs.step(plant.position_rad(), w, u).unwrap();
        peak_ev = peak_ev.max(out.error_vel_rad_s.abs());
        if k == 40_000 {
            e_at_4s = out.error_pos_rad;
        }
        for (i, g) in obs.gains().iter().enumerate().take(2) {
            assert!(*g >= cfg.gamma_min[i] && *g <= cfg.gamma_max[i]);
        }
        last = out;
        plant.advance(cfg.period_s, &[u - out.compensation_nm]);
    }
    let out: servolab_control::observer::ObserverOutput = last;
    assert_eq!(
        obs.gains()[1],
        cfg.gamma_max[1],
        "Gamma_i should reach its bound"
    );
    assert!(peak_ev > 0.01, "the step must excite the error: {peak_ev}");
    assert!(
        out.error_vel_rad_s.abs() < 1e-6 * peak_ev,
        "velocity error did not converge: {} (peak {peak_ev})",
        out.error_vel_rad_s
    );
    assert!(
        (out.error_pos_rad - e_at_4s).abs() < 1e-6 * out.error_pos_rad.abs(),
        "position error not settled: {} vs {e_at_4s}",
        out.error_pos_rad
    );
}

/// The adaptive law's sign and size on one step from a known error: with the box wide
/// open, `Gamma_i+ - Gamma_i = T eta (B_r^T P x_e) E_i` with `B_r^T P x_e =
/// (p12 e + p22 e') / J_n` (corrected sign), and exactly the negative for the paper sign.
#[test]
fn one_adaptation_step_matches_the_law() {
    for sign in [AdaptationSign::Corrected, AdaptationSign::Paper] {
        let cfg = MotorObserverConfig {
            gamma_init: [1.0, 2.0, 0.0],
            gamma_min: [-1e9, -1e9, 0.0],
            gamma_max: [1e9, 1e9, 0.0],
            law: AdaptiveLawConfig {
                adaptation_sign: sign,
                ..MotorObserverConfig::paper().law
            },
            ..MotorObserverConfig::paper()
        };
        let mut obs = MotorObserver::new(cfg).unwrap();
        obs.reset(0.0, 0.0);
        let (e, ev) = (1e-3, -0.02);
        obs.step(e, ev, 0.0).unwrap();
        let s = (1.0 * e + 0.3 * ev) / cfg.nominal_inertia_kg_m2;
        let k = sign.factor() * cfg.law.adaptation_rate * s * cfg.period_s;
        let g = obs.gains();
        assert!((g[0] - (1.0 + k * ev)).abs() < 1e-12, "{g:?}");
        assert!((g[1] - (2.0 + k * e)).abs() < 1e-12, "{g:?}");
        assert_eq!(g[2], 0.0);
    }
}

/// The compensation is `Gamma . E + u_rc` with `E = [e', e, de'/dt]` for y = w and
/// `[e, int e, e']` for y = theta, and `u_rc = J_n (k1 e + k2 e')`.
#[test]
fn compensation_terms_match_the_definition() {
    for output in [MotorOutput::Velocity, MotorOutput::Position] {
        let cfg = MotorObserverConfig {
            output,
            gamma_init: [3.0, 4.0, 5.0],
            gamma_min: [0.0; 3],
            gamma_max: [10.0; 3],
            law: AdaptiveLawConfig {
                gamma_type: GammaType::Pid,
                adaptive: false,
                ..MotorObserverConfig::paper().law
            },
            ..MotorObserverConfig::paper()
        };
        let mut obs = MotorObserver::new(cfg).unwrap();
        obs.reset(0.0, 0.0);
        let (e, ev) = (2e-3, 0.5);
        let out = obs.step(e, ev, 0.0).unwrap();
        let t = cfg.period_s;
        let big_e = match output {
            MotorOutput::Velocity => [ev, e, ev / t],
            MotorOutput::Position => [e, t * e, ev],
        };
        let u_hat = 3.0 * big_e[0] + 4.0 * big_e[1] + 5.0 * big_e[2];
        let u_rc = cfg.nominal_inertia_kg_m2 * (2.0 * e + 10.0 * ev);
        assert!(
            (out.u_hat_d_nm - u_hat).abs() < 1e-12 * u_hat.abs(),
            "{out:?}"
        );
        assert!((out.u_rc_nm - u_rc).abs() < 1e-15, "{out:?}");
        assert_eq!(out.compensation_nm, out.u_hat_d_nm + out.u_rc_nm);
        assert_eq!((out.error_pos_rad, out.error_vel_rad_s), (e, ev));
    }
}

/// `c1` cancels out of the robust term in the consistent reading (`Z2 = x_e2 - alpha1`):
/// two observers differing only in `c1` give the same outputs on the same inputs.
#[test]
fn backstepping_c1_cancels() {
    let mk = |c1| {
        let mut o = MotorObserver::new(MotorObserverConfig {
            law: AdaptiveLawConfig {
                backstepping_c1_per_s: c1,
                ..slow_config().law
            },
            ..slow_config()
        })
        .unwrap();
        o.reset(0.0, 0.0);
        o
    };
    let (mut a, mut b) = (mk(10.0), mk(0.01));
    let mut rng = Rng(7);
    for _ in 0..1000 {
        let (p, v, u) = (1e-2 * rng.next(), rng.next(), 1e-2 * rng.next());
        let (oa, ob) = (a.step(p, v, u).unwrap(), b.step(p, v, u).unwrap());
        assert!((oa.u_rc_nm - ob.u_rc_nm).abs() <= 1e-12 * oa.u_rc_nm.abs().max(1e-9));
    }
}

/// A non-finite input is reported, naming it, and leaves the state unchanged: the next
/// steps are bit-identical to a twin that never saw it.
#[test]
fn non_finite_input_rejected_state_unchanged() {
    let mut a = MotorObserver::new(slow_config()).unwrap();
    let mut b = a.clone();
    a.step(0.1, 1.0, 0.01).unwrap();
    b.step(0.1, 1.0, 0.01).unwrap();
    for (p, v, u, name) in [
        (f64::NAN, 1.0, 0.0, "pos_meas_rad"),
        (0.0, f64::INFINITY, 0.0, "vel_meas_rad_s"),
        (0.0, 1.0, f64::NEG_INFINITY, "u_nm"),
    ] {
        assert_eq!(a.step(p, v, u), Err(ControlError::NonFiniteInput(name)));
    }
    assert_eq!(a, b);
    for k in 0..100 {
        let x = f64::from(k) * 1e-3;
        assert_eq!(a.step(x, 1.0, 0.01), b.step(x, 1.0, 0.01));
    }
}

/// `reset` is bumpless: right after it, measuring the state it was given yields zero
/// errors and zero compensation, and the gains are back at their initial values.
#[test]
fn reset_is_bumpless() {
    let mut obs = MotorObserver::new(slow_config()).unwrap();
    for k in 0..500 {
        obs.step(0.01 * f64::from(k), 3.0, 0.5).unwrap();
    }
    assert_ne!(obs.gains(), slow_config().gamma_init);
    obs.reset(1.5, -4.0);
    assert_eq!(obs.gains(), slow_config().gamma_init);
    let out = obs.step(1.5, -4.0, 0.0).unwrap();
    assert_eq!(out.compensation_nm, 0.0);
    assert_eq!((out.error_pos_rad, out.error_vel_rad_s), (0.0, 0.0));
}

/// With `adaptive = false` (Eq. 4) the gains never move, whatever the errors.
#[test]
fn fixed_gain_does_not_adapt() {
    let cfg = MotorObserverConfig {
        law: AdaptiveLawConfig {
            adaptive: false,
            ..slow_config().law
        },
        ..slow_config()
    };
    let mut obs = MotorObserver::new(cfg).unwrap();
    let mut rng = Rng(3);
    for _ in 0..1000 {
        obs.step(rng.next(), 10.0 * rng.next(), rng.next()).unwrap();
        assert_eq!(obs.gains(), cfg.gamma_init);
    }
}

/// `validate` names the offending field for each kind of bad configuration.
#[test]
fn validate_names_fields() {
    let base = MotorObserverConfig::paper();
    let cases: Vec<(MotorObserverConfig, &str)> = vec![
        (
            MotorObserverConfig {
                period_s: 0.0,
                ..base
            },
            "period_s",
        ),
        (
            MotorObserverConfig {
                nominal_inertia_kg_m2: f64::NAN,
                ..base
            },
            "nominal_inertia_kg_m2",
        ),
        (
            MotorObserverConfig {
                nominal_viscous_nm_s_per_rad: -1.0,
                ..base
            },
            "nominal_viscous_nm_s_per_rad",
        ),
        (
            MotorObserverConfig {
                gamma_init: [10.0, 50.0, 0.0],
                ..base
            },
            "gamma_init[1]",
        ),
        (
            MotorObserverConfig {
                gamma_min: [70.0, 5.0, 0.0],
                gamma_init: [70.0, 5.0, 0.0],
                ..base
            },
            "gamma_min[0]",
        ),
        (
            MotorObserverConfig {
                law: AdaptiveLawConfig {
                    adaptation_rate: -1.0,
                    ..base.law
                },
                ..base
            },
            "adaptation_rate",
        ),
        (
            MotorObserverConfig {
                law: AdaptiveLawConfig {
                    a_k_lower_row: [2.0, -10.0],
                    ..base.law
                },
                ..base
            },
            "a_k_lower_row",
        ),
        (
            MotorObserverConfig {
                law: AdaptiveLawConfig {
                    q_lyapunov: [[4.0, 0.0], [0.0, -4.0]],
                    ..base.law
                },
                ..base
            },
            "q_lyapunov",
        ),
        (
            MotorObserverConfig {
                law: AdaptiveLawConfig {
                    backstepping_c1_per_s: 0.0,
                    ..base.law
                },
                ..base
            },
            "backstepping_c1_per_s",
        ),
    ];
    for (cfg, want) in cases {
        match cfg.validate() {
            Err(ControlError::InvalidParameter { field, .. }) => assert_eq!(field, want),
            other => panic!("{want}: expected InvalidParameter, got {other:?}"),
        }
        assert!(MotorObserver::new(cfg).is_err());
    }
    // Inactive entries' bounds are ignored (the D entry of a PI observer).
    let pi = MotorObserverConfig {
        gamma_max: [60.0, 40.0, -5.0],
        ..base
    };
    assert!(pi.validate().is_ok());
}

/// The sampled-loop figure of the seed notes: the paper's case at 100 kHz on the true
/// inertia is 1.88 (stable), on the nominal inertia 2.26 (past the limit), and at 10 kHz
/// far past it.
#[test]
fn sampled_loop_ratio_numbers() {
    let cfg = MotorObserverConfig::paper();
    let true_j = MotorParams::paper().inertia_kg_m2;
    let r = cfg.sampled_loop_ratio(true_j, 2.0);
    assert!((r - 1.881).abs() < 1e-3, "{r}");
    let r = cfg.sampled_loop_ratio(cfg.nominal_inertia_kg_m2, 2.0);
    assert!((r - 2.257).abs() < 1e-3, "{r}");
    let slow = MotorObserverConfig {
        period_s: 1e-4,
        ..cfg
    };
    assert!(slow.sampled_loop_ratio(true_j, 2.0) > 18.0);
}

/// Huge but finite inputs never panic: a step either succeeds with finite outputs or is
/// rejected (as a non-finite input) with the state unchanged.
#[test]
fn extreme_finite_inputs_never_panic_or_leak_non_finite() {
    let cfg = MotorObserverConfig {
        gamma_init: [1.0, 1.0, 1.0],
        gamma_min: [0.0; 3],
        gamma_max: [60.0; 3],
        law: AdaptiveLawConfig {
            gamma_type: GammaType::Pid,
            ..MotorObserverConfig::paper().law
        },
        ..MotorObserverConfig::paper()
    };
    let vals = [0.0, 1e-300, -1.0, 1e300, f64::MAX, -f64::MAX];
    for output in [MotorOutput::Velocity, MotorOutput::Position] {
        let mut obs = MotorObserver::new(MotorObserverConfig { output, ..cfg }).unwrap();
        for &p in &vals {
            for &v in &vals {
                for &u in &vals {
                    let before = obs.clone();
                    match obs.step(p, v, u) {
                        Ok(out) => {
                            assert!(out.compensation_nm.is_finite(), "{p} {v} {u}: {out:?}");
                            let (pn, vn) = obs.nominal_state();
                            assert!(pn.is_finite() && vn.is_finite());
                            assert!(obs.gains().iter().all(|g| g.is_finite()));
                        }
                        Err(e) => {
                            assert!(matches!(e, ControlError::NonFiniteInput(_)));
                            assert_eq!(obs, before);
                        }
                    }
                }
            }
        }
    }
}
