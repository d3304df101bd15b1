//! Evaluation as a sink: the contour error of a tool path or the velocity error of a
//! velocity loop, from the encoders and (when the backend has it) from the truth.
//!
//! [`Evaluator`] fills [`TickRecord::eval`] for every row and forwards it to the next
//! sink; over the metrics window it accumulates the statistics the summary reports.
//! Rows of a faulting tick are evaluated (so the log shows them) but not counted.
//!
//! Besides the whole-run contour (or velocity) error it keeps, without allocating per
//! tick (the per-segment table is sized at construction from
//! [`ToolPath::segments`] or [`EvalOptions::segments`]):
//!
//! * the same statistics per reference segment (the segment the reference reports
//!   active at the row);
//! * the tracking error along the path, the *lag*: the arc length of the commanded
//!   point's projection minus that of the tool's, both by [`ToolPath::locate`] with the
//!   active segment as the hint (positive when the tool is behind; on a closed segment,
//!   a full circle, taken modulo its length into `[-L/2, L/2)`);
//! * the following error per joint, setpoint position minus the measured (and the
//!   true) joint angle;
//! * an optional end of the window ([`EvalOptions::metrics_end_s`]), so that a long
//!   rest after the motion does not dilute the figures.

use std::borrow::Cow;
use std::sync::Arc;

use servolab_control::AXES;

use crate::metrics::ErrorStats;
use crate::reference::{PathLocation, ToolPath};
use crate::sink::{EvalRecord, Sink, TickRecord};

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

/// What the evaluator is told beyond the mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Rows before this time are not counted, s.
    pub window_start_s: f64,
    /// Rows after this time are not counted, s (`None`: to the end of the run).
    pub metrics_end_s: Option<f64>,
    /// Segments of the reference, for the per-segment table of a mode without a path
    /// ([`EvalMode::Velocity`]; a contour mode takes [`ToolPath::segments`]). At least 1.
    pub segments: u32,
}

impl EvalOptions {
    /// Count from `window_start_s` to the end of the run, one segment.
    pub fn from(window_start_s: f64) -> Self {
        EvalOptions {
            window_start_s,
            metrics_end_s: None,
            segments: 1,
        }
    }
}

/// Statistics of one reference segment over the window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SegmentStats {
    /// Contour error (m) or velocity error (rad/s) from the encoders.
    pub from_encoders: ErrorStats,
    /// The same from the true state.
    pub from_truth: ErrorStats,
    /// Lag along the path from the encoders, m (contour mode only).
    pub lag_encoders: ErrorStats,
    /// Lag along the path from the true state, m.
    pub lag_truth: ErrorStats,
    /// Time of the first row counted in the segment, s (`NaN`: none).
    pub first_s: f64,
    /// Time of the last row counted in the segment, s (`NaN`: none).
    pub last_s: f64,
}

impl SegmentStats {
    fn empty() -> Self {
        SegmentStats {
            first_s: f64::NAN,
            last_s: f64::NAN,
            ..SegmentStats::default()
        }
    }

    /// One counted row of the contour mode: its contour error and lag from the encoders,
    /// and from the true state if known (a lag is counted only where it is finite).
    #[inline]
    fn push_contour(&mut self, contour_m: f64, lag_m: f64, truth: Option<(f64, f64)>) {
        self.from_encoders.push(contour_m);
        if lag_m.is_finite() {
            self.lag_encoders.push(lag_m);
        }
        if let Some((contour_m, lag_m)) = truth {
            self.from_truth.push(contour_m);
            if lag_m.is_finite() {
                self.lag_truth.push(lag_m);
            }
        }
    }

    /// One counted row of the velocity mode: its velocity error from the encoders, and
    /// from the true state if known.
    #[inline]
    fn push_velocity(&mut self, err_rad_s: f64, truth: Option<f64>) {
        self.from_encoders.push(err_rad_s);
        if let Some(e) = truth {
            self.from_truth.push(e);
        }
    }

    /// A counted row at `time_s` (the span `first_s`..`last_s`).
    #[inline]
    fn span(&mut self, time_s: f64) {
        if self.first_s.is_nan() {
            self.first_s = time_s;
        }
        self.last_s = time_s;
    }
}

/// Evaluates each record, keeps the statistics over the window, forwards the record.
#[derive(Debug)]
pub struct Evaluator<S> {
    mode: EvalMode,
    window_start_s: f64,
    metrics_end_s: Option<f64>,
    inner: S,
    /// The statistics of the whole window: contour error (m) or velocity error (rad/s)
    /// and lag (m, contour mode), from the encoders and from the true state (empty
    /// without truth); `first_s`, `last_s`: the first and last rows counted.
    pub whole: SegmentStats,
    /// Following error per joint from the encoders, rad.
    pub following_encoders: [ErrorStats; AXES],
    /// Following error per joint from the true state, rad.
    pub following_truth: [ErrorStats; AXES],
    /// Per-segment table, kept only with more than one segment (with one, its
    /// statistics are [`Evaluator::whole`]: the same rows, in the same order).
    per_segment: Vec<SegmentStats>,
}

/// `x` modulo `period` into `[-period/2, period/2)`.
fn wrap(x: f64, period: f64) -> f64 {
    x - period * (x / period + 0.5).floor()
}

impl<S: Sink> Evaluator<S> {
    /// An evaluator counting rows from `window_start_s` on, forwarding to `inner`.
    pub fn new(mode: EvalMode, window_start_s: f64, inner: S) -> Self {
        Evaluator::with_options(mode, EvalOptions::from(window_start_s), inner)
    }

