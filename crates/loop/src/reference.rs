//! The reference a loop tracks: one trait for every trajectory and set-point, and the
//! commanded tool path for contour error.
//!
//! A reference is prepared once before the run ([`Reference::start`] with the measured
//! joint positions) and then sampled once per tick at the card's time, writing into a
//! caller-owned [`RefSample`] without allocating. `sample` takes `&mut self` so that a
//! reference may cache what it found at the last tick (the active segment of a path);
//! its result must still depend on `t_s` alone, so that a run is deterministic and the
//! row of a faulting tick can be evaluated again.

use std::sync::Arc;

use servolab_control::{AXES, Setpoint};

/// A reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample {
    /// Joint-space position, velocity and acceleration references.
    pub setpoint: Setpoint,
    /// The commanded tool point, m (`NaN` for references that are not a tool path).
    pub tool_m: [f64; 2],
    /// Index of the active path segment (0 for single-segment references).
    pub segment: u32,
}

impl Default for RefSample {
    #[inline]
    fn default() -> Self {
        RefSample {
            setpoint: Setpoint::default(),
            tool_m: [f64::NAN; 2],
            segment: 0,
        }
    }
}

/// Why a reference could not be evaluated at a time.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReferenceError {
    /// The commanded tool point lies outside the arm's reachable annulus.
    #[error(
        "at t = {t_s} s the tool point is {distance_m} m from the base, outside the reach {min_reach_m}..{max_reach_m} m"
    )]
    Unreachable {
        /// Time, s.
        t_s: f64,
        /// Distance of the commanded point from the base, m.
        distance_m: f64,
        /// Smallest reachable distance, m.
        min_reach_m: f64,
        /// Largest reachable distance, m.
        max_reach_m: f64,
    },
    /// The reference produced a non-finite value.
    #[error("at t = {t_s} s the reference is not finite")]
    NonFinite {
        /// Time, s.
        t_s: f64,
    },
}

/// A reference: joint-space set-points at the card's time, and, for Cartesian
/// references, the commanded tool path.
///
/// Non-realtime: [`Reference::start`]. Realtime: [`Reference::sample`] (no allocation,
/// no clock, no I/O).
pub trait Reference: Send {
    /// Axes the reference drives.
    fn axes(&self) -> usize;
    /// Prepare for a run starting at the measured joint positions (references relative
    /// to the start pose take it from here). Called once, before the first `sample` of
    /// the run.
    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        let _ = measured_pos_rad;
        Ok(())
    }
    /// The reference at `t_s` (seconds since the start of the run, `>= 0`).
    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError>;
    /// Time at which the motion ends and the reference holds still, s
    /// (`f64::INFINITY` for a reference that never ends, such as a set-point).
    fn motion_end_s(&self) -> f64;
    /// The commanded tool path, for Cartesian references (contour error).
    fn tool_path(&self) -> Option<Arc<dyn ToolPath>> {
        None
    }
    /// Number of segments [`RefSample::segment`] can name (`0..segments()`), for
    /// per-segment metrics sized before the run. Non-realtime.
    fn segments(&self) -> u32 {
        1
    }
    /// Where segment `segment` comes from in the reference's description (the spec field,
    /// the file line), for messages. Non-realtime; `None` when the reference has no such
    /// description.
    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        let _ = segment;
        None
    }
    /// Whether anything reads [`Setpoint::acc_rad_s2`] of the samples that follow (a
    /// controller's feed-forward). Decided once before a run, never per tick. A reference
    /// may then skip computing the accelerations and write zeros (what
    /// [`Setpoint::acc_rad_s2`] holds where a reference does not provide them); it must
    /// compute them again once told `true`. Default: ignored (always computed).
    /// Non-realtime.
    fn set_acceleration_needed(&mut self, needed: bool) {
        let _ = needed;
    }
}

/// Where a segment of a reference comes from in its description, for messages
/// (validation errors, reports).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SegmentOrigin {
    /// Field path inside the reference's spec (`segments[2]`, `file`, `points_rad[3]`).
    pub field: String,
    /// 1-based line of the file the segment was read from, if it came from a file.
    pub line: Option<u32>,
    /// What the segment is, briefly (`G1 X10 Y0`, `line to [0.3, 0.0] m`).
    pub what: String,
}

impl core::fmt::Display for SegmentOrigin {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.field)?;
        if let Some(line) = self.line {
            write!(f, " line {line}")?;
        }
        if !self.what.is_empty() {
            write!(f, " ({})", self.what)?;
        }
        Ok(())
    }
}

impl<R: Reference + ?Sized> Reference for Box<R> {
    fn axes(&self) -> usize {
        (**self).axes()
    }
    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        (**self).start(measured_pos_rad)
    }
    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        (**self).sample(t_s, out)
    }
    fn motion_end_s(&self) -> f64 {
        (**self).motion_end_s()
    }
    fn tool_path(&self) -> Option<Arc<dyn ToolPath>> {
        (**self).tool_path()
    }
    fn segments(&self) -> u32 {
        (**self).segments()
    }
    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        (**self).segment_origin(segment)
    }
    fn set_acceleration_needed(&mut self, needed: bool) {
        (**self).set_acceleration_needed(needed)
    }
}

/// Where a tool point lies relative to the commanded path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathLocation {
    /// Distance from the point to the path (the contour error), m, `>= 0`.
    pub contour_m: f64,
    /// The segment the nearest path point lies on.
    pub segment: u32,
    /// Arc length from the start of the path to the nearest path point, m.
    pub along_m: f64,
}

/// The geometry of a commanded tool path, for contour error. Evaluated on the tick path:
/// no allocation.
pub trait ToolPath: Send + Sync + core::fmt::Debug {
    /// Number of segments.
    fn segments(&self) -> u32;
    /// The nearest point of the path to `p_m`; `hint` is the segment active at this
    /// tick, so a long path need not be searched whole.
    fn locate(&self, p_m: [f64; 2], hint: u32) -> PathLocation;
    /// The distance from `p_m` to the path alone (what evaluation needs every tick;
    /// paths override it when it is cheaper than [`ToolPath::locate`]).
    fn contour_error_m(&self, p_m: [f64; 2], hint: u32) -> f64 {
        self.locate(p_m, hint).contour_m
    }
    /// Length of the path, m (`NaN` when a path does not say).
    fn length_m(&self) -> f64 {
        f64::NAN
    }
    /// For a closed segment (a full circle), the arc length after which
    /// [`PathLocation::along_m`] repeats on it, m: a difference of two locations on that
    /// segment is taken modulo this length (the lag). `None` for open segments.
    fn closed_length_m(&self, segment: u32) -> Option<f64> {
        let _ = segment;
        None
    }
    /// The path point at arc length `along_m` from the start (as
    /// [`PathLocation::along_m`] measures it), m; `NaN` when the path does not say.
    /// Non-realtime (plots draw the nearest path point of each tool point with it, to
    /// magnify the contour error).
    fn point_m(&self, along_m: f64) -> [f64; 2] {
        let _ = along_m;
        [f64::NAN; 2]
    }
}
