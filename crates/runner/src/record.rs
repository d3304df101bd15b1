//! Per-tick recording: `timeseries.csv` written incrementally (one row per tick, a
//! header of column names with their units), and in-memory series for the plots.
//!
//! One column table per experiment layout ([`Layout::columns`]) is the single source of
//! the CSV schema: it gives the header, the values of each row (from the tick record),
//! the plot series (by column name), the readers in `reproduce`, and the column
//! reference in `docs/outputs.md` ([`outputs_markdown`]).
//!
//! Recording is split between two threads. On the loop's thread, [`RunRecorder`] only
//! stores each recorded tick's tag (sequence number, truth flag) and row from the
//! table, without the derived columns ([`Layout::derived`]) and with the truth as the
//! probe gave it, into a preallocated block (nothing is formatted, checked, written or
//! allocated there); full blocks travel through a bounded ring to a writer thread,
//! which makes the rows whole ([`Expand`]: truth NaN in a tick without it, the derived
//! columns), checks them for non-finite values, formats and writes them
//! ([`crate::timeseries::RowWriter`]) and keeps the plot series. The file is closed and
//! the writer joined on every exit path by [`RunRecorder::finish`].

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use servolab_loop::sink::{Sink, TickRecord};

use crate::timeseries::RowWriter;

/// Which columns a run records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Motor velocity control (one axis).
    Motor,
    /// The arm tracking a reference (two joints).
    Arm,
}

/// How a column's values are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// A number, in its shortest round-trip form (`NaN` where unknown).
    Number,
    /// A flag, `0` or `1`.
    Flag,
}

/// One column of `timeseries.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// The header name (its unit is the name's suffix).
    pub name: &'static str,
    /// The unit, spelled out.
    pub unit: &'static str,
    /// What the column holds.
    pub description: &'static str,
    /// How it is written.
    pub kind: ColumnKind,
    /// The signal group it belongs to (an MCAP channel).
    pub group: Group,
}

/// A group of signals: one channel of an MCAP file (`/servolab/<name>`), whose messages
/// hold the group's columns of one tick, and `time_s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// The time column: in every group's messages.
    Time,
    /// The reference: setpoints, the commanded tool point, the active segment.
    Reference,
    /// What the encoders measured and what is derived from them.
    Measured,
    /// The simulator's true state (NaN without one).
    Truth,
    /// Tracking errors: velocity, following, contour, lag.
    Errors,
    /// The controller's outputs and the command written to the card.
    Command,
    /// The adaptive observer's gains.
    Observer,
}

impl Group {
    /// Every group with columns of its own, in channel order.
    pub const ALL: [Group; 6] = [
        Group::Reference,
        Group::Measured,
        Group::Truth,
        Group::Errors,
        Group::Command,
        Group::Observer,
    ];

    /// The group's name (the MCAP topic is `/servolab/<name>`).
    pub fn name(self) -> &'static str {
        match self {
            Group::Time => "time",
            Group::Reference => "reference",
            Group::Measured => "measured",
            Group::Truth => "truth",
            Group::Errors => "errors",
            Group::Command => "command",
            Group::Observer => "observer",
        }
    }
}

/// Generates a column table and the function that fills a row from the tick record:
/// the names, units and descriptions, and the value expressions, in one list.
macro_rules! table {
    ($columns:ident, $width:ident, $derived:ident, $primary_width:ident, $truth_cols:ident, $row:ident, $primary_row:ident, $tagged_row:ident, |$r:ident| {
        $( $name:literal [$unit:literal] $kind:ident $group:ident $desc:literal => $value:expr, )*
    }) => {
        /// Number of columns of the layout.
        pub const $width: usize = [$($name),*].len();
        /// Number of columns of the layout that are not derived ([`Layout::derived`]):
        /// the values the loop's thread stores per recorded row.
        pub const $primary_width: usize = $width - $derived.len();
        /// The columns of the layout, in file order.
        pub const $columns: [Column; $width] = [
            $( Column { name: $name, unit: $unit, description: $desc, kind: ColumnKind::$kind, group: Group::$group }, )*
        ];
        /// Which columns are a truth select (`truth(r, v)`: the true value, NaN in a
        /// tick without truth), in column order.
        const $truth_cols: [bool; $width] = [ $( starts_with(stringify!($value), "truth(") ),* ];
        /// The row of one tick, in column order (flags as 0 / 1), derived columns
        /// included (the slow path that names a non-finite column, and the tests).
        #[cold]
        #[inline(never)]
        fn $row($r: &TickRecord) -> [f64; $width] {
            [ $( $value, )* ]
        }
        /// The row of one tick without its derived columns (in column order): what the
        /// loop's thread checks for a tick it does not hand to the writer. The skipped
        /// expressions are not evaluated (the indices are constants: the branches fold
        /// away).
        #[inline(always)]
        fn $primary_row($r: &TickRecord, vals: &mut [f64; $primary_width]) {
            const SKIP: [bool; $width] = derived_mask(&$columns, &$derived);
            let mut i = 0;
            let mut j = 0;
            $(
                if !SKIP[i] {
                    vals[j] = $value;
                    j += 1;
                }
                i += 1;
            )*
            let _ = (i, j);
        }
        /// What the loop's thread stores of a recorded tick for the writer thread: the
        /// tick's tag ([`tag`]: its sequence number and whether it had truth) and the
        /// row without its derived columns, the truth columns as the probe left them
        /// (no select per value: the writer thread makes them NaN for a tick without
        /// truth, [`Expand::row`]).
        #[inline(always)]
        fn $tagged_row($r: &TickRecord, vals: &mut [f64; $primary_width + 1]) {
            /// The raw true value: this function's `truth(r, v)` (the select is the
            /// writer's).
            #[inline(always)]
            fn truth(_: &TickRecord, v: f64) -> f64 {
                v
            }
            const SKIP: [bool; $width] = derived_mask(&$columns, &$derived);
            vals[0] = tag($r);
            let mut i = 0;
            let mut j = 1;
            $(
                if !SKIP[i] {
                    vals[j] = $value;
                    j += 1;
                }
                i += 1;
            )*
            let _ = (i, j);
        }
    };
}

