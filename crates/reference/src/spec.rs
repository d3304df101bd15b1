//! The reference language of a config's `[reference.<kind>]` table: [`ReferenceSpec`], an
//! externally tagged enum over every reference (`[reference.path]`, `[reference.chirp]`,
//! the segments of a path likewise `{ line = { .. } }`), each a plain serde struct with its fields in
//! SI units (units in the names, unknown fields rejected), and [`ReferenceSpec::build`],
//! which checks every field and turns the spec into a running
//! [`servolab_loop::reference::Reference`]. Errors are [`SpecError`]s naming the spec's
//! own field (`segments[3]`, `points_rad[1]`, `velocity_m_s`) and, for files, the file and
//! the line; the runner puts the spec's place in the config in front (`reference.`).
//! Documented with examples in `docs/trajectories.md`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use servolab_control::scheme::SpecError;
use servolab_loop::reference::{Reference, SegmentOrigin};
use servolab_plant::{ArmParams, Elbow};

use crate::circle::{CirclePath, CircleTrajectory};
use crate::geometry::{Arc, Line, Primitive};
use crate::joint_move::{JointLimits, JointMove};
use crate::kinematics::ArmMap;
use crate::motor::{
    Interpolation, MotorMoves, MotorSignal, Quantity, Signal, Wave, schroeder_phases,
    setpoint_table,
};
use crate::path::{CartesianPath, Corners, PathSegment, PathSettings, PlanError};
use crate::profile::{Profile, ProfileLimits, ProfileShape};
use crate::setpoint::VelocitySetpoint;
use crate::spline::SplineOrder;
use crate::waypoints::{FeedLaw, Space, WaypointPath, read_table};

/// The mechanism a reference drives, and what it needs of it.
// Built once per run and passed by reference: the size of the arm variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceRig {
    /// One motor on axis 0.
    Motor,
    /// The two-link arm: its kinematics (the true arm's link lengths) and the elbow
    /// Cartesian references map through unless their spec names one.
    Arm {
        /// The arm.
        arm: ArmParams,
        /// The inverse-kinematics branch.
        elbow: Elbow,
    },
}

/// Everything a reference needs from outside its spec to be built.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceContext {
    /// The mechanism.
    pub rig: ReferenceRig,
    /// Sample period of the loop, s (integral tables of motor signals use it).
    pub period_s: f64,
    /// Directory relative file paths (`file = ...`) are resolved against: the config
    /// file's directory.
    pub base_dir: PathBuf,
    /// In-memory files, `(path as the spec writes it, contents)`, looked up before the
    /// file system: a bundled scenario embeds its data (`include_str!`) and runs from
    /// anywhere.
    pub files: Vec<(String, String)>,
}

fn default_tangent_tolerance_rad() -> f64 {
    1e-3
}
fn default_arc_tolerance_m() -> f64 {
    1e-6
}
fn default_revolutions() -> f64 {
    1.0
}

/// Direction of an arc or circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Counter-clockwise (positive angles, G3).
    Ccw,
    /// Clockwise (G2).
    Cw,
}

/// A straight line to `to_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct LineSpec {
    /// End point, m.
    pub to_m: [f64; 2],
    /// Speed limit on this segment, m/s (default: the profile's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<f64>,
}

/// A circular arc to `to_m`, by its centre or its radius.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ArcSpec {
    /// End point, m.
    pub to_m: [f64; 2],
    /// Direction of travel.
    pub direction: Direction,
    /// Centre, m (centre form; the end point must be on the circle through the start
    /// within `arc_tolerance_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre_m: Option<[f64; 2]>,
    /// Radius, m (radius form): `> 0` the arc of at most half a turn, `< 0` the longer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// Speed limit on this segment, m/s (default: the profile's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<f64>,
}

/// A full circle from the current point around `centre_m`, back to the current point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct CircleSegmentSpec {
    /// Centre, m.
    pub centre_m: [f64; 2],
    /// Direction of travel.
    pub direction: Direction,
    /// Turns (default 1; a fraction ends part-way round).
    #[serde(default = "default_revolutions")]
    pub revolutions: f64,
    /// Speed limit on this segment, m/s (default: the profile's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<f64>,
}

/// One segment of a path, named by its kind: `{ line = { .. } }`, `{ arc = { .. } }`
/// or `{ circle = { .. } }` (externally tagged, as every part of a config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum SegmentSpec {
    /// A straight line.
    Line(LineSpec),
    /// A circular arc.
    Arc(ArcSpec),
    /// A full circle.
    Circle(CircleSegmentSpec),
}

impl SegmentSpec {
    /// The kind of segment (the name of its table): `line`, `arc` or `circle`.
    pub fn kind(&self) -> &'static str {
        match self {
            SegmentSpec::Line(_) => "line",
            SegmentSpec::Arc(_) => "arc",
            SegmentSpec::Circle(_) => "circle",
        }
    }
}

/// A Cartesian tool path of lines and arcs, traversed with a profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// Start point (the tool is placed there before the run), m.
    pub start_m: [f64; 2],
    /// The segments, in order, each from the end of the previous one.
    pub segments: Vec<SegmentSpec>,
    /// Inverse-kinematics branch (default: the experiment's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elbow: Option<Elbow>,
    /// Profile shape (`trapezoidal` or `s_curve`).
    #[serde(default)]
    pub profile: ProfileShape,
    /// Speed limit along the path, m/s.
    pub velocity_m_s: f64,
    /// Acceleration limit along the path (and centripetal on arcs), m/s^2.
    pub acceleration_m_s2: f64,
    /// Jerk limit, m/s^3 (required by `s_curve`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_m_s3: Option<f64>,
    /// Corners: `exact_stop` or `blend`.
    #[serde(default)]
    pub corners: Corners,
    /// Rest at each exact stop, s.
    #[serde(default)]
    pub dwell_s: f64,
    /// A join turning by at most this much is tangent (no corner), rad.
    #[serde(default = "default_tangent_tolerance_rad")]
    pub tangent_tolerance_rad: f64,
    /// How far a centre-form arc's end may be off its circle, m.
    #[serde(default = "default_arc_tolerance_m")]
    pub arc_tolerance_m: f64,
}

