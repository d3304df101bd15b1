//! Evaluation as a sink: the contour error of a tool path or the velocity error of a
//! velocity loop, from the encoders and (when the backend has it) from the truth.
//!
//! [`Evaluator`] fills [`TickRecord::eval`] for every row and forwards it to the next
//! sink; over the metrics window it accumulates the statistics the summary reports.
//! Rows of a faulting tick are evaluated (so the log shows them) but not counted.

use std::sync::Arc;

use crate::metrics::ErrorStats;
use crate::reference::ToolPath;
use crate::sink::{Sink, TickRecord};

/// Forward kinematics: joint angles to the tool point, m.
pub type ForwardKinematics = Box<dyn Fn([f64; 2]) -> [f64; 2] + Send>;

/// What is evaluated.
pub enum EvalMode {
    /// The contour error of a tool path (the arm): the distance of the tool point,
    /// through the forward kinematics, to the commanded path.
    Contour {
        /// Forward kinematics of the arm.
        fk: ForwardKinematics,
        /// The commanded path.
        path: Arc<dyn ToolPath>,
    },
    /// The velocity error of one axis (the motor): reference minus the encoder estimate,
    /// and reference minus the true velocity.
    Velocity {
        /// The axis.
        axis: usize,
    },
}

impl core::fmt::Debug for EvalMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EvalMode::Contour { path, .. } => {
                f.debug_struct("Contour").field("path", path).finish()
            }
            EvalMode::Velocity { axis } => f.debug_struct("Velocity").field("axis", axis).finish(),
        }
    }
}

/// Evaluates each record, keeps the statistics over the window, forwards the record.
#[derive(Debug)]
pub struct Evaluator<S> {
    mode: EvalMode,
    window_start_s: f64,
    inner: S,
    /// Error from the encoders: contour error, m, or velocity error, rad/s.
    pub from_encoders: ErrorStats,
    /// Error from the true state (stays empty without truth).
    pub from_truth: ErrorStats,
    /// Time of the last row counted, s.
    pub window_end_s: f64,
}

impl<S: Sink> Evaluator<S> {
    /// An evaluator counting rows from `window_start_s` on, forwarding to `inner`.
    pub fn new(mode: EvalMode, window_start_s: f64, inner: S) -> Self {
        Evaluator {
            mode,
            window_start_s,
            inner,
            from_encoders: ErrorStats::default(),
            from_truth: ErrorStats::default(),
            window_end_s: f64::NAN,
        }
    }

    /// The sink records go to.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// The sink records go to.
    pub fn inner_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    /// Give the inner sink back.
    pub fn into_inner(self) -> S {
        self.inner
    }

    /// The evaluation mode.
    pub fn mode(&self) -> &EvalMode {
        &self.mode
    }
}

impl<S: Sink> Sink for Evaluator<S> {
    fn record(&mut self, r: &mut TickRecord) -> std::io::Result<()> {
        let counted = !r.fault && r.time_s >= self.window_start_s;
        match &self.mode {
            EvalMode::Contour { fk, path } => {
                let q = [r.meas_pos_rad[0], r.meas_pos_rad[1]];
                r.eval.tool_meas_m = fk(q);
                r.eval.contour_meas_m = path.contour_error_m(r.eval.tool_meas_m, r.segment);
                if r.has_truth {
                    r.eval.tool_true_m = fk([r.truth.q_rad[0], r.truth.q_rad[1]]);
                    r.eval.contour_true_m = path.contour_error_m(r.eval.tool_true_m, r.segment);
                }
                if counted {
                    self.from_encoders.push(r.eval.contour_meas_m);
                    if r.has_truth {
                        self.from_truth.push(r.eval.contour_true_m);
                    }
                }
            }
            EvalMode::Velocity { axis } => {
                let a = *axis;
                if counted {
                    let w = r.setpoint.vel_rad_s[a];
                    self.from_encoders.push(w - r.out.vel_est_rad_s[a]);
                    if r.has_truth {
                        self.from_truth.push(w - r.truth.qd_rad_s[a]);
                    }
                }
            }
        }
        if counted {
            self.window_end_s = r.time_s;
        }
        self.inner.record(r)
    }
}
