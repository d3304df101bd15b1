//! Per-tick recording: `timeseries.csv` written incrementally (one row per tick, a
//! header with units), and in-memory series for the plots.
//!
//! Buffers are sized once before the loop starts, so recording allocates nothing per
//! tick; the CSV goes through a `BufWriter` and is flushed on every exit path by
//! [`RunRecorder::finish`].

use std::fs::File;
use std::io::{BufWriter, Write};

use servolab_loop::sink::{Sink, TickRecord};

/// Which columns a run records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Motor velocity control (one axis).
    Motor,
    /// Circle tracking (two joints).
    Circle,
}

const MOTOR_HEADER: &str = "time_s,vel_ref_rad_s,vel_meas_rad_s,vel_true_rad_s,pos_ref_rad,pos_meas_rad,pos_true_rad,vel_err_meas_rad_s,vel_err_true_rad_s,u_nm,comp_nm,torque_cmd_nm,dac_v,disturbance_true_nm,gamma_p,gamma_i,gamma_d,saturated";

const CIRCLE_HEADER: &str = "time_s,q1_ref_rad,q2_ref_rad,q1_meas_rad,q2_meas_rad,q1_true_rad,q2_true_rad,qd1_ref_rad_s,qd2_ref_rad_s,qd1_est_rad_s,qd2_est_rad_s,qd1_true_rad_s,qd2_true_rad_s,x_ref_m,y_ref_m,x_meas_m,y_meas_m,x_true_m,y_true_m,contour_err_meas_um,contour_err_true_um,u1_nm,u2_nm,ff1_nm,ff2_nm,comp1_nm,comp2_nm,torque1_cmd_nm,torque2_cmd_nm,dac1_v,dac2_v,friction1_true_nm,friction2_true_nm,gamma_p1,gamma_i1,gamma_d1,gamma_p2,gamma_i2,gamma_d2,saturated";

/// Most samples per plot series; longer runs are thinned by a fixed stride.
pub const MAX_PLOT_SAMPLES: usize = 200_000;

/// Time series kept for plotting.
#[derive(Debug, Default, Clone)]
pub struct Series {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Motor: reference velocity; circle: reference x.
    pub a: Vec<f64>,
    /// Motor: true velocity; circle: reference y.
    pub b: Vec<f64>,
    /// Motor: measured velocity; circle: true x.
    pub c: Vec<f64>,
    /// Motor: disturbance; circle: true y.
    pub d: Vec<f64>,
    /// Circle: contour error from the encoders, um. Motor: compensation, N m.
    pub e: Vec<f64>,
    /// Circle: contour error from the true state, um. Motor: true velocity error.
    pub f: Vec<f64>,
    /// Observer gains per tick: `[p1, i1, d1, p2, i2, d2]`.
    pub gains: [Vec<f64>; 6],
}

impl Series {
    fn with_capacity(n: usize, gains: bool) -> Self {
        let g = if gains { n } else { 0 };
        Series {
            t_s: Vec::with_capacity(n),
            a: Vec::with_capacity(n),
            b: Vec::with_capacity(n),
            c: Vec::with_capacity(n),
            d: Vec::with_capacity(n),
            e: Vec::with_capacity(n),
            f: Vec::with_capacity(n),
            gains: std::array::from_fn(|_| Vec::with_capacity(g)),
        }
    }
}

/// Records a run: CSV rows and plot series.
#[derive(Debug)]
pub struct RunRecorder {
    layout: Layout,
    csv: Option<BufWriter<File>>,
    keep_series: bool,
    keep_gains: bool,
    /// Keep every `stride`-th tick in the plot series.
    stride: u64,
    /// The series kept for plotting.
    pub series: Series,
    /// Rows written.
    pub rows: u64,
}

impl RunRecorder {
    /// A recorder; `csv` is the open output file (header written here), `ticks` sizes the
    /// series buffers once.
    pub fn new(
        layout: Layout,
        csv: Option<File>,
        ticks: u64,
        keep_series: bool,
        keep_gains: bool,
    ) -> std::io::Result<Self> {
        let mut csv = csv.map(|f| BufWriter::with_capacity(1 << 16, f));
        if let Some(w) = &mut csv {
            let h = match layout {
                Layout::Motor => MOTOR_HEADER,
                Layout::Circle => CIRCLE_HEADER,
            };
            writeln!(w, "{h}")?;
        }
        // The plots draw at most a few thousand points per series (min/max decimation
        // in `plot`), so the series keep every tick only up to MAX_PLOT_SAMPLES and are
        // thinned by a fixed stride beyond: an hour at 1 kHz keeps 200 000 samples, not
        // 3.6 million (the CSV keeps every tick).
        let stride = (ticks.saturating_add(1))
            .div_ceil(MAX_PLOT_SAMPLES as u64)
            .max(1);
        let n = if keep_series {
            (ticks.saturating_add(1) / stride + 1) as usize
        } else {
            0
        };
        Ok(RunRecorder {
            layout,
            csv,
            keep_series,
            keep_gains,
            stride,
            series: Series::with_capacity(n, keep_gains),
            rows: 0,
        })
    }

    /// Flush the CSV. Called on every exit path of a run.
    pub fn finish(&mut self) -> std::io::Result<()> {
        if let Some(w) = &mut self.csv {
            w.flush()?;
        }
        Ok(())
    }
}