/// `s` begins with `prefix`, in a constant.
const fn starts_with(s: &str, prefix: &str) -> bool {
    let (s, p) = (s.as_bytes(), prefix.as_bytes());
    if s.len() < p.len() {
        return false;
    }
    let mut i = 0;
    while i < p.len() {
        if s[i] != p[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// A recorded tick's tag, stored as the first value of its row for the writer thread:
/// the bits of `seq * 2 + has_truth` (sequence numbers stay far below 2^63).
#[inline(always)]
fn tag(r: &TickRecord) -> f64 {
    f64::from_bits((r.seq << 1) | u64::from(r.has_truth))
}

/// The tick's sequence number and whether it had truth, from its tag ([`tag`]).
fn untag(t: f64) -> (u64, bool) {
    let b = t.to_bits();
    (b >> 1, b & 1 == 1)
}

/// `a == b`, in a constant.
const fn same_name(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Which of `columns` are derived (named in `derived`).
const fn derived_mask<const W: usize>(columns: &[Column; W], derived: &[Derived]) -> [bool; W] {
    let mut mask = [false; W];
    let mut i = 0;
    while i < W {
        let mut k = 0;
        while k < derived.len() {
            if same_name(columns[i].name, derived[k].name) {
                mask[i] = true;
            }
            k += 1;
        }
        i += 1;
    }
    mask
}

/// `1.0` for `true`.
fn flag(b: bool) -> f64 {
    if b { 1.0 } else { 0.0 }
}

/// The true value if the backend has truth, else `NaN`.
fn truth(r: &TickRecord, v: f64) -> f64 {
    if r.has_truth { v } else { f64::NAN }
}

table!(MOTOR_COLUMNS, MOTOR_WIDTH, MOTOR_DERIVED, MOTOR_PRIMARY_WIDTH, MOTOR_TRUTH, motor_row, motor_primary_row, motor_tagged_row, |r| {
    "time_s" ["s"] Number Time "card time of the tick (sequence x period)" => r.time_s,
    "vel_ref_rad_s" ["rad/s"] Number Reference "velocity reference" => r.setpoint.vel_rad_s[0],
    "vel_meas_rad_s" ["rad/s"] Number Measured "velocity estimated from the encoder (filtered difference)" => r.out.vel_est_rad_s[0],
    "vel_true_rad_s" ["rad/s"] Number Truth "true velocity (simulator only; NaN otherwise)" => truth(r, r.truth.qd_rad_s[0]),
    "pos_ref_rad" ["rad"] Number Reference "position reference (integral of the velocity reference from the start position)" => r.setpoint.pos_rad[0],
    "pos_meas_rad" ["rad"] Number Measured "position from the encoder" => r.meas_pos_rad[0],
    "pos_true_rad" ["rad"] Number Truth "true position (simulator only; NaN otherwise)" => truth(r, r.truth.q_rad[0]),
    "vel_err_meas_rad_s" ["rad/s"] Number Errors "velocity reference minus the encoder estimate" => r.setpoint.vel_rad_s[0] - r.out.vel_est_rad_s[0],
    "vel_err_true_rad_s" ["rad/s"] Number Errors "velocity reference minus the true velocity" => r.setpoint.vel_rad_s[0] - truth(r, r.truth.qd_rad_s[0]),
    "u_nm" ["N m"] Number Command "feedback output u" => r.out.u_nm[0],
    "comp_nm" ["N m"] Number Command "disturbance compensation c (subtracted)" => r.out.comp_nm[0],
    "torque_cmd_nm" ["N m"] Number Command "torque command after the supervisor (zero in a faulting tick)" => r.torque_cmd_nm[0],
    "dac_v" ["V"] Number Command "DAC voltage written" => r.dac_v[0],
    "disturbance_true_nm" ["N m"] Number Truth "true external disturbance (simulator only)" => truth(r, r.truth.disturbance_nm[0]),
    "gamma_p" [""] Number Observer "adaptive gain Gamma_p (units follow the observer's error vector)" => r.out.gains[0][0],
    "gamma_i" [""] Number Observer "adaptive gain Gamma_i" => r.out.gains[0][1],
    "gamma_d" [""] Number Observer "adaptive gain Gamma_d" => r.out.gains[0][2],
    "saturated" ["flag"] Flag Command "the torque command was saturated this tick" => flag(r.saturated),
    "segment" [""] Number Reference "active reference segment (index into `metrics.segments` of summary.json)" => f64::from(r.segment),
    "following_err_meas_rad" ["rad"] Number Errors "following error: position reference minus the encoder position" => r.eval.following_meas_rad[0],
    "following_err_true_rad" ["rad"] Number Errors "following error from the true position (simulator only; NaN otherwise)" => r.eval.following_true_rad[0],
});

table!(ARM_COLUMNS, ARM_WIDTH, ARM_DERIVED, ARM_PRIMARY_WIDTH, ARM_TRUTH, arm_row, arm_primary_row, arm_tagged_row, |r| {
    "time_s" ["s"] Number Time "card time of the tick (sequence x period)" => r.time_s,
    "q1_ref_rad" ["rad"] Number Reference "joint 1 angle reference" => r.setpoint.pos_rad[0],
    "q2_ref_rad" ["rad"] Number Reference "joint 2 angle reference" => r.setpoint.pos_rad[1],
    "q1_meas_rad" ["rad"] Number Measured "joint 1 angle from the encoder" => r.meas_pos_rad[0],
    "q2_meas_rad" ["rad"] Number Measured "joint 2 angle from the encoder" => r.meas_pos_rad[1],
    "q1_true_rad" ["rad"] Number Truth "true joint 1 angle (simulator only; NaN otherwise)" => truth(r, r.truth.q_rad[0]),
    "q2_true_rad" ["rad"] Number Truth "true joint 2 angle (simulator only; NaN otherwise)" => truth(r, r.truth.q_rad[1]),
    "qd1_ref_rad_s" ["rad/s"] Number Reference "joint 1 velocity reference" => r.setpoint.vel_rad_s[0],
    "qd2_ref_rad_s" ["rad/s"] Number Reference "joint 2 velocity reference" => r.setpoint.vel_rad_s[1],
    "qd1_est_rad_s" ["rad/s"] Number Measured "joint 1 velocity estimated from the encoder" => r.out.vel_est_rad_s[0],
    "qd2_est_rad_s" ["rad/s"] Number Measured "joint 2 velocity estimated from the encoder" => r.out.vel_est_rad_s[1],
    "qd1_true_rad_s" ["rad/s"] Number Truth "true joint 1 velocity (simulator only)" => truth(r, r.truth.qd_rad_s[0]),
    "qd2_true_rad_s" ["rad/s"] Number Truth "true joint 2 velocity (simulator only)" => truth(r, r.truth.qd_rad_s[1]),
    "x_ref_m" ["m"] Number Reference "commanded tool point, x" => r.tool_ref_m[0],
    "y_ref_m" ["m"] Number Reference "commanded tool point, y" => r.tool_ref_m[1],
    "x_meas_m" ["m"] Number Measured "tool point from the encoder-measured joints, x" => r.eval.tool_meas_m[0],
    "y_meas_m" ["m"] Number Measured "tool point from the encoder-measured joints, y" => r.eval.tool_meas_m[1],
    "x_true_m" ["m"] Number Truth "tool point from the true joints, x (simulator only; NaN otherwise)" => r.eval.tool_true_m[0],
    "y_true_m" ["m"] Number Truth "tool point from the true joints, y (simulator only; NaN otherwise)" => r.eval.tool_true_m[1],
    "contour_err_meas_um" ["um"] Number Errors "contour error from the encoders: distance of the tool point to the path" => r.eval.contour_meas_m * 1e6,
    "contour_err_true_um" ["um"] Number Errors "contour error from the true joints (simulator only; NaN otherwise)" => r.eval.contour_true_m * 1e6,
    "u1_nm" ["N m"] Number Command "joint 1 feedback output u" => r.out.u_nm[0],
    "u2_nm" ["N m"] Number Command "joint 2 feedback output u" => r.out.u_nm[1],
    "ff1_nm" ["N m"] Number Command "joint 1 friction feed-forward" => r.out.ff_nm[0],
    "ff2_nm" ["N m"] Number Command "joint 2 friction feed-forward" => r.out.ff_nm[1],
    "comp1_nm" ["N m"] Number Command "joint 1 disturbance compensation c (subtracted)" => r.out.comp_nm[0],
    "comp2_nm" ["N m"] Number Command "joint 2 disturbance compensation c (subtracted)" => r.out.comp_nm[1],
    "torque1_cmd_nm" ["N m"] Number Command "joint 1 torque command after the supervisor" => r.torque_cmd_nm[0],
    "torque2_cmd_nm" ["N m"] Number Command "joint 2 torque command after the supervisor" => r.torque_cmd_nm[1],
    "dac1_v" ["V"] Number Command "joint 1 DAC voltage written" => r.dac_v[0],
    "dac2_v" ["V"] Number Command "joint 2 DAC voltage written" => r.dac_v[1],
    "friction1_true_nm" ["N m"] Number Truth "true friction torque at joint 1 (simulator only)" => truth(r, r.truth.friction_nm[0]),
    "friction2_true_nm" ["N m"] Number Truth "true friction torque at joint 2 (simulator only)" => truth(r, r.truth.friction_nm[1]),
    "gamma_p1" ["N m/rad"] Number Observer "joint 1 adaptive gain Gamma_p" => r.out.gains[0][0],
    "gamma_i1" ["N m/(rad s)"] Number Observer "joint 1 adaptive gain Gamma_i" => r.out.gains[0][1],
    "gamma_d1" ["N m s/rad"] Number Observer "joint 1 adaptive gain Gamma_d" => r.out.gains[0][2],
    "gamma_p2" ["N m/rad"] Number Observer "joint 2 adaptive gain Gamma_p" => r.out.gains[1][0],
    "gamma_i2" ["N m/(rad s)"] Number Observer "joint 2 adaptive gain Gamma_i" => r.out.gains[1][1],
    "gamma_d2" ["N m s/rad"] Number Observer "joint 2 adaptive gain Gamma_d" => r.out.gains[1][2],
    "saturated" ["flag"] Flag Command "the torque command was saturated this tick" => flag(r.saturated),
    "segment" [""] Number Reference "active reference segment (index into `metrics.segments` of summary.json)" => f64::from(r.segment),
    "lag_meas_um" ["um"] Number Errors "tracking error along the path from the encoders (the lag: arc length of the commanded point minus the tool point's; positive when behind; NaN without a commanded point)" => r.eval.lag_meas_m * 1e6,
    "lag_true_um" ["um"] Number Errors "the lag from the true joints (simulator only; NaN otherwise)" => r.eval.lag_true_m * 1e6,
    "following_err1_meas_rad" ["rad"] Number Errors "joint 1 following error: angle reference minus the encoder angle" => r.eval.following_meas_rad[0],
    "following_err2_meas_rad" ["rad"] Number Errors "joint 2 following error: angle reference minus the encoder angle" => r.eval.following_meas_rad[1],
    "following_err1_true_rad" ["rad"] Number Errors "joint 1 following error from the true angle (simulator only; NaN otherwise)" => r.eval.following_true_rad[0],
    "following_err2_true_rad" ["rad"] Number Errors "joint 2 following error from the true angle (simulator only; NaN otherwise)" => r.eval.following_true_rad[1],
});

/// A column that is an exact function of two other columns of its layout: `minuend -
/// subtrahend` as `f64` (IEEE subtraction: the same bits as the column's own value).
/// Parquet leaves these columns out (they cost as much as the signals themselves and
/// add nothing: zstd cannot see across columns); [`crate::timeseries::read_columns`]
/// computes them back, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Derived {
    /// The column's name.
    pub name: &'static str,
    /// The column subtracted from.
    pub minuend: &'static str,
    /// The column subtracted.
    pub subtrahend: &'static str,
    /// `NaN` where the difference is not finite (the evaluator's following errors);
    /// otherwise the difference as it is (`inf` included).
    pub nan_unless_finite: bool,
}

impl Derived {
    /// The column's value from its operands.
    #[inline]
    pub fn value(&self, minuend: f64, subtrahend: f64) -> f64 {
        let d = minuend - subtrahend;
        if self.nan_unless_finite && !d.is_finite() {
            f64::NAN
        } else {
            d
        }
    }

    /// The formula as text (`a - b`, for the Parquet schema metadata and the docs).
    pub fn formula(&self) -> String {
        let tail = if self.nan_unless_finite {
            " (NaN where not finite)"
        } else {
            ""
        };
        format!("{} - {}{tail}", self.minuend, self.subtrahend)
    }
}

const fn diff(name: &'static str, minuend: &'static str, subtrahend: &'static str) -> Derived {
    Derived {
        name,
        minuend,
        subtrahend,
        nan_unless_finite: false,
    }
}

const fn finite_diff(
    name: &'static str,
    minuend: &'static str,
    subtrahend: &'static str,
) -> Derived {
    Derived {
        name,
        minuend,
        subtrahend,
        nan_unless_finite: true,
    }
}

/// The motor layout's derived columns (the row function computes each from the same
/// expressions as its operands' columns; the evaluator's following error is the
/// reference minus the position where finite, NaN otherwise).
const MOTOR_DERIVED: [Derived; 4] = [
    diff("vel_err_meas_rad_s", "vel_ref_rad_s", "vel_meas_rad_s"),
    diff("vel_err_true_rad_s", "vel_ref_rad_s", "vel_true_rad_s"),
    finite_diff("following_err_meas_rad", "pos_ref_rad", "pos_meas_rad"),
    finite_diff("following_err_true_rad", "pos_ref_rad", "pos_true_rad"),
];

/// The arm layout's derived columns.
const ARM_DERIVED: [Derived; 4] = [
    finite_diff("following_err1_meas_rad", "q1_ref_rad", "q1_meas_rad"),
    finite_diff("following_err2_meas_rad", "q2_ref_rad", "q2_meas_rad"),
    finite_diff("following_err1_true_rad", "q1_ref_rad", "q1_true_rad"),
    finite_diff("following_err2_true_rad", "q2_ref_rad", "q2_true_rad"),
];

impl Layout {
    /// The layout's columns, in file order.
    pub fn columns(self) -> &'static [Column] {
        match self {
            Layout::Motor => &MOTOR_COLUMNS,
            Layout::Arm => &ARM_COLUMNS,
        }
    }

    /// The layout's derived columns (exact differences of two other columns).
    pub fn derived(self) -> &'static [Derived] {
        match self {
            Layout::Motor => &MOTOR_DERIVED,
            Layout::Arm => &ARM_DERIVED,
        }
    }

    /// Which columns (in file order) are the simulator's truth as the probe gives it,
    /// NaN in a tick without truth.
    pub fn truth_columns(self) -> &'static [bool] {
        match self {
            Layout::Motor => &MOTOR_TRUTH,
            Layout::Arm => &ARM_TRUTH,
        }
    }

    /// The derived column called `name`, if it is one.
    pub fn derived_column(self, name: &str) -> Option<&'static Derived> {
        self.derived().iter().find(|d| d.name == name)
    }

    /// The layout whose name is `name` (`motor`, `arm`).
    pub fn from_name(name: &str) -> Option<Layout> {
        match name {
            "motor" => Some(Layout::Motor),
            "arm" => Some(Layout::Arm),
            _ => None,
        }
    }

    /// The layout's name (`motor`, `arm`).
    pub fn name(self) -> &'static str {
        match self {
            Layout::Motor => "motor",
            Layout::Arm => "arm",
        }
    }

    /// The index of the column called `name`.
    pub fn column(self, name: &str) -> Option<usize> {
        self.columns().iter().position(|c| c.name == name)
    }

    /// The CSV header line (without the newline).
    pub fn header(self) -> String {
        let names: Vec<&str> = self.columns().iter().map(|c| c.name).collect();
        names.join(",")
    }
}

