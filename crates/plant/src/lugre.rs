//! LuGre friction (Canudas de Wit et al. 1995; the paper's Eqs. 35-37).
//!
//! ```text
//! z' = v - sigma0 |v| z / s(v)
//! F  = sigma0 z + sigma1 z' + sigma2 v
//! s(v) = Fc + (Fs - Fc) exp(-alpha |v|)          (paper, Stribeck::Exponential)
//! s(v) = Fc + (Fs - Fc) exp(-(v / vs)^2)         (common form, Stribeck::Gaussian)
//! ```
//! `v` is the velocity of the surface the friction acts on (for the arm: the MOTOR
//! shaft, rad/s), `z` the mean bristle deflection (rad on that shaft), `F` the friction
//! torque (N m) opposing motion.
//!
//! ## Why an exact exponential update for the bristle state
//! For constant `v` the bristle equation is linear in `z`:
//! `z' = -lambda (z - z_ss)`, `lambda = sigma0 |v| / s(v)`, `z_ss = s(v) sgn(v) / sigma0`,
//! with the exact solution `z(t + h) = z_ss + (z - z_ss) exp(-lambda h)`. Holding `v`
//! over a sub-step and using this solution
//! * is unconditionally stable: `lambda h` can be 1e6 (sigma0 = 1e5 Nm/rad at a 250 us
//!   sub-step) and `z` simply lands on `z_ss`, where explicit RK4 on `z` would need
//!   `lambda h < 2.8` and explodes;
//! * keeps the invariant `|z| <= Fs / sigma0` by construction: `z(t + h)` is a convex
//!   combination of `z` and `z_ss`, and `|z_ss| = s(v) / sigma0 <= Fs / sigma0`
//!   (validated `Fs >= Fc`);
//! * gives the interval-average friction exactly for that `v`: the mean of `z` over the
//!   interval is `z_ss + (z - z_ss) (1 - exp(-lambda h)) / (lambda h)` and the mean of
//!   `z'` is `(z(t + h) - z) / h`, so the momentum impulse the friction delivers over
//!   the interval is exact. Because `|z(t + h) - z| <= 2 Fs / sigma0`, even the `sigma1`
//!   term stays bounded (`<= 2 sigma1 Fs / (sigma0 h)`), whatever the stiffness.
//!
//! Holding `v` over a sub-step is the one approximation. Which `v` to hold is the
//! plant's business: the arm solves for it implicitly (see [`crate::arm`]), using the
//! slope `dB/dv` this module also returns, so that a stiff bristle spring neither rings
//! nor creeps through stiction at the plant's sub-step.

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, check_non_negative, check_positive};

/// Shape of the Stribeck curve `s(v)` between stiction `Fs` (at rest) and Coulomb `Fc`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Stribeck {
    /// The paper's form `s(v) = Fc + (Fs - Fc) exp(-alpha |v|)`.
    Exponential {
        /// Decay rate `alpha`, s/rad (per rad/s of the friction surface). `>= 0`.
        alpha_s_per_rad: f64,
    },
    /// The common form `s(v) = Fc + (Fs - Fc) exp(-(v / vs)^2)`.
    Gaussian {
        /// Stribeck velocity `vs`, rad/s. `> 0`.
        velocity_rad_s: f64,
    },
}

/// LuGre parameters for one friction surface (Table 2 of the paper gives them per joint
/// drive, in motor-shaft units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct LuGreParams {
    /// Bristle stiffness `sigma0`, N m/rad. `> 0`.
    pub sigma0_nm_per_rad: f64,
    /// Bristle damping `sigma1`, N m s/rad. `>= 0`.
    pub sigma1_nm_s_per_rad: f64,
    /// Viscous coefficient `sigma2`, N m s/rad. `>= 0`.
    pub sigma2_nm_s_per_rad: f64,
    /// Coulomb level `Fc`, N m. `> 0`.
    pub coulomb_nm: f64,
    /// Stiction level `Fs`, N m. `>= Fc`.
    pub stiction_nm: f64,
    /// Stribeck curve shape.
    pub stribeck: Stribeck,
}

impl LuGreParams {
    /// Table 2, joint 1 (motor-shaft units).
    pub fn paper_joint1() -> Self {
        Self {
            sigma0_nm_per_rad: 0.18535,
            sigma1_nm_s_per_rad: 0.011494,
            sigma2_nm_s_per_rad: 0.00070987,
            coulomb_nm: 0.044398,
            stiction_nm: 0.05078,
            stribeck: Stribeck::Exponential {
                alpha_s_per_rad: 0.11953,
            },
        }
    }

    /// Table 2, joint 2 (motor-shaft units).
    pub fn paper_joint2() -> Self {
        Self {
            sigma0_nm_per_rad: 0.11208,
            sigma1_nm_s_per_rad: 0.020577,
            sigma2_nm_s_per_rad: 0.00089763,
            coulomb_nm: 0.022801,
            stiction_nm: 0.04575,
            stribeck: Stribeck::Exponential {
                alpha_s_per_rad: 0.05971,
            },
        }
    }

