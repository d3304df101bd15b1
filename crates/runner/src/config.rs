//! Experiment configuration: the TOML schema, its loading with precise errors, and
//! validation of every value a run depends on.
//!
//! One file fully describes an experiment: the true plant, the card, the controller and
//! its gains (including the nominal/identified models the controller believes), the
//! reference, the duration and the seed. Every key is SI with its unit in its name.
//! Unknown keys are errors (`deny_unknown_fields`); the few keys that may be left out
//! say their default in their documentation (and in `servolab schema`).

use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use servolab_control::scheme::SchemeSpec;
use servolab_plant::{Elbow, LinkParams, LuGreParams};
use servolab_reference::ReferenceSpec;

/// Limits on run size, stated so a typo cannot ask for a run that never ends or fills
/// the disk: at most 1e8 ticks (a 100 kHz motor run of 1000 s, or 27 h at 1 kHz).
pub const MAX_TICKS: f64 = 1e8;
/// Highest loop rate accepted, Hz. The sim card can go faster, but above 1 MHz the
/// double-precision time base and the CSV volume stop making sense.
pub const MAX_RATE_HZ: f64 = 1e6;
/// Lowest loop rate accepted, Hz.
pub const MIN_RATE_HZ: f64 = 10.0;

/// A whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Name, seed, duration and loop rate.
    pub scenario: Scenario,
    /// The motion card: the backend, what the run expects of any card, and the simulated
    /// card's own section (its plant and fault injection).
    pub card: CardSection,
    /// Safety limits around the controller.
    pub supervisor: SupervisorSection,
    /// The mechanism the controller drives and what it knows of it (its nominal model):
    /// `[rig.motor]` or `[rig.arm]` (the experiment kind).
    pub rig: RigSection,
    /// What the loop tracks: one table named after its kind, e.g. `[reference.circle]`,
    /// `[reference.path]`, `[reference.gcode]`, `[reference.velocity_setpoint]`,
    /// `[reference.chirp]` (the reference language of `servolab-reference`, documented
    /// in docs/trajectories.md).
    pub reference: ReferenceSpec,
    /// The controller, composed from parts: a `feedback` (`[controller.feedback.cascade]`,
    /// ...), an optional `friction` feed-forward and an optional disturbance `compensator`
    /// (`[controller.compensator.observer]`, ...).
    pub controller: SchemeSpec,
    /// What to write. Optional; defaults: CSV and plots on.
    #[serde(default)]
    pub output: OutputSection,
    /// Friction identification settings (`servolab identify`). Optional; a run ignores
    /// it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identify: Option<crate::identify::IdentifySection>,
    /// Where the config was read from (not part of the file format): relative data
    /// files of the reference resolve against it.
    #[serde(skip)]
    #[schemars(skip)]
    pub origin: ConfigOrigin,
}

/// Where a config came from, for the data files its reference names (a waypoint CSV, a
/// G-code program). Not part of the file format: [`load`] and
/// [`crate::bundled::load`] fill it in.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ConfigOrigin {
    /// Directory relative paths resolve against: the config file's folder (`None`: the
    /// current directory, for a config parsed from text).
    pub base_dir: Option<PathBuf>,
    /// Data files embedded with a bundled config, `(path as the config writes it,
    /// contents)`: found before the file system, so a bundled scenario runs by name from
    /// any folder.
    pub files: Vec<(String, String)>,
}

/// Identity, timing and seed of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used in `summary.json` and as the default output folder.
    pub name: String,
    /// One line for `servolab list`.
    pub description: String,
    /// Seed of every random process (noise, random disturbance, fault timing).
    pub seed: u64,
    /// Simulated (or wall-clock with `--realtime`) duration, s.
    pub duration_s: f64,
    /// Servo loop rate, Hz (1 kHz on a real card; the paper's motor case needs 100 kHz).
    pub rate_hz: f64,
    /// Start of the window the metrics are computed over, s (skips the start-up transient).
    pub metrics_start_s: f64,
    /// End of the metrics window, s (so that a rest after the motion does not dilute the
    /// figures). Optional; default: the end of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metrics_end_s: Option<f64>,
    /// Wall-clock pacing settings, used with `--realtime`. Optional; defaults below.
    #[serde(default)]
    pub realtime: RealtimeSection,
    /// Simulate a hung controller: the loop stops writing commands from this tick on
    /// (tests the card's watchdog). Optional; default: never.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_writing_at_tick: Option<u64>,
}