/// One CSV row: every value in its shortest round-trip form, then the saturation flag.
///
/// `zmij` prints the same digits `core::fmt` would (shortest representation that parses
/// back to the same `f64`; `NaN`, `inf`, `-inf` alike) but switches to exponent notation
/// for very small/large magnitudes (`1e-7`, not `0.0000001`), which every CSV reader
/// parses. Formatting dominated a run's wall time with `write!("{v}")` (about 1000
/// instructions per value under callgrind, 38 values x 10 000 rows); this is several
/// times cheaper and writes straight into the `BufWriter`, allocation-free.
fn row(w: &mut impl Write, vals: &[f64], saturated: bool) -> std::io::Result<()> {
    let mut buf = zmij::Buffer::new();
    for v in vals {
        w.write_all(buf.format(*v).as_bytes())?;
        w.write_all(b",")?;
    }
    w.write_all(if saturated { b"1\n" } else { b"0\n" })
}

impl Sink for RunRecorder {
    fn record(&mut self, r: &mut TickRecord) -> std::io::Result<()> {
        self.rows += 1;
        let tr = &r.truth;
        let g = &r.out.gains;
        let keep = self.keep_series && (self.rows - 1).is_multiple_of(self.stride);
        match self.layout {
            Layout::Motor => {
                let vel_true = if r.has_truth {
                    tr.qd_rad_s[0]
                } else {
                    f64::NAN
                };
                let pos_true = if r.has_truth { tr.q_rad[0] } else { f64::NAN };
                let vals = [
                    r.time_s,
                    r.setpoint.vel_rad_s[0],
                    r.out.vel_est_rad_s[0],
                    vel_true,
                    r.setpoint.pos_rad[0],
                    r.meas_pos_rad[0],
                    pos_true,
                    r.setpoint.vel_rad_s[0] - r.out.vel_est_rad_s[0],
                    r.setpoint.vel_rad_s[0] - vel_true,
                    r.out.u_nm[0],
                    r.out.comp_nm[0],
                    r.torque_cmd_nm[0],
                    r.dac_v[0],
                    tr.disturbance_nm[0],
                    g[0][0],
                    g[0][1],
                    g[0][2],
                ];
                if let Some(w) = &mut self.csv {
                    row(w, &vals, r.saturated)?;
                }
                if keep {
                    let s = &mut self.series;
                    s.t_s.push(r.time_s);
                    s.a.push(r.setpoint.vel_rad_s[0]);
                    s.b.push(vel_true);
                    s.c.push(r.out.vel_est_rad_s[0]);
                    s.d.push(tr.disturbance_nm[0]);
                    s.e.push(r.out.comp_nm[0]);
                    s.f.push(r.setpoint.vel_rad_s[0] - vel_true);
                }
            }
            Layout::Circle => {
                let vals = [
                    r.time_s,
                    r.setpoint.pos_rad[0],
                    r.setpoint.pos_rad[1],
                    r.meas_pos_rad[0],
                    r.meas_pos_rad[1],
                    tr.q_rad[0],
                    tr.q_rad[1],
                    r.setpoint.vel_rad_s[0],
                    r.setpoint.vel_rad_s[1],
                    r.out.vel_est_rad_s[0],
                    r.out.vel_est_rad_s[1],
                    tr.qd_rad_s[0],
                    tr.qd_rad_s[1],
                    r.tool_ref_m[0],
                    r.tool_ref_m[1],
                    r.eval.tool_meas_m[0],
                    r.eval.tool_meas_m[1],
                    r.eval.tool_true_m[0],
                    r.eval.tool_true_m[1],
                    r.eval.contour_meas_m * 1e6,
                    r.eval.contour_true_m * 1e6,
                    r.out.u_nm[0],
                    r.out.u_nm[1],
                    r.out.ff_nm[0],
                    r.out.ff_nm[1],
                    r.out.comp_nm[0],
                    r.out.comp_nm[1],
                    r.torque_cmd_nm[0],
                    r.torque_cmd_nm[1],
                    r.dac_v[0],
                    r.dac_v[1],
                    tr.friction_nm[0],
                    tr.friction_nm[1],
                    g[0][0],
                    g[0][1],
                    g[0][2],
                    g[1][0],
                    g[1][1],
                    g[1][2],
                ];
                if let Some(w) = &mut self.csv {
                    row(w, &vals, r.saturated)?;
                }
                if keep {
                    let s = &mut self.series;
                    s.t_s.push(r.time_s);
                    s.a.push(r.tool_ref_m[0]);
                    s.b.push(r.tool_ref_m[1]);
                    s.c.push(r.eval.tool_true_m[0]);
                    s.d.push(r.eval.tool_true_m[1]);
                    s.e.push(r.eval.contour_meas_m * 1e6);
                    s.f.push(r.eval.contour_true_m * 1e6);
                }
            }
        }
        if keep && self.keep_gains {
            let flat = [g[0][0], g[0][1], g[0][2], g[1][0], g[1][1], g[1][2]];
            for (v, x) in self.series.gains.iter_mut().zip(flat) {
                v.push(x);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::row;

    /// A CSV row parses back to exactly the values written (shortest round-trip
    /// formatting loses nothing), non-finite values included, and ends with the flag.
    #[test]
    fn row_round_trips_every_value() {
        let vals = [
            0.0,
            -0.0,
            1.0,
            0.1,
            -2.5e-7,
            1e-300,
            6.02214076e23,
            std::f64::consts::PI,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut out = Vec::new();
        row(&mut out, &vals, true).unwrap();
        let line = String::from_utf8(out).unwrap();
        let line = line.strip_suffix('\n').unwrap();
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), vals.len() + 1);
        for (f, v) in fields.iter().zip(vals) {
            let back: f64 = f.parse().unwrap();
            if v.is_nan() {
                assert!(back.is_nan(), "{f}");
            } else {
                assert_eq!(back.to_bits(), v.to_bits(), "{f} vs {v:e}");
            }
        }
        assert_eq!(fields[vals.len()], "1");
    }
}
