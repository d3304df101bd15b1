//! `servolab identify`: friction identification on the card an experiment config names,
//! and its outputs.
//!
//! The config is an ordinary arm experiment config: its `[card]`, `[supervisor]` and
//! `[rig.arm]` sections say what is driven and how safely; its reference and controller
//! are not used. An optional `[identify]` section sets the experiment
//! ([`IdentifySection`], every field optional). The identification itself is
//! [`servolab_identify::identify`], run on the card through the `MotionCard` trait only;
//! on the simulated card the true friction is read from `[card.sim]` for the outputs'
//! comparison columns, never by the identification.
//!
//! Outputs (in `--out DIR`): `friction_map.csv` (one row per measured point),
//! `friction_map.svg` (the paper's Fig. 5: measured points with their spread, the fitted
//! static curve and, on the simulator, the true one), `identified.toml` (a
//! `[controller.friction]` block ready to paste into an experiment config) and
//! `summary.json` (parameters, standard errors, fit quality, problems).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use servolab_hal::MotionCard;
use servolab_identify::{Identification, IdentifyError, Rig, Settings, static_map};
use servolab_plant::{LuGreParams, Stribeck};
use servolab_plot::{PlotSpec, Series, line_plot};

use crate::backend::{Backend, open_hm2eth};
use crate::config::{Config, ConfigError, ConfigErrors, RigSection};
use crate::experiment::{Experiment, ExperimentKind, SimBackendCard, SimPlant};
use crate::{build, output};

/// The `[identify]` section: the identification's settings (see
/// `servolab_identify::Settings` for each field's meaning and default). All optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct IdentifySection {
    /// Lowest map velocity, motor rad/s.
    pub min_velocity_motor_rad_s: f64,
    /// Highest map velocity, motor rad/s.
    pub max_velocity_motor_rad_s: f64,
    /// Log-spaced velocity magnitudes, each held in both directions.
    pub velocity_points: usize,
    /// Peak joint acceleration of the velocity ramps, rad/s^2.
    pub acceleration_rad_s2: f64,
    /// Least settling time of a plateau, s.
    pub settle_time_s: f64,
    /// Least settling travel of a plateau, motor rad.
    pub settle_distance_motor_rad: f64,
    /// Least measuring time of a plateau, s.
    pub measure_time_s: f64,
    /// Least measuring travel of a plateau, motor rad.
    pub measure_distance_motor_rad: f64,
    /// Position-loop bandwidth of the identification's velocity loop, Hz.
    pub position_bandwidth_hz: f64,
    /// Velocity-loop bandwidth, Hz.
    pub velocity_bandwidth_hz: f64,
    /// Encoder-difference velocity filter, Hz.
    pub velocity_filter_hz: f64,
    /// Pre-sliding step height, fraction of the fitted Coulomb level.
    pub presliding_torque_fraction: f64,
    /// Zero torque before the steps, s.
    pub presliding_relax_s: f64,
    /// Length of each step, s.
    pub presliding_step_s: f64,
    /// Cycles of the four steps.
    pub presliding_cycles: usize,
    /// Largest motor-shaft excursion in open loop, motor rad.
    pub presliding_max_excursion_motor_rad: f64,
    /// Run the friction experiments (map and pre-sliding); false measures the latency alone.
    pub friction: bool,
    /// Run the latency experiment (the card's input delay in ticks).
    pub latency: bool,
    /// Latency experiment: plateau velocity, motor rad/s.
    pub latency_velocity_motor_rad_s: f64,
    /// Latency experiment: dither amplitude, fraction of the identification's torque limit.
    pub latency_dither_fraction: f64,
    /// Latency experiment: time left out at the start of each plateau, s.
    pub latency_settle_s: f64,
    /// Latency experiment: measuring window per direction, s.
    pub latency_measure_s: f64,
    /// Latency experiment: lags fitted (the longest delay looked for), ticks.
    pub latency_max_lag_ticks: usize,
    /// Settling test tolerance (fraction of the mean).
    pub settle_tolerance: f64,
    /// Velocity-holding tolerance (fraction of the commanded velocity).
    pub velocity_tolerance: f64,
    /// Largest static-fit residual RMS, fraction of the friction's RMS.
    pub max_residual_fraction: f64,
    /// Largest relative standard error of a parameter.
    pub max_relative_se: f64,
    /// Least pre-sliding deflection, encoder counts.
    pub min_presliding_counts: f64,
    /// Largest pre-sliding residual RMS, fraction of the largest deflection.
    pub max_presliding_residual_fraction: f64,
    /// Largest joint travel either side of the start pose, rad.
    pub travel_rad: f64,
    /// Fraction of the supervisor's torque limit the identification may command.
    pub torque_limit_fraction: f64,
}

