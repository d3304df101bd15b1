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
/// Most simulated plant steps per run (ticks x RK4 sub-steps): about 10^3 s of
/// computing for the arm, whatever the rate and sub-step count.
pub const MAX_PLANT_STEPS: f64 = 1e9;
/// Longest scenario name (it names the output folder).
pub const MAX_NAME_LEN: usize = 100;
/// Largest config file read, bytes: the bundled configs are a few kB; a larger file is
/// not a config (and a device like /dev/zero never ends).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// `text` cut to 60 characters for a message (a name or value quoted back).
pub fn shorten(text: &str) -> String {
    if text.chars().count() <= 60 {
        text.to_string()
    } else {
        let head: String = text.chars().take(57).collect();
        format!("{head}...")
    }
}

/// A message with every number written with more than 6 significant digits (Rust
/// prints `1e308` as 309 digits) rewritten to 6 significant digits, e.g. `1.00000e308`.
pub fn tidy_numbers(msg: &str) -> String {
    let b = msg.as_bytes();
    let mut out = String::with_capacity(msg.len());
    let mut i = 0;
    while i < b.len() {
        let start = i;
        let word_before =
            start > 0 && (b[start - 1].is_ascii_alphanumeric() || b[start - 1] == b'_');
        if b[i].is_ascii_digit() && !word_before {
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == b'-' || b[j] == b'+') {
                    j += 1;
                }
                if j < b.len() && b[j].is_ascii_digit() {
                    i = j;
                    while i < b.len() && b[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let lit = msg[start..i].trim_end_matches('.');
            let digits = lit
                .split(['e', 'E'])
                .next()
                .unwrap_or("")
                .chars()
                .filter(char::is_ascii_digit)
                .collect::<String>();
            let significant = digits.trim_start_matches('0').len();
            // an integer of up to 15 digits is an exact count (ticks, bytes): kept
            let fractional = lit.contains(['.', 'e', 'E']);
            let too_long = if fractional {
                significant > 6
            } else {
                significant > 15
            };
            match lit.parse::<f64>() {
                Ok(x) if too_long && x.is_finite() => {
                    out += &format!("{x:.5e}");
                    out += &msg[start + lit.len()..i];
                }
                _ => out += &msg[start..i],
            }
        } else {
            let ch = msg[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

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
    /// As `skip`, but stop with a fault after `overrun_fault_after` overruns in a row,
    /// or after `overrun_fault_after` servo periods lost in a row (one long stall).
    Fault,
}

/// Wall-clock pacing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// Overrun policy. Default `skip`.
    #[serde(default = "default_overrun_policy")]
    pub overrun_policy: OverrunPolicy,
    /// Consecutive overruns, or consecutive lost periods, that fault the run under
    /// policy `fault`. Default 10.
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
    /// Most bytes the run may write, bytes: the CSV's worst-case size (ticks x the
    /// widest row) must fit, or the run is refused before it starts. Default 1e10
    /// (10 GB); raise it for a longer run, or set `csv = false`.
    #[serde(default = "default_max_output_bytes")]
    pub max_output_bytes: u64,
    /// Write every `record_every`-th tick to the time-series file (the ticks 0, N, 2N,
    /// ... of the run, plus the tick a fault stopped it in), at least 1. The metrics in
    /// `summary.json` are computed from every tick regardless; the plots draw the
    /// recorded rows. Default 1 (every tick).
    #[serde(default = "default_record_every", skip_serializing_if = "is_one")]
    pub record_every: u64,
    /// The time-series file's format: `csv` (`timeseries.csv`, the default), `parquet`
    /// (`timeseries.parquet`: pandas, polars, DuckDB, MATLAB) or `mcap`
    /// (`timeseries.mcap`: Foxglove, PlotJuggler). Written when `csv` is true (the key's
    /// name predates the formats).
    #[serde(default, skip_serializing_if = "OutputFormat::is_csv")]
    pub format: OutputFormat,
}

/// The format of a run's time-series file (`output.format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum OutputFormat {
    /// `timeseries.csv`: text, one line per row.
    #[default]
    Csv,
    /// `timeseries.parquet`: columnar, zstd-compressed, units in the schema.
    Parquet,
    /// `timeseries.mcap`: one JSON channel per signal group, zstd chunks.
    Mcap,
}

impl OutputFormat {
    fn is_csv(&self) -> bool {
        *self == OutputFormat::Csv
    }

    /// The file name of the time series in this format.
    pub fn file_name(self) -> &'static str {
        match self {
            OutputFormat::Csv => "timeseries.csv",
            OutputFormat::Parquet => "timeseries.parquet",
            OutputFormat::Mcap => "timeseries.mcap",
        }
    }

    /// The name as the config spells it.
    pub fn name(self) -> &'static str {
        match self {
            OutputFormat::Csv => "csv",
            OutputFormat::Parquet => "parquet",
            OutputFormat::Mcap => "mcap",
        }
    }
}

