//! Identification on the simulated card, driven through the `MotionCard` trait exactly
//! as a real card: the true friction is the configs' mismatched Table 2 (Fc, Fs +25 %,
//! sigma2 +50 %), and the identified parameters are compared with it.

use servolab_hal::{CardConfig, DacSpec};
use servolab_hal_sim::{AddedLatency, EncoderNoise, FaultPlan, SimCard, SimCardConfig};
use servolab_identify::{Identification, Rig, Settings, identify, measure_latency, static_map};
use servolab_loop::supervisor::SupervisorLimits;
use servolab_loop::{LoopPlan, MissedTickPolicy};
use servolab_plant::{ArmParams, Disturbance, LuGreParams, Stribeck, TwoLinkArm};

const N: f64 = 50.0;

/// The configs' true friction: Table 2 with Fc and Fs +25 % and sigma2 +50 %.
pub fn true_friction() -> [LuGreParams; 2] {
    let m = |p: LuGreParams| LuGreParams {
        coulomb_nm: 1.25 * p.coulomb_nm,
        stiction_nm: 1.25 * p.stiction_nm,
        sigma2_nm_s_per_rad: 1.5 * p.sigma2_nm_s_per_rad,
        ..p
    };
    [
        m(LuGreParams::paper_joint1()),
        m(LuGreParams::paper_joint2()),
    ]
}

fn rig() -> Rig {
    let kt = [0.38, 0.19];
    let cpr = 10_000u32;
    let mut counts_per_rev = [0u32; servolab_hal::MAX_AXES];
    counts_per_rev[0] = cpr;
    counts_per_rev[1] = cpr;
    let plan = LoopPlan {
        card: CardConfig {
            axes: 2,
            period_ns: 1_000_000,
            counts_per_rev,
            dac: DacSpec {
                bits: 16,
                range_v: 10.0,
            },
            watchdog_ticks: 5,
        },
        counter_bits: 32,
        end_seq: 1,
        period_s: 1e-3,
        axes: 2,
        rad_per_count: [std::f64::consts::TAU / (f64::from(cpr) * N); 2],
        volts_per_nm: [1.0 / (N * kt[0]), 1.0 / (N * kt[1])],
        check_following: true,
        stop_writing_at_tick: None,
        missed: MissedTickPolicy::STRICT,
        timeout_retries: 0,
    };
    let limits = SupervisorLimits {
        torque_limit_nm: [190.0, 95.0],
        position_limit_rad: [[-3.1, 3.1], [-3.1, 3.1]],
        velocity_limit_rad_s: [6.0, 6.0],
        following_error_min_rad: 0.002,
        following_error_max_rad: 0.01,
        following_error_speed_rad_s: 1.0,
        max_encoder_step_counts: 2000,
    };
    Rig {
        plan,
        limits,
        nominal: ArmParams::paper().without_friction(),
        start_pos_rad: [0.0; 2],
    }
}

fn card(cfg: SimCardConfig, disturbance: [Disturbance; 2]) -> SimCard<TwoLinkArm> {
    let mut p = ArmParams::paper();
    let f = true_friction();
    p.drives[0].friction = Some(f[0]);
    p.drives[1].friction = Some(f[1]);
    let arm = TwoLinkArm::new(p, disturbance, 4).unwrap();
    SimCard::new(
        arm,
        SimCardConfig {
            torque_constant_nm_per_v: vec![0.38, 0.19],
            ..cfg
        },
    )
    .unwrap()
}