impl From<&Settings> for IdentifySection {
    fn from(s: &Settings) -> Self {
        IdentifySection {
            min_velocity_motor_rad_s: s.map.min_velocity_motor_rad_s,
            max_velocity_motor_rad_s: s.map.max_velocity_motor_rad_s,
            velocity_points: s.map.velocity_points,
            acceleration_rad_s2: s.map.acceleration_rad_s2,
            settle_time_s: s.map.settle_time_s,
            settle_distance_motor_rad: s.map.settle_distance_motor_rad,
            measure_time_s: s.map.measure_time_s,
            measure_distance_motor_rad: s.map.measure_distance_motor_rad,
            position_bandwidth_hz: s.gains.position_bandwidth_hz,
            velocity_bandwidth_hz: s.gains.velocity_bandwidth_hz,
            velocity_filter_hz: s.gains.velocity_filter_hz,
            presliding_torque_fraction: s.presliding.torque_fraction,
            presliding_relax_s: s.presliding.relax_s,
            presliding_step_s: s.presliding.step_s,
            presliding_cycles: s.presliding.cycles,
            presliding_max_excursion_motor_rad: s.presliding.max_excursion_motor_rad,
            friction: s.friction,
            latency: s.latency.enabled,
            latency_velocity_motor_rad_s: s.latency.velocity_motor_rad_s,
            latency_dither_fraction: s.latency.dither_fraction,
            latency_settle_s: s.latency.settle_s,
            latency_measure_s: s.latency.measure_s,
            latency_max_lag_ticks: s.latency.max_lag_ticks,
            settle_tolerance: s.quality.settle_tolerance,
            velocity_tolerance: s.quality.velocity_tolerance,
            max_residual_fraction: s.quality.max_residual_fraction,
            max_relative_se: s.quality.max_relative_se,
            min_presliding_counts: s.quality.min_presliding_counts,
            max_presliding_residual_fraction: s.quality.max_presliding_residual_fraction,
            travel_rad: s.travel_rad,
            torque_limit_fraction: s.torque_limit_fraction,
        }
    }
}

impl Default for IdentifySection {
    fn default() -> Self {
        IdentifySection::from(&Settings::default())
    }
}

impl IdentifySection {
    /// The identification's settings.
    pub fn settings(&self) -> Settings {
        let mut s = Settings::default();
        s.map.min_velocity_motor_rad_s = self.min_velocity_motor_rad_s;
        s.map.max_velocity_motor_rad_s = self.max_velocity_motor_rad_s;
        s.map.velocity_points = self.velocity_points;
        s.map.acceleration_rad_s2 = self.acceleration_rad_s2;
        s.map.settle_time_s = self.settle_time_s;
        s.map.settle_distance_motor_rad = self.settle_distance_motor_rad;
        s.map.measure_time_s = self.measure_time_s;
        s.map.measure_distance_motor_rad = self.measure_distance_motor_rad;
        s.gains.position_bandwidth_hz = self.position_bandwidth_hz;
        s.gains.velocity_bandwidth_hz = self.velocity_bandwidth_hz;
        s.gains.velocity_filter_hz = self.velocity_filter_hz;
        s.presliding.torque_fraction = self.presliding_torque_fraction;
        s.presliding.relax_s = self.presliding_relax_s;
        s.presliding.step_s = self.presliding_step_s;
        s.presliding.cycles = self.presliding_cycles;
        s.presliding.max_excursion_motor_rad = self.presliding_max_excursion_motor_rad;
        s.friction = self.friction;
        s.latency.enabled = self.latency;
        s.latency.velocity_motor_rad_s = self.latency_velocity_motor_rad_s;
        s.latency.dither_fraction = self.latency_dither_fraction;
        s.latency.settle_s = self.latency_settle_s;
        s.latency.measure_s = self.latency_measure_s;
        s.latency.max_lag_ticks = self.latency_max_lag_ticks;
        s.quality.settle_tolerance = self.settle_tolerance;
        s.quality.velocity_tolerance = self.velocity_tolerance;
        s.quality.max_residual_fraction = self.max_residual_fraction;
        s.quality.max_relative_se = self.max_relative_se;
        s.quality.min_presliding_counts = self.min_presliding_counts;
        s.quality.max_presliding_residual_fraction = self.max_presliding_residual_fraction;
        s.travel_rad = self.travel_rad;
        s.torque_limit_fraction = self.torque_limit_fraction;
        s
    }
}