/// Joint-space point-to-point moves through `points_rad`, all joints arriving together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct JointMoveSpec {
    /// Joint angles `[q1, q2]` of each point, rad; the first is the start.
    pub points_rad: Vec<[f64; 2]>,
    /// Profile shape.
    #[serde(default)]
    pub profile: ProfileShape,
    /// Velocity limit per joint, rad/s.
    pub velocity_rad_s: [f64; 2],
    /// Acceleration limit per joint, rad/s^2.
    pub acceleration_rad_s2: [f64; 2],
    /// Jerk limit per joint, rad/s^3 (required by `s_curve`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_rad_s3: Option<[f64; 2]>,
    /// Rest at each intermediate point, s.
    #[serde(default)]
    pub dwell_s: f64,
}

/// Waypoints from a CSV file, interpolated by a spline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct WaypointsSpec {
    /// The CSV file (relative to the config's directory).
    pub file: String,
    /// `cubic` or `quintic`.
    #[serde(default)]
    pub interpolation: SplineOrder,
    /// Inverse-kinematics branch for Cartesian files (default: the experiment's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elbow: Option<Elbow>,
    /// Profile shape of a feed-rate file.
    #[serde(default)]
    pub profile: ProfileShape,
    /// Feed of a Cartesian file without time stamps, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feed_m_s: Option<f64>,
    /// Acceleration limit of a Cartesian feed-rate file, m/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration_m_s2: Option<f64>,
    /// Jerk limit of a Cartesian feed-rate file (`s_curve`), m/s^3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_m_s3: Option<f64>,
    /// Feed of a joint file without time stamps, rad/s of joint-space chord.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feed_rad_s: Option<f64>,
    /// Acceleration limit of a joint feed-rate file, rad/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration_rad_s2: Option<f64>,
    /// Jerk limit of a joint feed-rate file (`s_curve`), rad/s^3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_rad_s3: Option<f64>,
}

/// A G-code program (the subset of [`crate::gcode`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct GcodeSpec {
    /// The program file (relative to the config's directory).
    pub file: String,
    /// Program zero `X0 Y0` in the arm's base frame, m.
    pub origin_m: [f64; 2],
    /// Where the tool is before the first move, m (default: `origin_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_m: Option<[f64; 2]>,
    /// Inverse-kinematics branch (default: the experiment's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elbow: Option<Elbow>,
    /// Profile shape.
    #[serde(default)]
    pub profile: ProfileShape,
    /// Speed limit (a larger `F` is clamped to it), m/s.
    pub velocity_m_s: f64,
    /// Speed of `G0` rapids, m/s (default: `velocity_m_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rapid_m_s: Option<f64>,
    /// Acceleration limit, m/s^2.
    pub acceleration_m_s2: f64,
    /// Jerk limit, m/s^3 (required by `s_curve`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_m_s3: Option<f64>,
    /// Corners: `exact_stop` or `blend`.
    #[serde(default)]
    pub corners: Corners,
    /// Rest at each exact stop, s.
    #[serde(default)]
    pub dwell_s: f64,
    /// A join turning by at most this much is tangent, rad.
    #[serde(default = "default_tangent_tolerance_rad")]
    pub tangent_tolerance_rad: f64,
    /// How far a centre-form arc's end may be off its circle, m.
    #[serde(default = "default_arc_tolerance_m")]
    pub arc_tolerance_m: f64,
}

/// The motor's velocity set-point with a smooth ramp (the paper's motor experiment).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct VelocitySetpointSpec {
    /// Set-point, rad/s.
    pub velocity_rad_s: f64,
    /// Smooth ramp from zero, s (0: a step).
    pub ramp_s: f64,
}

/// A step at `at_s`, in position or in velocity (give exactly one amplitude).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    /// Time of the step, s.
    #[serde(default)]
    pub at_s: f64,
    /// A position step (relative to the start), rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad: Option<f64>,
    /// A velocity step, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad_s: Option<f64>,
}

/// A ramp from `at_s`, held after `duration_s` (give exactly one slope).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct RampSpec {
    /// Start, s.
    #[serde(default)]
    pub at_s: f64,
    /// A position ramp (constant velocity), rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slope_rad_s: Option<f64>,
    /// A velocity ramp (constant acceleration), rad/s^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slope_rad_s2: Option<f64>,
    /// Duration of the ramp, s (default: for ever).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// A sine in position or velocity (give the amplitude, and an offset if any, in one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SineSpec {
    /// Amplitude of a position sine, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad: Option<f64>,
    /// Amplitude of a velocity sine, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad_s: Option<f64>,
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Phase at `at_s`, rad.
    #[serde(default)]
    pub phase_rad: f64,
    /// Offset of a position sine, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad: Option<f64>,
    /// Offset of a velocity sine, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad_s: Option<f64>,
    /// Start, s.
    #[serde(default)]
    pub at_s: f64,
    /// Duration, s (default: for ever; required with `fade_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Smooth fade in and out, s.
    #[serde(default)]
    pub fade_s: f64,
}

/// How a chirp sweeps its frequency.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Sweep {
    /// Frequency linear in time.
    #[default]
    Linear,
    /// Frequency exponential in time (equal time per octave).
    Exponential,
}

/// A swept sine from `start_frequency_hz` to `end_frequency_hz` over `duration_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ChirpSpec {
    /// Amplitude of a position chirp, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad: Option<f64>,
    /// Amplitude of a velocity chirp, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude_rad_s: Option<f64>,
    /// Frequency at the start, Hz.
    pub start_frequency_hz: f64,
    /// Frequency at the end, Hz.
    pub end_frequency_hz: f64,
    /// Duration of the sweep, s.
    pub duration_s: f64,
    /// `linear` or `exponential`.
    #[serde(default)]
    pub sweep: Sweep,
    /// Offset of a position chirp, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad: Option<f64>,
    /// Offset of a velocity chirp, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad_s: Option<f64>,
    /// Start, s.
    #[serde(default)]
    pub at_s: f64,
    /// Smooth fade in and out, s.
    #[serde(default)]
    pub fade_s: f64,
}