    /// Check every field; the error names the field and the problem.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_positive("sigma0_nm_per_rad", self.sigma0_nm_per_rad)?;
        check_non_negative("sigma1_nm_s_per_rad", self.sigma1_nm_s_per_rad)?;
        check_non_negative("sigma2_nm_s_per_rad", self.sigma2_nm_s_per_rad)?;
        check_positive("coulomb_nm", self.coulomb_nm)?;
        check_positive("stiction_nm", self.stiction_nm)?;
        if self.stiction_nm < self.coulomb_nm {
            return Err(PlantError::invalid(
                "stiction_nm",
                format!(
                    "must be >= coulomb_nm ({}), got {}",
                    self.coulomb_nm, self.stiction_nm
                ),
            ));
        }
        match self.stribeck {
            Stribeck::Exponential { alpha_s_per_rad } => {
                check_non_negative("stribeck.alpha_s_per_rad", alpha_s_per_rad)
            }
            Stribeck::Gaussian { velocity_rad_s } => {
                check_positive("stribeck.velocity_rad_s", velocity_rad_s)
            }
        }
    }

    /// Stribeck curve `s(v)`, N m (always in `[Fc, Fs]`).
    #[inline]
    pub fn stribeck_nm(&self, v_rad_s: f64) -> f64 {
        let shape = match self.stribeck {
            Stribeck::Exponential { alpha_s_per_rad } => (-alpha_s_per_rad * v_rad_s.abs()).exp(),
            Stribeck::Gaussian { velocity_rad_s } => {
                let r = v_rad_s / velocity_rad_s;
                (-r * r).exp()
            }
        };
        self.coulomb_nm + (self.stiction_nm - self.coulomb_nm) * shape
    }

    /// Steady-state friction at constant velocity, `s(v) sgn(v) + sigma2 v`, N m
    /// (zero at `v = 0`, where the steady state is any `|F| <= Fs`).
    #[inline]
    pub fn steady_state_nm(&self, v_rad_s: f64) -> f64 {
        sgn(v_rad_s) * self.stribeck_nm(v_rad_s) + self.sigma2_nm_s_per_rad * v_rad_s
    }

    /// The largest bristle deflection the model can reach, `Fs / sigma0`, rad.
    #[inline]
    pub fn max_deflection_rad(&self) -> f64 {
        self.stiction_nm / self.sigma0_nm_per_rad
    }

    /// Bristle rate `z' = v - sigma0 |v| z / s(v)`, rad/s, at deflection `z_rad`.
    #[inline]
    pub fn bristle_rate_rad_s(&self, z_rad: f64, v_rad_s: f64) -> f64 {
        v_rad_s - self.sigma0_nm_per_rad * v_rad_s.abs() * z_rad / self.stribeck_nm(v_rad_s)
    }
}

