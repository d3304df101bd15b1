//! The evaluating sink's metrics on synthetic rows with known answers: per-segment and
//! whole-run contour statistics, the lag along the path (with the wrap on a closed
//! segment), the following error per joint, the window end, and the unchanged
//! behaviour of `Evaluator::new`.

use std::sync::Arc;

use servolab_loop::eval::{EvalMode, EvalOptions, Evaluator};
use servolab_loop::reference::{PathLocation, ToolPath};
use servolab_loop::sink::{Discard, EvalRecord, Sink, TickRecord};

/// An L-shaped path: segment 0 from (0, 0) to (1, 0), segment 1 from (1, 0) to (1, 1).
#[derive(Debug)]
struct LPath;

impl ToolPath for LPath {
    fn segments(&self) -> u32 {
        2
    }
    fn locate(&self, p: [f64; 2], _hint: u32) -> PathLocation {
        let a = PathLocation {
            contour_m: (p[0] - p[0].clamp(0.0, 1.0)).hypot(p[1]),
            segment: 0,
            along_m: p[0].clamp(0.0, 1.0),
        };
        let b = PathLocation {
            contour_m: (p[0] - 1.0).hypot(p[1] - p[1].clamp(0.0, 1.0)),
            segment: 1,
            along_m: 1.0 + p[1].clamp(0.0, 1.0),
        };
        if a.contour_m <= b.contour_m { a } else { b }
    }
}

/// The unit circle as one closed segment starting at angle 0.
#[derive(Debug)]
struct Ring;

impl ToolPath for Ring {
    fn segments(&self) -> u32 {
        1
    }
    fn locate(&self, p: [f64; 2], _hint: u32) -> PathLocation {
        PathLocation {
            contour_m: (p[0].hypot(p[1]) - 1.0).abs(),
            segment: 0,
            along_m: p[1].atan2(p[0]).rem_euclid(std::f64::consts::TAU),
        }
    }
    fn closed_length_m(&self, _segment: u32) -> Option<f64> {
        Some(std::f64::consts::TAU)
    }
}

/// "Forward kinematics" that is the identity: joint angles are the tool point.
fn identity() -> Box<dyn Fn([f64; 2]) -> [f64; 2] + Send> {
    Box::new(|q| q)
}

fn row(t: f64, seg: u32, tool_ref: [f64; 2], meas: [f64; 2]) -> TickRecord {
    let mut r = TickRecord {
        time_s: t,
        segment: seg,
        tool_ref_m: tool_ref,
        ..TickRecord::default()
    };
    r.setpoint.pos_rad = tool_ref;
    r.meas_pos_rad = meas;
    r
}

/// On the L path, rows in segment 0 are 1 mm off the path and 2 mm behind, rows in
/// segment 1 are 3 mm off and 1 mm ahead: each segment's AIAE/RMS/MAX and lag are those
/// values exactly, the whole run mixes them by count, the following error per joint is
/// the setpoint minus the measurement, and rows past `metrics_end_s` are not counted.
#[test]
fn per_segment_lag_following_and_window_end() {
    let mode = EvalMode::Contour {
        fk: identity(),
        path: Arc::new(LPath),
    };
    let opts = EvalOptions {
        window_start_s: 0.0,
        metrics_end_s: Some(0.0595),
        segments: 1,
    };
    let mut ev = Evaluator::with_options(mode, opts, Discard);
    assert_eq!(ev.segments().len(), 2);
    // what the evaluator wrote into the last row
    let mut last = EvalRecord::default();
    for k in 0..100 {
        let t = k as f64 * 1e-3;
        let mut r = if k < 40 {
            let x = 0.2 + k as f64 * 0.01;
            row(t, 0, [x, 0.0], [x - 0.002, 0.001])
        } else {
            let y = 0.1 + (k - 40) as f64 * 0.01;
            row(t, 1, [1.0, y], [1.003, y + 0.001])
        };
        ev.record(&mut r).unwrap();
        last = r.eval;
    }
    let s = ev.segments();
    let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
    assert_eq!(s[0].from_encoders.count(), 40);
    assert!(
        close(s[0].from_encoders.mean_abs(), 0.001) && close(s[0].from_encoders.max_abs(), 0.001)
    );
    assert!(close(s[0].lag_encoders.rms(), 0.002));
    // segment 1: rows 40..=59 counted (window ends at 59.5 ms)
    assert_eq!(s[1].from_encoders.count(), 20);
    assert!(close(s[1].from_encoders.rms(), 0.003));
    assert!(close(s[1].lag_encoders.max_abs(), 0.001));
    assert_eq!((s[1].first_s, s[1].last_s), (40.0 * 1e-3, 59.0 * 1e-3));
    assert_eq!(ev.whole.from_encoders.count(), 60);
    assert!(close(
        ev.whole.from_encoders.mean_abs(),
        (40.0 * 0.001 + 20.0 * 0.003) / 60.0
    ));
    assert!(close(ev.whole.from_encoders.max_abs(), 0.003));
    assert_eq!(ev.whole.last_s, 59.0 * 1e-3);
    // following error: x behind by 2 mm in segment 0, -3 mm in segment 1
    assert!(close(ev.following_encoders[0].max_abs(), 0.003));
    assert_eq!(ev.following_encoders[1].count(), 60);
    assert!(last.lag_meas_m < 0.0, "the last row is ahead");
    assert!(ev.whole.from_truth.count() == 0 && ev.whole.lag_truth.count() == 0);
}