/// A sum of sines (give the amplitudes, and an offset if any, in one quantity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct MultiSineSpec {
    /// Amplitudes of a position multi-sine, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitudes_rad: Option<Vec<f64>>,
    /// Amplitudes of a velocity multi-sine, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitudes_rad_s: Option<Vec<f64>>,
    /// Frequencies, Hz (one per amplitude).
    pub frequencies_hz: Vec<f64>,
    /// Phases, rad (default: Schroeder phases, a low crest factor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phases_rad: Option<Vec<f64>>,
    /// Offset of a position multi-sine, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad: Option<f64>,
    /// Offset of a velocity multi-sine, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_rad_s: Option<f64>,
    /// Start, s.
    #[serde(default)]
    pub at_s: f64,
    /// Duration, s (default: for ever; required with `fade_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// Smooth fade in and out, s.
    #[serde(default)]
    pub fade_s: f64,
}

/// Position moves of the motor to each target in turn (relative to the start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct PositionMoveSpec {
    /// Targets relative to the start position, rad.
    pub targets_rad: Vec<f64>,
    /// Profile shape.
    #[serde(default)]
    pub profile: ProfileShape,
    /// Velocity limit, rad/s.
    pub velocity_rad_s: f64,
    /// Acceleration limit, rad/s^2.
    pub acceleration_rad_s2: f64,
    /// Jerk limit, rad/s^3 (required by `s_curve`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_rad_s3: Option<f64>,
    /// Rest between moves, s.
    #[serde(default)]
    pub dwell_s: f64,
}

/// Time-stamped set-points for the motor from a CSV file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SetpointFileSpec {
    /// The CSV file (relative to the config's directory): `t_s` (or `t_ms`) and one of
    /// `position_rad`, `position_deg`, `velocity_rad_s`, `velocity_rpm`.
    pub file: String,
    /// `hold`, `linear` or `cubic`.
    #[serde(default)]
    pub interpolation: Interpolation,
}

/// A reference, as a config gives it: one table named after its kind
/// (`[reference.circle]`, `[reference.path]`, `[reference.chirp]`, ...), externally
/// tagged like every part of a config, so that serde's errors keep the field path and
/// the line inside the part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum ReferenceSpec {
    /// The arm's circle with smooth start and stop (the paper's experiment).
    Circle(CirclePath),
    /// A Cartesian path of lines, arcs and circles with a profile.
    Path(PathSpec),
    /// Joint-space point-to-point moves.
    JointMove(JointMoveSpec),
    /// Waypoints from a CSV file.
    Waypoints(WaypointsSpec),
    /// A G-code program.
    Gcode(GcodeSpec),
    /// The motor's velocity set-point with a ramp (the paper's experiment).
    VelocitySetpoint(VelocitySetpointSpec),
    /// A motor step.
    Step(StepSpec),
    /// A motor ramp.
    Ramp(RampSpec),
    /// A motor sine.
    Sine(SineSpec),
    /// A motor chirp.
    Chirp(ChirpSpec),
    /// A motor multi-sine.
    MultiSine(MultiSineSpec),
    /// Motor position moves.
    PositionMove(PositionMoveSpec),
    /// Motor set-points from a CSV file.
    SetpointFile(SetpointFileSpec),
}

/// Every kind (the name of its table), in the order of [`ReferenceSpec`].
pub const REFERENCE_KINDS: &[&str] = &[
    "circle",
    "path",
    "joint_move",
    "waypoints",
    "gcode",
    "velocity_setpoint",
    "step",
    "ramp",
    "sine",
    "chirp",
    "multi_sine",
    "position_move",
    "setpoint_file",
];

/// Collects field errors.
#[derive(Default)]
struct Check(Vec<SpecError>);

impl Check {
    fn err(&mut self, field: impl Into<String>, problem: impl Into<String>) {
        self.0.push(SpecError::new(field, problem));
    }
    fn finite(&mut self, field: &str, v: f64) -> bool {
        let ok = v.is_finite();
        if !ok {
            self.err(field, format!("must be finite, got {v}"));
        }
        ok
    }
    fn positive(&mut self, field: &str, v: f64) -> bool {
        let ok = v.is_finite() && v > 0.0;
        if !ok {
            self.err(field, format!("must be finite and > 0, got {v}"));
        }
        ok
    }
    fn non_negative(&mut self, field: &str, v: f64) -> bool {
        let ok = v.is_finite() && v >= 0.0;
        if !ok {
            self.err(field, format!("must be finite and >= 0, got {v}"));
        }
        ok
    }
    fn point(&mut self, field: &str, p: [f64; 2]) -> bool {
        let a = self.finite(&format!("{field}[0]"), p[0]);
        let b = self.finite(&format!("{field}[1]"), p[1]);
        a && b
    }
    fn result<T>(
        self,
        value: impl FnOnce() -> Result<T, Vec<SpecError>>,
    ) -> Result<T, Vec<SpecError>> {
        if self.0.is_empty() {
            value()
        } else {
            Err(self.0)
        }
    }
}

/// Exactly one of a position and a velocity field: the quantity and the value.
fn one_of<T: Clone>(
    c: &mut Check,
    pos_field: &str,
    pos: &Option<T>,
    vel_field: &str,
    vel: &Option<T>,
) -> Option<(Quantity, T)> {
    match (pos, vel) {
        (Some(p), None) => Some((Quantity::Position, p.clone())),
        (None, Some(v)) => Some((Quantity::Velocity, v.clone())),
        (Some(_), Some(_)) => {
            c.err(
                pos_field,
                format!("give `{pos_field}` or `{vel_field}`, not both"),
            );
            None
        }
        (None, None) => {
            c.err(
                pos_field,
                format!(
                    "give `{pos_field}` (a position signal) or `{vel_field}` (a velocity signal)"
                ),
            );
            None
        }
    }
}

/// The offset in the signal's quantity (a mismatch is an error).
fn offset(
    c: &mut Check,
    q: Quantity,
    pos: Option<f64>,
    vel: Option<f64>,
    pos_field: &str,
    vel_field: &str,
) -> f64 {
    match (q, pos, vel) {
        (_, None, None) => 0.0,
        (Quantity::Position, Some(v), None) => v,
        (Quantity::Velocity, None, Some(v)) => v,
        (Quantity::Position, _, Some(_)) => {
            c.err(vel_field, format!("a position signal takes `{pos_field}`"));
            0.0
        }
        _ => {
            c.err(pos_field, format!("a velocity signal takes `{vel_field}`"));
            0.0
        }
    }
}

