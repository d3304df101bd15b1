//! The "rig-realistic conditions" study (issue 19): the default circle with a command
//! latency of d = 0..3 ticks and with or without 1 count of encoder noise, for PI +
//! friction, the paper's observer settings and the latency-robust configuration (the
//! state predictor over the known delay, `gamma_max = "auto"` and the friction model
//! driven by the measured velocity), each with the sampled-loop analysis's verdict
//! beside the simulated result; PI + friction with the measured-velocity friction model
//! as a second baseline.

use std::fmt::Write as _;

use serde::Serialize;
use servolab::config::{Config, RigSection};
use servolab::experiment::Experiment;
use servolab::metrics::ContourMetrics;
use servolab::stability::{AxisAnalysis, AxisPlant, analyse};
use servolab::summary::Summary;
use servolab_control::friction::FrictionCompMode;
use servolab_control::scheme::{AutoBoxShape, AutoKeyword, CompensatorSpec, GammaMax};
use servolab_hal_sim::EncoderNoise;

use super::jobs::Job;
use super::scenarios::Scenario;

/// Command latencies of the study, ticks.
pub(super) const RIG_DELAYS: [u32; 4] = [0, 1, 2, 3];
/// Encoder noise levels, counts (standard deviation).
pub(super) const RIG_NOISE_COUNTS: [f64; 2] = [0.0, 1.0];

/// The configurations compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum RigScheme {
    /// Cascade + LuGre friction feed-forward.
    PiFriction,
    /// + the observer with the paper's settings, told nothing about the delay.
    Paper,
    /// The observer with `predictor_ticks = d` and `gamma_max = "auto"` (the paper's box
    /// narrowed to the margin target, `auto_box = "inside"`), and the friction model
    /// driven by the measured velocity (`friction.mode = "observer"`).
    Robust,
    /// Cascade + LuGre friction driven by the measured velocity (the baseline with the
    /// robust configuration's friction part).
    PiFrictionObserver,
}

/// Every configuration, in table order.
const RIG_SCHEMES: [RigScheme; 4] = [
    RigScheme::PiFriction,
    RigScheme::PiFrictionObserver,
    RigScheme::Paper,
    RigScheme::Robust,
];