impl std::str::FromStr for OutputFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "csv" => Ok(OutputFormat::Csv),
            "parquet" => Ok(OutputFormat::Parquet),
            "mcap" => Ok(OutputFormat::Mcap),
            _ => Err(format!("unknown format `{s}`: csv, parquet or mcap")),
        }
    }
}

fn default_record_every() -> u64 {
    1
}

fn is_one(n: &u64) -> bool {
    *n == 1
}

/// Default [`OutputSection::max_output_bytes`]: 10 GB.
pub const DEFAULT_MAX_OUTPUT_BYTES: u64 = 10_000_000_000;

fn default_max_output_bytes() -> u64 {
    DEFAULT_MAX_OUTPUT_BYTES
}

fn default_true() -> bool {
    true
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            csv: true,
            plots: true,
            max_output_bytes: DEFAULT_MAX_OUTPUT_BYTES,
            record_every: 1,
            format: OutputFormat::Csv,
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
    let cfg = serde_path_to_error::deserialize::<_, Config>(de).map_err(|e| {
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
    })?;
    let mut ignored = Vec::new();
    if let (Ok(source), Ok(toml::Value::Table(kept))) =
        (src.parse::<toml::Table>(), toml::Value::try_from(&cfg))
    {
        unused_content(&source, &kept, "", &mut ignored);
        out_of_range(&toml::Value::Table(source), "", &mut ignored);
    }
    if ignored.is_empty() {
        Ok(cfg)
    } else {
        Err(ConfigErrors(
            ignored
                .into_iter()
                .map(|(field, problem)| ConfigError {
                    file: file.to_string(),
                    field,
                    line_col: None,
                    problem,
                })
                .collect(),
        ))
    }
}

/// Keys the config serialises only when they differ from their default.
const SERIALISED_UNLESS_DEFAULT: &[&str] = &["output.record_every", "output.format"];

/// Content of the file that the parsed config does not hold: serde drops the extra
/// elements of a fixed-length array (`centre_m = [x, y, z]`, a third
/// `[[...friction]]`) and the keys of an internally tagged variant that takes no
/// settings (`kind = "none"` with `amplitude_nm`) without an error. The config is
/// serialised back and every key and array element of the source must be in it;
/// `(field, problem)` for each one that is not. Empty arrays and tables are skipped
/// (an optional list left empty is not serialised back).
fn unused_content(
    source: &toml::Table,
    kept: &toml::Table,
    path: &str,
    out: &mut Vec<(String, String)>,
) {
    for (key, value) in source {
        let field = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        match kept.get(key) {
            Some(k) => unused_value(value, k, &field, out),
            None if is_empty(value) => {}
            // settings serialised only when they differ from their default (so the
            // effective config.toml of a default run stays as it was): given at the
            // default, they are used, not ignored
            None if SERIALISED_UNLESS_DEFAULT.contains(&field.as_str()) => {}
            None => out.push((
                field,
                format!(
                    "`{key}` is not a setting of this section or of the kind chosen here (it would be ignored); remove it"
                ),
            )),
        }
    }
}