fn read_file(ctx: &ReferenceContext, file: &str) -> Result<(PathBuf, String), Vec<SpecError>> {
    if let Some((name, text)) = ctx.files.iter().find(|(name, _)| name == file) {
        return Ok((PathBuf::from(name), text.clone()));
    }
    let path = ctx.base_dir.join(file);
    std::fs::read_to_string(&path)
        .map(|t| (path.clone(), t))
        .map_err(|e| {
            vec![SpecError::new(
                "file",
                format!("cannot read `{}`: {e}", path.display()),
            )]
        })
}

fn plan_errors(
    e: Vec<PlanError>,
    segment_field: impl Fn(usize) -> (String, String),
    limit_field: impl Fn(&str) -> String,
) -> Vec<SpecError> {
    e.into_iter()
        .map(|e| match e.segment {
            Some(i) => {
                let (field, prefix) = segment_field(i);
                SpecError::new(field, format!("{prefix}{}", e.problem))
            }
            None if !e.field.is_empty() => SpecError::new(limit_field(e.field), e.problem),
            None => SpecError::new("", e.problem),
        })
        .collect()
}

impl ReferenceSpec {
    /// The registry name of this reference (the name of its table).
    pub fn kind(&self) -> &'static str {
        match self {
            ReferenceSpec::Circle(_) => "circle",
            ReferenceSpec::Path(_) => "path",
            ReferenceSpec::JointMove(_) => "joint_move",
            ReferenceSpec::Waypoints(_) => "waypoints",
            ReferenceSpec::Gcode(_) => "gcode",
            ReferenceSpec::VelocitySetpoint(_) => "velocity_setpoint",
            ReferenceSpec::Step(_) => "step",
            ReferenceSpec::Ramp(_) => "ramp",
            ReferenceSpec::Sine(_) => "sine",
            ReferenceSpec::Chirp(_) => "chirp",
            ReferenceSpec::MultiSine(_) => "multi_sine",
            ReferenceSpec::PositionMove(_) => "position_move",
            ReferenceSpec::SetpointFile(_) => "setpoint_file",
        }
    }

    /// Whether the reference drives the arm (else the motor).
    pub fn is_arm(&self) -> bool {
        matches!(
            self,
            ReferenceSpec::Circle(_)
                | ReferenceSpec::Path(_)
                | ReferenceSpec::JointMove(_)
                | ReferenceSpec::Waypoints(_)
                | ReferenceSpec::Gcode(_)
        )
    }

    /// Check every field and build the reference for `ctx` (files are read, programs
    /// interpreted and paths planned here, once). Errors name the spec's fields and,
    /// for files, the line.
    pub fn build(&self, ctx: &ReferenceContext) -> Result<Box<dyn Reference>, Vec<SpecError>> {
        let arm = match (self.is_arm(), ctx.rig) {
            (true, ReferenceRig::Arm { arm, elbow }) => Some((arm, elbow)),
            (false, ReferenceRig::Motor) => None,
            (true, ReferenceRig::Motor) => {
                return Err(vec![SpecError::new(
                    "",
                    format!(
                        "`{}` is a reference for the arm; this experiment drives the motor",
                        self.kind()
                    ),
                )]);
            }
            (false, ReferenceRig::Arm { .. }) => {
                return Err(vec![SpecError::new(
                    "",
                    format!(
                        "`{}` is a reference for the motor; this experiment drives the arm",
                        self.kind()
                    ),
                )]);
            }
        };
        if !(ctx.period_s.is_finite() && ctx.period_s > 0.0) {
            return Err(vec![SpecError::new(
                "",
                format!("the sample period {} s must be > 0", ctx.period_s),
            )]);
        }
        match (self, arm) {
            (ReferenceSpec::Circle(p), Some((arm, _))) => build_circle(p, arm),
            (ReferenceSpec::Path(p), Some((arm, elbow))) => build_path(p, arm, elbow),
            (ReferenceSpec::JointMove(p), Some((arm, elbow))) => build_joint_move(p, arm, elbow),
            (ReferenceSpec::Waypoints(p), Some((arm, elbow))) => {
                build_waypoints(p, arm, elbow, ctx)
            }
            (ReferenceSpec::Gcode(p), Some((arm, elbow))) => build_gcode(p, arm, elbow, ctx),
            (ReferenceSpec::VelocitySetpoint(p), None) => {
                let mut c = Check::default();
                c.finite("velocity_rad_s", p.velocity_rad_s);
                c.non_negative("ramp_s", p.ramp_s);
                c.result(|| {
                    Ok(Box::new(VelocitySetpoint::new(p.velocity_rad_s, p.ramp_s))
                        as Box<dyn Reference>)
                })
            }
            (ReferenceSpec::Step(p), None) => {
                let mut c = Check::default();
                c.non_negative("at_s", p.at_s);
                let q = one_of(
                    &mut c,
                    "amplitude_rad",
                    &p.amplitude_rad,
                    "amplitude_rad_s",
                    &p.amplitude_rad_s,
                );
                if let Some((qq, a)) = q {
                    c.finite(
                        if qq == Quantity::Position {
                            "amplitude_rad"
                        } else {
                            "amplitude_rad_s"
                        },
                        a,
                    );
                }
                c.result(|| {
                    let (q, amplitude) = q.unwrap_or((Quantity::Position, 0.0));
                    motor(
                        q,
                        Signal::Step {
                            at_s: p.at_s,
                            amplitude,
                        },
                        ctx.period_s,
                    )
                })
            }
            (ReferenceSpec::Ramp(p), None) => {
                let mut c = Check::default();
                c.non_negative("at_s", p.at_s);
                let q = one_of(
                    &mut c,
                    "slope_rad_s",
                    &p.slope_rad_s,
                    "slope_rad_s2",
                    &p.slope_rad_s2,
                );
                if let Some((qq, s)) = q {
                    c.finite(
                        if qq == Quantity::Position {
                            "slope_rad_s"
                        } else {
                            "slope_rad_s2"
                        },
                        s,
                    );
                }
                let duration_s = p.duration_s.unwrap_or(f64::INFINITY);
                if p.duration_s.is_some() {
                    c.positive("duration_s", duration_s);
                }
                c.result(|| {
                    let (q, slope) = q.unwrap_or((Quantity::Position, 0.0));
                    motor(
                        q,
                        Signal::Ramp {
                            at_s: p.at_s,
                            slope,
                            duration_s,
                        },
                        ctx.period_s,
                    )
                })
            }
            (ReferenceSpec::Sine(p), None) => {
                let mut c = Check::default();
                let q = one_of(
                    &mut c,
                    "amplitude_rad",
                    &p.amplitude_rad,
                    "amplitude_rad_s",
                    &p.amplitude_rad_s,
                );
                let (q, amplitude) = q.unwrap_or((Quantity::Position, 0.0));
                let off = offset(
                    &mut c,
                    q,
                    p.offset_rad,
                    p.offset_rad_s,
                    "offset_rad",
                    "offset_rad_s",
                );
                c.finite("amplitude", amplitude);
                c.positive("frequency_hz", p.frequency_hz);
                c.finite("phase_rad", p.phase_rad);
                c.finite("offset", off);
                let duration_s = window(&mut c, p.at_s, p.duration_s, p.fade_s);
                c.result(|| {
                    let wave = Wave::Sine {
                        amplitude,
                        frequency_hz: p.frequency_hz,
                        phase_rad: p.phase_rad,
                    };
                    motor(
                        q,
                        Signal::Window {
                            at_s: p.at_s,
                            duration_s,
                            fade_s: p.fade_s,
                            offset: off,
                            wave,
                        },
                        ctx.period_s,
                    )
                })
            }
            (ReferenceSpec::Chirp(p), None) => {
                let mut c = Check::default();
                let q = one_of(
                    &mut c,
                    "amplitude_rad",
                    &p.amplitude_rad,
                    "amplitude_rad_s",
                    &p.amplitude_rad_s,
                );
                let (q, amplitude) = q.unwrap_or((Quantity::Position, 0.0));
                let off = offset(
                    &mut c,
                    q,
                    p.offset_rad,
                    p.offset_rad_s,
                    "offset_rad",
                    "offset_rad_s",
                );
                c.finite("amplitude", amplitude);
                c.finite("offset", off);
                c.positive("start_frequency_hz", p.start_frequency_hz);
                c.positive("end_frequency_hz", p.end_frequency_hz);
                let duration_s = window(&mut c, p.at_s, Some(p.duration_s), p.fade_s);
                c.result(|| {
                    let wave = Wave::Chirp {
                        amplitude,
                        start_hz: p.start_frequency_hz,
                        end_hz: p.end_frequency_hz,
                        exponential: p.sweep == Sweep::Exponential,
                    };
                    motor(
                        q,
                        Signal::Window {
                            at_s: p.at_s,
                            duration_s,
                            fade_s: p.fade_s,
                            offset: off,
                            wave,
                        },
                        ctx.period_s,
                    )
                })
            }
            (ReferenceSpec::MultiSine(p), None) => {
                let mut c = Check::default();
                let q = one_of(
                    &mut c,
                    "amplitudes_rad",
                    &p.amplitudes_rad,
                    "amplitudes_rad_s",
                    &p.amplitudes_rad_s,
                );
                let (q, amplitudes) = q.unwrap_or((Quantity::Position, Vec::new()));
                let amp_field = if q == Quantity::Position {
                    "amplitudes_rad"
                } else {
                    "amplitudes_rad_s"
                };
                let off = offset(
                    &mut c,
                    q,
                    p.offset_rad,
                    p.offset_rad_s,
                    "offset_rad",
                    "offset_rad_s",
                );
                let n = p.frequencies_hz.len();
                if n == 0 {
                    c.err("frequencies_hz", "needs at least one frequency");
                }
                if amplitudes.len() != n && c.0.is_empty() {
                    c.err(
                        amp_field,
                        format!(
                            "needs one amplitude per frequency ({n}), got {}",
                            amplitudes.len()
                        ),
                    );
                }
                for (k, a) in amplitudes.iter().enumerate() {
                    c.finite(&format!("{amp_field}[{k}]"), *a);
                }
                for (k, f) in p.frequencies_hz.iter().enumerate() {
                    c.positive(&format!("frequencies_hz[{k}]"), *f);
                }
                let phases = match &p.phases_rad {
                    Some(ph) => {
                        if ph.len() != n {
                            c.err(
                                "phases_rad",
                                format!("needs one phase per frequency ({n}), got {}", ph.len()),
                            );
                        }
                        for (k, v) in ph.iter().enumerate() {
                            c.finite(&format!("phases_rad[{k}]"), *v);
                        }
                        ph.clone()
                    }
                    None => schroeder_phases(n),
                };
                c.finite("offset", off);
                let duration_s = window(&mut c, p.at_s, p.duration_s, p.fade_s);
                c.result(|| {
                    let wave = Wave::Multi {
                        amplitudes,
                        frequencies_hz: p.frequencies_hz.clone(),
                        phases_rad: phases,
                    };
                    motor(
                        q,
                        Signal::Window {
                            at_s: p.at_s,
                            duration_s,
                            fade_s: p.fade_s,
                            offset: off,
                            wave,
                        },
                        ctx.period_s,
                    )
                })
            }
            (ReferenceSpec::PositionMove(p), None) => build_position_move(p),
            (ReferenceSpec::SetpointFile(p), None) => build_setpoint_file(p, ctx),
            // the rig was matched above
            _ => Err(vec![SpecError::new("", "does not fit the experiment")]),
        }
    }
}