impl RigScheme {
    fn label(self) -> &'static str {
        match self {
            RigScheme::PiFriction => "PI + friction",
            RigScheme::Paper => "PI + friction + proposed (paper settings)",
            RigScheme::Robust => {
                "PI + friction observer + proposed, robust (predictor + auto box + friction on the measured velocity)"
            }
            RigScheme::PiFrictionObserver => {
                "PI + friction observer (LuGre on the measured velocity)"
            }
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

/// An analysis verdict as a table cell: spectral radius / damping ratio / stable scale
/// (`-` where there is no model).
fn verdict_cell(a: Option<AnalysisJson>) -> String {
    a.map_or("-".to_string(), |a| {
        format!(
            "{:.4} / {:.2} / {}",
            a.spectral_radius,
            a.min_damping_ratio,
            a.stable_scale.map_or("-".into(), |s| format!("{s:.2}"))
        )
    })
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

impl RigMeta {
    /// The sampled-loop analysis of `job` (this meta's job), for the job pool.
    pub(super) fn analysis_task(job: &Job) -> Vec<Option<AnalysisJson>> {
        analysis_of(&job.cfg, &job.name).unwrap_or_default()
    }

    /// Sets the analysis [`RigMeta::analysis_task`] computed.
    pub(super) fn set_analysis(&mut self, a: Vec<Option<AnalysisJson>>) {
        self.analysis = a;
    }
}

impl MotorMeta {
    /// The sampled-loop analysis of `job` (this meta's job), for the job pool.
    pub(super) fn analysis_task(job: &Job) -> Option<AnalysisJson> {
        motor_analysis(&job.cfg, &job.name)
    }

    /// Sets the analysis [`MotorMeta::analysis_task`] computed.
    pub(super) fn set_analysis(&mut self, a: Option<AnalysisJson>) {
        self.analysis = a;
    }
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
    let mut checks = Vec::new();
    for &d in &RIG_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            for scheme in RIG_SCHEMES {
                let base = if matches!(
                    scheme,
                    RigScheme::PiFriction | RigScheme::PiFrictionObserver
                ) {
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
                if matches!(scheme, RigScheme::Robust | RigScheme::PiFrictionObserver)
                    && let Some(f) = cfg.controller.friction.as_mut()
                {
                    f.mode = FrictionCompMode::Observer;
                }
                if scheme == RigScheme::Robust
                    && let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut()
                {
                    let paper_box = o.gamma_max.clone();
                    o.predictor_ticks = d;
                    // The paper's box narrowed, from both ends, to the margin target.
                    if let GammaMax::Values(v) = &paper_box {
                        o.auto_box = Some(AutoBoxShape::Inside);
                        o.auto_reference = Some(v.clone());
                    }
                    o.gamma_max = GammaMax::Auto(AutoKeyword::Auto);
                    note = format!(
                        "predictor_ticks = {d}, gamma_max = \"auto\" with auto_box = \"inside\" (the paper's box as auto_reference), friction.mode = \"observer\""
                    );
                    // Whether an automatic box exists is found by building the config,
                    // on the job pool's threads after the list (below).
                    checks.push(RobustCheck {
                        job: jobs.len(),
                        cfg: cfg.clone(),
                        file: base.name.clone(),
                        paper_box,
                        delay_ticks: d,
                    });
                }
                let name = format!("rig d{d} noise{noise} {:?}", scheme);
                cfg.scenario.name = format!("{}-rig-d{d}-noise{noise}", base.name);
                // The analysis (Schur decompositions in the gain-box bisections, ~20 ms a
                // config) is computed in the job pool: `RigMeta::analysis_task`.
                meta.push(RigMeta {
                    scheme,
                    delay_ticks: d,
                    noise,
                    note,
                    analysis: Vec::new(),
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
    // A robust config whose automatic box does not exist (no box meets the margin
    // target at its delay) runs with the box found at the largest smaller delay (the
    // motor case's rule, `motor_jobs`), with the predictor at its own delay, and says
    // so; with none, the paper's box. The box depends on the delay, not on the encoder
    // noise (the analysis does not model it): one search per delay, by building the
    // first config of that delay (its gain-box search, 0.1-0.3 s), in parallel.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut firsts: Vec<&RobustCheck> = Vec::new();
    for c in &checks {
        if !firsts.iter().any(|f| f.delay_ticks == c.delay_ticks) {
            firsts.push(c);
        }
    }
    let per_delay = super::jobs::par_map(&firsts, threads, |c: &&RobustCheck| {
        Experiment::for_run(&c.cfg, &c.file).ok().map(|e| {
            (0..2)
                .filter_map(|a| {
                    e.controller
                        .compensator()
                        .and_then(|o| o.gain_box(a))
                        .map(|b| (b.min, b.max))
                })
                .collect::<Vec<_>>()
        })
    });
    let resolved: Vec<Option<AxisBoxes>> = checks
        .iter()
        .map(|c| {
            firsts
                .iter()
                .position(|f| f.delay_ticks == c.delay_ticks)
                .and_then(|i| per_delay[i].clone())
        })
        .collect();
    for (k, c) in checks.iter().enumerate() {
        let Some(CompensatorSpec::Observer(o)) = jobs[c.job].cfg.controller.compensator.as_mut()
        else {
            continue;
        };
        o.auto_box = None;
        o.auto_reference = None;
        if let Some(boxes) = &resolved[k] {
            // The box as resolved, written in: the run and its analysis build the same
            // scheme without searching again (the search is most of a build).
            set_box(o, boxes);
            continue;
        }
        let nearest = checks
            .iter()
            .zip(&resolved)
            .filter(|(o, r)| r.is_some() && o.delay_ticks < c.delay_ticks)
            .max_by_key(|(o, _)| o.delay_ticks)
            .and_then(|(o, r)| r.as_ref().map(|r| (o.delay_ticks, r)));
        match nearest {
            Some((d0, boxes)) => {
                set_box(o, boxes);
                let shown: Vec<String> = boxes
                    .iter()
                    .map(|(lo, hi)| {
                        format!(
                            "[{:.4}, {:.4}, {:.4}] .. [{:.4}, {:.4}, {:.4}]",
                            lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
                        )
                    })
                    .collect();
                meta[c.job].note = format!(
                    "predictor_ticks = {}, friction.mode = \"observer\"; no automatic box meets the margin target at this delay: the d = {d0} box {}",
                    c.delay_ticks,
                    shown.join(", ")
                );
            }
            None => {
                o.gamma_max = c.paper_box.clone();
                meta[c.job].note = format!(
                    "predictor_ticks = {}, friction.mode = \"observer\"; no automatic box meets the margin target at this delay: the paper's box",
                    c.delay_ticks
                );
            }
        }
    }
    (jobs, meta)
}

/// A resolved gain box per axis, `(lower, upper)` corners as `[p, i, d]`.
type AxisBoxes = Vec<([f64; 3], [f64; 3])>;

/// The observer's box per axis set to `boxes` (`[lo, hi]`, as built), with its initial
/// gains projected into it: what `gamma_max = "auto"` resolves to.
fn set_box(o: &mut servolab_control::scheme::ObserverSpec, boxes: &[([f64; 3], [f64; 3])]) {
    let n = o.gamma_min.first().map_or(3, Vec::len);
    o.gamma_max = GammaMax::Values(boxes.iter().map(|(_, hi)| hi[..n].to_vec()).collect());
    for (a, (lo, hi)) in boxes.iter().enumerate() {
        o.set_lower_bounds(a, *lo, *hi);
    }
}

/// A robust configuration of [`rig_jobs`] to build before it runs: its job's index, the
/// config as checked (before the run's renaming), the paper's box to fall back on, and
/// its delay (to find the box of a smaller delay).
struct RobustCheck {
    job: usize,
    cfg: Config,
    file: String,
    paper_box: GammaMax,
    delay_ticks: u32,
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
         and, in the noisy rows, `card.sim.faults.encoder_noise = {{ std_counts = 1.0 }}`. Configurations: {}; {}; {}; {}: \
         the observer compares the nominal model with the measured state predicted over the d commands sent but not yet applied \
         (`predictor_ticks = d`), its gain box is the paper's box narrowed from both ends (upper bounds lowered, lower bounds \
         raised) to the box inside it that the sampled-loop analysis finds with 6 dB gain margin and a damping ratio of 0.3, \
         with the least sum of squared log-changes of its bounds (`gamma_max = \"auto\"`, `auto_box = \"inside\"`, \
         `auto_reference` the paper's box), and the LuGre model is driven by the \
         measured velocity (`friction.mode = \"observer\"`), so that the bristle damping of any deviation from the reference is \
         cancelled and the plant the observer sees is the free inertia of its nominal model (docs/algorithm.md section 12). \
         Contour RMS from the encoders, um. Machine-readable: [`rig_conditions.json`]({prefix}rig_conditions.json).\n",
        RigScheme::PiFriction.label(),
        RigScheme::PiFrictionObserver.label(),
        RigScheme::Paper.label(),
        RigScheme::Robust.label()
    );
    let _ = writeln!(
        s,
        "| d | noise (counts) | PI + friction | PI + friction observer | paper settings | robust | robust vs PI + friction | robust vs PI + friction observer | paper / robust |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|");
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    let change = |base: Option<f64>, new: Option<f64>| match (base, new) {
        (Some(a), Some(b)) => format!("{:+.0} %", 100.0 * (b - a) / a),
        _ => "-".into(),
    };
    for &d in &RIG_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            let pf = rms(runs, RigScheme::PiFriction, d, noise);
            let po = rms(runs, RigScheme::PiFrictionObserver, d, noise);
            let pa = rms(runs, RigScheme::Paper, d, noise);
            let ro = rms(runs, RigScheme::Robust, d, noise);
            let vs_pa = match (pa, ro) {
                (Some(a), Some(b)) => format!("{:.2}x", a / b),
                _ => "-".into(),
            };
            let _ = writeln!(
                s,
                "| {d} | {noise} | {} | {} | {} | {} | {} | {} | {vs_pa} |",
                f(pf),
                f(po),
                f(pa),
                f(ro),
                change(pf, ro),
                change(po, ro)
            );
        }
    }
    // d = 0 to the last digits: the robust box is the paper's narrowed to the target,
    // and the two are close there.
    let at0: Vec<String> = RIG_NOISE_COUNTS
        .iter()
        .filter_map(|&noise| {
            let pa = rms(runs, RigScheme::Paper, 0, noise)?;
            let ro = rms(runs, RigScheme::Robust, 0, noise)?;
            Some(format!(
                "{ro:.4} um against {pa:.4} um with {noise} counts of noise ({:+.2} %)",
                100.0 * (ro - pa) / pa
            ))
        })
        .collect();
    if !at0.is_empty() {
        let _ = writeln!(
            s,
            "\nAt d = 0, robust against the paper's settings: {}.",
            at0.join("; ")
        );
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
        for scheme in RIG_SCHEMES {
            let Some(r) = runs.iter().find(|r| {
                r.scheme == scheme && r.delay_ticks == d && r.encoder_noise_counts == 0.0
            }) else {
                continue;
            };
            let cell = |j: usize| verdict_cell(r.analysis.get(j).copied().flatten());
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

// ---- the 1 kHz motor case with the 10000-count encoder ----

/// Command latencies of the motor case, ticks.
const MOTOR_DELAYS: [u32; 2] = [0, 1];

/// The motor case's rig settings on top of the bundled 10 Hz motor configs: a 1 kHz card
/// with the 10000-count encoder, a velocity PI retuned for 1 kHz (the paper's `Kp = 2` on
/// `J = 3.3e-4` is unstable there on its own: `g T / J = 6`) and the supervisor's
/// encoder and following-error checks loosened to the motor's velocity loop.
pub const MOTOR_SETTINGS: [&str; 9] = [
    "scenario.rate_hz=1000.0",
    "card.counts_per_rev=10000",
    "card.watchdog_ticks=5",
    "supervisor.max_encoder_step_counts=2000",
    "supervisor.following_error_min_rad=0.5",
    "supervisor.following_error_max_rad=0.5",
    "controller.feedback.velocity_pi.velocity_filter_hz=200.0",
    "controller.feedback.velocity_pi.kp_nm_s_per_rad=0.1",
    "controller.feedback.velocity_pi.ki_nm_per_rad=2.0",
];

/// The DOB bandwidth the motor case compares at besides the paper's 100 Hz: the
/// highest below the 500 Hz Nyquist frequency, where the DOB does best at d = 0 (its
/// error falls monotonically with the bandwidth up to there: 14.2 rad/s at 100 Hz, 7.0
/// at 499 Hz).
const MOTOR_DOB_BEST_HZ: f64 = 499.0;

/// The DOB bandwidth that does best with one tick of latency: the highest, on a 5 Hz
/// grid, at which the d = 1 run completes (measured: 40 Hz 29.3 rad/s, 60 Hz 21.0, 65 Hz
/// 21.8, 70 Hz and above diverge). Run at d = 0 too, so each delay has a DOB that completes.
const MOTOR_DOB_DELAY_HZ: f64 = 60.0;

/// The robust configuration of the motor case: the observer's own tracking velocity
/// estimator at 450 Hz, `gamma_max = "auto"` designed over +-25 % of the nominal inertia,
/// from `gamma_min = [0.06, 20]` (chosen as the largest disturbance stiffness `Gamma_i`
/// for which an automatic box exists over that inertia range, on a grid of estimators
/// and `gamma_min`: docs/algorithm.md section 12.5), and the predictor over the delay.
const MOTOR_ROBUST: [&str; 5] = [
    "controller.compensator.observer.gamma_min=[[0.06, 20.0]]",
    "controller.compensator.observer.gamma_init=[[0.06, 20.0]]",
    "controller.compensator.observer.gamma_max=\"auto\"",
    "controller.compensator.observer.auto_inertia_range=[0.8, 1.25]",
    "controller.compensator.observer.velocity_estimator={ tracking = { bandwidth_hz = 450.0 } }",
];

/// The configurations of the motor case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum MotorScheme {
    /// Velocity PI alone.
    Pi,
    /// + the conventional DOB at the paper's 100 Hz.
    Dob100,
    /// + the DOB at [`MOTOR_DOB_BEST_HZ`].
    DobBest,
    /// + the DOB at [`MOTOR_DOB_DELAY_HZ`].
    DobDelay,
    /// + the observer with the paper's settings.
    Paper,
    /// + the observer, robust configuration ([`MOTOR_ROBUST`]).
    Robust,
}

const MOTOR_SCHEMES: [MotorScheme; 6] = [
    MotorScheme::Pi,
    MotorScheme::Dob100,
    MotorScheme::DobBest,
    MotorScheme::DobDelay,
    MotorScheme::Paper,
    MotorScheme::Robust,
];

impl MotorScheme {
    fn label(self) -> &'static str {
        match self {
            MotorScheme::Pi => "PI",
            MotorScheme::Dob100 => "PI + DOB 100 Hz",
            MotorScheme::DobBest => "PI + DOB 499 Hz",
            MotorScheme::DobDelay => "PI + DOB 60 Hz",
            MotorScheme::Paper => "PI + proposed (paper settings)",
            MotorScheme::Robust => "PI + proposed, robust",
        }
    }

    fn base(self) -> &'static str {
        match self {
            MotorScheme::Pi => "motor-pi-10hz",
            MotorScheme::Dob100 | MotorScheme::DobBest | MotorScheme::DobDelay => {
                "motor-pi-dob-10hz"
            }
            MotorScheme::Paper | MotorScheme::Robust => "motor-pi-proposed-10hz",
        }
    }
}

/// One run of the motor case.
#[derive(Debug, Clone, Serialize)]
pub(super) struct MotorRun {
    pub(super) scheme: MotorScheme,
    pub(super) delay_ticks: u32,
    pub(super) encoder_noise_counts: f64,
    /// What the robust configuration ended up as.
    pub(super) note: String,
    pub(super) status: String,
    /// Velocity error from the true velocity, rad/s.
    pub(super) velocity_error_true_rad_s: Option<servolab::metrics::RmsMax>,
    /// The sampled-loop analysis on the true inertia at this delay (`None`: no model, e.g.
    /// the DOB).
    pub(super) analysis: Option<AnalysisJson>,
}

/// What a motor job is, before it runs.
pub(super) struct MotorMeta {
    scheme: MotorScheme,
    delay_ticks: u32,
    noise: f64,
    note: String,
    analysis: Option<AnalysisJson>,
}

fn motor_cfg(base: &str, sets: &[String]) -> Result<Config, String> {
    let src = servolab::bundled::text(base).ok_or_else(|| format!("no bundled {base}"))?;
    let overrides = sets
        .iter()
        .map(|s| s.parse::<servolab::overrides::Override>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    servolab::overrides::parse_with(src, base, &overrides).map_err(|e| e.to_string())
}

/// The analysis of a motor config on its true inertia, at its card's delay.
fn motor_analysis(cfg: &Config, name: &str) -> Option<AnalysisJson> {
    let exp = Experiment::for_run(cfg, name).ok()?;
    let sim = cfg.card.sim.as_ref()?;
    let servolab::config::SimPlantSection::Motor {
        inertia_kg_m2,
        viscous_nm_s_per_rad,
        ..
    } = &sim.plant
    else {
        return None;
    };
    let j_n = match &cfg.controller.compensator {
        Some(CompensatorSpec::Observer(o)) => o.nominal_inertia_kg_m2,
        _ => None,
    };
    let axis = AxisPlant {
        nominal_inertia_kg_m2: j_n.unwrap_or(*inertia_kg_m2),
        plant_inertia_kg_m2: *inertia_kg_m2,
        plant_viscous_nm_s_per_rad: *viscous_nm_s_per_rad,
    };
    analyse(
        &exp.controller,
        1.0 / cfg.scenario.rate_hz,
        &[axis],
        Some(sim.transport_delay_ticks as usize),
    )
    .into_iter()
    .next()
    .flatten()
    .map(AnalysisJson::from)
}

/// The motor case's jobs (metrics only, in memory).
pub(super) fn motor_jobs() -> (Vec<Job>, Vec<MotorMeta>) {
    let mut jobs = Vec::new();
    let mut meta = Vec::new();
    for &d in &MOTOR_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            for scheme in MOTOR_SCHEMES {
                let mut sets: Vec<String> = MOTOR_SETTINGS.iter().map(|s| s.to_string()).collect();
                sets.push(format!("card.sim.transport_delay_ticks={d}"));
                if noise > 0.0 {
                    sets.push(format!(
                        "card.sim.faults.encoder_noise.std_counts={noise:?}"
                    ));
                }
                let dob_hz = match scheme {
                    MotorScheme::DobBest => Some(MOTOR_DOB_BEST_HZ),
                    MotorScheme::DobDelay => Some(MOTOR_DOB_DELAY_HZ),
                    _ => None,
                };
                if let Some(hz) = dob_hz {
                    sets.push(format!("controller.compensator.dob.bandwidth_hz={hz:?}"));
                }
                let mut note = String::new();
                if scheme == MotorScheme::Robust {
                    sets.extend(MOTOR_ROBUST.iter().map(|s| s.to_string()));
                    sets.push(format!(
                        "controller.compensator.observer.predictor_ticks={d}"
                    ));
                    note = format!(
                        "tracking velocity 450 Hz, gamma_min = [0.06, 20], gamma_max = \"auto\" over 0.8..1.25 x J_n, predictor_ticks = {d}"
                    );
                    let builds = motor_cfg(scheme.base(), &sets)
                        .ok()
                        .is_some_and(|c| Experiment::for_run(&c, "robust").is_ok());
                    if !builds {
                        // No automatic box at this delay: the d = 0 box, with the predictor.
                        let mut at0 = sets.clone();
                        at0.push("controller.compensator.observer.predictor_ticks=0".into());
                        let resolved = motor_cfg(scheme.base(), &at0)
                            .ok()
                            .and_then(|c| Experiment::for_run(&c, "robust0").ok())
                            .and_then(|e| {
                                e.controller
                                    .compensator()
                                    .and_then(|c| c.gain_box(0))
                                    .map(|b| b.max)
                            });
                        if let Some(m) = resolved {
                            sets.push(format!(
                                "controller.compensator.observer.gamma_max=[[{:?}, {:?}]]",
                                m[0], m[1]
                            ));
                            note = format!(
                                "tracking velocity 450 Hz, predictor_ticks = {d}; no automatic box meets the margin target at this delay: the d = 0 box [{:.4}, {:.2}]",
                                m[0], m[1]
                            );
                        }
                    }
                }
                let Ok(mut cfg) = motor_cfg(scheme.base(), &sets) else {
                    continue;
                };
                let name = format!("rig motor d{d} noise{noise} {scheme:?}");
                cfg.scenario.name = format!("{}-rig-1khz-d{d}-noise{noise}", scheme.base());
                meta.push(MotorMeta {
                    scheme,
                    delay_ticks: d,
                    noise,
                    note,
                    analysis: None,
                });
                jobs.push(Job {
                    name,
                    label: format!(
                        "{} (rig-realistic motor, 1 kHz, 10000 counts/rev: d = {d}, noise {noise} counts)",
                        scheme.label()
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

/// The motor runs, from the jobs' metadata and summaries.
pub(super) fn motor_runs(meta: Vec<MotorMeta>, summaries: &[&Summary]) -> Vec<MotorRun> {
    meta.into_iter()
        .zip(summaries)
        .map(|(m, s)| MotorRun {
            scheme: m.scheme,
            delay_ticks: m.delay_ticks,
            encoder_noise_counts: m.noise,
            note: m.note,
            status: s.status.clone(),
            velocity_error_true_rad_s: s.metrics.velocity_error_true_rad_s,
            analysis: m.analysis,
        })
        .collect()
}

/// The motor subsection's markdown.
pub(super) fn motor_section(runs: &[MotorRun], prefix: &str) -> String {
    let mut s = String::new();
    if runs.is_empty() {
        return s;
    }
    let get = |scheme: MotorScheme, d: u32, noise: f64| {
        runs.iter()
            .find(|r| r.scheme == scheme && r.delay_ticks == d && r.encoder_noise_counts == noise)
    };
    let cell = |r: Option<&MotorRun>| match r {
        None => "-".to_string(),
        Some(r) if r.status != "completed" => r.status.clone(),
        Some(r) => r
            .velocity_error_true_rad_s
            .map_or("-".into(), |m| format!("{:.2}", m.rms)),
    };
    let ok_rms = |r: Option<&MotorRun>| {
        r.filter(|r| r.status == "completed")
            .and_then(|r| r.velocity_error_true_rad_s)
            .map(|m| m.rms)
    };
    let _ = writeln!(
        s,
        "#### 3.9.1 The 1 kHz motor case with the 10000-count encoder\n\n\
         The paper's motor case (10 Hz disturbance of 15 N m) on a 1 kHz card with the 10000-count encoder, and 0 or 1 tick of \
         command latency: the bundled `motor-pi-*-10hz` configs with `{}`. Velocity-error RMS from the true velocity over \
         0.5..1.5 s, rad/s. The DOB at the paper's 100 Hz and at {MOTOR_DOB_BEST_HZ} Hz, the highest bandwidth below Nyquist, where \
         it does best at d = 0 (its error falls with the bandwidth all the way up there), and at {MOTOR_DOB_DELAY_HZ} Hz, the highest \
         bandwidth at which it completes at d = 1 (on a 5 Hz grid; 70 Hz and above diverge there); the robust configuration: `{}` and \
         `predictor_ticks = d` (docs/algorithm.md section 12.5). \
         Machine-readable: [`rig_motor.json`]({prefix}rig_motor.json).\n",
        MOTOR_SETTINGS.join("`, `"),
        MOTOR_ROBUST
            .join("`, `")
            .replace("controller.compensator.observer.", "")
    );
    let _ = writeln!(
        s,
        "| d | noise (counts) | PI | PI + DOB 100 Hz | PI + DOB {MOTOR_DOB_BEST_HZ} Hz | PI + DOB {MOTOR_DOB_DELAY_HZ} Hz | paper settings | robust | robust / best completed DOB |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|");
    for &d in &MOTOR_DELAYS {
        for &noise in &RIG_NOISE_COUNTS {
            let dob = [
                MotorScheme::Dob100,
                MotorScheme::DobBest,
                MotorScheme::DobDelay,
            ]
            .iter()
            .filter_map(|&k| ok_rms(get(k, d, noise)))
            .fold(f64::INFINITY, f64::min);
            let ratio = match ok_rms(get(MotorScheme::Robust, d, noise)) {
                Some(r) if dob.is_finite() => format!("{:.2}", r / dob),
                Some(_) => "(no DOB completed)".into(),
                None => "-".into(),
            };
            let _ = writeln!(
                s,
                "| {d} | {noise} | {} | {} | {} | {} | {} | {} | {ratio} |",
                cell(get(MotorScheme::Pi, d, noise)),
                cell(get(MotorScheme::Dob100, d, noise)),
                cell(get(MotorScheme::DobBest, d, noise)),
                cell(get(MotorScheme::DobDelay, d, noise)),
                cell(get(MotorScheme::Paper, d, noise)),
                cell(get(MotorScheme::Robust, d, noise)),
            );
        }
    }
    let _ = writeln!(
        s,
        "\nPredicted (sampled-loop analysis on the true inertia, 20 % above the observer's nominal, at the card's delay) against \
         simulated; rho / zeta / s as above (the DOB has no model in the analysis).\n"
    );
    let _ = writeln!(
        s,
        "| d | configuration | rho / zeta / s | simulated RMS (no noise) | configuration used |"
    );
    let _ = writeln!(s, "|---|---|---|---:|---|");
    for &d in &MOTOR_DELAYS {
        for scheme in MOTOR_SCHEMES {
            let Some(r) = get(scheme, d, 0.0) else {
                continue;
            };
            let a = verdict_cell(r.analysis);
            let _ = writeln!(
                s,
                "| {d} | {} | {a} | {} | {} |",
                scheme.label(),
                cell(Some(r)),
                if r.note.is_empty() {
                    "as bundled, with the settings above"
                } else {
                    &r.note
                }
            );
        }
    }
    s.push('\n');
    s
}