/// What the pacer does when a tick starts later than one period after its deadline
/// (the config-file form of [`servolab_loop::pacer::OverrunPolicy`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OverrunPolicy {
    /// Drop the missed deadlines and re-align to the next future one.
    Skip,
    /// Keep the deadline grid and run late ticks back to back until caught up.
    CatchUp,
    /// As `skip`, but stop with a fault after `overrun_fault_after` overruns in a row.
    Fault,
}

/// Wall-clock pacing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// Overrun policy. Default `skip`.
    #[serde(default = "default_overrun_policy")]
    pub overrun_policy: OverrunPolicy,
    /// Consecutive overruns that fault the run under policy `fault`. Default 10.
    #[serde(default = "default_overrun_fault_after")]
    pub overrun_fault_after: u32,
    /// The pacer sleeps until this long before the deadline, then spins, us. Default 150.
    #[serde(default = "default_spin_us")]
    pub spin_us: u32,
}

impl From<OverrunPolicy> for servolab_loop::pacer::OverrunPolicy {
    fn from(p: OverrunPolicy) -> Self {
        match p {
            OverrunPolicy::Skip => Self::Skip,
            OverrunPolicy::CatchUp => Self::CatchUp,
            OverrunPolicy::Fault => Self::Fault,
        }
    }
}

fn default_overrun_policy() -> OverrunPolicy {
    OverrunPolicy::Skip
}
fn default_overrun_fault_after() -> u32 {
    10
}
fn default_spin_us() -> u32 {
    150
}

impl Default for RealtimeSection {
    fn default() -> Self {
        RealtimeSection {
            overrun_policy: default_overrun_policy(),
            overrun_fault_after: default_overrun_fault_after(),
            spin_us: default_spin_us(),
        }
    }
}

/// The motion card. `backend` picks it; the other keys are what the run expects of any
/// card (a card that does not match refuses the configuration before anything moves).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CardSection {
    /// The card backend: `sim` (the simulated card in this process). Optional; default
    /// `sim`. The command line's `--card` overrides it.
    #[serde(default)]
    #[schemars(with = "String")]
    pub backend: crate::backend::Backend,
    /// Encoder counts per MOTOR revolution after quadrature (paper rig: 2500 x 4 = 10000).
    pub counts_per_rev: u32,
    /// Width of the card's position counters, bits (1..=32); counts wrap modulo 2^bits.
    pub encoder_counter_bits: u8,
    /// DAC resolution, bits (2..=24).
    pub dac_bits: u8,
    /// DAC full scale, +- volts.
    pub dac_range_v: f64,
    /// Amplifier gain in torque mode per axis: motor-shaft torque per DAC volt, N m/V.
    pub torque_constant_nm_per_v: Vec<f64>,
    /// Ticks without a command before the card's watchdog zeroes outputs and faults.
    pub watchdog_ticks: u32,
    /// The simulated card (backend `sim`): its plant and card model. Required by the
    /// `sim` backend, ignored by the others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim: Option<SimSection>,
}

/// The simulated card: the true plant it hosts, its command-path delay and its fault
/// injection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// Extra transport delay on the command path, ticks (0 = command applied next tick).
    /// Optional; default 0.
    #[serde(default)]
    pub transport_delay_ticks: u32,
    /// Typed fault injection (the simulated card's own plan). Optional; default none.
    #[serde(default)]
    pub faults: servolab_hal_sim::FaultPlan,
    /// The true plant inside the card: `[card.sim.plant.motor]` or `[card.sim.plant.arm]`,
    /// matching the rig.
    pub plant: SimPlantSection,
}