fn motor(q: Quantity, s: Signal, period_s: f64) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    MotorSignal::new(q, s, period_s, vec![])
        .map(|r| Box::new(r) as Box<dyn Reference>)
        .map_err(|e| vec![SpecError::new("duration_s", e)])
}

/// Check a signal window; the duration (`INFINITY` when open).
fn window(c: &mut Check, at_s: f64, duration_s: Option<f64>, fade_s: f64) -> f64 {
    c.non_negative("at_s", at_s);
    c.non_negative("fade_s", fade_s);
    match duration_s {
        None => {
            if fade_s > 0.0 {
                c.err(
                    "duration_s",
                    "a fade needs a finite duration (the fade-out ends it)",
                );
            }
            f64::INFINITY
        }
        Some(d) => {
            if c.positive("duration_s", d) && 2.0 * fade_s > d {
                c.err(
                    "fade_s",
                    format!("fades in and out ({fade_s} s each) longer than the duration {d} s"),
                );
            }
            d
        }
    }
}

fn profile_limits(
    c: &mut Check,
    shape: ProfileShape,
    (vf, v): (&str, f64),
    (af, a): (&str, f64),
    (jf, j): (&str, Option<f64>),
) -> ProfileLimits {
    c.positive(vf, v);
    c.positive(af, a);
    let jerk = match (shape, j) {
        (ProfileShape::SCurve, None) => {
            c.err(jf, "the s_curve profile needs a jerk limit");
            f64::NAN
        }
        (ProfileShape::SCurve, Some(j)) => {
            c.positive(jf, j);
            j
        }
        (ProfileShape::Trapezoidal, j) => j.unwrap_or(f64::INFINITY),
    };
    ProfileLimits {
        velocity_per_s: v,
        acceleration_per_s2: a,
        jerk_per_s3: jerk,
    }
}