/// Where an identification writes and which card it uses.
#[derive(Debug, Clone)]
pub struct IdentifyOptions {
    /// Output folder.
    pub out_dir: PathBuf,
    /// The backend, overriding the config's `[card] backend`.
    pub backend: Option<Backend>,
}

/// Why `servolab identify` produced no identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyRunError {
    /// Bad input (exit 2): the config, the `[identify]` section, the output folder.
    #[error("{0}")]
    Config(ConfigErrors),
    /// A run faulted or was interrupted (exit 3, or 130 for an interrupt); the card is
    /// in its safe state.
    #[error("{0}")]
    Run(IdentifyError),
    /// An output could not be written (exit 3).
    #[error("{path}: {problem}")]
    Output {
        /// The file or folder.
        path: String,
        /// What went wrong.
        problem: String,
    },
}

/// A finished identification and what was written.
#[derive(Debug, Clone)]
pub struct IdentifyResult {
    /// The identification.
    pub identification: Identification,
    /// The true friction per axis, on the simulated card (for comparison only).
    pub truth: Option<Vec<LuGreParams>>,
    /// `summary.json`'s content.
    pub summary: Value,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
    /// The output folder.
    pub out_dir: PathBuf,
}

impl IdentifyResult {
    /// Whether every quality test passed.
    pub fn passed(&self) -> bool {
        let id = &self.identification;
        id.problems.is_empty() && (id.lugre().is_some() || id.axes.is_empty())
    }

    /// A few lines for the terminal.
    pub fn human(&self) -> String {
        let mut s = String::new();
        for (a, ax) in self.identification.axes.iter().enumerate() {
            let settled = ax.points.iter().filter(|p| p.settled).count();
            let _ = writeln!(
                s,
                "joint {}: {settled}/{} map points settled",
                a + 1,
                ax.points.len()
            );
            if let Some(f) = &ax.static_fit {
                let _ = writeln!(
                    s,
                    "  Fc {:.5} +- {:.1e} N m, Fs {:.5} +- {:.1e} N m, alpha {:.4} +- {:.1e} s/rad, sigma2 {:.4e} +- {:.1e} N m s/rad (residual {:.1e} N m)",
                    f.coulomb_nm.0,
                    f.coulomb_nm.1,
                    f.stiction_nm.0,
                    f.stiction_nm.1,
                    f.alpha_s_per_rad.0,
                    f.alpha_s_per_rad.1,
                    f.sigma2_nm_s_per_rad.0,
                    f.sigma2_nm_s_per_rad.1,
                    f.residual_rms_nm
                );
            }
            if let Some(d) = &ax.dynamic_fit {
                let _ = writeln!(
                    s,
                    "  sigma0 {:.4} +- {:.1e} N m/rad, sigma1 {:.4e} +- {:.1e} N m s/rad (deflection {:.0} counts, residual {:.2} counts)",
                    d.sigma0_nm_per_rad.0,
                    d.sigma0_nm_per_rad.1,
                    d.sigma1_nm_s_per_rad.0,
                    d.sigma1_nm_s_per_rad.1,
                    d.max_deflection_counts,
                    d.residual_rms_counts
                );
            }
        }
        for l in &self.identification.latency {
            let _ = writeln!(
                s,
                "joint {}: input delay {} tick(s) (response before it {:.0} % of its peak, {} samples)",
                l.axis + 1,
                l.delay_ticks,
                100.0 * l.precursor,
                l.samples
            );
        }
        if let Some(d) = self.identification.delay_ticks() {
            let _ = writeln!(
                s,
                "  for the latency-aware observer: nominal_input_delay_ticks = {d} (or predictor_ticks = {d})"
            );
            let _ = writeln!(
                s,
                "  the latency-robust configuration (docs/algorithm.md 12.5): in [controller.compensator.observer] predictor_ticks = {d}, \
                 gamma_max = \"auto\", auto_box = \"inside\", auto_reference = your hand-tuned gamma_max; in [controller.friction] \
                 mode = \"observer\"; then `servolab validate` prints the resolved box"
            );
        }
        for p in &self.identification.problems {
            let _ = writeln!(s, "quality test failed: {p}");
        }
        s.trim_end().to_string()
    }
}

