//! The friction-velocity map from the recorded plateaus: one point per joint, velocity
//! and direction, with its spread and its settling test.
//!
//! For a plateau's measuring window `[t0, t1)` (the ticks `k` with `t0 <= k T < t1`):
//!
//! * velocity: the encoder's mean, `(x(k1) - x(k0)) / ((k1 - k0) T)` on the motor shaft;
//! * friction: the mean applied torque over the window minus the nominal rigid-body
//!   torque of the measured motion (`M(q) q'' + C(q, q') q'` at the window's mean pose,
//!   velocity and mean acceleration: zero for a settled plateau, kept so that a drifting
//!   window is not misread), reflected to the motor shaft (`/ N`);
//! * spread: the standard deviation of the per-tick torque in the window (the torque
//!   ripple of the velocity loop, what the error bars show); standard error of the mean
//!   by batch means (10 batches), which allows for the ripple's correlation;
//! * settling test: the means of the window's two halves differ by at most
//!   `settle_tolerance` of the mean, or three standard errors of the difference
//!   (batch means of each half), whichever is larger; and the encoder's mean velocity
//!   is within `velocity_tolerance` of the commanded one. A point that fails is
//!   reported with the reason and left out of the fit.

use servolab_control::AXES;
use servolab_plant::ArmParams;

use crate::controller::Row;
use crate::schedule::MapPointPlan;
use crate::settings::QualitySettings;

/// One measured point of the friction-velocity map (motor-shaft units).
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    /// The axis (0-based).
    pub axis: usize,
    /// Commanded velocity, motor rad/s.
    pub velocity_cmd_motor_rad_s: f64,
    /// Encoder-measured mean velocity over the window, motor rad/s.
    pub velocity_motor_rad_s: f64,
    /// Mean friction torque, motor N m.
    pub friction_nm: f64,
    /// Standard deviation of the per-tick torque in the window, motor N m.
    pub spread_nm: f64,
    /// Standard error of the mean, motor N m.
    pub se_nm: f64,
    /// The nominal rigid-body torque subtracted, motor N m.
    pub rigid_body_nm: f64,
    /// Second half's mean minus the first half's, motor N m.
    pub drift_nm: f64,
    /// What the settling test allows for `|drift_nm|`, motor N m.
    pub drift_limit_nm: f64,
    /// Ticks in the window.
    pub samples: usize,
    /// The window, s.
    pub window_s: [f64; 2],
    /// Whether the point passed the settling test (and is used in the fit).
    pub settled: bool,
    /// Why it failed, if it did.
    pub reason: Option<String>,
}

/// What the analysis needs of the rig.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geometry {
    pub nominal: ArmParams,
    pub gear_ratio: [f64; AXES],
    /// Joint rad per count.
    pub rad_per_count: [f64; AXES],
    pub period_s: f64,
    pub axes: usize,
}

impl Geometry {
    /// The geometry of `rig` (its axes, at most [`AXES`]).
    pub(crate) fn of(rig: &crate::Rig) -> Self {
        let axes = rig.plan.axes.min(AXES);
        let mut gear_ratio = [1.0; AXES];
        for (a, n) in gear_ratio.iter_mut().enumerate().take(axes) {
            *n = rig.nominal.drives[a].gear_ratio;
        }
        Geometry {
            nominal: rig.nominal,
            gear_ratio,
            rad_per_count: rig.plan.rad_per_count,
            period_s: rig.plan.period_s,
            axes,
        }
    }
}