/// On a closed segment the lag is taken modulo its length: a tool just before the start
/// of the circle with the reference just past it lags by the small angle, not by almost
/// a full turn.
#[test]
fn lag_wraps_on_a_closed_segment() {
    let mut ev = Evaluator::new(
        EvalMode::Contour {
            fk: identity(),
            path: Arc::new(Ring),
        },
        0.0,
        Discard,
    );
    let a = 0.01f64;
    let mut r = row(0.0, 0, [a.cos(), a.sin()], [(-a).cos(), (-a).sin()]);
    ev.record(&mut r).unwrap();
    assert!(
        (r.eval.lag_meas_m - 2.0 * a).abs() < 1e-12,
        "{}",
        r.eval.lag_meas_m
    );
}

/// `Evaluator::new` keeps its meaning: the window starts at the given time, runs to the
/// end, fault rows are logged but not counted, and the contour error is the path's.
#[test]
fn new_counts_from_window_start_to_the_end() {
    let mut ev = Evaluator::new(
        EvalMode::Contour {
            fk: identity(),
            path: Arc::new(LPath),
        },
        0.01,
        Discard,
    );
    for k in 0..30 {
        let mut r = row(k as f64 * 1e-3, 0, [0.5, 0.0], [0.5, 0.004]);
        r.fault = k == 29;
        ev.record(&mut r).unwrap();
    }
    assert_eq!(ev.whole.from_encoders.count(), 19);
    assert_eq!(ev.whole.from_encoders.max_abs(), Some(0.004));
    assert_eq!(ev.whole.last_s, 28.0 * 1e-3);
}

/// With one segment the per-segment table is the whole run: the same counts, AIAE, RMS,
/// MAX and lag (bit for bit, since they are the same rows), from the encoders and the
/// truth, and the segment's window is that of the counted rows (rows before the window
/// start are not in it).
#[test]
fn one_segment_table_is_the_whole_run() {
    let mode = EvalMode::Contour {
        fk: identity(),
        path: Arc::new(Ring),
    };
    let mut ev = Evaluator::with_options(mode, EvalOptions::from(0.01), Discard);
    for k in 0..50 {
        let t = k as f64 * 1e-3;
        let a = 0.1 * k as f64;
        let off = 1.0 + 1e-3 * (k % 7) as f64;
        let mut r = row(
            t,
            0,
            [a.cos(), a.sin()],
            [off * (a - 0.01).cos(), off * (a - 0.01).sin()],
        );
        r.has_truth = true;
        r.truth.q_rad = [1.002 * (a + 0.02).cos(), 1.002 * (a + 0.02).sin()];
        ev.record(&mut r).unwrap();
    }
    let s = ev.segments();
    assert_eq!(s.len(), 1);
    assert_eq!(s[0].from_encoders, ev.whole.from_encoders);
    assert_eq!(s[0].from_truth, ev.whole.from_truth);
    assert_eq!(s[0].lag_encoders, ev.whole.lag_encoders);
    assert_eq!(s[0].lag_truth, ev.whole.lag_truth);
    assert_eq!(s[0].from_encoders.count(), 40);
    assert!(s[0].lag_truth.count() == 40 && s[0].lag_truth.max_abs().unwrap() > 0.0);
    assert_eq!((s[0].first_s, s[0].last_s), (10.0 * 1e-3, 49.0 * 1e-3));
}
