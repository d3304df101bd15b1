//! The dynamic LuGre parameters `sigma0` and `sigma1` from the pre-sliding experiment.
//!
//! The tested joint is released (open loop) and driven by torque steps `+A, 0, -A, 0`
//! below break-away (`A` a fraction of the fitted Coulomb level). The joint then moves
//! only by the bristle deflection: a damped spring, `J x'' = u - b - F(x', z)` on the
//! motor shaft, with `F = sigma0 z + sigma1 z' + sigma2 x'`,
//! `z' = x' - sigma0 |x'| z / s(x')`, the static part (`s`, `sigma2`, the offset `b`) from
//! the friction-velocity map and `J = M_jj / N^2` from the nominal rigid body.
//!
//! The method is the second step of the usual two-step LuGre identification (the
//! static map from constant-velocity runs, then the dynamic parameters from pre-sliding
//! motion; Canudas de Wit and Lischinsky 1997, see docs/identification.md), done as an
//! output-error fit: the model is simulated tick by tick with the recorded applied
//! torque, and `[ln sigma0, ln sigma1]` are fitted by Levenberg-Marquardt to the
//! encoder positions (motor rad). The steady deflection
//! of each step fixes `sigma0` (to within the count resolution over the deflection);
//! the rise of each step, whose time constant is about `(sigma1 + sigma2) / sigma0`
//! when the spring is over-damped, fixes `sigma1`.

use servolab_plant::{LuGre, LuGreParams, Stribeck};

use crate::controller::Row;
use crate::lsq::{self, Model};
use crate::map::{Geometry, window};
use crate::schedule::PreslidingPlan;
use crate::settings::QualitySettings;
use crate::static_fit::StaticFit;

/// Integration substeps per tick of the model.
const SUBSTEPS: usize = 20;

/// The identified dynamic parameters of one axis (motor shaft).
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicFit {
    /// The axis.
    pub axis: usize,
    /// Bristle stiffness `sigma0`, N m/rad, and its standard error.
    pub sigma0_nm_per_rad: (f64, f64),
    /// Bristle damping `sigma1`, N m s/rad, and its standard error.
    pub sigma1_nm_s_per_rad: (f64, f64),
    /// Step height, motor N m.
    pub step_torque_nm: f64,
    /// Largest measured deflection from the start of the steps, encoder counts.
    pub max_deflection_counts: f64,
    /// RMS of the position residual, encoder counts.
    pub residual_rms_counts: f64,
    /// Ticks fitted.
    pub samples: usize,
    /// Integrated autocorrelation time of the residual, ticks: the standard errors
    /// count `samples / correlation_ticks` independent samples.
    pub correlation_ticks: f64,
    /// Whether Levenberg-Marquardt reported convergence.
    pub converged: bool,
    /// Why it stopped.
    pub termination: String,
}

impl DynamicFit {
    /// Every reason this fit fails the quality test (empty: it passes).
    pub fn issues(&self, q: &QualitySettings) -> Vec<String> {
        let mut v = Vec::new();
        let a = self.axis;
        if !self.converged {
            v.push(format!(
                "axis {number}: the pre-sliding fit did not converge ({})",
                self.termination,
                number = a + 1
            ));
        }
        if !crate::at_most(q.min_presliding_counts, self.max_deflection_counts) {
            v.push(format!(
                "axis {number}: the pre-sliding steps moved the joint {:.1} encoder counts, fewer than the {} needed to resolve the bristle stiffness (raise presliding_torque_fraction)",
                self.max_deflection_counts, q.min_presliding_counts, number = a + 1
            ));
        }
        let lim = (q.max_presliding_residual_fraction * self.max_deflection_counts).max(1.0);
        if !crate::at_most(self.residual_rms_counts, lim) {
            v.push(format!(
                "axis {number}: the pre-sliding residual RMS is {:.2} counts, more than {lim:.2} counts: the response does not follow the LuGre model (did the joint slide?)",
                self.residual_rms_counts, number = a + 1
            ));
        }
        for (name, (x, se)) in [
            ("sigma0", self.sigma0_nm_per_rad),
            ("sigma1", self.sigma1_nm_s_per_rad),
        ] {
            let rel = se / x.abs();
            if !(x.is_finite() && x > 0.0 && rel <= q.max_relative_se) {
                v.push(format!(
                    "axis {number}: {name} = {x:.4e} is not determined: relative standard error {:.1} % (at most {:.1} % allowed)",
                    100.0 * rel,
                    100.0 * q.max_relative_se, number = a + 1
                ));
            }
        }
        v
    }
}

/// The recorded pre-sliding response of one axis, on the motor shaft.
struct StepModel {
    /// Motor torque applied over each period (after the offset), N m.
    u_nm: Vec<f64>,
    /// Measured position at each tick minus that at the first, motor rad.
    x_rad: Vec<f64>,
    /// Motor-side inertia, kg m^2.
    j_kg_m2: f64,
    period_s: f64,
    stat: StaticFit,
}

impl StepModel {
    fn params(&self, sigma0: f64, sigma1: f64) -> LuGreParams {
        let s = &self.stat;
        LuGreParams {
            sigma0_nm_per_rad: sigma0,
            sigma1_nm_s_per_rad: sigma1,
            sigma2_nm_s_per_rad: s.sigma2_nm_s_per_rad.0.max(0.0),
            coulomb_nm: s.coulomb_nm.0,
            stiction_nm: s.stiction_nm.0.max(s.coulomb_nm.0),
            stribeck: Stribeck::Exponential {
                alpha_s_per_rad: s.alpha_s_per_rad.0.max(0.0),
            },
        }
    }