fn build_circle(p: &CirclePath, arm: ArmParams) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let mut c = Check::default();
    c.point("centre_m", p.centre_m);
    c.positive("radius_m", p.radius_m);
    c.positive("period_s", p.period_s);
    c.non_negative("revolutions", p.revolutions);
    c.non_negative("ramp_s", p.ramp_s);
    c.finite("start_angle_rad", p.start_angle_rad);
    c.result(|| Ok(Box::new(CircleTrajectory::new(arm, p)) as Box<dyn Reference>))
}

/// Cartesian path settings from the common fields of `path` and `gcode`.
#[allow(clippy::too_many_arguments)]
fn settings(
    c: &mut Check,
    shape: ProfileShape,
    velocity_m_s: f64,
    acceleration_m_s2: f64,
    jerk_m_s3: Option<f64>,
    corners: Corners,
    dwell_s: f64,
    tangent_tolerance_rad: f64,
    arc_tolerance_m: f64,
) -> PathSettings {
    let limits = profile_limits(
        c,
        shape,
        ("velocity_m_s", velocity_m_s),
        ("acceleration_m_s2", acceleration_m_s2),
        ("jerk_m_s3", jerk_m_s3),
    );
    c.non_negative("dwell_s", dwell_s);
    c.non_negative("tangent_tolerance_rad", tangent_tolerance_rad);
    c.non_negative("arc_tolerance_m", arc_tolerance_m);
    PathSettings {
        shape,
        limits,
        corners,
        dwell_s,
        tangent_tolerance_rad,
    }
}

fn limit_field_m(f: &str) -> String {
    match f {
        "velocity" => "velocity_m_s".into(),
        "acceleration" => "acceleration_m_s2".into(),
        "jerk" => "jerk_m_s3".into(),
        other => other.into(),
    }
}

fn build_path(
    p: &PathSpec,
    arm: ArmParams,
    elbow: Elbow,
) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let mut c = Check::default();
    let st = settings(
        &mut c,
        p.profile,
        p.velocity_m_s,
        p.acceleration_m_s2,
        p.jerk_m_s3,
        p.corners,
        p.dwell_s,
        p.tangent_tolerance_rad,
        p.arc_tolerance_m,
    );
    c.point("start_m", p.start_m);
    if p.segments.is_empty() {
        c.err("segments", "the path needs at least one segment");
    }
    let mut segs = Vec::with_capacity(p.segments.len());
    let mut pos = p.start_m;
    for (i, s) in p.segments.iter().enumerate() {
        let f = format!("segments[{i}]");
        // the fields of a segment live under its kind's table: `segments[2].arc.to_m`
        let fk = format!("{f}.{}", s.kind());
        let (prim, v, what) = match s {
            SegmentSpec::Line(l) => {
                if !c.point(&format!("{fk}.to_m"), l.to_m) {
                    continue;
                }
                match Line::new(pos, l.to_m) {
                    Some(line) => (
                        Primitive::Line(line),
                        l.velocity_m_s,
                        format!("line to {:?} m", l.to_m),
                    ),
                    None => {
                        c.err(
                            format!("{fk}.to_m"),
                            "ends where it starts (a line of zero length)",
                        );
                        continue;
                    }
                }
            }
            SegmentSpec::Arc(a) => {
                if !c.point(&format!("{fk}.to_m"), a.to_m) {
                    continue;
                }
                let ccw = a.direction == Direction::Ccw;
                let r = match (a.centre_m, a.radius_m) {
                    (Some(cm), None) => {
                        if !c.point(&format!("{fk}.centre_m"), cm) {
                            continue;
                        }
                        Arc::from_centre(pos, a.to_m, cm, ccw, p.arc_tolerance_m)
                    }
                    (None, Some(r)) => Arc::from_radius(pos, a.to_m, r, ccw, p.arc_tolerance_m),
                    _ => {
                        c.err(&f, "an arc needs exactly one of `centre_m` (centre form) and `radius_m` (radius form)");
                        continue;
                    }
                };
                match r {
                    Ok(arc) => (
                        Primitive::Arc(arc),
                        a.velocity_m_s,
                        format!("arc to {:?} m", a.to_m),
                    ),
                    Err(e) => {
                        c.err(&f, e.0);
                        continue;
                    }
                }
            }
            SegmentSpec::Circle(ci) => {
                if !c.point(&format!("{fk}.centre_m"), ci.centre_m) {
                    continue;
                }
                match Arc::circle(
                    pos,
                    ci.centre_m,
                    ci.direction == Direction::Ccw,
                    ci.revolutions,
                ) {
                    Ok(arc) => (
                        Primitive::Arc(arc),
                        ci.velocity_m_s,
                        format!("circle around {:?} m", ci.centre_m),
                    ),
                    Err(e) => {
                        c.err(&f, e.0);
                        continue;
                    }
                }
            }
        };
        if let Some(v) = v {
            c.positive(&format!("{fk}.velocity_m_s"), v);
        }
        pos = prim.to_m();
        segs.push(PathSegment {
            prim,
            speed_limit_m_s: v.unwrap_or(f64::INFINITY),
            origin: SegmentOrigin {
                field: f,
                line: None,
                what,
            },
        });
    }
    let map = ArmMap {
        arm,
        elbow: p.elbow.unwrap_or(elbow),
    };
    c.result(|| {
        let fields: Vec<String> = segs.iter().map(|s| s.origin.field.clone()).collect();
        CartesianPath::plan(map, segs, st)
            .map(|r| Box::new(r) as Box<dyn Reference>)
            .map_err(|e| plan_errors(e, |i| (fields[i].clone(), String::new()), limit_field_m))
    })
}

