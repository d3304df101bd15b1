//! Nonlinear least squares with the `levenberg-marquardt` crate (MINPACK's trust-region
//! Levenberg-Marquardt), and the standard errors of the estimate from the Jacobian and
//! the residual.
//!
//! At the minimum `p*` of `|r(p)|^2` with `m` residuals and `n` parameters, the
//! covariance of the estimate is approximated by `s^2 (J^T J)^-1` with
//! `s^2 = |r(p*)|^2 / (m - n)` (the residual variance) and `J` the Jacobian of `r` at
//! `p*`; a standard error is the square root of a diagonal entry. This is the usual
//! Gauss-Newton (linearised) covariance: it assumes independent, equal-variance
//! residuals, which encoder quantisation and low-pass noise are not exactly, so it is a
//! measure of precision, not a guarantee. For a time series whose residuals are
//! correlated from sample to sample (a disturbance acting on the pre-sliding
//! response), [`solve_series`] inflates the covariance by the integrated
//! autocorrelation time `tau = 1 + 2 sum_k rho_k` of the residuals (summed while
//! `rho_k > 0`): `m` correlated samples carry the information of about `m / tau`
//! independent ones.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra_lm::{DMatrix, DVector, Dyn, Owned};

/// A least-squares model: residuals (and optionally their Jacobian) at parameters `p`.
pub(crate) trait Model {
    /// Number of parameters.
    fn n_params(&self) -> usize;
    /// Residuals at `p` (`None`: not computable there, e.g. non-finite).
    fn residuals(&self, p: &[f64]) -> Option<Vec<f64>>;
    /// Jacobian `d r_i / d p_j`, row-major (`m x n`); default: central differences.
    fn jacobian(&self, p: &[f64]) -> Option<DMatrix<f64>> {
        numeric_jacobian(self, p)
    }
}

/// Central-difference Jacobian of `model`'s residuals at `p`.
pub(crate) fn numeric_jacobian<M: Model + ?Sized>(model: &M, p: &[f64]) -> Option<DMatrix<f64>> {
    let n = model.n_params();
    let mut cols = Vec::with_capacity(n);
    let mut q = p.to_vec();
    for j in 0..n {
        let h = 1e-6 * p[j].abs().max(1e-3);
        q[j] = p[j] + h;
        let up = model.residuals(&q)?;
        q[j] = p[j] - h;
        let down = model.residuals(&q)?;
        q[j] = p[j];
        cols.push(
            up.iter()
                .zip(&down)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect::<Vec<f64>>(),
        );
    }
    let m = cols.first().map_or(0, Vec::len);
    Some(DMatrix::from_fn(m, n, |i, j| cols[j][i]))
}

struct Problem<'a, M: ?Sized> {
    model: &'a M,
    p: DVector<f64>,
}

impl<M: Model + ?Sized> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }
    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.model.residuals(self.p.as_slice())?;
        r.iter()
            .all(|x| x.is_finite())
            .then(|| DVector::from_vec(r))
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let j = self.model.jacobian(self.p.as_slice())?;
        j.iter().all(|x| x.is_finite()).then_some(j)
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Fit {
    /// Parameters at the minimum.
    pub params: Vec<f64>,
    /// Covariance `s^2 (J^T J)^-1` (`None` when `J^T J` is singular or `m <= n`).
    pub covariance: Option<DMatrix<f64>>,
    /// Residuals at the minimum.
    pub residuals: Vec<f64>,
    /// Whether the minimiser reported success.
    pub converged: bool,
    /// Why it stopped.
    pub termination: String,
    /// Residual evaluations used.
    pub evaluations: usize,
}

impl Fit {
    /// Standard error of parameter `j` (`inf` without a covariance).
    pub fn se(&self, j: usize) -> f64 {
        self.covariance
            .as_ref()
            .map_or(f64::INFINITY, |c| c[(j, j)].max(0.0).sqrt())
    }

    /// Covariance of parameters `i` and `j` (`NaN` without a covariance).
    pub fn cov(&self, i: usize, j: usize) -> f64 {
        self.covariance.as_ref().map_or(f64::NAN, |c| c[(i, j)])
    }