    /// The simulated positions at the ticks (same length as `x_rad`).
    fn simulate(&self, sigma0: f64, sigma1: f64) -> Vec<f64> {
        let mut f = LuGre::new(self.params(sigma0, sigma1));
        let h = self.period_s / SUBSTEPS as f64;
        let (mut x, mut v) = (0.0, 0.0);
        let mut out = Vec::with_capacity(self.x_rad.len());
        out.push(0.0);
        for &u in self.u_nm.iter().take(self.x_rad.len().saturating_sub(1)) {
            for _ in 0..SUBSTEPS {
                // Semi-implicit Euler; the bristle update is LuGre's exact one at fixed v.
                let fr = f.step(v, h);
                v += h * (u - fr) / self.j_kg_m2;
                x += h * v;
            }
            out.push(x);
        }
        out
    }
}

impl Model for StepModel {
    fn n_params(&self) -> usize {
        2
    }
    fn residuals(&self, p: &[f64]) -> Option<Vec<f64>> {
        let (s0, s1) = (p[0].exp(), p[1].exp());
        if !(s0.is_finite() && s1.is_finite()) {
            return None;
        }
        let sim = self.simulate(s0, s1);
        Some(sim.iter().zip(&self.x_rad).map(|(a, b)| a - b).collect())
    }
}

/// Fit `sigma0`, `sigma1` of `plan.axis` from the recorded `rows`, with the axis'
/// static fit. `None` when the window holds too few ticks.
pub(crate) fn fit(
    rows: &[Row],
    plan: &PreslidingPlan,
    g: &Geometry,
    stat: &StaticFit,
) -> Option<DynamicFit> {
    let a = plan.axis;
    let n = g.gear_ratio[a];
    let w = window(rows, g.period_s, plan.steps_t0_s, plan.steps_t1_s);
    if w.len() < 50 {
        return None;
    }
    let motor_per_count = g.rad_per_count[a] * n;
    let c0 = w[0].counts[a];
    let x_rad: Vec<f64> = w
        .iter()
        .map(|r| (r.counts[a] - c0) as f64 * motor_per_count)
        .collect();
    let u_nm: Vec<f64> = w
        .iter()
        .map(|r| r.applied_nm[a] / n - stat.offset_nm.0)
        .collect();
    let mut q = [0.0; 2];
    for (j, qj) in q.iter_mut().enumerate().take(g.axes.min(2)) {
        *qj = w[0].counts[j] as f64 * g.rad_per_count[j];
    }
    let j_kg_m2 = g.nominal.mass_matrix(q)[a][a] / (n * n);
    let max_defl = x_rad.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // Start: sigma0 from the largest deflection under the step (the bristle's own
    // nonlinearity included, x = -(s / sigma0) ln(1 - A / s)); sigma1 for a critically
    // damped spring.
    let amp = plan.torque_nm.abs() / n;
    let s = stat.stiction_nm.0.max(amp * 1.01);
    let s0 = if max_defl > 0.0 {
        -(s / max_defl) * (1.0 - amp / s).ln()
    } else {
        1.0
    };
    let s1 = 2.0 * (s0 * j_kg_m2).sqrt();
    let model = StepModel {
        u_nm,
        x_rad,
        j_kg_m2,
        period_s: g.period_s,
        stat: stat.clone(),
    };
    let (r, tau) = lsq::solve_series(&model, &[s0.ln(), s1.ln()]);
    let (sigma0, sigma1) = (r.params[0].exp(), r.params[1].exp());
    Some(DynamicFit {
        axis: a,
        sigma0_nm_per_rad: (sigma0, sigma0 * r.se(0)),
        sigma1_nm_s_per_rad: (sigma1, sigma1 * r.se(1)),
        step_torque_nm: amp,
        max_deflection_counts: max_defl / motor_per_count,
        residual_rms_counts: r.rms() / motor_per_count,
        samples: model.x_rad.len(),
        correlation_ticks: tau,
        converged: r.converged,
        termination: r.termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table2_static() -> StaticFit {
        StaticFit {
            coulomb_nm: (0.044398, 0.0),
            stiction_nm: (0.05078, 0.0),
            alpha_s_per_rad: (0.11953, 0.0),
            sigma2_nm_s_per_rad: (0.00070987, 0.0),
            offset_nm: (0.0, 0.0),
            residual_rms_nm: 0.0,
            friction_rms_nm: 0.05,
            points: 20,
            converged: true,
            termination: String::new(),
            evaluations: 0,
        }
    }

    /// Positions simulated with Table 2's sigma0, sigma1 and quantised to encoder counts
    /// give the parameters back: sigma0 within 1 %, sigma1 within 5 %.
    #[test]
    fn recovers_sigma0_sigma1_from_quantised_steps() {
        let period = 1e-3;
        let mut u = Vec::new();
        for a in [0.022, 0.0, -0.022, 0.0] {
            u.extend(std::iter::repeat_n(a, 800));
        }
        let truth = StepModel {
            u_nm: u.clone(),
            x_rad: vec![0.0; u.len()],
            j_kg_m2: 5e-5,
            period_s: period,
            stat: table2_static(),
        };
        let q = std::f64::consts::TAU / 10_000.0;
        let x: Vec<f64> = truth
            .simulate(0.18535, 0.011494)
            .iter()
            .map(|x| (x / q).floor() * q)
            .collect();
        let m = StepModel { x_rad: x, ..truth };
        let r = lsq::solve(&m, &[0.1f64.ln(), 0.005f64.ln()]);
        let (s0, s1) = (r.params[0].exp(), r.params[1].exp());
        assert!((s0 / 0.18535 - 1.0).abs() < 0.01, "{s0}");
        assert!((s1 / 0.011494 - 1.0).abs() < 0.05, "{s1}");
    }
}
