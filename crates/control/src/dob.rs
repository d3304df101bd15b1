//! Conventional disturbance observer (DOB), the paper's comparison baseline.
//!
//! ## Continuous law
//! For the plant `J w' = tau - B w + d`, the DOB inverts the nominal model
//! `J_n s + B_n` and low-passes the result through `Q(s)`:
//!
//! ```text
//! d_hat = Q(s) [ (J_n s + B_n) w - tau ]
//! ```
//!
//! `Q(s) J_n s` is proper because `Q` is at least first order, so no differentiator is
//! needed: for `Q = w_q / (s + w_q)`, `Q J_n s = J_n w_q (1 - Q)` and
//! `d_hat = J_n w_q w - Q[ (J_n w_q - B_n) w + tau ]`, one filter state. The second-order
//! option is `Q = w_q^2 / (s^2 + sqrt2 w_q s + w_q^2)`.
//!
//! ## Discretisation (exact per-period model + ZOH-equivalent Q, one state-space filter)
//! Discretising the continuous realisation by ZOH would treat `w` as held over a period,
//! which it is not (it is the integral of the held torque). Instead, over the period
//! `[t_{k-1}, t_k]` during which `tau_{k-1}` was applied, the nominal plant gives exactly
//!
//! ```text
//! m_k = J_n (w_k - w_{k-1}) / T + B_n (w_k + w_{k-1}) / 2 - tau_{k-1}
//! ```
//!
//! = the mean of `d` over that period (exact for `B_n = 0`, the paper's case; the viscous
//! term is the trapezoid rule). `m_k` is then filtered through the exact ZOH solution of
//! `Q`'s state equation over the same period, with `m_k` as the input held over it:
//! `x_k = Phi x_{k-1} + Gamma m_k`, `d_hat_k = x_{k,1}` (`Phi = exp(A_Q T)`,
//! `Gamma = A_Q^-1 (Phi - I) B_Q`, computed in closed form). The two are merged into one
//! state-space filter driven by `(w, tau)` — with the substitution
//! `xi = x - Gamma c_1 w` the `1/T` terms cancel and the realisation has bounded
//! coefficients as `T -> 0`, like the continuous one:
//!
//! ```text
//! xi_k    = Phi xi_{k-1} + g_w w_{k-1} - Gamma tau_{k-1}
//! d_hat_k = xi_{k,1} + h w_k
//! c_1 = J_n / T + B_n / 2,  c_0 = -J_n / T + B_n / 2,
//! g_w = Phi Gamma c_1 + Gamma c_0,  h = Gamma_1 c_1
//! ```
//!
//! For first-order `Q`, `h -> J_n w_q` and `g_w -> -(1 - a)(J_n w_q - B_n)` as `T -> 0`:
//! exactly the continuous realisation above. On the nominal plant the map from the
//! disturbance to its estimate is `Q_d(z) = z C (zI - Phi)^-1 Gamma` (first order:
//! `(1 - a) z / (z - a)`, `a = exp(-w_q T)`), and a constant disturbance is estimated
//! exactly in steady state whatever the motion. [`Dob::sensitivity_at`] returns
//! `|1 - Q_d(e^{j w T})|`.
//!
//! ## Causality
//! `applied_torque_nm` passed at step `k` is the torque actually applied over the *last*
//! period (after saturation, `u - c` as the plant saw it), so the estimate at `k` uses
//! only past torques and the current velocity.
//!
//! ## Non-finite input
//! A non-finite velocity or torque (or finite inputs so large that the update would
//! overflow) leaves the state unchanged and returns the last estimate again,
//! incrementing [`Dob::non_finite_inputs`].

use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::filter::{below_nyquist, non_negative, positive};

const TWO_PI: f64 = 2.0 * core::f64::consts::PI;

/// Order of the DOB's low-pass `Q(s)` (unity DC gain).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum QOrder {
    /// `w_q / (s + w_q)` (the paper's filter; its order is not stated there).
    #[default]
    First,
    /// `w_q^2 / (s^2 + sqrt2 w_q s + w_q^2)` (Butterworth).
    Second,
}