/// The true plant of the simulated card: the truth the controller does not know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SimPlantSection {
    /// The motor: `J w' = tau - B w + d(t)`.
    Motor {
        /// Rotor + load inertia, kg m^2 (paper: 3.2964e-4).
        inertia_kg_m2: f64,
        /// Viscous friction, N m s/rad (paper: 2.7312e-4).
        viscous_nm_s_per_rad: f64,
        /// RK4 sub-steps per control tick.
        substeps: u32,
        /// External disturbance torque at the shaft.
        disturbance: DisturbanceSection,
    },
    /// The two-link arm of `rig`, with the true friction on each motor shaft.
    Arm {
        /// RK4 sub-steps per control tick.
        substeps: u32,
        /// True LuGre friction on each motor shaft, one per joint.
        friction: Vec<LuGreParams>,
        /// External disturbance per joint, N m (joint side), one per joint.
        disturbance: Vec<DisturbanceSection>,
    },
}

impl SimPlantSection {
    /// The kind name (`motor`, `arm`).
    pub fn kind(&self) -> &'static str {
        match self {
            SimPlantSection::Motor { .. } => "motor",
            SimPlantSection::Arm { .. } => "arm",
        }
    }
}

/// Safety limits. A trip zeroes the outputs in the same tick and ends the run (exit 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SupervisorSection {
    /// Joint-side torque limit per axis, N m; commands are saturated to it (not a trip).
    pub torque_limit_nm: Vec<f64>,
    /// Joint position limits per axis, rad: `[min, max]`. Use a wide range for the motor.
    pub position_limit_rad: Vec<[f64; 2]>,
    /// Joint velocity limit per axis (absolute), rad/s.
    pub velocity_limit_rad_s: Vec<f64>,
    /// Following-error limit at standstill, rad (LinuxCNC's MIN_FERROR). Also the
    /// stuck-encoder distance: an axis whose count does not change while its position
    /// reference moves this far trips `encoder_stuck` (in velocity loops too, which have
    /// no following-error trip). At least 4 encoder counts.
    pub following_error_min_rad: f64,
    /// Following-error limit at `following_error_speed_rad_s`, rad (LinuxCNC's FERROR);
    /// the limit grows linearly with commanded speed between the two.
    pub following_error_max_rad: f64,
    /// Commanded speed at which the limit reaches `following_error_max_rad`, rad/s.
    pub following_error_speed_rad_s: f64,
    /// Largest plausible encoder jump between two ticks, counts (more is an encoder fault).
    pub max_encoder_step_counts: u64,
    /// Ticks the card may miss at once before the run faults (0: any missed tick
    /// faults). Optional; default: 0 on the `sim` backend (strict), 5 on a wall-clock card.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_missed_ticks: Option<u64>,
    /// Ticks the card may miss within one second of card time. Optional; default: 0 on
    /// the `sim` backend, 1 % of the rate on a wall-clock card.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_missed_ticks_per_s: Option<u64>,
    /// Consecutive `Timeout`s waiting for a tick that are retried before the run faults.
    /// Optional; default: 0 on the `sim` backend, 3 on other cards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout_retries: Option<u32>,
}

/// The mechanism the controller drives, and what it knows of it (the nominal model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RigSection {
    /// One motor (paper Sec. 4.1). The parts that need a nominal inertia carry their own.
    Motor {},
    /// The two-link planar arm (paper Sec. 4.2, Table 1) behind its transmissions.
    Arm {
        /// Link 1 (paper: 0.24 m, 2.35 kg, 0.1557 m, 0.01238 kg m^2).
        link1: LinkParams,
        /// Link 2 (paper: 0.16 m, 0.751 kg, 0.0981 m, 0.00187 kg m^2).
        link2: LinkParams,
        /// Gear ratio per joint, motor rad per joint rad.
        gear_ratio: Vec<f64>,
        /// Rotor inertia per motor, kg m^2 (reflected to the joint as N^2 J).
        rotor_inertia_kg_m2: Vec<f64>,
        /// The inverse-kinematics branch Cartesian references map through unless they
        /// name their own (`up` or `down`). Optional; default `down`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        elbow: Option<Elbow>,
    },
}