/// Rows a run of `ticks` ticks records with `every`: the ticks 0, N, 2N, ... plus,
/// at most, the tick a fault stopped it in.
pub fn recorded_rows(ticks: u64, every: u64) -> u64 {
    let every = every.max(1);
    let rows = ticks.div_ceil(every);
    if every > 1 {
        rows.saturating_add(1)
    } else {
        rows
    }
}

/// Most samples per plot series; longer runs are thinned by a fixed stride.
pub const MAX_PLOT_SAMPLES: usize = 200_000;

/// The columns the run's plots draw, kept in memory (every column of a layout would
/// hold the whole CSV in memory).
pub const PLOT_COLUMNS: &[&str] = &[
    "time_s",
    // motor
    "vel_ref_rad_s",
    "vel_true_rad_s",
    "vel_meas_rad_s",
    "vel_err_true_rad_s",
    "disturbance_true_nm",
    "comp_nm",
    "gamma_p",
    "gamma_i",
    "gamma_d",
    // arm
    "x_ref_m",
    "y_ref_m",
    "x_true_m",
    "y_true_m",
    "segment",
    "contour_err_meas_um",
    "contour_err_true_um",
    "gamma_p1",
    "gamma_i1",
    "gamma_d1",
    "gamma_p2",
    "gamma_i2",
    "gamma_d2",
];

/// Time series kept for plotting: named columns of the layout.
#[derive(Debug, Default, Clone)]
pub struct Series {
    /// `(column index in the layout, values)` of each kept column.
    kept: Vec<(usize, Vec<f64>)>,
    layout: Option<Layout>,
    /// Every `stride`-th recorded row is kept (1: every row; 0 in an empty series).
    stride: u64,
}

impl Series {
    fn new(layout: Layout, n: usize, keep_gains: bool, stride: u64) -> Self {
        let kept = PLOT_COLUMNS
            .iter()
            .filter(|name| keep_gains || !name.starts_with("gamma_"))
            .filter_map(|name| layout.column(name))
            .map(|i| (i, Vec::with_capacity(n)))
            .collect();
        Series {
            kept,
            layout: Some(layout),
            stride,
        }
    }

    /// The values of column `name` if it was kept for every recorded row (not thinned,
    /// see [`MAX_PLOT_SAMPLES`]): the same numbers the time-series file holds, in the
    /// same order. `None` if the column was not kept or the series is thinned.
    pub fn every_row(&self, name: &str) -> Option<&[f64]> {
        let i = self.layout.and_then(|l| l.column(name))?;
        if self.stride != 1 {
            return None;
        }
        self.kept
            .iter()
            .find(|(k, _)| *k == i)
            .map(|(_, v)| v.as_slice())
    }

    /// The kept values of column `name` (empty if it was not kept).
    pub fn get(&self, name: &str) -> &[f64] {
        let Some(i) = self.layout.and_then(|l| l.column(name)) else {
            return &[];
        };
        self.kept
            .iter()
            .find(|(k, _)| *k == i)
            .map_or(&[], |(_, v)| v.as_slice())
    }

    fn push(&mut self, row: &[f64]) {
        for (i, v) in &mut self.kept {
            v.push(row[*i]);
        }
    }
}

const _: () = assert!(
    ARM_PRIMARY_WIDTH >= MOTOR_PRIMARY_WIDTH,
    "the scratch row holds either layout"
);

