//! The static LuGre parameters from the friction-velocity map.
//!
//! At a constant velocity the LuGre bristles stand still at `z = s(v) sgn(v) / sigma0`
//! and the friction is the static map `F(v) = s(v) sgn(v) + sigma2 v`, with the paper's
//! Stribeck curve `s(v) = Fc + (Fs - Fc) exp(-alpha |v|)`. The fitted model adds a
//! constant offset `b` (a torque that does not change sign with the velocity: an
//! amplifier offset, or gravity on a rig that has it), so that it does not bias `Fc`:
//!
//! ```text
//! F(v) = sgn(v) (Fc + dF exp(-alpha |v|)) + sigma2 v + b,     Fs = Fc + dF
//! ```
//!
//! fitted by Levenberg-Marquardt over `p = [Fc, dF, ln alpha, sigma2, b]` (`ln alpha`
//! keeps the decay rate positive) with the analytic Jacobian, each point weighted by
//! `1 / se` (its batch-means standard error: a point with a short or disturbed window
//! counts less), from a linear start
//! (`Fc`, `sigma2`, `b` by linear least squares on the faster half of the points; `dF`
//! from the slowest point; `alpha = 2 / v` at the geometric mean of the velocities).
//! Standard errors come from `s^2 (J^T J)^-1` ([`crate::lsq`]); that of `Fs` adds the
//! covariance of `Fc` and `dF`.

use nalgebra_lm::{DMatrix, Matrix3, Vector3};

use crate::lsq::{self, Model};
use crate::map::MapPoint;
use crate::settings::QualitySettings;

/// The static part of an identified LuGre model (motor shaft).
#[derive(Debug, Clone, PartialEq)]
pub struct StaticFit {
    /// Coulomb level `Fc`, N m, and its standard error.
    pub coulomb_nm: (f64, f64),
    /// Stiction level `Fs`, N m, and its standard error.
    pub stiction_nm: (f64, f64),
    /// Stribeck decay rate `alpha` of the paper's form, s/rad, and its standard error.
    pub alpha_s_per_rad: (f64, f64),
    /// Viscous coefficient `sigma2`, N m s/rad, and its standard error.
    pub sigma2_nm_s_per_rad: (f64, f64),
    /// Direction-independent offset `b`, N m, and its standard error.
    pub offset_nm: (f64, f64),
    /// RMS of the fit's residuals, N m.
    pub residual_rms_nm: f64,
    /// RMS of the measured friction, N m.
    pub friction_rms_nm: f64,
    /// Points used (settled ones).
    pub points: usize,
    /// Whether Levenberg-Marquardt reported convergence.
    pub converged: bool,
    /// Why it stopped.
    pub termination: String,
    /// Residual evaluations.
    pub evaluations: usize,
}

impl StaticFit {
    /// The fitted static map at motor velocity `v`, N m (without the offset).
    pub fn friction_nm(&self, v_motor_rad_s: f64) -> f64 {
        static_map(
            self.coulomb_nm.0,
            self.stiction_nm.0,
            self.alpha_s_per_rad.0,
            self.sigma2_nm_s_per_rad.0,
            v_motor_rad_s,
        )
    }

    /// Every reason this fit fails the quality test (empty: it passes).
    pub fn issues(&self, q: &QualitySettings) -> Vec<String> {
        let mut v = Vec::new();
        if !self.converged {
            v.push(format!(
                "the static fit did not converge ({})",
                self.termination
            ));
        }
        let (fc, fs, a, s2) = (
            self.coulomb_nm.0,
            self.stiction_nm.0,
            self.alpha_s_per_rad.0,
            self.sigma2_nm_s_per_rad.0,
        );
        if !(fc.is_finite() && fc > 0.0) {
            v.push(format!("Fc = {fc} N m is not positive"));
        }
        if !(fs.is_finite() && fs >= fc) {
            v.push(format!("Fs = {fs} N m is below Fc = {fc} N m"));
        }
        if !(a.is_finite() && a >= 0.0) {
            v.push(format!("alpha = {a} s/rad is not a decay rate"));
        }
        if !(s2.is_finite() && s2 >= 0.0) {
            v.push(format!("sigma2 = {s2} N m s/rad is negative"));
        }
        let frac = self.residual_rms_nm / self.friction_rms_nm;
        if !crate::at_most(frac, q.max_residual_fraction) {
            v.push(format!(
                "the static fit's residual RMS is {:.1} % of the friction's RMS (at most {:.1} % allowed): the map does not follow the LuGre static curve",
                100.0 * frac,
                100.0 * q.max_residual_fraction
            ));
        }
        for (name, (x, se)) in [
            ("Fc", self.coulomb_nm),
            ("Fs", self.stiction_nm),
            ("sigma2", self.sigma2_nm_s_per_rad),
        ] {
            let rel = se / x.abs();
            if !crate::at_most(rel, q.max_relative_se) {
                v.push(format!(
                    "{name} is not determined: relative standard error {:.1} % (at most {:.1} % allowed)",
                    100.0 * rel,
                    100.0 * q.max_relative_se
                ));
            }
        }
        v
    }
}