fn config_error(file: &str, field: impl Into<String>, problem: impl Into<String>) -> ConfigErrors {
    ConfigErrors(vec![ConfigError {
        file: file.to_string(),
        field: field.into(),
        problem: problem.into(),
        line_col: None,
    }])
}

/// The rig of an arm experiment.
fn rig_of(exp: &Experiment) -> Result<Rig, ConfigErrors> {
    let RigSection::Arm {
        link1,
        link2,
        gear_ratio,
        rotor_inertia_kg_m2,
        ..
    } = &exp.cfg.rig
    else {
        return Err(config_error(
            &exp.file,
            "rig",
            "identification drives the two-link arm: the config needs [rig.arm]",
        ));
    };
    let nominal = build::nominal_arm(link1, link2, gear_ratio, rotor_inertia_kg_m2)
        .map_err(|e| config_error(&exp.file, e.field.clone(), e.problem.clone()))?;
    Ok(Rig {
        plan: exp.plan.clone(),
        limits: exp.limits,
        nominal,
        start_pos_rad: exp.start_pos_rad,
    })
}

/// Run the identification `cfg` describes (its `[identify]` section, or the defaults)
/// on its card and write the outputs.
pub fn identify(
    cfg: &Config,
    file: &str,
    opts: &IdentifyOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<IdentifyResult, IdentifyRunError> {
    let mut cfg = cfg.clone();
    if let Some(b) = &opts.backend {
        cfg.card.backend = b.clone();
    }
    let mut exp = Experiment::for_run(&cfg, file).map_err(IdentifyRunError::Config)?;
    if exp.kind != ExperimentKind::Arm {
        return Err(IdentifyRunError::Config(config_error(
            file,
            "rig",
            "identification drives the two-link arm: the config needs [rig.arm]",
        )));
    }
    let settings = cfg.identify.clone().unwrap_or_default().settings();
    let errs: Vec<ConfigError> = settings
        .check()
        .into_iter()
        .map(|e| ConfigError {
            file: file.to_string(),
            field: format!("identify.{}", e.field),
            problem: e.problem,
            line_col: None,
        })
        .collect();
    if !errs.is_empty() {
        return Err(IdentifyRunError::Config(ConfigErrors(errs)));
    }
    let rig = rig_of(&exp).map_err(IdentifyRunError::Config)?;
    output::prepare_dir(&opts.out_dir).map_err(|problem| IdentifyRunError::Output {
        path: opts.out_dir.display().to_string(),
        problem,
    })?;
    let truth = match &exp.sim {
        Some(s) if cfg.card.backend == Backend::Sim => match &s.plant {
            SimPlant::Arm(a) => a
                .params()
                .drives
                .iter()
                .map(|d| d.friction)
                .collect::<Option<Vec<_>>>(),
            SimPlant::Motor(_) => None,
        },
        _ => None,
    };
    let id = match cfg.card.backend.clone() {
        Backend::Sim => match exp.sim_card().map_err(IdentifyRunError::Config)? {
            SimBackendCard::Arm(card) => run_on(&mut exp, card, &rig, &settings, interrupted),
            SimBackendCard::Motor(_) => unreachable!("an arm experiment has an arm plant"),
        },
        Backend::Hm2Eth(address) => {
            let card = open_hm2eth(&exp, &address).map_err(IdentifyRunError::Config)?;
            run_on(&mut exp, card, &rig, &settings, interrupted)
        }
    }?;
    write_outputs(&cfg, file, &settings, id, truth, &opts.out_dir)
}

fn run_on<C: MotionCard>(
    exp: &mut Experiment,
    mut card: C,
    rig: &Rig,
    settings: &Settings,
    interrupted: &dyn Fn() -> bool,
) -> Result<Identification, IdentifyRunError> {
    exp.fit_card(&card.capabilities())
        .map_err(IdentifyRunError::Config)?;
    if exp.plan.counter_bits < 32 {
        let mut start = [0.0; servolab_hal::MAX_AXES];
        for (a, c) in start.iter_mut().enumerate().take(rig.plan.axes) {
            *c = exp.start_pos_rad[a] / exp.plan.rad_per_count[a];
        }
        let mut wide = crate::run::ExtendedCounts::new(card, start);
        let mut rig = rig.clone();
        rig.plan.counter_bits = 32;
        return servolab_identify::identify(&mut wide, &rig, settings, interrupted)
            .map_err(IdentifyRunError::Run);
    }
    servolab_identify::identify(&mut card, rig, settings, interrupted)
        .map_err(IdentifyRunError::Run)
}

fn alpha_of(p: &LuGreParams) -> Option<f64> {
    match p.stribeck {
        Stribeck::Exponential { alpha_s_per_rad } => Some(alpha_s_per_rad),
        Stribeck::Gaussian { .. } => None,
    }
}

/// `[controller.friction]` with the identified parameters, ready to paste.
pub fn identified_toml(file: &str, params: &[LuGreParams]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# LuGre friction identified by `servolab identify` from {file} (motor-shaft units).\n# Paste into an experiment config in place of its [controller.friction] section.\n[controller.friction]\nmode = \"feed_forward\""
    );
    for p in params {
        let alpha = alpha_of(p).unwrap_or(0.0);
        let _ = writeln!(
            s,
            "\n[[controller.friction.identified]]\nsigma0_nm_per_rad = {:?}\nsigma1_nm_s_per_rad = {:?}\nsigma2_nm_s_per_rad = {:?}\ncoulomb_nm = {:?}\nstiction_nm = {:?}\nstribeck = {{ kind = \"exponential\", alpha_s_per_rad = {:?} }}",
            p.sigma0_nm_per_rad,
            p.sigma1_nm_s_per_rad,
            p.sigma2_nm_s_per_rad,
            p.coulomb_nm,
            p.stiction_nm,
            alpha
        );
    }
    s
}

