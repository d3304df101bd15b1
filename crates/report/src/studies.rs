//! The studies beyond the paper: the disturbance-frequency sweep grid, the
//! encoder-resolution study parameters and the rig-realism conditions.

use servolab_control::scheme::CompensatorSpec;
use servolab_hal_sim::EncoderNoise;

use servolab::config::{Config, DisturbanceSection, SimPlantSection};
use servolab::summary::Summary;

use super::PAPER_TABLE3_UM;
use super::figures::hz_tag;
use super::json::{RealismEntry, RealismRun, RealismStudy};
use super::scenarios::Scenario;

/// Number of log-spaced points of the disturbance-frequency sweep (the paper's two
/// cases, 10 and 80 Hz, are added to them).
pub const SWEEP_POINTS: usize = 16;
/// Lowest frequency of the sweep, Hz.
pub const SWEEP_MIN_HZ: f64 = 1.0;
/// Highest frequency of the sweep, Hz.
pub const SWEEP_MAX_HZ: f64 = 200.0;
/// Encoder resolutions of the encoder study, counts per motor revolution:
/// the bundled near-ideal 2^28, 2^24, and the paper rig's 2500 lines x 4.
pub const ENCODER_COUNTS: [u32; 3] = [1 << 28, 1 << 24, 10_000];
/// Disturbance case of the encoder study, Hz (the harder paper case).
pub const ENCODER_STUDY_HZ: f64 = 80.0;

/// Command-path latencies of the realism study, ticks (`card.transport_delay_ticks`).
pub const REALISM_LATENCY_TICKS: [u32; 2] = [1, 2];
/// Encoder noise of the realism study, standard deviation in counts
/// (`card.faults.encoder_noise_counts`, seeded by the scenario seed).
pub const REALISM_NOISE_COUNTS: f64 = 1.0;
/// Random torque levels of the realism study on each joint, standard deviation N m
/// (joint side; 2 N m is 0.04 N m at the motor through the 50:1 gear, about 1 % of
/// the larger motor's peak torque). Two levels, because a run may trip the
/// supervisor's following-error limit; the report says which runs, if any, did.
pub const REALISM_TORQUE_STD_NM: [f64; 2] = [1.0, 2.0];
/// Bandwidth of the realism study's random torque, Hz.
pub const REALISM_TORQUE_BANDWIDTH_HZ: f64 = 20.0;

/// One way the rig-realism study makes the circle less ideal. Each is applied alone
/// to an in-memory copy of every bundled circle config (no config file changes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Realism {
    /// The bundled configs as they are (the paper runs themselves).
    Ideal,
    /// `card.sim.transport_delay_ticks` set to this many ticks.
    Latency(u32),
    /// The same latency, with the observer told of it
    /// (`controller.compensator.observer.nominal_input_delay_ticks` = the same ticks): an
    /// extension of the paper's structure, see docs/algorithm.md.
    LatencyAware(u32),
    /// `card.sim.faults.encoder_noise.std_counts` set to this standard deviation, counts.
    EncoderNoise(f64),
    /// Both `card.sim.plant.arm.disturbance` entries set to a band-limited random torque.
    RandomTorque {
        /// Standard deviation, N m (joint side).
        std_nm: f64,
        /// First-order filter bandwidth, Hz.
        bandwidth_hz: f64,
    },
}

impl Realism {
    /// The study's conditions, the idealised baseline first.
    pub fn all() -> Vec<Realism> {
        let mut v = vec![Realism::Ideal];
        v.extend(REALISM_LATENCY_TICKS.iter().map(|&n| Realism::Latency(n)));
        v.extend(
            REALISM_LATENCY_TICKS
                .iter()
                .map(|&n| Realism::LatencyAware(n)),
        );
        v.push(Realism::EncoderNoise(REALISM_NOISE_COUNTS));
        v.extend(
            REALISM_TORQUE_STD_NM
                .iter()
                .map(|&std_nm| Realism::RandomTorque {
                    std_nm,
                    bandwidth_hz: REALISM_TORQUE_BANDWIDTH_HZ,
                }),
        );
        v
    }

    /// Stable identifier (the `condition` of `realism_study.json`).
    pub fn name(&self) -> String {
        match *self {
            Realism::Ideal => "ideal".into(),
            Realism::Latency(n) => format!("latency_{n}_ticks"),
            Realism::LatencyAware(n) => format!("latency_{n}_ticks_aware_nominal"),
            Realism::EncoderNoise(c) => format!("encoder_noise_{}_counts", hz_tag(c)),
            Realism::RandomTorque {
                std_nm,
                bandwidth_hz,
            } => format!(
                "random_torque_{}nm_{}hz",
                hz_tag(std_nm),
                hz_tag(bandwidth_hz)
            ),
        }
    }