    /// An evaluator with a window end and a per-segment table (sized here: nothing is
    /// allocated per row).
    pub fn with_options(mode: EvalMode, options: EvalOptions, inner: S) -> Self {
        let segments = match &mode {
            EvalMode::Contour { path, .. } => path.segments(),
            EvalMode::Velocity { .. } => options.segments,
        }
        .max(1) as usize;
        Evaluator {
            mode,
            window_start_s: options.window_start_s,
            metrics_end_s: options.metrics_end_s,
            inner,
            whole: SegmentStats::empty(),
            following_encoders: [ErrorStats::default(); AXES],
            following_truth: [ErrorStats::default(); AXES],
            per_segment: vec![SegmentStats::empty(); segments],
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

    /// The window: start and optional end, s.
    pub fn window(&self) -> (f64, Option<f64>) {
        (self.window_start_s, self.metrics_end_s)
    }

    /// Statistics per reference segment (index = segment). With one segment they are
    /// the whole-run statistics (not accumulated twice per row). Non-realtime.
    pub fn segments(&self) -> Cow<'_, [SegmentStats]> {
        match self.per_segment.as_slice() {
            [_] => Cow::Owned(vec![self.whole]),
            all => Cow::Borrowed(all),
        }
    }
}

/// Lag of the tool location `tool` behind the commanded location `reference`.
fn lag(path: &dyn ToolPath, reference: &PathLocation, tool: &PathLocation) -> f64 {
    let d = reference.along_m - tool.along_m;
    match path.closed_length_m(tool.segment) {
        Some(l) if tool.segment == reference.segment && l > 0.0 => wrap(d, l),
        _ => d,
    }
}

impl<S: Sink> Sink for Evaluator<S> {
    fn record(&mut self, r: &mut TickRecord) -> std::io::Result<()> {
        let counted = !r.fault
            && r.time_s >= self.window_start_s
            && self.metrics_end_s.is_none_or(|end| r.time_s <= end);
        let seg = (r.segment as usize).min(self.per_segment.len() - 1);
        // with one segment its statistics are the whole-run ones (see `segments`)
        let split = self.per_segment.len() > 1;
        // the lag and following-error fields are written at every row (NaN where not
        // evaluated); the tool and contour fields as before
        let mut tick = EvalRecord::default();
        let axes = match &self.mode {
            EvalMode::Contour { fk, path } => {
                let q = [r.meas_pos_rad[0], r.meas_pos_rad[1]];
                r.eval.tool_meas_m = fk(q);
                let along_ref = (r.tool_ref_m[0].is_finite() && r.tool_ref_m[1].is_finite())
                    .then(|| path.locate(r.tool_ref_m, r.segment));
                let loc = path.locate(r.eval.tool_meas_m, r.segment);
                r.eval.contour_meas_m = loc.contour_m;
                if let Some(lr) = &along_ref {
                    tick.along_ref_m = lr.along_m;
                    tick.lag_meas_m = lag(path.as_ref(), lr, &loc);
                }
                if r.has_truth {
                    r.eval.tool_true_m = fk([r.truth.q_rad[0], r.truth.q_rad[1]]);
                    let lt = path.locate(r.eval.tool_true_m, r.segment);
                    r.eval.contour_true_m = lt.contour_m;
                    if let Some(lr) = &along_ref {
                        tick.lag_true_m = lag(path.as_ref(), lr, &lt);
                    }
                }
                if counted {
                    let truth = r
                        .has_truth
                        .then_some((r.eval.contour_true_m, tick.lag_true_m));
                    self.whole
                        .push_contour(r.eval.contour_meas_m, tick.lag_meas_m, truth);
                    if split {
                        self.per_segment[seg].push_contour(
                            r.eval.contour_meas_m,
                            tick.lag_meas_m,
                            truth,
                        );
                    }
                }
                0..2
            }
            EvalMode::Velocity { axis } => {
                let a = *axis;
                if counted {
                    let w = r.setpoint.vel_rad_s[a];
                    let err = w - r.out.vel_est_rad_s[a];
                    let truth = r.has_truth.then(|| w - r.truth.qd_rad_s[a]);
                    self.whole.push_velocity(err, truth);
                    if split {
                        self.per_segment[seg].push_velocity(err, truth);
                    }
                }
                a..(a + 1).min(AXES)
            }
        };
        for a in axes {
            let e = r.setpoint.pos_rad[a] - r.meas_pos_rad[a];
            if e.is_finite() {
                tick.following_meas_rad[a] = e;
                if counted {
                    self.following_encoders[a].push(e);
                }
            }
            if r.has_truth {
                let e = r.setpoint.pos_rad[a] - r.truth.q_rad[a];
                if e.is_finite() {
                    tick.following_true_rad[a] = e;
                    if counted {
                        self.following_truth[a].push(e);
                    }
                }
            }
        }
        if counted {
            self.whole.span(r.time_s);
            if split {
                self.per_segment[seg].span(r.time_s);
            }
        }
        r.eval.lag_meas_m = tick.lag_meas_m;
        r.eval.lag_true_m = tick.lag_true_m;
        r.eval.along_ref_m = tick.along_ref_m;
        r.eval.following_meas_rad = tick.following_meas_rad;
        r.eval.following_true_rad = tick.following_true_rad;
        self.inner.record(r)
    }
}
