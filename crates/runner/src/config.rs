//! Experiment configuration: the TOML schema, its loading with precise errors, and
//! validation of every value a run depends on.
//!
//! One file fully describes an experiment: the true plant, the card, the controller and
//! its gains (including the nominal/identified models the controller believes), the
//! reference, the duration and the seed. Every key is SI with its unit in its name.
//! Unknown keys are errors (`deny_unknown_fields`); the few keys that may be left out
//! say their default in their documentation (and in `servolab schema`).

use std::path::Path;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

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
    /// The (simulated) motion card.
    pub card: CardSection,
    /// Safety limits around the controller.
    pub supervisor: SupervisorSection,
    /// Motor velocity-control experiment (paper Sec. 4.1). Exactly one of `motor` and
    /// `circle` must be present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor: Option<MotorExperiment>,
    /// Two-link arm circle-tracking experiment (paper Sec. 4.2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleExperiment>,
    /// What to write. Optional; defaults: CSV and plots on.
    #[serde(default)]
    pub output: OutputSection,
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
    /// Wall-clock pacing settings, used with `--realtime`. Optional; defaults below.
    #[serde(default)]
    pub realtime: RealtimeSection,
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

/// The motion card (here simulated; the same fields configure a real card).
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
    /// Extra transport delay on the command path, ticks (0 = command applied next tick).
    pub transport_delay_ticks: u32,
    /// Fault injection (simulated card only). Optional; default: none.
    #[serde(default)]
    pub faults: FaultsSection,
}

/// Typed fault injection for the simulated card. Every entry is optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// A wrong count of `counts` on `axis` at `tick` (one sample, or from then on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_glitch: Option<EncoderGlitchFault>,
    /// The encoder line of `axis` breaks at `tick` (the card detects it and faults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_loss: Option<EncoderLossFault>,
    /// The counter of `axis` freezes from `from_tick` on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stuck_encoder: Option<StuckEncoderFault>,
    /// The card misses `count` ticks at `at_tick` (the plant keeps moving).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missed_ticks: Option<MissedTicksFault>,
    /// Extra command latency of `ticks` from `from_tick` on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_latency: Option<AddedLatencyFault>,
    /// The drive of `axis` raises its fault input at `tick`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplifier_fault: Option<AmplifierFault>,
    /// Gaussian encoder noise, standard deviation in counts (seeded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_noise_counts: Option<f64>,
    /// The controller stops writing commands from this tick on (tests the card's watchdog).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_writing_at_tick: Option<u64>,
}

/// See [`FaultsSection::encoder_glitch`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EncoderGlitchFault {
    /// Axis index (0-based).
    pub axis: usize,
    /// Tick at which the jump happens.
    pub tick: u64,
    /// Size of the error, counts.
    pub counts: i64,
    /// `spike` (that sample only) or `slip` (every sample from then on). Default spike.
    #[serde(default)]
    pub mode: GlitchModeSection,
}

/// See [`EncoderGlitchFault::mode`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GlitchModeSection {
    /// One bad sample.
    #[default]
    Spike,
    /// A permanent offset (miscounted edges).
    Slip,
}

/// See [`FaultsSection::encoder_loss`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EncoderLossFault {
    /// Axis index (0-based).
    pub axis: usize,
    /// Tick at which the line breaks.
    pub tick: u64,
}

/// See [`FaultsSection::stuck_encoder`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StuckEncoderFault {
    /// Axis index (0-based).
    pub axis: usize,
    /// First tick with a frozen counter.
    pub from_tick: u64,
}

/// See [`FaultsSection::missed_ticks`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MissedTicksFault {
    /// Tick at which ticks are missed.
    pub at_tick: u64,
    /// How many ticks are missed.
    pub count: u64,
}

/// See [`FaultsSection::added_latency`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AddedLatencyFault {
    /// First tick with the extra latency.
    pub from_tick: u64,
    /// Extra delay, ticks.
    pub ticks: u32,
}

/// See [`FaultsSection::amplifier_fault`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AmplifierFault {
    /// Axis index (0-based).
    pub axis: usize,
    /// Tick at which the drive reports a fault.
    pub tick: u64,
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
    /// Ticks the card may miss at once before the run faults (0: any missed tick faults).
    pub max_missed_ticks: u64,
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

// ------------------------------------------------------------------------------------
// Motor experiment
// ------------------------------------------------------------------------------------