/// Where a value of a whole row comes from, given the row the loop's thread stored.
#[derive(Debug, Clone, Copy)]
enum Source {
    /// The stored row's value at this index.
    Stored(usize),
    /// A derived column: its formula of the stored values at these indices.
    Derived(usize, usize, &'static Derived),
}

/// Makes whole rows (every column of the layout, in file order) from the rows the
/// loop's thread stores (a tag, [`tag`], and the columns that are not derived, truth
/// columns as the probe left them): on the writer thread, so that the loop moves 4
/// values a row fewer and selects nothing. A truth column of a tick without truth is
/// NaN (what the column table's `truth(r, v)` gives); a derived value is its formula
/// ([`Derived::value`]) of its operands, the same bits the column table computes.
#[derive(Debug, Clone)]
pub struct Expand {
    sources: Vec<Source>,
    /// Indices in the stored row of the truth columns.
    truth: Vec<usize>,
    stored_width: usize,
}

impl Expand {
    /// The expansion of `layout`'s stored rows.
    pub fn new(layout: Layout) -> Self {
        let columns = layout.columns();
        let stored: Vec<usize> = (0..columns.len())
            .filter(|&i| layout.derived_column(columns[i].name).is_none())
            .collect();
        // 1 + : the tag comes first
        let at = |name: &str| {
            1 + stored
                .iter()
                .position(|&i| columns[i].name == name)
                .expect("a derived column's operands are stored")
        };
        let sources = columns
            .iter()
            .map(|c| match layout.derived_column(c.name) {
                Some(d) => Source::Derived(at(d.minuend), at(d.subtrahend), d),
                None => Source::Stored(at(c.name)),
            })
            .collect();
        let truth = stored
            .iter()
            .filter(|&&i| layout.truth_columns()[i])
            .map(|&i| at(columns[i].name))
            .collect();
        Expand {
            sources,
            truth,
            stored_width: 1 + stored.len(),
        }
    }

    /// Values per stored row (the tag and the columns that are not derived).
    pub fn stored_width(&self) -> usize {
        self.stored_width
    }

    /// Values per whole row.
    pub fn width(&self) -> usize {
        self.sources.len()
    }

    /// The whole row of one stored row (`stored`, its truth columns made NaN here for a
    /// tick without truth) into `out`; returns the tick's sequence number and whether
    /// it had truth (its tag).
    pub fn row(&self, stored: &mut [f64], out: &mut [f64]) -> (u64, bool) {
        let (seq, has_truth) = untag(stored[0]);
        if !has_truth {
            for &i in &self.truth {
                stored[i] = f64::NAN;
            }
        }
        for (v, src) in out.iter_mut().zip(&self.sources) {
            *v = match *src {
                Source::Stored(i) => stored[i],
                Source::Derived(a, b, d) => d.value(stored[a], stored[b]),
            };
        }
        (seq, has_truth)
    }
}

/// Rows per block of the recorder's ring.
pub const BLOCK_ROWS: u64 = 512;

/// Default capacity of the recorder's ring, rows (64 blocks of [`BLOCK_ROWS`]: 32 768
/// rows, 33 s at 1 kHz or 0.3 s at 100 kHz of a writer that does not keep up, at most
/// 12 MB for the arm's 47 columns).
pub const DEFAULT_RING_ROWS: u64 = 64 * BLOCK_ROWS;

/// What a [`RunRecorder`] keeps and how.
#[derive(Debug, Clone, Copy)]
pub struct RecorderOptions {
    /// Ticks of the run (sizes the buffers once).
    pub ticks: u64,
    /// Keep the plot series.
    pub keep_series: bool,
    /// Keep the gain columns among them.
    pub keep_gains: bool,
    /// Record every `every`-th tick (`output.record_every`, at least 1).
    pub every: u64,
    /// Capacity of the ring between the loop and the writer thread, rows (rounded up to
    /// whole blocks, at most the rows the run records plus one block).
    pub ring_rows: u64,
}

impl RecorderOptions {
    /// Every tick, no plot series, the default ring.
    pub fn new(ticks: u64) -> Self {
        RecorderOptions {
            ticks,
            keep_series: false,
            keep_gains: false,
            every: 1,
            ring_rows: DEFAULT_RING_ROWS,
        }
    }
}

/// How full the recorder's ring got (reported with `--realtime`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RingStats {
    /// Capacity, rows.
    pub capacity_rows: u64,
    /// Most rows recorded but not yet written at any block hand-off.
    pub high_water_rows: u64,
    /// Block hand-offs at which the loop had to wait for the writer (the ring was full).
    pub stalls: u64,
}

/// One block of rows, row-major.
struct Block {
    /// A block's worth of values, allocated once (the loop writes each row in place).
    vals: Vec<f64>,
    /// Values filled (whole rows).
    len: usize,
}

impl Block {
    fn new(block_len: usize) -> Self {
        Block {
            vals: vec![0.0; block_len],
            len: 0,
        }
    }
}

/// What the writer thread hands back at the end.
struct WriterDone {
    series: Series,
    result: std::io::Result<()>,
}

/// The first row the writer thread got holding a value that is not finite where a
/// number was computed (`(tick, column)`, as [`RunRecorder::first_non_finite`]): shared,
/// so that it is known even if the writer thread panics after finding it.
type FirstNonFinite = Arc<Mutex<Option<(u64, &'static str)>>>;

/// The loop's end of the ring: the block being filled, the channels, the writer.
struct Ring {
    current: Block,
    block_len: usize,
    /// Values per row.
    width: u64,
    full_tx: Option<SyncSender<Block>>,
    free_rx: Receiver<Block>,
    writer: Option<JoinHandle<WriterDone>>,
    /// Rows the writer has written (or dropped after an error).
    done_rows: Arc<AtomicU64>,
    /// The writer's first error, once there is one.
    failed: Arc<Mutex<Option<String>>>,
    /// The first non-finite row the writer found.
    non_finite_at: FirstNonFinite,
    stats: RingStats,
    /// Rows handed to the writer so far.
    sent_rows: u64,
}

impl std::fmt::Debug for Ring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ring").field("stats", &self.stats).finish()
    }
}

/// The writer thread: make each block's whole rows (`expand`, into `whole`: a block's
/// worth, allocated by the caller), check them for non-finite values (the first is
/// handed back), write them, keep the plot series, hand the block back.
#[allow(clippy::too_many_arguments)]
fn writer_thread(
    layout: Layout,
    mut out: Option<Box<dyn RowWriter>>,
    mut series: Option<Series>,
    stride: u64,
    expand: Expand,
    mut whole: Vec<f64>,
    full_rx: Receiver<Block>,
    free_tx: SyncSender<Block>,
    done_rows: Arc<AtomicU64>,
    failed: Arc<Mutex<Option<String>>>,
    non_finite_at: FirstNonFinite,
) -> WriterDone {
    let mut result = Ok(());
    let mut row_index = 0u64;
    let mut first_non_finite = None;
    let width = expand.width();
    while let Ok(mut block) = full_rx.recv() {
        let rows = block.len / expand.stored_width();
        let whole = &mut whole[..rows * width];
        let len = block.len;
        for (s, o) in block.vals[..len]
            .chunks_exact_mut(expand.stored_width())
            .zip(whole.chunks_exact_mut(width))
        {
            let (seq, has_truth) = expand.row(s, o);
            if first_non_finite.is_none()
                && !all_finite_halves(o)
                && let Some(c) = non_finite(layout.columns(), o, has_truth)
            {
                first_non_finite = Some((seq, c));
                *non_finite_at.lock().unwrap_or_else(|p| p.into_inner()) = first_non_finite;
            }
        }
        // The loop may have stopped taking blocks back (at its end): nothing to do.
        let _ = free_tx.send(block);
        if result.is_ok()
            && let Some(w) = &mut out
            && let Err(e) = w.write_rows(whole)
        {
            *failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(e.to_string());
            result = Err(e);
        }
        if let Some(s) = &mut series {
            for r in whole.chunks_exact(width) {
                if row_index.is_multiple_of(stride) {
                    s.push(r);
                }
                row_index += 1;
            }
        }
        done_rows.fetch_add(rows as u64, Ordering::Release);
    }
    if let Some(w) = out.take() {
        let end = w.finish();
        if result.is_ok() {
            result = end;
        }
    }
    WriterDone {
        series: series.unwrap_or_default(),
        result,
    }
}