/// `sgn` with `sgn(0) = 0`.
#[inline]
fn sgn(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Result of advancing the bristle state over one interval with `v` held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BristleStep {
    /// Deflection at the end of the interval, rad.
    pub z_end_rad: f64,
    /// Bristle part of the friction averaged over the interval,
    /// `B = sigma0 mean(z) + sigma1 mean(z')`, N m (the `sigma2 v` term is not included).
    pub bristle_nm: f64,
    /// `dB/dv` at the held velocity, N m s/rad (for an implicit treatment of the
    /// friction; see [`crate::arm`]). In the stick regime it is
    /// `~ sigma0 h/2 + sigma1`; at `v = 0`, where `B` has a kink, the mean of the two
    /// one-sided slopes is given. It can be negative on the Stribeck branch.
    pub slope_nm_s_per_rad: f64,
}

/// Exact bristle update for constant `v` over `h_s > 0` (see the module docs).
///
/// With `x = lambda h`, `u = z_ss - z`: `z_end = z + u (1 - e^-x)` and
/// `B = sigma0 z + u [sigma0 (1 - phi(x)) + sigma1 (1 - e^-x) / h]`,
/// `phi(x) = (1 - e^-x) / x` (the weight of the initial offset in the interval mean).
#[inline]
pub fn bristle_step(p: &LuGreParams, z_rad: f64, v_rad_s: f64, h_s: f64) -> BristleStep {
    let s0 = p.sigma0_nm_per_rad;
    let s1 = p.sigma1_nm_s_per_rad;
    if v_rad_s == 0.0 {
        // z' = 0: the bristle holds its deflection and acts as a spring.
        return BristleStep {
            z_end_rad: z_rad,
            bristle_nm: s0 * z_rad,
            slope_nm_s_per_rad: 0.5 * s0 * h_s + s1,
        };
    }
    let w = v_rad_s.abs();
    let sg = sgn(v_rad_s);
    // Stribeck curve s(w) and its slope ds/dw from one exponential.
    let drop = p.stiction_nm - p.coulomb_nm;
    let (shape, dshape) = match p.stribeck {
        Stribeck::Exponential { alpha_s_per_rad } => {
            let e = (-alpha_s_per_rad * w).exp();
            (e, -alpha_s_per_rad * e)
        }
        Stribeck::Gaussian { velocity_rad_s } => {
            let r = w / velocity_rad_s;
            let e = (-r * r).exp();
            (e, -2.0 * r / velocity_rad_s * e)
        }
    };
    let s = p.coulomb_nm + drop * shape;
    let sp = drop * dshape;
    // Reciprocals once (independent divisions, so they overlap in the pipeline).
    let inv_s = 1.0 / s;
    let inv_s0 = 1.0 / s0;
    let inv_h = 1.0 / h_s;
    let u = sg * s * inv_s0 - z_rad;
    let x = s0 * w * h_s * inv_s;
    let one_minus_e = -(-x).exp_m1();
    let e = 1.0 - one_minus_e;
    // phi and phi' = (e^-x - phi)/x, by series near 0 where the closed forms cancel.
    let (phi, dphi) = if x < 1e-4 {
        (1.0 - x / 2.0 + x * x / 6.0, -0.5 + x / 3.0 - x * x / 8.0)
    } else {
        let inv_x = 1.0 / x;
        let phi = one_minus_e * inv_x;
        (phi, (e - phi) * inv_x)
    };
    let weight = s0 * (1.0 - phi) + s1 * one_minus_e * inv_h;
    let dweight_dx = -s0 * dphi + s1 * e * inv_h;
    let dx_dw = s0 * h_s * (s - w * sp) * inv_s * inv_s;
    BristleStep {
        z_end_rad: z_rad + u * one_minus_e,
        bristle_nm: s0 * z_rad + u * weight,
        // dB/dv = sg dB/dw, with du/dw = sg s'/sigma0.
        slope_nm_s_per_rad: sp * inv_s0 * weight + sg * u * dweight_dx * dx_dw,
    }
}

/// A LuGre friction element: the parameters plus the bristle state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LuGre {
    params: LuGreParams,
    z_rad: f64,
}

impl LuGre {
    /// A relaxed element (`z = 0`). The parameters are taken as given; call
    /// [`LuGreParams::validate`] first (the plants do).
    pub fn new(params: LuGreParams) -> Self {
        Self { params, z_rad: 0.0 }
    }

    /// The parameters.
    pub fn params(&self) -> &LuGreParams {
        &self.params
    }

    /// Bristle deflection `z`, rad.
    pub fn z_rad(&self) -> f64 {
        self.z_rad
    }

    /// Relax the bristles (`z = 0`).
    pub fn reset(&mut self) {
        self.z_rad = 0.0;
    }

    /// Set the bristle deflection, rad. Clamped to `+-Fs/sigma0` so the model invariant
    /// holds; a non-finite value is ignored (state unchanged).
    pub fn set_z_rad(&mut self, z: f64) {
        if z.is_finite() {
            let m = self.params.max_deflection_rad();
            self.z_rad = z.clamp(-m, m);
        }
    }

    /// Advance the bristle state over `dt_s` with `v_rad_s` held constant (exact
    /// exponential update) and return the friction torque averaged over the interval,
    /// N m. If `v` or `dt` is non-finite or `dt <= 0`, the state is unchanged and the
    /// friction at the current state is returned (`sigma0 z` if `v` is non-finite).
    pub fn step(&mut self, v_rad_s: f64, dt_s: f64) -> f64 {
        if !v_rad_s.is_finite() {
            return self.params.sigma0_nm_per_rad * self.z_rad;
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.friction_nm(v_rad_s);
        }
        self.step_bristle_nm(v_rad_s, dt_s) + self.params.sigma2_nm_s_per_rad * v_rad_s
    }

    /// Like [`LuGre::step`] but without the viscous `sigma2 v` term (the arm integrates
    /// that term inside RK4 at the stage velocities). Expects finite `v` and `dt > 0`.
    #[inline]
    pub fn step_bristle_nm(&mut self, v_rad_s: f64, dt_s: f64) -> f64 {
        let s = bristle_step(&self.params, self.z_rad, v_rad_s, dt_s);
        self.z_rad = s.z_end_rad;
        s.bristle_nm
    }

    /// Set `z` from an exact update computed elsewhere (already within the bound).
    #[inline]
    pub(crate) fn set_z_unchecked(&mut self, z_rad: f64) {
        self.z_rad = z_rad;
    }

    /// Instantaneous friction `sigma0 z + sigma1 z' + sigma2 v` at the current `z`, N m.
    pub fn friction_nm(&self, v_rad_s: f64) -> f64 {
        let p = &self.params;
        p.sigma0_nm_per_rad * self.z_rad
            + p.sigma1_nm_s_per_rad * p.bristle_rate_rad_s(self.z_rad, v_rad_s)
            + p.sigma2_nm_s_per_rad * v_rad_s
    }
}