    /// The config change, in the configs' own keys.
    pub fn change(&self) -> String {
        match *self {
            Realism::Ideal => "none (bundled configs)".into(),
            Realism::Latency(n) => format!("card.sim.transport_delay_ticks = {n}"),
            Realism::LatencyAware(n) => format!(
                "card.sim.transport_delay_ticks = {n}, controller.compensator.observer.nominal_input_delay_ticks = {n}"
            ),
            Realism::EncoderNoise(c) => {
                format!("card.sim.faults.encoder_noise = {{ std_counts = {c:?} }}")
            }
            Realism::RandomTorque {
                std_nm,
                bandwidth_hz,
            } => format!(
                "card.sim.plant.arm.disturbance = [random {{ std_nm = {std_nm:?}, bandwidth_hz = {bandwidth_hz:?} }}] x 2 joints"
            ),
        }
    }

    /// Apply the change to a circle config (a motor config only gets the card changes).
    pub fn apply(&self, cfg: &mut Config) {
        match *self {
            Realism::Ideal => {}
            Realism::Latency(n) => {
                if let Some(sim) = cfg.card.sim.as_mut() {
                    sim.transport_delay_ticks = n;
                }
            }
            Realism::LatencyAware(n) => {
                if let Some(sim) = cfg.card.sim.as_mut() {
                    sim.transport_delay_ticks = n;
                }
                if let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut() {
                    o.nominal_input_delay_ticks = n;
                }
            }
            Realism::EncoderNoise(c) => {
                if let Some(sim) = cfg.card.sim.as_mut() {
                    sim.faults.encoder_noise = Some(EncoderNoise { std_counts: c });
                }
            }
            Realism::RandomTorque {
                std_nm,
                bandwidth_hz,
            } => {
                if let Some(SimPlantSection::Arm { disturbance, .. }) =
                    cfg.card.sim.as_mut().map(|s| &mut s.plant)
                {
                    // Each joint's stream is seeded separately (seed, seed + 1) by the run.
                    *disturbance = vec![
                        DisturbanceSection::Random {
                            std_nm,
                            bandwidth_hz,
                        };
                        2
                    ];
                }
            }
        }
    }
}

impl RealismStudy {
    pub(super) fn from_runs(conditions: Vec<(Realism, Vec<RealismRun>)>) -> RealismStudy {
        let p = &PAPER_TABLE3_UM;
        let conditions = conditions
            .into_iter()
            .map(|(cond, runs)| {
                let rms = |sc: &str| {
                    runs.iter()
                        .find(|r| r.scheme == sc && r.status == "completed")
                        .and_then(|r| r.contour_error_um)
                        .map(|m| m.rms)
                };
                let step = |a: &str, b: &str| match (rms(a), rms(b)) {
                    (Some(x), Some(y)) => Some(percent_change(x, y)).filter(|v| v.is_finite()),
                    _ => None,
                };
                RealismEntry {
                    condition: cond.name(),
                    change: cond.change(),
                    friction_rms_change_percent: step("pi", "pi+friction"),
                    proposed_rms_change_percent: step("pi+friction", "pi+friction+proposed"),
                    eso_rms_change_percent: step("pi+friction", "pi+friction+eso"),
                    runs,
                }
            })
            .collect();
        RealismStudy {
            paper_friction_rms_change_percent: percent_change(p[0].1.rms, p[1].1.rms),
            paper_proposed_rms_change_percent: percent_change(p[1].1.rms, p[2].1.rms),
            conditions,
        }
    }
}

pub(super) fn realism_run(s: &Scenario, summary: &Summary) -> RealismRun {
    RealismRun {
        scheme: s.scheme().to_string(),
        scenario: s.name.clone(),
        status: summary.status.clone(),
        fault: summary.fault.clone(),
        contour_error_um: summary.metrics.contour_error_um,
        contour_error_true_um: summary.metrics.contour_error_true_um,
        max_following_error_rad: summary.max_following_error_rad.clone(),
        saturated_ticks: summary.loop_stats.saturated_ticks,
    }
}