/// Compensation scheme of the motor experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum MotorScheme {
    /// Velocity PI alone.
    #[serde(rename = "pi")]
    Pi,
    /// PI with the conventional DOB.
    #[serde(rename = "pi+dob")]
    PiDob,
    /// PI with the linear ESO.
    #[serde(rename = "pi+eso")]
    PiEso,
    /// PI with the adaptive open-loop observer (the paper's proposal).
    #[serde(rename = "pi+proposed")]
    PiProposed,
}

impl MotorScheme {
    /// The name used in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            MotorScheme::Pi => "pi",
            MotorScheme::PiDob => "pi+dob",
            MotorScheme::PiEso => "pi+eso",
            MotorScheme::PiProposed => "pi+proposed",
        }
    }
}

/// Motor velocity control against an external disturbance (paper Sec. 4.1, Fig. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorExperiment {
    /// Compensation scheme.
    pub scheme: MotorScheme,
    /// Velocity set-point, rad/s (the paper gives none).
    pub velocity_setpoint_rad_s: f64,
    /// Time to ramp the set-point from 0, s (0 = step).
    pub setpoint_ramp_s: f64,
    /// True motor.
    pub plant: MotorPlantSection,
    /// External disturbance torque at the shaft.
    pub disturbance: DisturbanceSection,
    /// Velocity feedback.
    pub pi: MotorPiSection,
    /// Conventional DOB (required by `pi+dob`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dob: Option<DobSection>,
    /// Linear ESO (required by `pi+eso`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eso: Option<EsoSection>,
    /// Adaptive open-loop observer (required by `pi+proposed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<MotorObserverSection>,
}

/// True motor parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorPlantSection {
    /// Rotor + load inertia, kg m^2 (paper: 3.2964e-4).
    pub inertia_kg_m2: f64,
    /// Viscous friction, N m s/rad (paper: 2.7312e-4).
    pub viscous_nm_s_per_rad: f64,
    /// RK4 sub-steps per control tick.
    pub substeps: u32,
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

/// Velocity PI of the motor experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorPiSection {
    /// Proportional gain, N m s/rad (paper: 2).
    pub kp_nm_s_per_rad: f64,
    /// Integral gain, N m/rad (paper: 0.8).
    pub ki_nm_per_rad: f64,
    /// Cut-off of the encoder-difference velocity filter, Hz.
    pub velocity_filter_hz: f64,
}

/// Second or first-order Q filter of the DOB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum QOrderSection {
    /// `w / (s + w)`.
    First,
    /// `w^2 / (s^2 + sqrt(2) w s + w^2)`.
    Second,
}

/// Conventional DOB.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DobSection {
    /// Nominal inertia inside the DOB, kg m^2 (paper: 2e-4).
    pub nominal_inertia_kg_m2: f64,
    /// Nominal viscous friction inside the DOB, N m s/rad (paper: none, 0).
    pub nominal_viscous_nm_s_per_rad: f64,
    /// Q-filter bandwidth, Hz (paper: 100).
    pub bandwidth_hz: f64,
    /// Q-filter order (paper: not given; first).
    pub order: QOrderSection,
}

/// Linear extended-state observer (LADRC-style).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EsoSection {
    /// Nominal inertia, kg m^2 (b0 = 1 / this).
    pub nominal_inertia_kg_m2: f64,
    /// Observer bandwidth (all three poles at -2 pi f), Hz.
    pub observer_bandwidth_hz: f64,
}

/// Gain structure of the open-loop observer's compensation `Gamma . E`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GammaTypeSection {
    /// Proportional only.
    P,
    /// Proportional and integral.
    Pi,
    /// Proportional, integral and derivative.
    Pid,
}

/// Sign of the adaptive law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AdaptationSignSection {
    /// `Gamma' = +eta (B^T P x_e) E`, which makes the Lyapunov terms cancel (this project).
    Corrected,
    /// The paper's printed `-eta ...` (Eq. 18), for comparison.
    Paper,
}

/// Which output the motor observer regulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObserverOutputSection {
    /// y = velocity: E = [w - w_n, int(w - w_n)] (the reading this project implements).
    Velocity,
    /// y = position: E = [th - th_n, int(th - th_n), ...] (for comparison).
    Position,
}