fn run(cfg: SimCardConfig, disturbance: [Disturbance; 2]) -> Identification {
    let mut c = card(cfg, disturbance);
    identify(&mut c, &rig(), &Settings::default(), &|| false).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

fn alpha(p: &LuGreParams) -> f64 {
    match p.stribeck {
        Stribeck::Exponential { alpha_s_per_rad } => alpha_s_per_rad,
        Stribeck::Gaussian { .. } => unreachable!(),
    }
}

/// On the ideal simulated card, Fc, Fs and sigma2 are recovered within 5 %, the fitted
/// Stribeck curve's effect (`(Fs - Fc) exp(-alpha |v|)`) is within 5 % of the true
/// one's largest value over the measured range, and sigma0, sigma1 within 5 % and 20 %.
#[test]
fn identifies_the_true_friction_within_tolerance() {
    let id = run(SimCardConfig::default(), [Disturbance::None; 2]);
    assert!(id.problems.is_empty(), "{:?}", id.problems);
    let truth = true_friction();
    let got = id.lugre().expect("both fits on both axes");
    for a in 0..2 {
        let (t, g) = (&truth[a], &got[a]);
        eprintln!("axis {a}: true {t:?}\n        got  {g:?}");
        assert!(rel(g.coulomb_nm, t.coulomb_nm) < 0.05, "Fc axis {a}");
        assert!(rel(g.stiction_nm, t.stiction_nm) < 0.05, "Fs axis {a}");
        assert!(
            rel(g.sigma2_nm_s_per_rad, t.sigma2_nm_s_per_rad) < 0.05,
            "sigma2 axis {a}"
        );
        let sm = |p: &LuGreParams, v: f64| (p.stiction_nm - p.coulomb_nm) * (-alpha(p) * v).exp();
        let top = sm(t, 0.0);
        for k in 0..=100 {
            let v = 0.5 * 100f64.powf(f64::from(k) / 100.0);
            let e = (sm(g, v) - sm(t, v)).abs() / top;
            assert!(e < 0.05, "Stribeck effect axis {a} at {v} motor rad/s: {e}");
            let fe = (static_map(
                g.coulomb_nm,
                g.stiction_nm,
                alpha(g),
                g.sigma2_nm_s_per_rad,
                v,
            ) - t.steady_state_nm(v))
            .abs();
            assert!(
                fe < 0.02 * t.steady_state_nm(v),
                "static curve axis {a} at {v}: {fe}"
            );
        }
        assert!(
            rel(g.sigma0_nm_per_rad, t.sigma0_nm_per_rad) < 0.05,
            "sigma0 axis {a}"
        );
        assert!(
            rel(g.sigma1_nm_s_per_rad, t.sigma1_nm_s_per_rad) < 0.2,
            "sigma1 axis {a}"
        );
    }
}

/// Relative errors of the identified parameters against the truth, per axis:
/// `[Fc, Fs, sigma2, sigma0, sigma1]`.
fn errors(id: &Identification) -> Vec<[f64; 5]> {
    let truth = true_friction();
    let got = id.lugre().expect("both fits on both axes");
    (0..2)
        .map(|a| {
            let (t, g) = (&truth[a], &got[a]);
            [
                rel(g.coulomb_nm, t.coulomb_nm),
                rel(g.stiction_nm, t.stiction_nm),
                rel(g.sigma2_nm_s_per_rad, t.sigma2_nm_s_per_rad),
                rel(g.sigma0_nm_per_rad, t.sigma0_nm_per_rad),
                rel(g.sigma1_nm_s_per_rad, t.sigma1_nm_s_per_rad),
            ]
        })
        .collect()
}

/// With 1 count of encoder noise, 1 ms of extra command latency and a random torque
/// disturbance at each joint (0.1 and 0.05 N m std at the joint, 3 % and 2 % of the
/// sliding friction there, 20 Hz band), the identification still passes its quality
/// tests; Fc, Fs, sigma2 and sigma0 stay within 5 % of the truth, sigma1 within 50 %
/// (the unmeasured disturbance dithers the bristles, which the deterministic
/// pre-sliding model does not describe: sigma1 is the parameter it biases most, see
/// docs/identification.md).
#[test]
fn degrades_gracefully_with_noise_latency_and_disturbance() {
    let cfg = SimCardConfig {
        faults: FaultPlan {
            encoder_noise: Some(EncoderNoise { std_counts: 1.0 }),
            added_latency: Some(AddedLatency {
                from_tick: 0,
                ticks: 1,
            }),
            ..FaultPlan::default()
        },
        seed: 7,
        ..SimCardConfig::default()
    };
    let dist = [
        Disturbance::Random {
            std_nm: 0.1,
            bandwidth_hz: 20.0,
            seed: 11,
        },
        Disturbance::Random {
            std_nm: 0.05,
            bandwidth_hz: 20.0,
            seed: 12,
        },
    ];
    let id = run(cfg, dist);
    assert!(id.problems.is_empty(), "{:?}", id.problems);
    for (a, e) in errors(&id).iter().enumerate() {
        eprintln!("axis {a}: relative errors Fc, Fs, sigma2, sigma0, sigma1 = {e:.4?}");
        assert!(e[0] < 0.05 && e[1] < 0.05 && e[2] < 0.05, "axis {a}: {e:?}");
        assert!(e[3] < 0.05, "axis {a} sigma0: {e:?}");
        assert!(e[4] < 0.50, "axis {a} sigma1: {e:?}");
    }
}

/// A torque disturbance as large as the friction itself (3 N m std at joint 1) makes
/// the map too noisy to determine the LuGre curve: the identification says so in its
/// problems instead of returning parameters that look fine.
#[test]
fn a_map_drowned_in_disturbance_fails_its_quality_test() {
    let dist = [
        Disturbance::Random {
            std_nm: 3.0,
            bandwidth_hz: 5.0,
            seed: 3,
        },
        Disturbance::None,
    ];
    let id = run(SimCardConfig::default(), dist);
    assert!(
        id.problems.iter().any(|p| p.starts_with("axis 1:")),
        "{:?}",
        id.problems
    );
}

/// The latency experiment reads the card's input delay off the encoder: for a transport
/// delay of 0, 1 and 2 ticks on the simulated card (quantised encoder, 16-bit DAC, the true
/// friction) it finds exactly that delay on both joints, with nothing responding before
/// it (precursor below 20 % of the peak; the second joint, coupled to the held first, shows 8-15 %), and once more with 1-count encoder noise. (At
/// 3 ticks the identification's own stiff loop trips the rig's following-error limit
/// during joint 2's plateaus, with the default gains and with softer ones tried: the
/// experiment reports that fault instead of a delay; see docs/identification.md.)
#[test]
fn the_latency_experiment_finds_the_transport_delay() {
    let r = rig();
    for (d, noise) in [(0u32, false), (1, false), (2, false), (2, true)] {
        let settings = Settings::default();
        let faults = FaultPlan {
            encoder_noise: noise.then_some(EncoderNoise { std_counts: 1.0 }),
            ..FaultPlan::default()
        };
        let mut c = card(
            SimCardConfig {
                transport_delay_ticks: d,
                faults,
                seed: 5,
                ..SimCardConfig::default()
            },
            [Disturbance::None; 2],
        );
        let (est, problems, dur) = measure_latency(&mut c, &r, &settings, &|| false).unwrap();
        assert!(problems.is_empty(), "d = {d}: {problems:?}");
        assert_eq!(est.len(), 2);
        assert!(dur > 2.0, "{dur}");
        for e in &est {
            eprintln!(
                "d = {d} noise {noise} axis {}: delay {} ticks, precursor {:.3}, {} samples, h = {:.3?}",
                e.axis + 1,
                e.delay_ticks,
                e.precursor,
                e.samples,
                e.response_rad_per_nm
            );
            assert_eq!(e.delay_ticks, d as usize, "axis {}: {e:?}", e.axis + 1);
            assert!(
                e.precursor < servolab_identify::latency::MAX_PRECURSOR,
                "{e:?}"
            );
        }
    }
}