/// `n` log-spaced frequencies from `lo` to `hi` (inclusive), plus `extra`, sorted,
/// duplicates (within 1e-9 relative) removed.
pub fn sweep_frequencies(lo_hz: f64, hi_hz: f64, n: usize, extra_hz: &[f64]) -> Vec<f64> {
    let mut f: Vec<f64> = (0..n)
        .map(|k| {
            if n <= 1 {
                lo_hz
            } else {
                lo_hz * (hi_hz / lo_hz).powf(k as f64 / (n - 1) as f64)
            }
        })
        .collect();
    f.extend_from_slice(extra_hz);
    f.retain(|x| x.is_finite() && *x > 0.0);
    f.sort_by(f64::total_cmp);
    f.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs());
    f
}

/// Relative change from `from` to `to`, percent (`NaN` when `from` is 0).
pub fn percent_change(from: f64, to: f64) -> f64 {
    if from == 0.0 {
        f64::NAN
    } else {
        (to - from) / from * 100.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenarios::paper_scenarios;

    /// The sweep grid is log-spaced, covers both ends, includes the extra points once
    /// and is sorted.
    #[test]
    fn sweep_grid() {
        let f = sweep_frequencies(1.0, 200.0, 16, &[10.0, 80.0, 1.0]);
        assert_eq!(f.len(), 18);
        assert!((f[0] - 1.0).abs() < 1e-12 && (f[17] - 200.0).abs() < 1e-9);
        assert!(f.windows(2).all(|w| w[0] < w[1]));
        assert!(f.contains(&10.0) && f.contains(&80.0));
        let r = f[2] / f[1];
        assert!(r > 1.3 && r < 1.5, "log step {r}");
    }

    /// Each realism condition changes exactly the config key it names (the rest of the
    /// config stays as bundled), the baseline changes nothing, and names are unique.
    #[test]
    fn realism_conditions_change_one_key() {
        let base = paper_scenarios()
            .unwrap()
            .into_iter()
            .find(|s| s.scheme() == "pi+friction+proposed")
            .unwrap()
            .cfg;
        let all = Realism::all();
        assert_eq!(all[0], Realism::Ideal);
        let mut names: Vec<String> = all.iter().map(Realism::name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len());
        let sim = |c: &Config| c.card.sim.clone().unwrap();
        let noise = |c: &Config| sim(c).faults.encoder_noise.map(|n| n.std_counts);
        let delay = |c: &Config| sim(c).transport_delay_ticks;
        let observer_delay = |c: &Config| match &c.controller.compensator {
            Some(CompensatorSpec::Observer(o)) => Some(o.nominal_input_delay_ticks),
            _ => None,
        };
        for cond in &all {
            let mut cfg = base.clone();
            cond.apply(&mut cfg);
            // Only the simulated card and the observer's delay may change.
            let mut back = cfg.clone();
            back.card.sim = base.card.sim.clone();
            back.controller.compensator = base.controller.compensator.clone();
            assert_eq!(back, base, "{}: changed more than it names", cond.name());
            let mut rest = sim(&cfg);
            rest.transport_delay_ticks = delay(&base);
            rest.faults.encoder_noise = sim(&base).faults.encoder_noise;
            match *cond {
                Realism::Ideal => assert_eq!(cfg, base),
                Realism::Latency(n) => {
                    assert_eq!(delay(&cfg), n);
                    assert_eq!(rest, sim(&base));
                    assert_eq!(cfg.controller, base.controller);
                }
                Realism::LatencyAware(n) => {
                    assert_eq!(delay(&cfg), n);
                    assert_eq!(observer_delay(&cfg), Some(n));
                    assert_eq!(rest, sim(&base));
                }
                Realism::EncoderNoise(c) => {
                    assert_eq!(noise(&cfg), Some(c));
                    assert_eq!(rest, sim(&base));
                    assert_eq!(cfg.controller, base.controller);
                }
                Realism::RandomTorque {
                    std_nm,
                    bandwidth_hz,
                } => {
                    let want = DisturbanceSection::Random {
                        std_nm,
                        bandwidth_hz,
                    };
                    let SimPlantSection::Arm { disturbance, .. } = &sim(&cfg).plant else {
                        panic!("a circle config")
                    };
                    assert_eq!(disturbance, &vec![want; 2]);
                    let mut rest = sim(&cfg);
                    rest.plant = sim(&base).plant;
                    assert_eq!(rest, sim(&base));
                    assert_eq!(cfg.controller, base.controller);
                }
            }
        }
    }
}
