//! The "rig-realistic conditions" study (issue 19): the default circle with a command
//! latency of d = 0..3 ticks and with or without 1 count of encoder noise, for PI +
//! friction, the paper's observer settings and the latency-robust configuration (the
//! state predictor over the known delay with `gamma_max = "auto"`), each with the
//! sampled-loop analysis's verdict beside the simulated result.

use std::fmt::Write as _;

use serde::Serialize;
use servolab::config::{Config, RigSection};
use servolab::experiment::Experiment;
use servolab::metrics::ContourMetrics;
use servolab::stability::{AxisAnalysis, AxisPlant, analyse};
use servolab::summary::Summary;
use servolab_control::scheme::{AutoKeyword, CompensatorSpec, GammaMax};
use servolab_hal_sim::EncoderNoise;

use super::jobs::Job;
use super::scenarios::Scenario;

/// Command latencies of the study, ticks.
pub(super) const RIG_DELAYS: [u32; 4] = [0, 1, 2, 3];
/// Encoder noise levels, counts (standard deviation).
pub(super) const RIG_NOISE_COUNTS: [f64; 2] = [0.0, 1.0];

/// The three configurations compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum RigScheme {
    /// Cascade + LuGre friction feed-forward.
    PiFriction,
    /// + the observer with the paper's settings, told nothing about the delay.
    Paper,
    /// + the observer with `predictor_ticks = d` and `gamma_max = "auto"`.
    Robust,
}

impl RigScheme {
    fn label(self) -> &'static str {
        match self {
            RigScheme::PiFriction => "PI + friction",
            RigScheme::Paper => "PI + friction + proposed (paper settings)",
            RigScheme::Robust => "PI + friction + proposed, robust (predictor + auto box)",
        }
    }
}

/// One run of the study.
#[derive(Debug, Clone, Serialize)]
pub(super) struct RigRun {
    pub(super) scheme: RigScheme,
    pub(super) delay_ticks: u32,
    pub(super) encoder_noise_counts: f64,
    /// What the robust configuration ended up as (e.g. the paper box when no automatic
    /// box meets the margin target at this delay).
    pub(super) note: String,
    pub(super) status: String,
    pub(super) contour_error_um: Option<ContourMetrics>,
    /// The sampled-loop analysis per joint at this delay (no observer: the feedback).
    pub(super) analysis: Vec<Option<AnalysisJson>>,
}

/// [`AxisAnalysis`] for the JSON file.
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct AnalysisJson {
    pub(super) spectral_radius: f64,
    pub(super) min_damping_ratio: f64,
    pub(super) stable_scale: Option<f64>,
    pub(super) margin_scale: Option<f64>,
}

impl From<AxisAnalysis> for AnalysisJson {
    fn from(a: AxisAnalysis) -> Self {
        AnalysisJson {
            spectral_radius: a.spectral_radius,
            min_damping_ratio: a.min_damping_ratio,
            stable_scale: a.stable_scale,
            margin_scale: a.margin_scale,
        }
    }
}

/// What a job of the study is, before it runs.
pub(super) struct RigMeta {
    scheme: RigScheme,
    delay_ticks: u32,
    noise: f64,
    note: String,
    analysis: Vec<Option<AnalysisJson>>,
}

/// The analysis of a config at its card's delay (the arm's joints at the tuning pose).
fn analysis_of(cfg: &Config, name: &str) -> Result<Vec<Option<AnalysisJson>>, String> {
    let exp = Experiment::for_run(cfg, name).map_err(|e| e.to_string())?;
    let RigSection::Arm {
        link1,
        link2,
        gear_ratio,
        rotor_inertia_kg_m2,
        ..
    } = &cfg.rig
    else {
        return Ok(Vec::new());
    };
    let arm = servolab::build::nominal_arm(link1, link2, gear_ratio, rotor_inertia_kg_m2)
        .map_err(|e| format!("{e:?}"))?;
    let j = servolab::build::tuning_inertia(&arm, [exp.start_pos_rad[0], exp.start_pos_rad[1]]);
    let axes = j.map(|j| AxisPlant {
        nominal_inertia_kg_m2: j,
        plant_inertia_kg_m2: j,
        plant_viscous_nm_s_per_rad: 0.0,
    });
    let d = cfg
        .card
        .sim
        .as_ref()
        .map(|s| s.transport_delay_ticks as usize);
    Ok(
        analyse(&exp.controller, 1.0 / cfg.scenario.rate_hz, &axes, d)
            .into_iter()
            .map(|a| a.map(AnalysisJson::from))
            .collect(),
    )
}