/// The adaptive open-loop observer for the motor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorObserverSection {
    /// Nominal inertia J_n, kg m^2 (paper: 2.747e-4).
    pub nominal_inertia_kg_m2: f64,
    /// Nominal viscous friction B_n, N m s/rad (paper: 2.7312e-4).
    pub nominal_viscous_nm_s_per_rad: f64,
    /// Lower row `[a21, a22]` of the target error dynamics A_k = [[0, 1], [a21, a22]],
    /// 1/s^2 and 1/s (paper: [-2, -10], i.e. k1 = 2, k2 = 10).
    pub a_k_lower_row: [f64; 2],
    /// Diagonal of Q in A_k^T P + P A_k = -Q (paper: [4, 4]).
    pub q_lyapunov_diag: [f64; 2],
    /// Gain structure (paper: pi).
    pub gamma_type: GammaTypeSection,
    /// Lower bounds, in the order [p, i, d] for the entries the type uses (paper: [10, 5]).
    pub gamma_min: Vec<f64>,
    /// Upper bounds (paper: [60, 40]).
    pub gamma_max: Vec<f64>,
    /// Initial gains (within the bounds).
    pub gamma_init: Vec<f64>,
    /// Adaptation rate eta (paper: 10).
    pub adaptation_rate: f64,
    /// Backstepping constant c1, 1/s (paper: 10).
    pub backstepping_c1_per_s: f64,
    /// Adapt the gains (false: the fixed-gain observer of Eq. 4 with `gamma_init`).
    pub adaptive: bool,
    /// Add the backstepping robust term u_rc.
    pub robust_term: bool,
    /// Sign of the adaptive law.
    pub adaptation_sign: AdaptationSignSection,
    /// Regulated output.
    pub output: ObserverOutputSection,
}

// ------------------------------------------------------------------------------------
// Circle experiment
// ------------------------------------------------------------------------------------

/// Compensation scheme of the circle experiment (paper Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum CircleScheme {
    /// The position/velocity cascade alone ("PI" in Table 3).
    #[serde(rename = "pi")]
    Pi,
    /// Cascade + LuGre friction compensation.
    #[serde(rename = "pi+friction")]
    PiFriction,
    /// Cascade + friction compensation + the adaptive open-loop observer.
    #[serde(rename = "pi+friction+proposed")]
    PiFrictionProposed,
    /// Cascade + friction compensation + a linear ESO per joint (baseline).
    #[serde(rename = "pi+friction+eso")]
    PiFrictionEso,
}

impl CircleScheme {
    /// The name used in configs and results.
    pub fn as_str(self) -> &'static str {
        match self {
            CircleScheme::Pi => "pi",
            CircleScheme::PiFriction => "pi+friction",
            CircleScheme::PiFrictionProposed => "pi+friction+proposed",
            CircleScheme::PiFrictionEso => "pi+friction+eso",
        }
    }
    /// True when the scheme uses friction compensation.
    pub fn uses_friction_comp(self) -> bool {
        !matches!(self, CircleScheme::Pi)
    }
}

/// Circle tracking with the two-link arm (paper Sec. 4.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CircleExperiment {
    /// Compensation scheme.
    pub scheme: CircleScheme,
    /// The reference circle.
    pub path: servolab_reference::CirclePath,
    /// The true arm and its drives.
    pub arm: ArmSection,
    /// External disturbance per joint, N m (joint side).
    pub disturbance: [DisturbanceSection; 2],
    /// The position/velocity cascade per joint.
    pub cascade: CascadeSection,
    /// LuGre friction compensation with the identified parameters (required by every
    /// scheme but `pi`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_comp: Option<FrictionCompSection>,
    /// Adaptive open-loop observer (required by `pi+friction+proposed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ArmObserverSection>,
    /// Linear ESO per joint (required by `pi+friction+eso`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eso: Option<ArmEsoSection>,
}

/// Linear ESO per joint of the arm; b0 = 1 / M_jj of the nominal arm at the start pose
/// (the same inertia the cascade is tuned against).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmEsoSection {
    /// Observer bandwidth (all three poles at -2 pi f), Hz.
    pub observer_bandwidth_hz: f64,
}

/// One link (paper Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkSection {
    /// Length, m.
    pub length_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Distance of the centre of mass from the joint, m.
    pub com_m: f64,
    /// Inertia about the centre of mass, kg m^2.
    pub inertia_kg_m2: f64,
}

/// LuGre parameters, motor side (paper Table 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LuGreSection {
    /// Bristle stiffness sigma0, N m/rad.
    pub sigma0_nm_per_rad: f64,
    /// Bristle damping sigma1, N m s/rad.
    pub sigma1_nm_s_per_rad: f64,
    /// Viscous friction sigma2, N m s/rad.
    pub sigma2_nm_s_per_rad: f64,
    /// Coulomb friction Fc, N m.
    pub coulomb_nm: f64,
    /// Stiction Fs, N m.
    pub stiction_nm: f64,
    /// Stribeck shape alpha in `exp(-alpha |v|)`, s/rad.
    pub stribeck_alpha_s_per_rad: f64,
}