fn pm(x: (f64, f64)) -> Value {
    json!({ "value": x.0, "se": x.1 })
}

fn write_outputs(
    cfg: &Config,
    file: &str,
    settings: &Settings,
    id: Identification,
    truth: Option<Vec<LuGreParams>>,
    out: &Path,
) -> Result<IdentifyResult, IdentifyRunError> {
    let io = |name: &str| {
        let path = out.join(name).display().to_string();
        move |e: std::io::Error| IdentifyRunError::Output {
            path,
            problem: e.to_string(),
        }
    };
    let mut files = Vec::new();
    // friction_map.csv
    let mut csv = String::from(
        "joint,velocity_cmd_motor_rad_s,velocity_motor_rad_s,friction_nm,spread_nm,se_nm,rigid_body_nm,drift_nm,drift_limit_nm,samples,window_t0_s,window_t1_s,settled,fitted_nm,true_nm,reason\n",
    );
    for ax in &id.axes {
        for p in &ax.points {
            let fitted = ax.static_fit.as_ref().map_or(f64::NAN, |f| {
                f.friction_nm(p.velocity_motor_rad_s) + f.offset_nm.0
            });
            let tr = truth
                .as_ref()
                .and_then(|t| t.get(ax.axis))
                .map_or(f64::NAN, |t| t.steady_state_nm(p.velocity_motor_rad_s));
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                ax.axis + 1,
                p.velocity_cmd_motor_rad_s,
                p.velocity_motor_rad_s,
                p.friction_nm,
                p.spread_nm,
                p.se_nm,
                p.rigid_body_nm,
                p.drift_nm,
                p.drift_limit_nm,
                p.samples,
                p.window_s[0],
                p.window_s[1],
                p.settled,
                fitted,
                tr,
                p.reason.as_deref().unwrap_or("").replace(',', ";")
            );
        }
    }
    if !id.axes.is_empty() {
        std::fs::write(out.join("friction_map.csv"), csv).map_err(io("friction_map.csv"))?;
        files.push("friction_map.csv".to_string());
        // friction_map.svg
        match plot_map(
            &out.join("friction_map.svg"),
            &id,
            truth.as_deref(),
            settings,
        ) {
            Ok(()) => files.push("friction_map.svg".into()),
            Err(e) => tracing::warn!("friction_map.svg not written: {e}"),
        }
    }
    // identified.toml
    let lugre = id.lugre();
    if let Some(params) = &lugre {
        std::fs::write(out.join("identified.toml"), identified_toml(file, params))
            .map_err(io("identified.toml"))?;
        files.push("identified.toml".into());
    }
    // summary.json
    let axes: Vec<Value> = id
        .axes
        .iter()
        .map(|ax| {
            let t = truth.as_ref().and_then(|t| t.get(ax.axis));
            let err = |got: f64, want: Option<f64>| {
                want.map_or(Value::Null, |w| json!((got - w) / w))
            };
            let st = ax.static_fit.as_ref().map(|f| {
                json!({
                    "coulomb_nm": pm(f.coulomb_nm),
                    "stiction_nm": pm(f.stiction_nm),
                    "alpha_s_per_rad": pm(f.alpha_s_per_rad),
                    "sigma2_nm_s_per_rad": pm(f.sigma2_nm_s_per_rad),
                    "offset_nm": pm(f.offset_nm),
                    "residual_rms_nm": f.residual_rms_nm,
                    "friction_rms_nm": f.friction_rms_nm,
                    "points": f.points,
                    "converged": f.converged,
                    "termination": f.termination,
                    "relative_error_vs_truth": t.map(|t| json!({
                        "coulomb_nm": err(f.coulomb_nm.0, Some(t.coulomb_nm)),
                        "stiction_nm": err(f.stiction_nm.0, Some(t.stiction_nm)),
                        "alpha_s_per_rad": err(f.alpha_s_per_rad.0, alpha_of(t)),
                        "sigma2_nm_s_per_rad": err(f.sigma2_nm_s_per_rad.0, Some(t.sigma2_nm_s_per_rad)),
                    })),
                })
            });
            let dy = ax.dynamic_fit.as_ref().map(|d| {
                json!({
                    "sigma0_nm_per_rad": pm(d.sigma0_nm_per_rad),
                    "sigma1_nm_s_per_rad": pm(d.sigma1_nm_s_per_rad),
                    "step_torque_nm": d.step_torque_nm,
                    "max_deflection_counts": d.max_deflection_counts,
                    "residual_rms_counts": d.residual_rms_counts,
                    "correlation_ticks": d.correlation_ticks,
                    "samples": d.samples,
                    "converged": d.converged,
                    "termination": d.termination,
                    "relative_error_vs_truth": t.map(|t| json!({
                        "sigma0_nm_per_rad": err(d.sigma0_nm_per_rad.0, Some(t.sigma0_nm_per_rad)),
                        "sigma1_nm_s_per_rad": err(d.sigma1_nm_s_per_rad.0, Some(t.sigma1_nm_s_per_rad)),
                    })),
                })
            });
            json!({
                "joint": ax.axis + 1,
                "points": ax.points.len(),
                "points_settled": ax.points.iter().filter(|p| p.settled).count(),
                "static": st,
                "dynamic": dy,
                "true": t.map(|t| serde_json::to_value(t).unwrap_or(Value::Null)),
            })
        })
        .collect();
    files.push("summary.json".into());
    let passed = id.problems.is_empty() && (lugre.is_some() || id.axes.is_empty());
    let summary = json!({
        "scenario": cfg.scenario.name,
        "config": file,
        "backend": cfg.card.backend.to_string(),
        "status": if passed { "identified" } else { "failed_quality_test" },
        "problems": id.problems,
        "map_duration_s": id.map_duration_s,
        "presliding_duration_s": id.presliding_duration_s,
        "latency": if id.latency.is_empty() { Value::Null } else { json!({
            "delay_ticks": id.delay_ticks(),
            "duration_s": id.latency_duration_s,
            // the simulated card's configured delay, for comparison (null on a rig)
            "true_delay_ticks": if cfg.card.backend.to_string() == "sim" {
                cfg.card.sim.as_ref().map(|s| s.transport_delay_ticks)
            } else {
                None
            },
            "joints": id.latency.iter().map(|l| json!({
                "joint": l.axis + 1,
                "delay_ticks": l.delay_ticks,
                "precursor": l.precursor,
                "samples": l.samples,
                "response_rad_per_nm": l.response_rad_per_nm,
            })).collect::<Vec<_>>(),
        }) },
        "settings": IdentifySection::from(settings),
        "joints": axes,
        "files": files,
    });
    let mut text = serde_json::to_string_pretty(&summary).unwrap_or_default();
    text.push('\n');
    std::fs::write(out.join("summary.json"), text).map_err(io("summary.json"))?;
    Ok(IdentifyResult {
        identification: id,
        truth,
        summary,
        files,
        out_dir: out.to_path_buf(),
    })
}