/// The study's jobs (metrics only, in memory) from the bundled circle scenarios.
pub(super) fn rig_jobs(scenarios: &[Scenario]) -> (Vec<Job>, Vec<RigMeta>) {
    let find = |scheme: &str| {
        scenarios
            .iter()
            .find(|s| s.circle().is_some_and(|c| c.scheme == scheme))
    };
    let (Some(pf), Some(prop)) = (find("pi+friction"), find("pi+friction+proposed")) else {
        return (Vec::new(), Vec::new());
    };
    let mut jobs = Vec::new();
    let mut meta = Vec::new();
    for &d in &RIG_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            for scheme in [RigScheme::PiFriction, RigScheme::Paper, RigScheme::Robust] {
                let base = if scheme == RigScheme::PiFriction {
                    pf
                } else {
                    prop
                };
                let mut cfg = base.cfg.clone();
                if let Some(sim) = cfg.card.sim.as_mut() {
                    sim.transport_delay_ticks = d;
                    if noise > 0.0 {
                        sim.faults.encoder_noise = Some(EncoderNoise { std_counts: noise });
                    }
                }
                let mut note = String::new();
                if scheme == RigScheme::Robust
                    && let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut()
                {
                    let paper_box = o.gamma_max.clone();
                    o.predictor_ticks = d;
                    o.gamma_max = GammaMax::Auto(AutoKeyword::Auto);
                    note = format!("predictor_ticks = {d}, gamma_max = \"auto\"");
                    if Experiment::for_run(&cfg, &base.name).is_err() {
                        if let Some(CompensatorSpec::Observer(o)) =
                            cfg.controller.compensator.as_mut()
                        {
                            o.gamma_max = paper_box;
                        }
                        note = format!(
                            "predictor_ticks = {d}; no automatic box meets the margin target at this delay: the paper's box"
                        );
                    }
                }
                let name = format!("rig d{d} noise{noise} {:?}", scheme);
                cfg.scenario.name = format!("{}-rig-d{d}-noise{noise}", base.name);
                let analysis = analysis_of(&cfg, &name).unwrap_or_default();
                meta.push(RigMeta {
                    scheme,
                    delay_ticks: d,
                    noise,
                    note,
                    analysis,
                });
                jobs.push(Job {
                    name,
                    label: format!(
                        "{} (rig-realistic: d = {d}, noise {noise} counts)",
                        base.label
                    ),
                    cfg,
                    out_dir: None,
                    columns: &[],
                });
            }
        }
    }
    (jobs, meta)
}

/// The runs, from the jobs' metadata and summaries.
pub(super) fn rig_runs(meta: Vec<RigMeta>, summaries: &[&Summary]) -> Vec<RigRun> {
    meta.into_iter()
        .zip(summaries)
        .map(|(m, s)| RigRun {
            scheme: m.scheme,
            delay_ticks: m.delay_ticks,
            encoder_noise_counts: m.noise,
            note: m.note,
            status: s.status.clone(),
            contour_error_um: s.metrics.contour_error_um,
            analysis: m.analysis,
        })
        .collect()
}

fn rms(runs: &[RigRun], scheme: RigScheme, d: u32, noise: f64) -> Option<f64> {
    runs.iter()
        .find(|r| r.scheme == scheme && r.delay_ticks == d && r.encoder_noise_counts == noise)
        .and_then(|r| r.contour_error_um)
        .map(|m| m.rms)
}

