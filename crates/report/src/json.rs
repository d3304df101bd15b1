//! The serde types of the JSON files a reproduction writes (`results.json`,
//! `sweep.json`, `encoder_study.json`, `realism_study.json`) and its claims.

use serde::{Deserialize, Serialize};

use servolab::metrics::ContourMetrics;
use servolab::summary::{FaultJson, MetricsJson};

/// One entry of `results.json`: a bundled paper scenario and its metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultEntry {
    /// Scenario name (= the bundled config's file stem).
    pub scenario: String,
    /// "motor" or "circle".
    pub experiment: String,
    /// One of [`MOTOR_SCHEMES`](super::MOTOR_SCHEMES) or [`CIRCLE_SCHEMES`](super::CIRCLE_SCHEMES).
    pub scheme: String,
    /// Frequency of the sinusoidal disturbance, Hz (motor; `null` for the circle).
    pub disturbance_hz: Option<f64>,
    /// "completed", "faulted" or "interrupted" (as in `summary.json`).
    pub status: String,
    /// The run's folder, relative to `DIR`.
    pub dir: String,
    /// The config the run came from.
    pub config: String,
    /// The same object as the run's `summary.json` `metrics`.
    pub metrics: MetricsJson,
    /// Final adaptive gains per axis `[p, i, d]` (proposed schemes only).
    pub gains_final: Option<Vec<[f64; 3]>>,
}

/// One run of the other trajectories (`trajectories.json`): a bundled trajectory
/// beyond the paper with one scheme.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryEntry {
    /// The bundled config's name.
    pub scenario: String,
    /// The reference's kind (`path`, `joint_move`, `waypoints`, `gcode`, `chirp`, ...).
    pub reference: String,
    /// "arm" or "motor" (as in `summary.json`).
    pub experiment: String,
    /// The scheme of this run: the bundled one, or the baseline without its compensator.
    pub scheme: String,
    /// "completed", "faulted" or "interrupted".
    pub status: String,
    /// The run's folder, relative to `DIR`.
    pub dir: String,
    /// The config the run came from.
    pub config: String,
    /// The files the run wrote (as in `summary.json`).
    pub files: Vec<String>,
    /// The same object as the run's `summary.json` `metrics` (with per-segment figures).
    pub metrics: MetricsJson,
}

/// One point of the disturbance-frequency sweep (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Motor scheme.
    pub scheme: String,
    /// Disturbance frequency, Hz.
    pub disturbance_hz: f64,
    /// Run status.
    pub status: String,
    /// Velocity-error RMS from the true velocity, rad/s.
    pub rms_true_rad_s: f64,
    /// Velocity-error maximum from the true velocity, rad/s.
    pub max_true_rad_s: f64,
    /// Velocity-error RMS from the encoder estimate, rad/s.
    pub rms_encoder_rad_s: f64,
}

/// One run of the encoder-resolution study (`encoder_study.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncoderPoint {
    /// Motor scheme.
    pub scheme: String,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// One count per sample period as a velocity, rad/s (2 pi / counts x rate).
    pub velocity_quantum_rad_s: f64,
    /// Disturbance frequency, Hz.
    pub disturbance_hz: f64,
    /// Run status.
    pub status: String,
    /// The run's folder, relative to `DIR`.
    pub dir: String,
    /// The run's metrics.
    pub metrics: MetricsJson,
}

/// One circle run of the realism study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealismRun {
    /// Circle scheme (one of [`CIRCLE_SCHEMES`](super::CIRCLE_SCHEMES)).
    pub scheme: String,
    /// The bundled scenario the run was derived from.
    pub scenario: String,
    /// Run status: "completed" or "faulted" (a supervisor trip is reported, not hidden).
    pub status: String,
    /// The trip, when `status` is "faulted".
    pub fault: Option<FaultJson>,
    /// Contour error from the encoder-measured joints, um (what the rig measures).
    pub contour_error_um: Option<ContourMetrics>,
    /// Contour error from the true joint state, um (simulation only).
    pub contour_error_true_um: Option<ContourMetrics>,
    /// Largest following error per joint, rad (the supervisor's trip quantity).
    pub max_following_error_rad: Vec<f64>,
    /// Ticks with a saturated torque command.
    pub saturated_ticks: u64,
}

/// One condition of the realism study: the four circle schemes and the steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealismEntry {
    /// Identifier, see [`Realism::name`](super::Realism::name).
    pub condition: String,
    /// The config change, see [`Realism::change`](super::Realism::change).
    pub change: String,
    /// One run per circle scheme, in [`CIRCLE_SCHEMES`](super::CIRCLE_SCHEMES) order.
    pub runs: Vec<RealismRun>,
    /// Encoder contour RMS change PI -> PI + friction, percent (`null` if either faulted).
    pub friction_rms_change_percent: Option<f64>,
    /// Encoder contour RMS change PI + friction -> PI + friction + proposed, percent.
    pub proposed_rms_change_percent: Option<f64>,
    /// Encoder contour RMS change PI + friction -> PI + friction + ESO, percent.
    pub eso_rms_change_percent: Option<f64>,
}

/// `realism_study.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealismStudy {
    /// The paper's Table 3 RMS change PI -> PI + friction, percent.
    pub paper_friction_rms_change_percent: f64,
    /// The paper's Table 3 RMS change PI + friction -> PI + friction + proposed, percent.
    pub paper_proposed_rms_change_percent: f64,
    /// Every condition, the idealised baseline first.
    pub conditions: Vec<RealismEntry>,
}

/// Whether one of the paper's claims holds here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    /// The claim, in words.
    pub claim: String,
    /// The numbers behind the verdict.
    pub evidence: String,
    /// The verdict.
    pub holds: bool,
}