fn unused_value(
    source: &toml::Value,
    kept: &toml::Value,
    field: &str,
    out: &mut Vec<(String, String)>,
) {
    match (source, kept) {
        (toml::Value::Table(s), toml::Value::Table(k)) => unused_content(s, k, field, out),
        (toml::Value::Array(s), toml::Value::Array(k)) => {
            if s.len() > k.len() {
                out.push((
                    field.to_string(),
                    format!(
                        "has {} entries, but exactly {} are used: remove the extra ones",
                        s.len(),
                        k.len()
                    ),
                ));
            }
            for (i, (sv, kv)) in s.iter().zip(k).enumerate() {
                unused_value(sv, kv, &format!("{field}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// Largest magnitude of any decimal setting, in its SI unit: no mass, length, gain,
/// frequency or time servolab models is beyond 1e9, so a larger value is a typo or a
/// unit slip (and would overflow the models into infinities downstream).
pub const MAX_SETTING_MAGNITUDE: f64 = 1e9;

/// Every float of `v` beyond [`MAX_SETTING_MAGNITUDE`], as `(field, problem)`.
fn out_of_range(v: &toml::Value, field: &str, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Float(x) if x.is_finite() && x.abs() > MAX_SETTING_MAGNITUDE => {
            out.push((
                field.to_string(),
                tidy_numbers(&format!(
                    "{x} is beyond any physically meaningful value of a setting here (|x| <= {MAX_SETTING_MAGNITUDE:e} in SI units): a typo or a unit slip?"
                )),
            ));
        }
        toml::Value::Table(t) => {
            for (k, v) in t {
                let f = if field.is_empty() {
                    k.clone()
                } else {
                    format!("{field}.{k}")
                };
                out_of_range(v, &f, out);
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                out_of_range(v, &format!("{field}[{i}]"), out);
            }
        }
        _ => {}
    }
}

fn is_empty(v: &toml::Value) -> bool {
    match v {
        toml::Value::Array(a) => a.is_empty(),
        toml::Value::Table(t) => t.is_empty(),
        _ => false,
    }
}

/// Read and parse a config file; its folder is where the reference's relative data
/// files are found.
///
/// Only a regular file of at most [`MAX_CONFIG_BYTES`] is read: a FIFO (which would
/// block for a writer), a device (`/dev/zero` never ends) or a huge file is refused
/// before anything is read, and the read itself stops one byte past the limit.
pub fn load(path: &Path) -> Result<Config, ConfigErrors> {
    let file = path.display().to_string();
    let fail = |problem: String| {
        ConfigErrors(vec![ConfigError {
            file: file.clone(),
            field: String::new(),
            problem,
            line_col: None,
        }])
    };
    let src = read_bounded(path).map_err(fail)?;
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

/// The text of a regular file of at most [`MAX_CONFIG_BYTES`], or why not.
pub fn read_bounded(path: &Path) -> Result<String, String> {
    use std::io::Read as _;
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read the file: {e}"))?;
    if !meta.is_file() {
        return Err(format!(
            "is not a regular file ({}): a config is read from a regular file only",
            if meta.is_dir() {
                "a folder"
            } else {
                "a FIFO, socket or device"
            }
        ));
    }
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(format!(
            "is {} bytes; a config is at most {MAX_CONFIG_BYTES} bytes (1 MiB)",
            meta.len()
        ));
    }
    let f = std::fs::File::open(path).map_err(|e| format!("cannot read the file: {e}"))?;
    let mut bytes = Vec::new();
    f.take(MAX_CONFIG_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read the file: {e}"))?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(format!(
            "grew past {MAX_CONFIG_BYTES} bytes (1 MiB) while being read; a config is at most that"
        ));
    }
    String::from_utf8(bytes).map_err(|e| format!("is not UTF-8 text: {e}"))
}

/// The JSON Schema of [`Config`], pretty-printed (what `servolab schema` prints).
pub fn json_schema() -> String {
    let schema = schemars::schema_for!(Config);
    let mut s = serde_json::to_string_pretty(&schema).unwrap_or_default();
    s.push('\n');
    s
}

#[cfg(test)]
mod tidy_tests {
    use super::*;

    /// Numbers longer than 6 significant digits (1e308 printed whole is 309 digits) are
    /// cut to 6 in messages; exact counts up to 15 digits, short numbers, and digits
    /// inside names (`q1`, `0x`) are kept.
    #[test]
    fn long_numbers_are_cut_to_six_digits() {
        let big = format!("got {}", 1e308);
        assert_eq!(tidy_numbers(&big), "got 1.00000e308");
        assert_eq!(
            tidy_numbers("must be > 0, got 0.123456789 rad"),
            "must be > 0, got 1.23457e-1 rad"
        );
        assert_eq!(
            tidy_numbers("at 1000 Hz, 90000000 ticks"),
            "at 1000 Hz, 90000000 ticks"
        );
        assert_eq!(tidy_numbers("gamma_p1 = 2.5, 1e-3"), "gamma_p1 = 2.5, 1e-3");
        assert_eq!(tidy_numbers("x 1.2345678e-12."), "x 1.23457e-12.");
    }
}