/// `s(v) sgn(v) + sigma2 v` with the paper's Stribeck curve.
pub fn static_map(fc: f64, fs: f64, alpha: f64, sigma2: f64, v: f64) -> f64 {
    let sg = if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    };
    sg * (fc + (fs - fc) * (-alpha * v.abs()).exp()) + sigma2 * v
}

struct MapModel {
    v: Vec<f64>,
    f: Vec<f64>,
    /// Weight of each point, `1 / se` normalised to a mean of 1.
    w: Vec<f64>,
}

impl MapModel {
    /// The unweighted residuals (model minus measured), N m.
    fn plain_residuals(&self, p: &[f64]) -> Vec<f64> {
        let (fc, df, alpha, s2, b) = (p[0], p[1], p[2].exp(), p[3], p[4]);
        self.v
            .iter()
            .zip(&self.f)
            .map(|(&v, &f)| static_map(fc, fc + df, alpha, s2, v) + b - f)
            .collect()
    }
}

impl Model for MapModel {
    fn n_params(&self) -> usize {
        5
    }
    fn residuals(&self, p: &[f64]) -> Option<Vec<f64>> {
        let r = self.plain_residuals(p);
        Some(r.iter().zip(&self.w).map(|(r, w)| r * w).collect())
    }
    fn jacobian(&self, p: &[f64]) -> Option<DMatrix<f64>> {
        let (df, alpha) = (p[1], p[2].exp());
        Some(DMatrix::from_fn(self.v.len(), 5, |i, j| {
            let v = self.v[i];
            let sg = v.signum();
            let e = (-alpha * v.abs()).exp();
            self.w[i]
                * match j {
                    0 => sg,
                    1 => sg * e,
                    2 => -sg * df * e * alpha * v.abs(),
                    3 => v,
                    _ => 1.0,
                }
        }))
    }
}

/// Weights `1 / se` of the points, normalised to a mean of 1. A standard error is
/// floored at a tenth of the median (a batch-means estimate can come out near zero by
/// chance); without usable standard errors every weight is 1.
fn weights(se: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = se
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if s.len() < se.len() || s.is_empty() {
        return vec![1.0; se.len()];
    }
    s.sort_by(f64::total_cmp);
    let floor = 0.1 * s[s.len() / 2];
    let w: Vec<f64> = se.iter().map(|x| 1.0 / x.max(floor)).collect();
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    w.iter().map(|x| x / mean).collect()
}