/// Records a run: on the loop's thread it only stores each recorded tick's row (the
/// column table) into a preallocated block, and checks the ticks it does not record
/// for non-finite values (the writer thread checks the recorded ones); full blocks go through a bounded ring (two channels of
/// preallocated blocks, full ones to the writer thread and empty ones back) to a writer
/// thread that formats and writes them ([`RowWriter`]) and keeps the plot series. No
/// formatting, I/O or allocation on the loop's thread; when the writer falls a whole
/// ring behind, the loop waits for it (counted in [`RingStats::stalls`]) rather than
/// dropping rows.
#[derive(Debug)]
pub struct RunRecorder {
    layout: Layout,
    ring: Option<Ring>,
    /// The ring's figures once it is closed.
    ring_final: RingStats,
    /// The series kept for plotting (filled by [`RunRecorder::finish`]).
    pub series: Series,
    /// Rows recorded (handed to the writer; each written whole to the file, when there
    /// is one).
    pub rows: u64,
    /// Ticks seen (recorded or skipped by the decimation).
    pub ticks: u64,
    /// Record every `every`-th tick (`output.record_every`).
    every: u64,
    /// The index (in [`RunRecorder::ticks`]) of the next tick to record.
    next_recorded: u64,
    /// The row of a tick that is not handed to a writer thread (not recorded, or a
    /// recorder without one), wide enough for either layout.
    scratch: [f64; ARM_PRIMARY_WIDTH],
    /// The first row holding a value that is not finite where a number was computed
    /// (`(tick, column)`): an overflowing model, a diverging controller. NaN in a truth
    /// column of a run without truth is by design and not counted. Every tick is
    /// checked, recorded or not: on the loop's thread when it is not handed to the
    /// writer thread, on the writer thread when it is; complete once
    /// [`RunRecorder::finish`] has joined the writer.
    pub first_non_finite: Option<(u64, &'static str)>,
}

/// Whether every value is finite and below 2^1023 in magnitude (its exponent bits are
/// neither all ones nor all ones but the last), so that the difference of any two of
/// them is finite too: |a - b| <= |a| + |b| <= 2 (2^1023 - 2^970) = `f64::MAX`, which
/// rounding cannot exceed. True for a stored row (the columns that are not derived)
/// means its whole row, derived columns included, is finite; false sends the row to the
/// exact check of the whole row. Branch-free over the row (the compiler vectorises the
/// and-add-or), where `Iterator::all`'s early exit cost ~8 instructions a value
/// (callgrind: 172 of the motor's and 354 of the arm's recording instructions per tick).
#[inline(always)]
fn all_finite_halves(vals: &[f64]) -> bool {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    // exponent bits 0x7fe or 0x7ff + two exponent steps carry into the sign bit; any
    // smaller exponent does not: and, add, or only (no compare, no branch per value).
    let mut any = 0u64;
    for v in vals {
        any |= (v.to_bits() & EXP).wrapping_add(2 << 52);
    }
    any >> 63 == 0
}

/// The first column of `vals` that is not finite where a value is expected: every
/// column, except the `_true` ones of a run without truth (NaN by design).
/// Called only for a row that is not all finite (rare: out of line).
#[cold]
#[inline(never)]
fn non_finite(columns: &'static [Column], vals: &[f64], has_truth: bool) -> Option<&'static str> {
    columns
        .iter()
        .zip(vals)
        .find(|(c, v)| !v.is_finite() && (has_truth || !v.is_nan() || !c.name.contains("_true")))
        .map(|(c, _)| c.name)
}

impl RunRecorder {
    /// A recorder writing through `out` (its header already written), on a writer
    /// thread started here; `None` and no series: no thread, the rows are only checked.
    pub fn new(
        layout: Layout,
        out: Option<Box<dyn RowWriter>>,
        opts: RecorderOptions,
    ) -> std::io::Result<Self> {
        let every = opts.every.max(1);
        let rows = recorded_rows(opts.ticks, every);
        let mut rec = RunRecorder {
            layout,
            ring: None,
            ring_final: RingStats::default(),
            series: Series::default(),
            rows: 0,
            ticks: 0,
            every,
            next_recorded: 0,
            scratch: [0.0; ARM_PRIMARY_WIDTH],
            first_non_finite: None,
        };
        if out.is_none() && !opts.keep_series {
            return Ok(rec);
        }
        // The plots draw at most a few thousand points per series (min/max decimation
        // in the plot crate), so the series keep every row only up to MAX_PLOT_SAMPLES
        // and are thinned by a fixed stride beyond: an hour at 1 kHz keeps 200 000
        // samples, not 3.6 million (the file keeps every recorded row).
        let stride = rows
            .saturating_add(1)
            .div_ceil(MAX_PLOT_SAMPLES as u64)
            .max(1);
        let series = opts.keep_series.then(|| {
            Series::new(
                layout,
                (rows.saturating_add(1) / stride + 1) as usize,
                opts.keep_gains,
                stride,
            )
        });
        let expand = Expand::new(layout);
        let width = expand.stored_width();
        let block_rows = BLOCK_ROWS.min(rows.max(1));
        let blocks = opts
            .ring_rows
            .div_ceil(block_rows)
            .clamp(2, rows.div_ceil(block_rows) + 1);
        let block_len = block_rows as usize * width;
        let (full_tx, full_rx) = sync_channel::<Block>(blocks as usize);
        let (free_tx, free_rx) = sync_channel::<Block>(blocks as usize);
        // One block is the loop's, the rest wait in the free channel.
        for _ in 1..blocks {
            let _ = free_tx.send(Block::new(block_len));
        }
        // The writer's whole rows of a block, allocated here (not on its thread).
        let whole = vec![0.0; block_rows as usize * expand.width()];
        let done_rows = Arc::new(AtomicU64::new(0));
        let failed = Arc::new(Mutex::new(None));
        let non_finite_at: FirstNonFinite = Arc::new(Mutex::new(None));
        let writer = {
            let (done_rows, failed, at) =
                (done_rows.clone(), failed.clone(), non_finite_at.clone());
            std::thread::Builder::new()
                .name("servolab-writer".into())
                .spawn(move || {
                    writer_thread(
                        layout, out, series, stride, expand, whole, full_rx, free_tx, done_rows,
                        failed, at,
                    )
                })?
        };
        rec.ring = Some(Ring {
            current: Block::new(block_len),
            block_len,
            width: width as u64,
            full_tx: Some(full_tx),
            free_rx,
            writer: Some(writer),
            done_rows,
            failed,
            non_finite_at,
            stats: RingStats {
                capacity_rows: blocks * block_rows,
                ..RingStats::default()
            },
            sent_rows: 0,
        });
        Ok(rec)
    }

    /// How full the ring got (zeros without one).
    pub fn ring_stats(&self) -> RingStats {
        self.ring.as_ref().map_or(self.ring_final, |r| r.stats)
    }

    /// Hand the loop's current block to the writer and take an empty one. Never
    /// allocates: the blocks are all made up front; waits while the writer holds every
    /// block.
    fn hand_off(ring: &mut Ring) -> std::io::Result<()> {
        if let Some(msg) = ring
            .failed
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
        {
            return Err(std::io::Error::other(msg.clone()));
        }
        let Some(tx) = &ring.full_tx else {
            return Ok(());
        };
        let in_flight = ring.sent_rows + ring.current.len as u64 / ring.width
            - ring.done_rows.load(Ordering::Acquire);
        ring.stats.high_water_rows = ring.stats.high_water_rows.max(in_flight);
        let mut next = match ring.free_rx.try_recv() {
            Ok(b) => b,
            Err(TryRecvError::Disconnected) => {
                return Err(std::io::Error::other("the writer thread ended early"));
            }
            Err(TryRecvError::Empty) => {
                ring.stats.stalls += 1;
                let mut spins = 0u32;
                loop {
                    match ring.free_rx.try_recv() {
                        Ok(b) => break b,
                        Err(TryRecvError::Empty) => {
                            spins += 1;
                            if spins < 64 {
                                std::thread::yield_now();
                            } else {
                                std::thread::sleep(std::time::Duration::from_micros(20));
                            }
                        }
                        Err(TryRecvError::Disconnected) => {
                            return Err(std::io::Error::other("the writer thread ended early"));
                        }
                    }
                }
            }
        };
        next.len = 0;
        let full = std::mem::replace(&mut ring.current, next);
        ring.sent_rows += full.len as u64 / ring.width;
        // The channel holds every block there is: it is never full.
        tx.send(full)
            .map_err(|_| std::io::Error::other("the writer thread ended early"))
    }

    /// Hand the last rows to the writer, wait for it, and take the plot series. Called
    /// once, on every exit path of a run; the writer's first error is returned.
    pub fn finish(&mut self) -> std::io::Result<()> {
        let Some(mut ring) = self.ring.take() else {
            return Ok(());
        };
        let handed = if ring.current.len == 0 {
            Ok(())
        } else {
            let handed = Self::hand_off(&mut ring);
            if handed.is_err()
                && ring.current.len > 0
                && let Some(tx) = &ring.full_tx
            {
                // After a write error the writer still checks the rows it gets for
                // non-finite values (it writes nothing more): the last rows go to it
                // too, as the loop's own check of them did. The channel holds every
                // block there is: never full.
                let _ = tx.send(std::mem::replace(&mut ring.current, Block::new(0)));
            }
            handed
        };
        self.ring_final = ring.stats;
        drop(ring.full_tx.take());
        let joined = ring.writer.take().map(JoinHandle::join);
        // The first non-finite row of the run: the loop's (ticks it did not hand over)
        // or the writer's (the rows it got), whichever tick came first; the writer's
        // is known even if it panicked afterwards.
        let writer_found = *ring.non_finite_at.lock().unwrap_or_else(|p| p.into_inner());
        self.first_non_finite = match (self.first_non_finite, writer_found) {
            (Some(a), Some(b)) => Some(if b.0 < a.0 { b } else { a }),
            (a, b) => a.or(b),
        };
        let done = match joined {
            Some(Ok(done)) => done,
            Some(Err(_)) => return Err(std::io::Error::other("the writer thread panicked")),
            None => return Ok(()),
        };
        self.series = done.series;
        done.result.and(handed)
    }

    /// Record one tick. A recorded tick with a writer thread is stored straight into
    /// the block (`tagged_row`: its tag, every column but the derived ones, truth as the
    /// probe gave it) and left to the writer thread to make whole and check for
    /// non-finite values, so the loop's thread moves each value once and checks
    /// nothing. Any other tick (not recorded, or no writer) is checked here: its row
    /// without the derived columns (`row`, into a scratch row), and when that may hold
    /// a non-finite value the whole row (`whole_row`, derived columns included, out of
    /// line), as the writer checks it.
    #[inline]
    fn push<const W: usize, const S: usize, const F: usize>(
        &mut self,
        r: &TickRecord,
        row: impl Fn(&TickRecord, &mut [f64; W]),
        tagged_row: impl Fn(&TickRecord, &mut [f64; S]),
        whole_row: impl Fn(&TickRecord) -> [f64; F],
    ) -> std::io::Result<()> {
        // ticks 0, N, 2N, ...: the next recorded tick's index, not a division per tick
        let k = self.ticks;
        self.ticks = k + 1;
        let due = k == self.next_recorded;
        if due {
            self.next_recorded = k + self.every;
        }
        let recorded = due || r.fault;
        if recorded && let Some(ring) = &mut self.ring {
            self.rows += 1;
            let b = &mut ring.current;
            let at = b.len;
            let vals: &mut [f64; S] = (&mut b.vals[at..at + S])
                .try_into()
                .expect("a block holds whole rows");
            tagged_row(r, vals);
            b.len = at + S;
            if at + 2 * S > ring.block_len {
                Self::hand_off(ring)?;
            }
            return Ok(());
        }
        let vals: &mut [f64; W] = (&mut self.scratch[..W])
            .try_into()
            .expect("the scratch row is the widest layout's");
        row(r, vals);
        if self.first_non_finite.is_none()
            && !all_finite_halves(vals)
            && let Some(c) = non_finite(self.layout.columns(), &whole_row(r), r.has_truth)
        {
            self.first_non_finite = Some((r.seq, c));
        }
        if recorded {
            self.rows += 1;
        }
        Ok(())
    }
}

impl Sink for RunRecorder {
    #[inline]
    fn record(&mut self, r: &mut TickRecord) -> std::io::Result<()> {
        match self.layout {
            Layout::Motor => self.push(r, motor_primary_row, motor_tagged_row, motor_row),
            Layout::Arm => self.push(r, arm_primary_row, arm_tagged_row, arm_row),
        }
    }
}

/// The column reference of `timeseries.csv` as Markdown (what `docs/outputs.md`
/// holds; a test keeps the two equal).
pub fn outputs_markdown() -> String {
    let mut s = String::from(
        "# The time series: formats and column reference\n\n\
         Generated from the column tables in `crates/runner/src/record.rs` (the single \
         source of the time-series schema; `cargo test` checks this file against them). A \
         run writes one time-series file beside its `summary.json`, in the format of \
         `output.format` (`--format`), with the same columns in each:\n\n\
         | format | file | for | layout |\n|---|---|---|---|\n\
         | `csv` (default) | `timeseries.csv` | any tool; small runs | one row per recorded tick, comma-separated, a header of column names; numbers in their shortest round-trip form (`NaN` where unknown), flags `0` or `1` |\n\
         | `parquet` | `timeseries.parquet` | pandas, polars, DuckDB, MATLAB, Arrow | one column per CSV column and name, except the derived ones (the `derived` column below: an exact difference of two other columns, which Parquet leaves out and `servolab compare`/`reproduce` compute back bit for bit); numbers `Float64` (`NaN` where unknown), flags `Boolean`; each field's `unit` and `description` in the Arrow field metadata, `servolab.layout` (`arm`/`motor`) and `servolab.derived` (a JSON object: each derived column's formula, `a - b`) in the schema metadata; zstd-compressed, numbers byte-stream-split encoded, one data page per column and row group of 131 072 rows |\n\
         | `mcap` | `timeseries.mcap` | Foxglove, PlotJuggler | one channel per signal group (the `group` column below), topic `/servolab/<group>`, JSON messages with a JSON Schema (`jsonschema`) giving each field's `unit`; one message per group and recorded tick, logged at the tick's time, each holding `time_s` and the group's columns; a non-finite number is `null`; zstd-compressed chunks |\n\n\
         Every column name ends in its unit. The row of a tick in which a fault stopped the \
         run is written with a zero command. `output.record_every = N` (`--record-every N`) \
         keeps the ticks 0, N, 2N, ... (and the tick a fault stopped the run in); the \
         metrics of `summary.json` are computed from every tick regardless, the plots draw \
         the recorded rows, and the manifest entry of the file states `every_ticks` and \
         `rows`. `servolab compare` reads whichever format a run wrote. `servolab reproduce` \
         draws its figures from the columns each run kept in memory, the numbers the file \
         holds (it reads the file only when a series was thinned); `reproduce --format \
         parquet` writes its runs in Parquet, and the figures are the same.\n\n\
         The loop's thread only copies each recorded tick's row into a preallocated block; a \
         writer thread formats and writes the blocks (see docs/architecture.md). With \
         `--realtime`, `summary.json` reports the ring between them as `loop.record_ring`: \
         `capacity_rows`, `high_water_rows` (most rows waiting for the writer at once) and \
         `stalls` (times the loop waited for a full ring; 0 in a healthy run).\n",
    );
    for (title, layout) in [
        ("Motor experiments (`[rig.motor]`)", Layout::Motor),
        ("Arm experiments (`[rig.arm]`)", Layout::Arm),
    ] {
        s.push_str(&format!(
            "\n## {title}\n\n| # | column | unit | group | derived | what |\n|---|---|---|---|---|---|\n"
        ));
        for (i, c) in layout.columns().iter().enumerate() {
            let unit = if c.unit.is_empty() { "–" } else { c.unit };
            let group = if c.group == Group::Time {
                "all"
            } else {
                c.group.name()
            };
            let derived = layout
                .derived_column(c.name)
                .map_or_else(String::new, |d| format!("`{}`", d.formula()));
            s.push_str(&format!(
                "| {} | `{}` | {} | {} | {} | {} |\n",
                i + 1,
                c.name,
                unit,
                group,
                derived,
                c.description
            ));
        }
    }
    s.push_str(
        "\n# `summary.json`: the `metrics` object\n\n\
         Every error figure is an object `{aiae, rms, max}` (the whole-run velocity errors \
         `{rms, max}`) over the metrics window; a figure that is not defined for the run (no \
         samples in the window, no truth on a real card) is `null` or left out, never zeros; \
         a key that does not apply to the experiment is left out. (`cargo test` checks this list against the \
         keys of real arm and motor runs.)\n\n| key | unit | experiment | what |\n|---|---|---|---|\n",
    );
    for (key, unit, exp, what) in METRICS_KEYS {
        s.push_str(&format!("| `{key}` | {unit} | {exp} | {what} |\n"));
    }
    s.push_str(
        "\n# Provenance: what a run folder says about how it was made\n\n\
         Beside its outputs a run writes `config.toml`: the config it ran, after every \
         override (`--set`, `--duration`, `--seed`), as TOML `servolab run` accepts; running \
         it again on the same card reproduces `timeseries.csv` byte for byte (data files a \
         reference names, a waypoint CSV or a G-code program, are found relative to the \
         folder of the config that names them: copy them beside it, or use absolute paths). \
         `summary.json` names the `config` file it came from, the `seed`, the `backend`, \
         the servolab `version` and the `host` (`cpu` model, logical `cpus`, `os` and kernel \
         release), and lists every file of the folder with its size in `manifest` \
         (written last: see docs/architecture.md on run folders).\n",
    );
    s
}

/// The keys of `summary.json`'s `metrics` object (and of each entry of its
/// `segments`), for docs/outputs.md: `(key, unit, experiment, what)`.
pub const METRICS_KEYS: &[(&str, &str, &str, &str)] = &[
    (
        "window_s",
        "s",
        "all",
        "`[start, end]` of the metrics window: `scenario.metrics_start_s` to `scenario.metrics_end_s` or the end of the run",
    ),
    ("samples", "–", "all", "ticks counted in the window"),
    (
        "contour_error_um",
        "um",
        "arm",
        "contour error from the encoders: distance of the tool point to the commanded path",
    ),
    (
        "contour_error_true_um",
        "um",
        "arm",
        "the contour error from the true joints (simulator only)",
    ),
    (
        "lag_um",
        "um",
        "arm",
        "tracking error along the path (the lag): arc length of the commanded point minus the tool point's, from the encoders",
    ),
    (
        "lag_true_um",
        "um",
        "arm",
        "the lag from the true joints (simulator only)",
    ),
    (
        "velocity_error_rad_s",
        "rad/s",
        "motor",
        "velocity reference minus the encoder estimate",
    ),
    (
        "velocity_error_true_rad_s",
        "rad/s",
        "motor",
        "velocity reference minus the true velocity (simulator only)",
    ),
    (
        "following_error_rad",
        "rad",
        "all",
        "one entry per axis: position reference minus the encoder position",
    ),
    (
        "following_error_true_rad",
        "rad",
        "all",
        "one entry per axis: the following error from the true position (simulator only)",
    ),
    (
        "segments",
        "–",
        "all",
        "one object per reference segment, in order, with `segment` (the CSV column's index), `origin` (the spec field or file line it comes from), `window_s` (its first and last counted time, `null` if none), `samples`, and its own `contour_error_um`, `contour_error_true_um`, `lag_um`, `lag_true_um` (arm) or `velocity_error_rad_s`, `velocity_error_true_rad_s` (motor)",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// `all_finite_halves` is false for a row with a NaN or an infinity in any position,
    /// or a value of magnitude 2^1023 or more, and true for smaller finite extremes
    /// (subnormals, the largest double below 2^1023, -0); the difference of any two
    /// values it accepts is finite.
    #[test]
    fn all_finite_halves_finds_every_value_a_difference_could_overflow() {
        let below = f64::from_bits(2f64.powi(1023).to_bits() - 1);
        let mut row = [1.0, -0.0, below, -below, f64::MIN_POSITIVE, 5e-324, -3.5];
        assert!(all_finite_halves(&row));
        for a in row {
            for b in row {
                assert!((a - b).is_finite(), "{a} - {b}");
            }
        }
        for bad in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -f64::NAN,
            f64::MAX,
            -f64::MAX,
            2f64.powi(1023),
        ] {
            for i in 0..row.len() {
                let keep = row[i];
                row[i] = bad;
                assert!(!all_finite_halves(&row), "{bad} at {i}");
                row[i] = keep;
            }
        }
    }

    /// A tick of the motor or the arm with every field distinct, the evaluator's
    /// following errors as it computes them (the difference where finite, NaN else).
    fn tick(k: f64, has_truth: bool) -> TickRecord {
        let mut r = TickRecord {
            seq: 7,
            time_s: 0.125 * k,
            has_truth,
            saturated: k > 1.0,
            segment: 2,
            ..TickRecord::default()
        };
        for a in 0..2 {
            let x = k + a as f64;
            r.setpoint.pos_rad[a] = 0.3 * x;
            r.setpoint.vel_rad_s[a] = -1.7 * x;
            r.meas_pos_rad[a] = 0.29 * x;
            r.out.vel_est_rad_s[a] = -1.69 * x;
            r.truth.q_rad[a] = 0.31 * x;
            r.truth.qd_rad_s[a] = -1.71 * x;
            r.out.u_nm[a] = 0.01 * x;
            r.out.comp_nm[a] = 0.02 * x;
            r.torque_cmd_nm[a] = 0.03 * x;
            r.dac_v[a] = 0.04 * x;
        }
        r
    }

    fn evaluate(r: &mut TickRecord) {
        for a in 0..2 {
            let e = r.setpoint.pos_rad[a] - r.meas_pos_rad[a];
            r.eval.following_meas_rad[a] = if e.is_finite() { e } else { f64::NAN };
            let e = r.setpoint.pos_rad[a] - r.truth.q_rad[a];
            r.eval.following_true_rad[a] = if r.has_truth && e.is_finite() {
                e
            } else {
                f64::NAN
            };
        }
    }

    /// The loop's stored row (tag, raw truth) made whole by the writer's [`Expand`] is
    /// the column table's whole row, bit for bit (NaN alike), with and without truth
    /// (the probe's values left in a tick without truth become NaN) and with infinite
    /// or NaN operands (an infinite difference, a NaN following error); the tag gives
    /// back the tick's sequence number and truth flag.
    #[test]
    fn expanded_rows_are_the_column_tables_rows() {
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        let mut ticks = Vec::new();
        for has_truth in [true, false] {
            ticks.push(tick(0.5, has_truth));
            ticks.push(tick(3.0, has_truth));
            let mut r = tick(1.5, has_truth);
            r.setpoint.vel_rad_s[0] = f64::INFINITY;
            r.meas_pos_rad[1] = f64::NEG_INFINITY;
            r.truth.q_rad[0] = f64::NAN;
            ticks.push(r);
            let mut r = tick(2.0, has_truth);
            r.setpoint.pos_rad = [f64::MAX, -f64::MAX];
            r.meas_pos_rad = [-f64::MAX, f64::MAX];
            ticks.push(r);
        }
        for r in &mut ticks {
            evaluate(r);
        }
        for r in &ticks {
            let e = Expand::new(Layout::Motor);
            let mut stored = [0.0; MOTOR_PRIMARY_WIDTH + 1];
            motor_tagged_row(r, &mut stored);
            // the loop stores the probe's value as it is (no select per value)
            assert!(stored.contains(&r.truth.qd_rad_s[0]), "{stored:?}");
            let mut whole = [0.0; MOTOR_WIDTH];
            assert_eq!(e.row(&mut stored, &mut whole), (r.seq, r.has_truth));
            for (i, (a, b)) in whole.iter().zip(motor_row(r)).enumerate() {
                assert!(same(*a, b), "motor {}: {a} vs {b}", MOTOR_COLUMNS[i].name);
            }
            let e = Expand::new(Layout::Arm);
            let mut stored = [0.0; ARM_PRIMARY_WIDTH + 1];
            arm_tagged_row(r, &mut stored);
            let mut whole = [0.0; ARM_WIDTH];
            assert_eq!(e.row(&mut stored, &mut whole), (r.seq, r.has_truth));
            for (i, (a, b)) in whole.iter().zip(arm_row(r)).enumerate() {
                assert!(same(*a, b), "arm {}: {a} vs {b}", ARM_COLUMNS[i].name);
            }
        }
    }

    /// The non-finite check of the stored row names the same tick and column as the
    /// check of the whole row would: a derived column that overflows from finite
    /// operands (`vel_ref_rad_s - vel_meas_rad_s` = inf, a following error that is NaN
    /// because its difference overflowed) is found, and a run without truth does not
    /// count its NaN truth columns.
    #[test]
    fn a_derived_column_that_overflows_is_named() {
        let run = |r: &TickRecord| {
            let mut rec = RunRecorder::new(Layout::Motor, None, RecorderOptions::new(1)).unwrap();
            let mut r = *r;
            rec.record(&mut r).unwrap();
            rec.first_non_finite
        };
        let mut r = tick(1.0, false);
        evaluate(&mut r);
        assert_eq!(run(&r), None);
        let mut r = tick(1.0, true);
        r.setpoint.vel_rad_s[0] = f64::MAX;
        r.out.vel_est_rad_s[0] = -f64::MAX;
        evaluate(&mut r);
        assert_eq!(run(&r), Some((7, "vel_err_meas_rad_s")));
        let mut r = tick(1.0, true);
        r.setpoint.pos_rad[0] = -f64::MAX;
        r.meas_pos_rad[0] = f64::MAX;
        evaluate(&mut r);
        assert_eq!(run(&r), Some((7, "following_err_meas_rad")));
        let mut r = tick(1.0, true);
        r.out.comp_nm[0] = f64::NAN;
        evaluate(&mut r);
        assert_eq!(run(&r), Some((7, "comp_nm")));
    }

    /// The truth columns the writer makes NaN in a tick without truth are exactly the
    /// columns the table gives NaN then while the probe's state is finite (the truth
    /// selects): 3 for the motor, 6 for the arm.
    #[test]
    fn the_truth_columns_are_the_truth_selects() {
        let r = tick(1.0, false);
        for (layout, whole) in [
            (Layout::Motor, motor_row(&r).to_vec()),
            (Layout::Arm, arm_row(&r).to_vec()),
        ] {
            let mut with = tick(1.0, true);
            evaluate(&mut with);
            let with = match layout {
                Layout::Motor => motor_row(&with).to_vec(),
                Layout::Arm => arm_row(&with).to_vec(),
            };
            let selects: Vec<bool> = whole
                .iter()
                .zip(&with)
                .map(|(a, b)| a.is_nan() && b.is_finite())
                .collect();
            // the evaluator's true columns are NaN without truth too, but not selects
            let derived_or_eval = |n: &str| {
                layout.derived_column(n).is_some()
                    || ["x_true_m", "y_true_m", "contour_err_true_um", "lag_true_um"].contains(&n)
            };
            for (i, c) in layout.columns().iter().enumerate() {
                if !derived_or_eval(c.name) {
                    assert_eq!(layout.truth_columns()[i], selects[i], "{}", c.name);
                }
            }
            let n = layout.truth_columns().iter().filter(|t| **t).count();
            assert_eq!(n, if layout == Layout::Motor { 3 } else { 6 });
        }
    }

    /// With a writer thread the recorded rows are checked there and the others on the
    /// loop's thread; after `finish` the recorder names the first non-finite tick and
    /// column of the run either way, as the loop's own check of every tick would: a
    /// recorded tick's, an unrecorded tick's (`every` 3), the earlier of the two, and a
    /// NaN truth column of a tick without truth not at all.
    #[test]
    fn a_non_finite_value_is_named_on_either_thread() {
        let run = |every: u64, bad: &[(u64, bool)]| {
            let opts = RecorderOptions {
                keep_series: true,
                every,
                ..RecorderOptions::new(12)
            };
            let mut rec = RunRecorder::new(Layout::Motor, None, opts).unwrap();
            for k in 0..12u64 {
                let mut r = tick(1.0, true);
                r.seq = k + 1;
                if let Some(&(_, comp)) = bad.iter().find(|(t, _)| *t == k) {
                    if comp {
                        r.out.comp_nm[0] = f64::INFINITY;
                    } else {
                        r.truth.disturbance_nm[0] = f64::NAN;
                    }
                }
                evaluate(&mut r);
                rec.record(&mut r).unwrap();
            }
            rec.finish().unwrap();
            rec.first_non_finite
        };
        // every tick recorded: the writer's check
        assert_eq!(run(1, &[(4, true), (7, false)]), Some((5, "comp_nm")));
        assert_eq!(run(1, &[(7, false)]), Some((8, "disturbance_true_nm")));
        assert_eq!(run(1, &[]), None);
        // every 3rd: ticks 0, 3, 6, 9 go to the writer, the others are the loop's
        assert_eq!(run(3, &[(4, true), (6, false)]), Some((5, "comp_nm")));
        assert_eq!(
            run(3, &[(3, false), (4, true)]),
            Some((4, "disturbance_true_nm"))
        );
        assert_eq!(run(3, &[(8, true)]), Some((9, "comp_nm")));
        // without truth the truth columns are NaN by design
        let opts = RecorderOptions {
            keep_series: true,
            ..RecorderOptions::new(3)
        };
        let mut rec = RunRecorder::new(Layout::Motor, None, opts).unwrap();
        for k in 0..3u64 {
            let mut r = tick(1.0, false);
            r.seq = k + 1;
            r.truth.qd_rad_s[0] = f64::INFINITY;
            evaluate(&mut r);
            rec.record(&mut r).unwrap();
        }
        rec.finish().unwrap();
        assert_eq!(rec.first_non_finite, None);
        assert_eq!(rec.series.get("vel_true_rad_s").len(), 3);
        assert!(rec.series.get("vel_true_rad_s").iter().all(|v| v.is_nan()));
    }

    /// After the writer thread failed to write, the rows still recorded (the last,
    /// partial block) are checked for non-finite values all the same: `finish` reports
    /// the write error and the first non-finite tick of those rows.
    #[test]
    fn rows_after_a_write_error_are_still_checked() {
        struct Fails;
        impl RowWriter for Fails {
            fn write_rows(&mut self, _rows: &[f64]) -> std::io::Result<()> {
                Err(std::io::Error::other("disk full"))
            }
            fn finish(self: Box<Self>) -> std::io::Result<()> {
                Ok(())
            }
        }
        let ticks = BLOCK_ROWS + 3;
        let mut rec = RunRecorder::new(
            Layout::Motor,
            Some(Box::new(Fails)),
            RecorderOptions::new(ticks),
        )
        .unwrap();
        let record = |rec: &mut RunRecorder, k: u64| {
            let mut r = tick(1.0, true);
            r.seq = k + 1;
            if k == BLOCK_ROWS + 1 {
                r.out.u_nm[0] = f64::NAN;
            }
            evaluate(&mut r);
            rec.record(&mut r).unwrap();
        };
        for k in 0..BLOCK_ROWS {
            record(&mut rec, k);
        }
        // the first block went to the writer, which failed on it
        let failed = rec.ring.as_ref().unwrap().failed.clone();
        while failed.lock().unwrap().is_none() {
            std::thread::yield_now();
        }
        for k in BLOCK_ROWS..ticks {
            record(&mut rec, k);
        }
        let e = rec.finish().unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert_eq!(rec.first_non_finite, Some((BLOCK_ROWS + 2, "u_nm")));
    }

    /// A non-finite row the writer thread found is reported even when the writer then
    /// panics (here in the file's `write_rows`, after its check of the block): `finish`
    /// says the writer panicked and names the tick and column.
    #[test]
    fn a_non_finite_row_is_named_when_the_writer_panics() {
        struct Panics;
        impl RowWriter for Panics {
            fn write_rows(&mut self, _rows: &[f64]) -> std::io::Result<()> {
                panic!("a writer bug");
            }
            fn finish(self: Box<Self>) -> std::io::Result<()> {
                Ok(())
            }
        }
        let mut rec = RunRecorder::new(
            Layout::Motor,
            Some(Box::new(Panics)),
            RecorderOptions::new(4),
        )
        .unwrap();
        for k in 0..4u64 {
            let mut r = tick(1.0, true);
            r.seq = k + 1;
            if k == 2 {
                r.dac_v[0] = f64::NEG_INFINITY;
            }
            evaluate(&mut r);
            rec.record(&mut r).unwrap();
        }
        let e = rec.finish().unwrap_err();
        assert!(e.to_string().contains("panicked"), "{e}");
        assert_eq!(rec.first_non_finite, Some((3, "dac_v")));
    }

    /// Every column name is unique within its layout and ends in a unit suffix that
    /// agrees with its unit; the plot columns exist in some layout.
    #[test]
    fn the_column_tables_are_consistent() {
        let suffix = |unit: &str| match unit {
            "s" => "_s",
            "rad" => "_rad",
            "rad/s" => "_rad_s",
            "m" => "_m",
            "um" => "_um",
            "N m" => "_nm",
            "V" => "_v",
            _ => "",
        };
        for layout in [Layout::Motor, Layout::Arm] {
            let cols = layout.columns();
            for (i, c) in cols.iter().enumerate() {
                assert_eq!(layout.column(c.name), Some(i), "{} duplicated", c.name);
                assert!(
                    c.name.ends_with(suffix(c.unit)),
                    "{}: unit {}",
                    c.name,
                    c.unit
                );
                assert!(!c.description.is_empty());
            }
            assert_eq!(cols[0].name, "time_s");
            for d in layout.derived() {
                for n in [d.name, d.minuend, d.subtrahend] {
                    assert!(layout.column(n).is_some(), "{n}");
                }
                assert!(layout.derived_column(d.minuend).is_none(), "{}", d.name);
                assert!(layout.derived_column(d.subtrahend).is_none(), "{}", d.name);
            }
        }
        for name in PLOT_COLUMNS {
            assert!(
                Layout::Motor.column(name).is_some() || Layout::Arm.column(name).is_some(),
                "{name}"
            );
        }
    }
}
