//! What the loop hands out every tick: one [`TickRecord`], given to a [`Sink`].
//!
//! The tick itself only ticks. Evaluation (contour and velocity error) is a sink
//! ([`crate::eval::Evaluator`]) that fills [`TickRecord::eval`] and forwards the record;
//! recording to files is another sink, in the runner.

use servolab_control::{AXES, ControlOutput, Setpoint};

use crate::truth::TrueState;

/// What evaluation derived from a tick (filled by an evaluating sink; `NaN` where
/// nothing was evaluated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalRecord {
    /// Tool point from the encoder-measured joints, m.
    pub tool_meas_m: [f64; 2],
    /// Tool point from the true joints, m.
    pub tool_true_m: [f64; 2],
    /// Contour error from the encoder-measured joints, m.
    pub contour_meas_m: f64,
    /// Contour error from the true joints, m.
    pub contour_true_m: f64,
    /// Tracking error along the path from the encoders (the lag: the commanded point's
    /// arc length minus the tool's), m; positive when the tool is behind.
    pub lag_meas_m: f64,
    /// The lag from the true joints, m.
    pub lag_true_m: f64,
    /// Arc length of the commanded point along the path, m.
    pub along_ref_m: f64,
    /// Following error per joint from the encoders (setpoint minus measured), rad.
    pub following_meas_rad: [f64; AXES],
    /// Following error per joint from the true joints, rad.
    pub following_true_rad: [f64; AXES],
}

impl Default for EvalRecord {
    fn default() -> Self {
        EvalRecord {
            tool_meas_m: [f64::NAN; 2],
            tool_true_m: [f64::NAN; 2],
            contour_meas_m: f64::NAN,
            contour_true_m: f64::NAN,
            lag_meas_m: f64::NAN,
            lag_true_m: f64::NAN,
            along_ref_m: f64::NAN,
            following_meas_rad: [f64::NAN; AXES],
            following_true_rad: [f64::NAN; AXES],
        }
    }
}

/// Everything one tick produced.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickRecord {
    /// Tick sequence number from the card (1 = first period after start).
    pub seq: u64,
    /// Time of the tick, s (`seq * period`, the card's time).
    pub time_s: f64,
    /// The joint-space setpoint.
    pub setpoint: Setpoint,
    /// The commanded tool point, m (`NaN` for joint-space references).
    pub tool_ref_m: [f64; 2],
    /// The active reference segment.
    pub segment: u32,
    /// Measured joint angles, rad (`NaN` when the card gave no feedback).
    pub meas_pos_rad: [f64; AXES],
    /// Unwrapped encoder counts.
    pub counts: [i64; AXES],
    /// Controller output.
    pub out: ControlOutput,
    /// Torque command after the supervisor (joint side), N m.
    pub torque_cmd_nm: [f64; AXES],
    /// DAC voltage written.
    pub dac_v: [f64; AXES],
    /// True state (valid when `has_truth`).
    pub truth: TrueState,
    /// Whether `truth` is valid.
    pub has_truth: bool,
    /// The command was saturated this tick.
    pub saturated: bool,
    /// Ticks the card reported missed before this one.
    pub missed_ticks: u64,
    /// Wake-up lateness of this tick (realtime only), ns.
    pub late_ns: u64,
    /// This is the row of the tick a fault stopped the run in (outputs zeroed); it is
    /// logged but kept out of the metrics.
    pub fault: bool,
    /// Evaluation, filled by an evaluating sink.
    pub eval: EvalRecord,
}

/// Receives every tick's record. Realtime: `record` runs on the loop's thread once per
/// tick and must not block for long.
///
/// The record is lent mutably so that a stage can annotate it in place before passing
/// it on (the evaluator fills [`TickRecord::eval`]) without copying it every tick; the
/// loop overwrites every other field at the next tick. A stage writes only `eval`: the
/// loop reads the record's other fields again (the controller writes its output into
/// [`TickRecord::out`], and the row of a tick the card faults in shows the last tick's
/// velocity estimates and gains from there).
pub trait Sink {
    /// Record one tick. An error stops the loop safely (kind `output`).
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()>;
}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        (**self).record(rec)
    }
}

impl<S: Sink + ?Sized> Sink for Box<S> {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        (**self).record(rec)
    }
}

/// A sink that keeps nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Discard;

impl Sink for Discard {
    fn record(&mut self, _rec: &mut TickRecord) -> std::io::Result<()> {
        Ok(())
    }
}