/// Fit the static map to the settled points of one axis (`None` with fewer than 6).
pub fn fit(points: &[&MapPoint]) -> Option<StaticFit> {
    let pts: Vec<&&MapPoint> = points.iter().filter(|p| p.settled).collect();
    if pts.len() < 6 {
        return None;
    }
    let v: Vec<f64> = pts.iter().map(|p| p.velocity_motor_rad_s).collect();
    let f: Vec<f64> = pts.iter().map(|p| p.friction_nm).collect();
    // Linear start on the faster half: F = sgn(v) Fc + sigma2 v + b.
    let mut speeds: Vec<f64> = v.iter().map(|x| x.abs()).collect();
    speeds.sort_by(f64::total_cmp);
    let median = speeds[speeds.len() / 2];
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (&vi, &fi) in v.iter().zip(&f) {
        if vi.abs() >= median {
            let row = Vector3::new(vi.signum(), vi, 1.0);
            ata += row * row.transpose();
            atb += row * fi;
        }
    }
    let lin = ata.try_inverse().map(|inv| inv * atb);
    let (fc0, s20, b0) = match lin {
        Some(x) if x[0] > 0.0 => (x[0], x[1].max(0.0), x[2]),
        _ => {
            let mean_abs = f.iter().map(|x| x.abs()).sum::<f64>() / f.len() as f64;
            (mean_abs, 0.0, 0.0)
        }
    };
    let slowest = v
        .iter()
        .zip(&f)
        .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
        .map_or(fc0, |(vi, fi)| (fi - b0) * vi.signum() - s20 * vi.abs());
    let df0 = (slowest - fc0).max(0.05 * fc0);
    let vgeo = (speeds.iter().map(|x| x.ln()).sum::<f64>() / speeds.len() as f64).exp();
    let p0 = [fc0, df0, (2.0 / vgeo).ln(), s20, b0];
    let model = MapModel {
        v,
        f,
        w: weights(&pts.iter().map(|p| p.se_nm).collect::<Vec<_>>()),
    };
    let r = lsq::solve(&model, &p0);
    let (fc, df, la, s2, b) = (
        r.params[0],
        r.params[1],
        r.params[2],
        r.params[3],
        r.params[4],
    );
    let alpha = la.exp();
    let se_fs = (r.se(0).powi(2) + r.se(1).powi(2) + 2.0 * r.cov(0, 1))
        .max(0.0)
        .sqrt();
    let se_fs = if r.covariance.is_some() {
        se_fs
    } else {
        f64::INFINITY
    };
    Some(StaticFit {
        coulomb_nm: (fc, r.se(0)),
        stiction_nm: (fc + df, se_fs),
        alpha_s_per_rad: (alpha, alpha * r.se(2)),
        sigma2_nm_s_per_rad: (s2, r.se(3)),
        offset_nm: (b, r.se(4)),
        residual_rms_nm: lsq::rms(&model.plain_residuals(&r.params)),
        friction_rms_nm: lsq::rms(&model.f),
        points: model.v.len(),
        converged: r.converged,
        termination: r.termination,
        evaluations: r.evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(v: f64, f: f64) -> MapPoint {
        MapPoint {
            axis: 0,
            velocity_cmd_motor_rad_s: v,
            velocity_motor_rad_s: v,
            friction_nm: f,
            spread_nm: 0.0,
            se_nm: 0.0,
            rigid_body_nm: 0.0,
            drift_nm: 0.0,
            drift_limit_nm: 1.0,
            samples: 100,
            window_s: [0.0, 1.0],
            settled: true,
            reason: None,
        }
    }

    /// Exact static-map data of Table 2 (both joints, with an offset) give back the
    /// parameters to 1e-6 relative, and the fit passes its quality test.
    #[test]
    fn exact_data_recover_parameters() {
        for (fc, fs, alpha, s2) in [
            (0.044398, 0.05078, 0.11953, 0.00070987),
            (0.022801, 0.04575, 0.05971, 0.00089763),
        ] {
            let mut pts = Vec::new();
            for k in 0..10 {
                let v = 0.5 * 100f64.powf(k as f64 / 9.0);
                for s in [1.0, -1.0] {
                    pts.push(pt(s * v, static_map(fc, fs, alpha, s2, s * v) + 0.003));
                }
            }
            let refs: Vec<&MapPoint> = pts.iter().collect();
            let r = fit(&refs).unwrap();
            let rel = |a: f64, b: f64| ((a - b) / b).abs();
            assert!(rel(r.coulomb_nm.0, fc) < 1e-6, "{r:?}");
            assert!(rel(r.stiction_nm.0, fs) < 1e-6, "{r:?}");
            assert!(rel(r.alpha_s_per_rad.0, alpha) < 1e-5, "{r:?}");
            assert!(rel(r.sigma2_nm_s_per_rad.0, s2) < 1e-6, "{r:?}");
            assert!((r.offset_nm.0 - 0.003).abs() < 1e-9);
            assert!(r.issues(&QualitySettings::default()).is_empty(), "{r:?}");
        }
    }

    /// Purely viscous "friction" (no Coulomb level, as the paper's motor has) fails the
    /// quality test instead of returning a LuGre model.
    #[test]
    fn viscous_only_fails_the_quality_test() {
        let mut pts = Vec::new();
        for k in 0..10 {
            let v = 0.5 * 100f64.powf(k as f64 / 9.0);
            let noise = 1e-5 * ((k * 7919) % 13) as f64;
            pts.push(pt(v, 2.7e-4 * v + noise));
            pts.push(pt(-v, -2.7e-4 * v - noise));
        }
        let refs: Vec<&MapPoint> = pts.iter().collect();
        let r = fit(&refs).unwrap();
        assert!(!r.issues(&QualitySettings::default()).is_empty(), "{r:?}");
    }
}