/// The markdown section.
pub(super) fn rig_section(runs: &[RigRun], prefix: &str) -> String {
    let mut s = String::new();
    if runs.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "### 3.9 Rig-realistic conditions: command latency and encoder noise\n"
    );
    let _ = writeln!(
        s,
        "The default circle with `card.sim.transport_delay_ticks = d` (a command computed at tick k acts from k + d) \
         and, in the noisy rows, `card.sim.faults.encoder_noise = {{ std_counts = 1.0 }}`. Three configurations: {}; {}; {}: \
         the observer compares the nominal model with the measured state predicted over the d commands sent but not yet applied \
         (`predictor_ticks = d`), and its gain box is `[gamma_min, s gamma_min]` with the largest `s` the sampled-loop analysis \
         finds with 6 dB gain margin and a damping ratio of 0.3 (`gamma_max = \"auto\"`; docs/algorithm.md section 12). \
         Contour RMS from the encoders, um. Machine-readable: [`rig_conditions.json`]({prefix}rig_conditions.json).\n",
        RigScheme::PiFriction.label(),
        RigScheme::Paper.label(),
        RigScheme::Robust.label()
    );
    let _ = writeln!(
        s,
        "| d | noise (counts) | PI + friction | paper settings | robust | robust vs PI + friction | paper / robust |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|");
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    for &d in &RIG_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            let pf = rms(runs, RigScheme::PiFriction, d, noise);
            let pa = rms(runs, RigScheme::Paper, d, noise);
            let ro = rms(runs, RigScheme::Robust, d, noise);
            let vs_pf = match (pf, ro) {
                (Some(a), Some(b)) => format!("{:+.0} %", 100.0 * (b - a) / a),
                _ => "-".into(),
            };
            let vs_pa = match (pa, ro) {
                (Some(a), Some(b)) => format!("{:.2}x", a / b),
                _ => "-".into(),
            };
            let _ = writeln!(
                s,
                "| {d} | {noise} | {} | {} | {} | {vs_pf} | {vs_pa} |",
                f(pf),
                f(pa),
                f(ro)
            );
        }
    }
    let _ = writeln!(
        s,
        "\nStatus of every run: {}.\n",
        if runs.iter().all(|r| r.status == "completed") {
            "completed".to_string()
        } else {
            runs.iter()
                .filter(|r| r.status != "completed")
                .map(|r| {
                    format!(
                        "{} at d = {}, noise {} counts ({})",
                        r.scheme.label(),
                        r.delay_ticks,
                        r.encoder_noise_counts,
                        r.status
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        }
    );
    let _ = writeln!(
        s,
        "Predicted (sampled-loop analysis of each joint, linearised, at the card's delay) against simulated. \
         rho: spectral radius with the observer's gains at the top of its box (< 1: stable); zeta: smallest damping ratio; \
         s: largest stable scale of the box's upper corner.\n"
    );
    let _ = writeln!(
        s,
        "| d | configuration | joint 1 rho / zeta / s | joint 2 rho / zeta / s | simulated RMS (no noise) | configuration used |"
    );
    let _ = writeln!(s, "|---|---|---|---|---:|---|");
    for &d in &RIG_DELAYS {
        for scheme in [RigScheme::PiFriction, RigScheme::Paper, RigScheme::Robust] {
            let Some(r) = runs.iter().find(|r| {
                r.scheme == scheme && r.delay_ticks == d && r.encoder_noise_counts == 0.0
            }) else {
                continue;
            };
            let cell = |j: usize| match r.analysis.get(j).copied().flatten() {
                None => "-".to_string(),
                Some(a) => format!(
                    "{:.4} / {:.2} / {}",
                    a.spectral_radius,
                    a.min_damping_ratio,
                    a.stable_scale.map_or("-".into(), |s| format!("{s:.2}"))
                ),
            };
            let _ = writeln!(
                s,
                "| {d} | {} | {} | {} | {} | {} |",
                scheme.label(),
                cell(0),
                cell(1),
                f(rms(runs, scheme, d, 0.0)),
                if r.note.is_empty() {
                    "as bundled"
                } else {
                    &r.note
                }
            );
        }
    }
    s.push('\n');
    s
}