impl RigSection {
    /// The kind name (`motor`, `arm`).
    pub fn kind(&self) -> &'static str {
        match self {
            RigSection::Motor {} => "motor",
            RigSection::Arm { .. } => "arm",
        }
    }
}

/// Outputs of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Write `timeseries.csv` (one row per tick). Default true.
    #[serde(default = "default_true")]
    pub csv: bool,
    /// Write SVG plots. Default true.
    #[serde(default = "default_true")]
    pub plots: bool,
}

fn default_true() -> bool {
    true
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            csv: true,
            plots: true,
        }
    }
}

/// An external disturbance torque, N m, at the joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceSection {
    /// No disturbance.
    None,
    /// `amplitude_nm sin(2 pi frequency_hz t + phase_rad)`.
    Sine {
        /// Amplitude, N m.
        amplitude_nm: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Phase, rad.
        phase_rad: f64,
    },
    /// A step of `amplitude_nm` at `start_s`.
    Step {
        /// Step height, N m.
        amplitude_nm: f64,
        /// Step time, s.
        start_s: f64,
    },
    /// Band-limited random torque (white noise through a first-order filter), seeded by
    /// the scenario seed.
    Random {
        /// Standard deviation, N m.
        std_nm: f64,
        /// Filter bandwidth, Hz.
        bandwidth_hz: f64,
    },
}

// ------------------------------------------------------------------------------------
// Loading and errors
// ------------------------------------------------------------------------------------

/// A configuration problem: the file, the field path and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{loc}: {field}: {problem}", loc = match line_col { Some((l, c)) => format!(":{l}:{c}"), None => String::new() }, field = if field.is_empty() { "(document)" } else { field.as_str() })]
pub struct ConfigError {
    /// The file (or `<embedded default>`).
    pub file: String,
    /// Dotted path of the field, e.g. `circle.path.radius_m`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
    /// 1-based line and column in the file, where known.
    pub line_col: Option<(usize, usize)>,
}

/// One or more configuration problems.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigErrors(pub Vec<ConfigError>);

impl std::fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigErrors {}

fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let before = &src[..offset.min(src.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, col)
}

/// Parse a config from TOML text; `file` names it in errors. Only parses: call
/// [`crate::validate::validate`] before running.
pub fn parse(src: &str, file: &str) -> Result<Config, ConfigErrors> {
    let de = toml::Deserializer::parse(src).map_err(|e| {
        ConfigErrors(vec![ConfigError {
            file: file.to_string(),
            field: String::new(),
            problem: e.message().to_string(),
            line_col: e.span().map(|s| line_col(src, s.start)),
        }])
    })?;
    serde_path_to_error::deserialize::<_, Config>(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let mut problem = inner.message().to_string();
        // A part named by its table (`[rig.arm]`, `[controller.compensator.observer]`)
        // with a second table beside it: say so in the config's terms.
        if problem.contains("wanted exactly 1 element") {
            problem = format!(
                "name exactly one kind here (one table [{path}.<kind>]), found more than one"
            );
        }
        ConfigErrors(vec![ConfigError {
            file: file.to_string(),
            field: if path == "." { String::new() } else { path },
            problem,
            line_col: inner.span().map(|s| line_col(src, s.start)),
        }])
    })
}

/// Read and parse a config file; its folder is where the reference's relative data
/// files are found.
pub fn load(path: &Path) -> Result<Config, ConfigErrors> {
    let file = path.display().to_string();
    let src = std::fs::read_to_string(path).map_err(|e| {
        ConfigErrors(vec![ConfigError {
            file: file.clone(),
            field: String::new(),
            problem: format!("cannot read the file: {e}"),
            line_col: None,
        }])
    })?;
    let mut cfg = parse(&src, &file)?;
    cfg.origin.base_dir = Some(base_dir_of(path));
    Ok(cfg)
}

/// The folder a config file's relative data files resolve against: the file's own.
pub fn base_dir_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The JSON Schema of [`Config`], pretty-printed (what `servolab schema` prints).
pub fn json_schema() -> String {
    let schema = schemars::schema_for!(Config);
    let mut s = serde_json::to_string_pretty(&schema).unwrap_or_default();
    s.push('\n');
    s
}