fn build_joint_move(
    p: &JointMoveSpec,
    arm: ArmParams,
    elbow: Elbow,
) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let mut c = Check::default();
    for j in 0..2 {
        c.positive(&format!("velocity_rad_s[{j}]"), p.velocity_rad_s[j]);
        c.positive(
            &format!("acceleration_rad_s2[{j}]"),
            p.acceleration_rad_s2[j],
        );
    }
    let jerk = match (p.profile, p.jerk_rad_s3) {
        (ProfileShape::SCurve, None) => {
            c.err("jerk_rad_s3", "the s_curve profile needs a jerk limit");
            [f64::NAN; 2]
        }
        (_, Some(j)) => {
            for k in 0..2 {
                c.positive(&format!("jerk_rad_s3[{k}]"), j[k]);
            }
            j
        }
        (ProfileShape::Trapezoidal, None) => [f64::INFINITY; 2],
    };
    c.non_negative("dwell_s", p.dwell_s);
    if p.points_rad.len() < 2 {
        c.err(
            "points_rad",
            format!(
                "needs at least two points (the start and a target), got {}",
                p.points_rad.len()
            ),
        );
    }
    for (i, q) in p.points_rad.iter().enumerate() {
        c.point(&format!("points_rad[{i}]"), *q);
    }
    c.result(|| {
        let origins = (1..p.points_rad.len())
            .map(|i| SegmentOrigin {
                field: format!("points_rad[{i}]"),
                line: None,
                what: format!("move to {:?} rad", p.points_rad[i]),
            })
            .collect();
        let lim = JointLimits {
            velocity_rad_s: p.velocity_rad_s,
            acceleration_rad_s2: p.acceleration_rad_s2,
            jerk_rad_s3: jerk,
        };
        JointMove::plan(
            ArmMap { arm, elbow },
            &p.points_rad,
            p.profile,
            lim,
            p.dwell_s,
            origins,
        )
        .map(|r| Box::new(r) as Box<dyn Reference>)
        .map_err(|e| {
            plan_errors(
                e,
                |i| (format!("points_rad[{i}]"), String::new()),
                |f| match f {
                    "velocity" => "velocity_rad_s".into(),
                    "acceleration" => "acceleration_rad_s2".into(),
                    "jerk" => "jerk_rad_s3".into(),
                    o => o.into(),
                },
            )
        })
    })
}

fn csv_errors(path: &Path, e: Vec<crate::csv::CsvError>) -> Vec<SpecError> {
    e.into_iter()
        .map(|e| SpecError::new("file", format!("`{}` {e}", path.display())))
        .collect()
}

fn build_waypoints(
    p: &WaypointsSpec,
    arm: ArmParams,
    elbow: Elbow,
    ctx: &ReferenceContext,
) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let (path, text) = read_file(ctx, &p.file)?;
    let table = crate::csv::parse(&text).map_err(|e| csv_errors(&path, e))?;
    let wt = read_table(&table).map_err(|e| csv_errors(&path, e))?;
    let mut c = Check::default();
    let (feed, acc, jerk, names) = match wt.space {
        Space::Cartesian => {
            for (f, v) in [
                ("feed_rad_s", p.feed_rad_s),
                ("acceleration_rad_s2", p.acceleration_rad_s2),
                ("jerk_rad_s3", p.jerk_rad_s3),
            ] {
                if v.is_some() {
                    c.err(f, "the file has Cartesian points: give the feed-rate fields in m (feed_m_s, acceleration_m_s2, jerk_m_s3)");
                }
            }
            (
                p.feed_m_s,
                p.acceleration_m_s2,
                p.jerk_m_s3,
                ["feed_m_s", "acceleration_m_s2", "jerk_m_s3"],
            )
        }
        Space::Joint => {
            for (f, v) in [
                ("feed_m_s", p.feed_m_s),
                ("acceleration_m_s2", p.acceleration_m_s2),
                ("jerk_m_s3", p.jerk_m_s3),
            ] {
                if v.is_some() {
                    c.err(f, "the file has joint points: give the feed-rate fields in rad (feed_rad_s, acceleration_rad_s2, jerk_rad_s3)");
                }
            }
            (
                p.feed_rad_s,
                p.acceleration_rad_s2,
                p.jerk_rad_s3,
                ["feed_rad_s", "acceleration_rad_s2", "jerk_rad_s3"],
            )
        }
    };
    let law = match (&wt.times_s, feed) {
        (Some(_), Some(_)) => {
            c.err(
                names[0],
                "the file is time-stamped: a feed rate does not apply",
            );
            None
        }
        (Some(_), None) => None,
        (None, None) => {
            c.err(
                names[0],
                format!(
                    "`{}` has no time column, so a feed rate is needed",
                    path.display()
                ),
            );
            None
        }
        (None, Some(f)) => {
            let a = acc.unwrap_or(f64::NAN);
            if acc.is_none() {
                c.err(names[1], "a feed-rate file needs an acceleration limit");
            }
            let lim = profile_limits(
                &mut c,
                p.profile,
                (names[0], f),
                (names[1], a),
                (names[2], jerk),
            );
            Some(FeedLaw {
                shape: p.profile,
                limits: lim,
            })
        }
    };
    let map = ArmMap {
        arm,
        elbow: p.elbow.unwrap_or(elbow),
    };
    c.result(|| {
        let lines = wt.lines.clone();
        let file = path.display().to_string();
        WaypointPath::new(map, &wt, p.interpolation, law, |i| SegmentOrigin {
            field: "file".into(),
            line: Some(lines[i]),
            what: format!(
                "{file}: waypoints of lines {} to {}",
                lines[i],
                lines[i + 1]
            ),
        })
        .map(|r| Box::new(r) as Box<dyn Reference>)
        .map_err(|e| csv_errors(&path, e))
    })
}