/// The rows with `t0 <= seq T < t1` (rows are in seq order).
pub(crate) fn window(rows: &[Row], period_s: f64, t0: f64, t1: f64) -> &[Row] {
    let k0 = (t0 / period_s - 1e-9).ceil() as u64;
    let k1 = (t1 / period_s - 1e-9).ceil() as u64;
    let i0 = rows.partition_point(|r| r.seq < k0);
    let i1 = rows.partition_point(|r| r.seq < k1);
    &rows[i0..i1.max(i0)]
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Standard error of the mean of `x` by `batches` batch means.
fn batch_se(x: &[f64], batches: usize) -> f64 {
    let b = batches.min(x.len()).max(2);
    let len = x.len() / b;
    if len == 0 {
        return f64::INFINITY;
    }
    let means: Vec<f64> = (0..b).map(|i| mean(&x[i * len..(i + 1) * len])).collect();
    let m = mean(&means);
    let var = means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (b - 1) as f64;
    (var / b as f64).sqrt()
}

/// Joint velocity of `axis` over `rows` from the encoder, rad/s.
fn velocity(rows: &[Row], g: &Geometry, axis: usize) -> f64 {
    match (rows.first(), rows.last()) {
        (Some(a), Some(b)) if b.seq > a.seq => {
            (b.counts[axis] - a.counts[axis]) as f64 * g.rad_per_count[axis]
                / ((b.seq - a.seq) as f64 * g.period_s)
        }
        _ => f64::NAN,
    }
}

/// Analyse one planned point.
pub(crate) fn point(
    rows: &[Row],
    plan: &MapPointPlan,
    g: &Geometry,
    q: &QualitySettings,
) -> MapPoint {
    let a = plan.axis;
    let n = g.gear_ratio[a];
    let w = window(rows, g.period_s, plan.measure_t0_s, plan.measure_t1_s);
    let mut p = MapPoint {
        axis: a,
        velocity_cmd_motor_rad_s: plan.velocity_motor_rad_s,
        velocity_motor_rad_s: f64::NAN,
        friction_nm: f64::NAN,
        spread_nm: f64::NAN,
        se_nm: f64::NAN,
        rigid_body_nm: f64::NAN,
        drift_nm: f64::NAN,
        drift_limit_nm: f64::NAN,
        samples: w.len(),
        window_s: [plan.measure_t0_s, plan.measure_t1_s],
        settled: false,
        reason: None,
    };
    if w.len() < 20 {
        p.reason = Some(format!("only {} ticks recorded in the window", w.len()));
        return p;
    }
    // Motor-side torque per tick.
    let tau: Vec<f64> = w.iter().map(|r| r.applied_nm[a] / n).collect();
    let m = mean(&tau);
    let sd = (tau.iter().map(|t| (t - m).powi(2)).sum::<f64>() / (tau.len() - 1) as f64).sqrt();
    // Rigid-body part of the measured motion, from the encoder only.
    let half = w.len() / 2;
    let (h1, h2) = (&w[..half], &w[half..]);
    let mut qm = [0.0; AXES];
    let mut qd = [0.0; AXES];
    let mut qdd = [0.0; AXES];
    for j in 0..g.axes.min(AXES) {
        qm[j] =
            w.iter().map(|r| r.counts[j] as f64).sum::<f64>() / w.len() as f64 * g.rad_per_count[j];
        qd[j] = velocity(w, g, j);
        let dt = 0.5 * (h2.len() + h1.len()) as f64 * g.period_s;
        qdd[j] = (velocity(h2, g, j) - velocity(h1, g, j)) / dt;
    }
    let mm = g.nominal.mass_matrix(qm);
    let cc = g.nominal.coriolis_matrix(qm, qd);
    let rb_joint = (0..AXES)
        .map(|k| mm[a][k] * qdd[k] + cc[a][k] * qd[k])
        .sum::<f64>();
    let rb = rb_joint / n;
    p.velocity_motor_rad_s = qd[a] * n;
    p.rigid_body_nm = rb;
    p.friction_nm = m - rb;
    p.spread_nm = sd;
    p.se_nm = batch_se(&tau, 10);
    let (t1, t2) = (&tau[..half], &tau[half..]);
    p.drift_nm = mean(t2) - mean(t1);
    let se_d = (batch_se(t1, 5).powi(2) + batch_se(t2, 5).powi(2)).sqrt();
    p.drift_limit_nm = (q.settle_tolerance * p.friction_nm.abs()).max(3.0 * se_d);
    let v_err = (p.velocity_motor_rad_s - plan.velocity_motor_rad_s).abs();
    let v_lim = q.velocity_tolerance * plan.velocity_motor_rad_s.abs();
    if !(p.friction_nm.is_finite() && p.velocity_motor_rad_s.is_finite()) {
        p.reason = Some("non-finite torque or velocity in the window".into());
    } else if !crate::at_most(p.drift_nm.abs(), p.drift_limit_nm) {
        p.reason = Some(format!(
            "not settled: the window's halves differ by {:.3e} N m, more than {:.3e} N m",
            p.drift_nm, p.drift_limit_nm
        ));
    } else if !crate::at_most(v_err, v_lim) {
        p.reason = Some(format!(
            "velocity not held: {:.4} motor rad/s measured for {:.4} commanded (tolerance {:.4})",
            p.velocity_motor_rad_s, plan.velocity_motor_rad_s, v_lim
        ));
    } else {
        p.settled = true;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The window picks exactly the ticks with `t0 <= k T < t1`.
    #[test]
    fn window_bounds() {
        let rows: Vec<Row> = (1..=100)
            .map(|k| Row {
                seq: k,
                ..Row::default()
            })
            .collect();
        let w = window(&rows, 0.01, 0.2, 0.5);
        assert_eq!(w.first().unwrap().seq, 20);
        assert_eq!(w.last().unwrap().seq, 49);
        assert!(window(&rows, 0.01, 2.0, 3.0).is_empty());
    }

    /// Batch-means standard error of white noise is close to sd / sqrt(n); of a
    /// constant, zero.
    #[test]
    fn batch_standard_error() {
        let mut s = 7u64;
        let x: Vec<f64> = (0..10_000)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let se = batch_se(&x, 10);
        let want = (1.0f64 / 12.0).sqrt() / 100.0;
        assert!(se > 0.4 * want && se < 2.0 * want, "{se} vs {want}");
        assert_eq!(batch_se(&[1.0; 100], 10), 0.0);
    }
}