/// The true arm and its drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// Link 1 (paper: 0.24 m, 2.35 kg, 0.1557 m, 0.01238 kg m^2).
    pub link1: LinkSection,
    /// Link 2 (paper: 0.16 m, 0.751 kg, 0.0981 m, 0.00187 kg m^2).
    pub link2: LinkSection,
    /// Gear ratio per joint, motor rad per joint rad.
    pub gear_ratio: [f64; 2],
    /// Rotor inertia per motor, kg m^2 (reflected to the joint as N^2 J).
    pub rotor_inertia_kg_m2: [f64; 2],
    /// True LuGre friction on each motor shaft.
    pub friction: [LuGreSection; 2],
    /// RK4 sub-steps per control tick.
    pub substeps: u32,
}

/// Position/velocity cascade per joint (tuned by bandwidths against the diagonal
/// inertia at the start pose).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CascadeSection {
    /// Position-loop bandwidth per joint, Hz (kp_pos = 2 pi f).
    pub position_bandwidth_hz: [f64; 2],
    /// Position-loop integral gain per joint, 1/s^2 (0 = P only).
    pub ki_pos_per_s2: [f64; 2],
    /// Velocity-loop bandwidth per joint, Hz (kp_vel = 2 pi f J).
    pub velocity_bandwidth_hz: [f64; 2],
    /// Cut-off of the encoder-difference velocity filter, Hz.
    pub velocity_filter_hz: f64,
    /// Limit of the velocity command per joint, rad/s.
    pub velocity_limit_rad_s: [f64; 2],
}

/// How the friction compensation is driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrictionModeSection {
    /// LuGre model driven by the desired velocity.
    FeedForward,
    /// LuGre model driven by the measured velocity.
    Observer,
}

/// LuGre friction compensation with identified parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrictionCompSection {
    /// Drive mode.
    pub mode: FrictionModeSection,
    /// Identified LuGre parameters per motor (paper Table 2).
    pub identified: [LuGreSection; 2],
}

/// The adaptive open-loop observer for the two joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmObserverSection {
    /// Per joint `[a21, a22]` = the diagonals of K1, K2 in A_k = [[0, I], [K1, K2]],
    /// 1/s^2 and 1/s (paper: [-0.5, -0.7]).
    pub a_k_lower_row: [f64; 2],
    /// Diagonal of the per-joint Q (paper: Q = 50 I, so [50, 50]).
    pub q_lyapunov_diag: [f64; 2],
    /// Gain structure (paper: pid).
    pub gamma_type: GammaTypeSection,
    /// Lower bounds per joint [p, i, d] (paper: [20, 6, 10] and [10, 5, 4]).
    pub gamma_min: [Vec<f64>; 2],
    /// Upper bounds per joint (paper: [60, 30, 50] and [50, 20, 40]).
    pub gamma_max: [Vec<f64>; 2],
    /// Initial gains per joint.
    pub gamma_init: [Vec<f64>; 2],
    /// Known command-path latency, ticks, by which the feedback output is delayed on its
    /// way into the nominal model (so the nominal arm sees the torque the real one gets).
    /// Optional; default 0 (the paper's structure). At most 16.
    #[serde(default)]
    pub nominal_input_delay_ticks: u32,
    /// Adaptation rate eta (paper: 100).
    pub adaptation_rate: f64,
    /// Backstepping constant c1, 1/s (paper: 0.3).
    pub backstepping_c1_per_s: f64,
    /// Adapt the gains.
    pub adaptive: bool,
    /// Add the robust term.
    pub robust_term: bool,
    /// Sign of the adaptive law.
    pub adaptation_sign: AdaptationSignSection,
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
        ConfigErrors(vec![ConfigError {
            file: file.to_string(),
            field: if path == "." { String::new() } else { path },
            problem: inner.message().to_string(),
            line_col: inner.span().map(|s| line_col(src, s.start)),
        }])
    })
}

/// Read and parse a config file.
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
    parse(&src, &file)
}

/// The JSON Schema of [`Config`], pretty-printed (what `servolab schema` prints).
pub fn json_schema() -> String {
    let schema = schemars::schema_for!(Config);
    let mut s = serde_json::to_string_pretty(&schema).unwrap_or_default();
    s.push('\n');
    s
}