/// Configuration of a [`Dob`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct DobConfig {
    /// Nominal inertia `J_n` (the paper's `J_DOB` = 2e-4), kg m^2 (> 0).
    pub nominal_inertia_kg_m2: f64,
    /// Nominal viscous friction `B_n`, N m s/rad (>= 0; 0 = pure inertia, as the paper).
    pub nominal_viscous_nm_s_per_rad: f64,
    /// Bandwidth of `Q`, Hz (> 0, below Nyquist; paper: 100).
    pub bandwidth_hz: f64,
    /// Order of `Q`.
    pub order: QOrder,
    /// Sample period, s (> 0).
    pub period_s: f64,
}

impl DobConfig {
    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ControlError> {
        positive("period_s", self.period_s)?;
        positive("nominal_inertia_kg_m2", self.nominal_inertia_kg_m2)?;
        non_negative(
            "nominal_viscous_nm_s_per_rad",
            self.nominal_viscous_nm_s_per_rad,
        )?;
        below_nyquist("bandwidth_hz", self.bandwidth_hz, self.period_s)?;
        Ok(())
    }
}

/// Conventional DOB, one axis (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Dob {
    cfg: DobConfig,
    /// `exp(A_Q T)`.
    phi: [[f64; 2]; 2],
    /// `A_Q^-1 (Phi - I) B_Q`.
    gamma: [f64; 2],
    /// Input gain of the previous velocity, `Phi Gamma c_1 + Gamma c_0`.
    g_w: [f64; 2],
    /// Feed-through of the current velocity, `Gamma_1 c_1`.
    h: f64,
    /// `c_1 = J_n / T + B_n / 2`.
    c1: f64,
    /// Pre-computed `Phi xi_{k-1} + g_w w_{k-1}`; the step subtracts `Gamma tau_{k-1}`.
    pre: [f64; 2],
    d_hat_nm: f64,
    rejected: u64,
}

impl Dob {
    /// A DOB at rest (velocity 0, estimate 0).
    pub fn new(cfg: DobConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        let t = cfg.period_s;
        let wq = TWO_PI * cfg.bandwidth_hz;
        let (phi, gamma) = match cfg.order {
            QOrder::First => {
                let a = (-wq * t).exp();
                ([[a, 0.0], [0.0, 0.0]], [-(-wq * t).exp_m1(), 0.0])
            }
            QOrder::Second => second_order_zoh(wq, t),
        };
        let j = cfg.nominal_inertia_kg_m2;
        let b = cfg.nominal_viscous_nm_s_per_rad;
        let c1 = j / t + 0.5 * b;
        let c0 = -j / t + 0.5 * b;
        let phi_gamma = [
            phi[0][0] * gamma[0] + phi[0][1] * gamma[1],
            phi[1][0] * gamma[0] + phi[1][1] * gamma[1],
        ];
        let g_w = [
            phi_gamma[0] * c1 + gamma[0] * c0,
            phi_gamma[1] * c1 + gamma[1] * c0,
        ];
        let mut dob = Self {
            cfg,
            phi,
            gamma,
            g_w,
            h: gamma[0] * c1,
            c1,
            pre: [0.0; 2],
            d_hat_nm: 0.0,
            rejected: 0,
        };
        dob.reset(0.0);
        Ok(dob)
    }

    /// Restart in the steady state of an axis moving at `vel_rad_s` with no disturbance
    /// (the torque holding it being `B_n vel_rad_s`): the estimate is 0 and stays 0 while
    /// that holds. A non-finite `vel_rad_s` is taken as 0.
    pub fn reset(&mut self, vel_rad_s: f64) {
        let w = if vel_rad_s.is_finite() {
            vel_rad_s
        } else {
            0.0
        };
        // Filter state x = 0 (no disturbance), hence xi = x - Gamma c_1 w.
        let xi = [-self.gamma[0] * self.c1 * w, -self.gamma[1] * self.c1 * w];
        self.pre = self.advance(xi, w);
        self.d_hat_nm = 0.0;
        self.rejected = 0;
    }

    fn advance(&self, xi: [f64; 2], w: f64) -> [f64; 2] {
        [
            self.phi[0][0] * xi[0] + self.phi[0][1] * xi[1] + self.g_w[0] * w,
            self.phi[1][0] * xi[0] + self.phi[1][1] * xi[1] + self.g_w[1] * w,
        ]
    }