    /// RMS of the residuals.
    pub fn rms(&self) -> f64 {
        rms(&self.residuals)
    }
}

/// Root mean square (`NaN` for an empty slice).
pub(crate) fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Integrated autocorrelation time of `r`, samples (1 for white residuals): `1 + 2 sum
/// rho_k` over the lags while `rho_k > 0`, at most `len / 4` lags.
pub(crate) fn autocorrelation_time(r: &[f64]) -> f64 {
    let m = r.len();
    let mean = r.iter().sum::<f64>() / m.max(1) as f64;
    let c0: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
    if !crate::at_most(f64::MIN_POSITIVE, c0) {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..m / 4 {
        let ck: f64 = r[..m - k]
            .iter()
            .zip(&r[k..])
            .map(|(a, b)| (a - mean) * (b - mean))
            .sum();
        let rho = ck / c0;
        if rho <= 0.0 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau
}

/// [`solve`] for a time series: the covariance is inflated by the residuals'
/// autocorrelation time (see the module docs); also returns that time, samples.
pub(crate) fn solve_series<M: Model + ?Sized>(model: &M, p0: &[f64]) -> (Fit, f64) {
    let mut f = solve(model, p0);
    let tau = autocorrelation_time(&f.residuals);
    if let Some(c) = f.covariance.as_mut() {
        *c *= tau;
    }
    (f, tau)
}

/// Minimise `|r(p)|^2` from `p0`.
pub(crate) fn solve<M: Model + ?Sized>(model: &M, p0: &[f64]) -> Fit {
    let problem = Problem {
        model,
        p: DVector::from_column_slice(p0),
    };
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    let params = problem.p.as_slice().to_vec();
    let residuals = model.residuals(&params).unwrap_or_default();
    let m = residuals.len();
    let n = params.len();
    let covariance = if m > n {
        model.jacobian(&params).and_then(|j| {
            let jtj = j.transpose() * &j;
            let s2 = residuals.iter().map(|r| r * r).sum::<f64>() / (m - n) as f64;
            jtj.try_inverse().map(|inv| inv * s2)
        })
    } else {
        None
    };
    Fit {
        params,
        covariance,
        residuals,
        converged: report.termination.was_successful(),
        termination: format!("{:?}", report.termination),
        evaluations: report.number_of_evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Exp {
        t: Vec<f64>,
        y: Vec<f64>,
    }
    impl Model for Exp {
        fn n_params(&self) -> usize {
            2
        }
        fn residuals(&self, p: &[f64]) -> Option<Vec<f64>> {
            Some(
                self.t
                    .iter()
                    .zip(&self.y)
                    .map(|(t, y)| p[0] * (-p[1] * t).exp() - y)
                    .collect(),
            )
        }
    }

    /// An exponential decay with known deterministic "noise" is recovered, and the
    /// standard errors agree with the spread of estimates over repeated noisy fits
    /// (within a factor of 1.5, over 40 repetitions).
    #[test]
    fn recovers_parameters_and_standard_errors() {
        let t: Vec<f64> = (0..200).map(|k| k as f64 * 0.01).collect();
        let mut estimates = Vec::new();
        let mut se = 0.0;
        let mut state = 12345u64;
        for _ in 0..40 {
            let y: Vec<f64> = t
                .iter()
                .map(|t| {
                    // uniform noise of std 0.01 from a small LCG
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    2.0 * (-1.5 * t).exp() + 0.01 * 12f64.sqrt() * u
                })
                .collect();
            let f = solve(&Exp { t: t.clone(), y }, &[1.0, 1.0]);
            assert!(f.converged, "{}", f.termination);
            estimates.push(f.params[1]);
            se += f.se(1) / 40.0;
        }
        let mean = estimates.iter().sum::<f64>() / 40.0;
        let sd = (estimates.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / 39.0).sqrt();
        assert!(
            (mean - 1.5).abs() < 3.0 * sd / 40f64.sqrt() + 1e-3,
            "{mean}"
        );
        assert!(se / sd > 1.0 / 1.5 && se / sd < 1.5, "se {se} vs sd {sd}");
    }
}