fn build_gcode(
    p: &GcodeSpec,
    arm: ArmParams,
    elbow: Elbow,
    ctx: &ReferenceContext,
) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let mut c = Check::default();
    let st = settings(
        &mut c,
        p.profile,
        p.velocity_m_s,
        p.acceleration_m_s2,
        p.jerk_m_s3,
        p.corners,
        p.dwell_s,
        p.tangent_tolerance_rad,
        p.arc_tolerance_m,
    );
    c.point("origin_m", p.origin_m);
    let start = p.start_m.unwrap_or(p.origin_m);
    c.point("start_m", start);
    let rapid = p.rapid_m_s.unwrap_or(p.velocity_m_s);
    if p.rapid_m_s.is_some() {
        c.positive("rapid_m_s", rapid);
    }
    if !c.0.is_empty() {
        return Err(c.0);
    }
    let (path, text) = read_file(ctx, &p.file)?;
    let file = path.display().to_string();
    let moves =
        crate::gcode::interpret(&text, p.origin_m, start, p.arc_tolerance_m).map_err(|e| {
            e.into_iter()
                .map(|e| SpecError::new("file", format!("`{file}` line {}: {}", e.line, e.problem)))
                .collect::<Vec<_>>()
        })?;
    let segs: Vec<PathSegment> = moves
        .into_iter()
        .map(|m| PathSegment {
            prim: m.prim,
            speed_limit_m_s: if m.rapid { rapid } else { m.feed_m_s },
            origin: SegmentOrigin {
                field: "file".into(),
                line: Some(m.line),
                what: format!("{file}: {}", m.text),
            },
        })
        .collect();
    let origins: Vec<SegmentOrigin> = segs.iter().map(|s| s.origin.clone()).collect();
    let map = ArmMap {
        arm,
        elbow: p.elbow.unwrap_or(elbow),
    };
    CartesianPath::plan(map, segs, st)
        .map(|r| Box::new(r) as Box<dyn Reference>)
        .map_err(|e| {
            plan_errors(
                e,
                |i| {
                    let o = &origins[i];
                    (
                        "file".into(),
                        format!("`{file}` line {} ({}): ", o.line.unwrap_or(0), o.what),
                    )
                },
                limit_field_m,
            )
        })
}

fn build_position_move(p: &PositionMoveSpec) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let mut c = Check::default();
    let lim = profile_limits(
        &mut c,
        p.profile,
        ("velocity_rad_s", p.velocity_rad_s),
        ("acceleration_rad_s2", p.acceleration_rad_s2),
        ("jerk_rad_s3", p.jerk_rad_s3),
    );
    c.non_negative("dwell_s", p.dwell_s);
    if p.targets_rad.is_empty() {
        c.err("targets_rad", "needs at least one target");
    }
    for (i, t) in p.targets_rad.iter().enumerate() {
        c.finite(&format!("targets_rad[{i}]"), *t);
    }
    c.result(|| {
        let mut from = 0.0;
        let mut profiles = Vec::with_capacity(p.targets_rad.len());
        let mut errors = Vec::new();
        for (i, &to) in p.targets_rad.iter().enumerate() {
            match Profile::plan(to - from, p.profile, lim) {
                Ok(pr) => profiles.push(pr),
                Err(e) => errors.push(SpecError::new(format!("targets_rad[{i}]"), e.problem)),
            }
            from = to;
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let origins = (0..p.targets_rad.len())
            .map(|i| SegmentOrigin {
                field: format!("targets_rad[{i}]"),
                line: None,
                what: format!("move to {} rad", p.targets_rad[i]),
            })
            .collect();
        Ok(Box::new(MotorMoves::new(
            &p.targets_rad,
            profiles,
            p.dwell_s,
            origins,
        )) as Box<dyn Reference>)
    })
}

fn build_setpoint_file(
    p: &SetpointFileSpec,
    ctx: &ReferenceContext,
) -> Result<Box<dyn Reference>, Vec<SpecError>> {
    let (path, text) = read_file(ctx, &p.file)?;
    let table = crate::csv::parse(&text).map_err(|e| csv_errors(&path, e))?;
    let hdr = Some(table.header_line);
    let fail = |line: Option<u32>, problem: String| {
        csv_errors(&path, vec![crate::csv::CsvError { line, problem }])
    };
    let time = match (table.column("t_s"), table.column("t_ms")) {
        (Some(i), None) => (i, 1.0),
        (None, Some(i)) => (i, 1e-3),
        _ => {
            return Err(fail(
                hdr,
                "the header needs exactly one time column, `t_s` or `t_ms`".into(),
            ));
        }
    };
    let cands = [
        ("position_rad", Quantity::Position, 1.0),
        (
            "position_deg",
            Quantity::Position,
            std::f64::consts::PI / 180.0,
        ),
        ("velocity_rad_s", Quantity::Velocity, 1.0),
        (
            "velocity_rpm",
            Quantity::Velocity,
            std::f64::consts::TAU / 60.0,
        ),
    ];
    let found: Vec<_> = cands
        .iter()
        .filter_map(|(n, q, k)| table.column(n).map(|i| (i, *q, *k)))
        .collect();
    if found.len() != 1 || table.columns.len() != 2 {
        return Err(fail(
            hdr,
            format!(
                "the header `{}` must be a time column and exactly one of position_rad, position_deg, velocity_rad_s, velocity_rpm",
                table.columns.join(",")
            ),
        ));
    }
    let (iv, q, k) = found[0];
    let mut times = Vec::with_capacity(table.rows.len());
    let mut values = Vec::with_capacity(table.rows.len());
    let mut errors = Vec::new();
    for (line, row) in &table.rows {
        let t = row[time.0] * time.1;
        if t < 0.0 {
            errors.push(crate::csv::CsvError {
                line: Some(*line),
                problem: format!("time stamp {t} s is negative"),
            });
        }
        if let Some(&last) = times.last()
            && t <= last
        {
            errors.push(crate::csv::CsvError {
                line: Some(*line),
                problem: format!("time stamp {t} s is not after the previous one ({last} s): time stamps must increase"),
            });
        }
        times.push(t);
        values.push(row[iv] * k);
    }
    if !errors.is_empty() {
        return Err(csv_errors(&path, errors));
    }
    let Some(tab) = setpoint_table(&times, &values, p.interpolation) else {
        return Err(fail(
            None,
            "the set-points could not be interpolated".into(),
        ));
    };
    let file = path.display().to_string();
    let origins = (0..table.rows.len().saturating_sub(1).max(1))
        .map(|i| SegmentOrigin {
            field: "file".into(),
            line: Some(table.rows[i].0),
            what: format!("{file}: set-point of line {}", table.rows[i].0),
        })
        .collect();
    MotorSignal::new(q, Signal::Table(tab), ctx.period_s, origins)
        .map(|r| Box::new(r) as Box<dyn Reference>)
        .map_err(|e| vec![SpecError::new("file", e)])
}