    /// One period: `vel_meas_rad_s` sampled now, `applied_torque_nm` the torque the plant
    /// received over the last period. Returns `d_hat`, N m (compensate with `c = d_hat`).
    pub fn step(&mut self, vel_meas_rad_s: f64, applied_torque_nm: f64) -> f64 {
        if !vel_meas_rad_s.is_finite() || !applied_torque_nm.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            return self.d_hat_nm;
        }
        let xi = [
            self.pre[0] - self.gamma[0] * applied_torque_nm,
            self.pre[1] - self.gamma[1] * applied_torque_nm,
        ];
        let d_hat_nm = xi[0] + self.h * vel_meas_rad_s;
        let pre = self.advance(xi, vel_meas_rad_s);
        if !(d_hat_nm.is_finite() && pre[0].is_finite() && pre[1].is_finite()) {
            // Finite but absurd inputs that overflow: treated like a non-finite input.
            self.rejected = self.rejected.saturating_add(1);
            return self.d_hat_nm;
        }
        self.d_hat_nm = d_hat_nm;
        self.pre = pre;
        self.d_hat_nm
    }

    /// The last estimate, N m.
    pub fn estimate_nm(&self) -> f64 {
        self.d_hat_nm
    }

    /// `|1 - Q_d(e^{j 2 pi f T})|`: the fraction of a sinusoidal disturbance at `freq_hz`
    /// that the discrete DOB leaves uncompensated on the nominal plant (`Q_d` maps the
    /// per-period mean disturbance to `d_hat`). Even in `freq_hz`; NaN for NaN.
    pub fn sensitivity_at(&self, freq_hz: f64) -> f64 {
        let theta = TWO_PI * freq_hz * self.cfg.period_s;
        let z = Cplx::new(theta.cos(), theta.sin());
        let p = &self.phi;
        let g = &self.gamma;
        // First component of (zI - Phi)^-1 Gamma, times z.
        let det = (z - p[0][0]) * (z - p[1][1]) - Cplx::real(p[0][1] * p[1][0]);
        let num = (z - p[1][1]) * Cplx::real(g[0]) + Cplx::real(p[0][1] * g[1]);
        let q = z * num / det;
        (Cplx::real(1.0) - q).abs()
    }

    /// The configuration in force.
    pub fn config(&self) -> &DobConfig {
        &self.cfg
    }

    /// Non-finite inputs rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}

/// Exact ZOH of `Q(s) = w^2 / (s^2 + 2 zeta w s + w^2)`, `zeta = 1/sqrt2`, in the state
/// `x = [y, y']`: returns `(Phi, Gamma)`. With `zeta = 1/sqrt2` the decay rate and the
/// damped frequency are both `sigma = w / sqrt2`, so `exp(A t)` is
/// `e^{-sigma t} [[c + s, s / sigma], [-w^2 s / sigma, c - s]]` with `c = cos(sigma t)`,
/// `s = sin(sigma t)`, and `Gamma = A^-1 (Phi - I) [0, w^2]^T = [1 - Phi_22 - 2 sigma Phi_12, w^2 Phi_12]`.
fn second_order_zoh(w: f64, t: f64) -> ([[f64; 2]; 2], [f64; 2]) {
    let sigma = w * core::f64::consts::FRAC_1_SQRT_2;
    let e = (-sigma * t).exp();
    let (sn, cs) = (sigma * t).sin_cos();
    let phi12 = e * sn / sigma;
    let phi22 = e * (cs - sn);
    let phi = [[e * (cs + sn), phi12], [-w * w * phi12, phi22]];
    let gamma = [1.0 - phi22 - 2.0 * sigma * phi12, w * w * phi12];
    (phi, gamma)
}

/// Minimal complex arithmetic for the frequency response (no extra dependency).
#[derive(Debug, Clone, Copy)]
struct Cplx {
    re: f64,
    im: f64,
}

impl Cplx {
    fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    fn real(re: f64) -> Self {
        Self { re, im: 0.0 }
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
}

impl core::ops::Sub for Cplx {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
}

impl core::ops::Sub<f64> for Cplx {
    type Output = Self;
    fn sub(self, o: f64) -> Self {
        Self::new(self.re - o, self.im)
    }
}

impl core::ops::Add for Cplx {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
}

impl core::ops::Mul for Cplx {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

impl core::ops::Div for Cplx {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let d = o.re * o.re + o.im * o.im;
        Self::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
}