/// The Fig. 5 equivalent: per joint, the measured points (a cross each) with their
/// spread (a vertical bar of +-1 standard deviation of the torque), the fitted static
/// curve and, on the simulator, the true one.
pub fn plot_map(
    path: &Path,
    id: &Identification,
    truth: Option<&[LuGreParams]>,
    settings: &Settings,
) -> Result<(), servolab_plot::PlotError> {
    let vmax = settings.map.max_velocity_motor_rad_s * 1.05;
    let grid: Vec<f64> = (0..=400)
        .map(|k| -vmax + 2.0 * vmax * f64::from(k) / 400.0)
        .filter(|v| v.abs() > 1e-9)
        .collect();
    let mut owned: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for ax in &id.axes {
        let j = ax.axis + 1;
        let (mut x, mut y) = (Vec::new(), Vec::new());
        let w = 0.01 * vmax;
        for p in ax.points.iter().filter(|p| p.friction_nm.is_finite()) {
            let (v, f, sd) = (p.velocity_motor_rad_s, p.friction_nm, p.spread_nm);
            // The bar, then a horizontal tick at the mean.
            x.extend([v, v, f64::NAN, v - w, v + w, f64::NAN]);
            y.extend([f - sd, f + sd, f64::NAN, f, f, f64::NAN]);
        }
        owned.push((format!("joint {j} measured (mean, +-1 sd)"), x, y));
        if let Some(f) = &ax.static_fit {
            let y = grid
                .iter()
                .map(|&v| f.friction_nm(v) + f.offset_nm.0)
                .collect();
            owned.push((format!("joint {j} fitted LuGre"), grid.clone(), y));
        }
        if let Some(t) = truth.and_then(|t| t.get(ax.axis)) {
            let y = grid.iter().map(|&v| t.steady_state_nm(v)).collect();
            owned.push((format!("joint {j} true"), grid.clone(), y));
        }
    }
    let series: Vec<Series> = owned
        .iter()
        .map(|(l, x, y)| Series { label: l, x, y })
        .collect();
    let spec = PlotSpec {
        title: "Friction-velocity map (steady state, motor shaft)",
        x_label: "motor velocity (rad/s)",
        y_label: "friction torque (N m)",
        ..PlotSpec::default()
    };
    line_plot(path, &spec, &series)
}

/// The static curve `s(v) sgn(v) + sigma2 v` of `p` (exponential Stribeck) at `v`.
pub fn static_curve_nm(p: &LuGreParams, v_motor_rad_s: f64) -> f64 {
    static_map(
        p.coulomb_nm,
        p.stiction_nm,
        alpha_of(p).unwrap_or(0.0),
        p.sigma2_nm_s_per_rad,
        v_motor_rad_s,
    )
}

/// `cfg` with its friction compensation's parameters replaced by `params` (one per
/// axis): its mode and lead are kept, `feed_forward` if it had no friction compensation. The
/// closing step of identification: identify, then compensate, then run.
pub fn with_friction_params(cfg: &Config, params: &[LuGreParams]) -> Config {
    let mut c = cfg.clone();
    let (mode, lead_ticks) = c
        .controller
        .friction
        .as_ref()
        .map(|f| (f.mode, f.lead_ticks))
        .unwrap_or_default();
    c.controller.friction = Some(servolab_control::scheme::FrictionSpec {
        mode,
        identified: params.to_vec(),
        lead_ticks,
    });
    c
}
