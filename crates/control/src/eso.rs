//! Linear extended state observer (ESO), the LADRC baseline (Gao 2003), in discrete
//! current-observer form.
//!
//! ## Model
//! The axis is treated as a double integrator with input gain `b0 = 1/J_n` and a lumped
//! "total disturbance" `f` (everything else: disturbance torque, friction, inertia
//! mismatch), modelled as constant between samples:
//!
//! ```text
//! q'' = b0 tau + f,   f' = 0,    states x = [q, q', f],  measured y = q
//! ```
//!
//! For `J q'' = tau - B q' + d`, `f = (d - B q')/J + (1/J - b0) tau`. The observer
//! reports `f_hat / b0` in N m: with `c = f_hat / b0` the plant input
//! `tau = u - c` turns the axis into `q'' = b0 u` (the LADRC idea), and on a plant with
//! `J = J_n`, `B = 0` it is exactly the disturbance torque `d`.
//!
//! ## Discretisation: current observer on the exact ZOH model
//! The torque is held over a period, so the model's exact ZOH discretisation is
//!
//! ```text
//! Phi = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]],  Gamma = [b0 T^2/2, b0 T, 0]
//! ```
//!
//! Each step predicts with the torque applied over the last period and corrects with the
//! angle measured now (the "current" observer, which uses `y_k` in `x_hat_k` rather than
//! one period later):
//!
//! ```text
//! x_bar_k = Phi x_hat_{k-1} + Gamma tau_{k-1}
//! x_hat_k = x_bar_k + L (y_k - x_bar_k,1)
//! ```
//!
//! The estimation error obeys `e_k = (I - L C) Phi e_{k-1}`. Expanding
//! `det(zI - (I - LC) Phi)` for this `Phi` gives
//! `z^3 - (3 - l1 - l2 T - l3 T^2/2) z^2 + (3 - 2 l1 - l2 T + l3 T^2/2) z - (1 - l1)`;
//! matching it to `(z - p)^3` with `p = exp(-w_o T)` (the image of the continuous
//! design's triple pole at `-w_o`) gives
//!
//! ```text
//! l1 = 1 - p^3,   l2 = (3/2) (1 - p)^2 (1 + p) / T,   l3 = (1 - p)^3 / T^2
//! ```
//!
//! As `T -> 0` these tend to `T [3 w_o, 3 w_o^2, w_o^3]`, the continuous ESO's gains.
//! A usual LADRC choice is `w_o` three to five times the controller bandwidth.
//!
//! ## Non-finite input
//! A non-finite angle or torque (or finite inputs so large that the update would
//! overflow) leaves the state unchanged and returns the last output again, incrementing
//! [`Eso::non_finite_inputs`].

use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::filter::{below_nyquist, positive};

const TWO_PI: f64 = 2.0 * core::f64::consts::PI;

/// Configuration of an [`Eso`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EsoConfig {
    /// Input gain `b0 = 1/J_n`, 1/(kg m^2) (> 0).
    pub b0_per_kg_m2: f64,
    /// Observer bandwidth `w_o / 2 pi`, Hz (> 0, below Nyquist): all three poles at `-w_o`.
    pub observer_bandwidth_hz: f64,
    /// Sample period, s (> 0).
    pub period_s: f64,
}

impl EsoConfig {
    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ControlError> {
        positive("period_s", self.period_s)?;
        positive("b0_per_kg_m2", self.b0_per_kg_m2)?;
        below_nyquist(
            "observer_bandwidth_hz",
            self.observer_bandwidth_hz,
            self.period_s,
        )?;
        Ok(())
    }
}

/// What one ESO step produces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EsoOutput {
    /// Estimated angle, rad.
    pub pos_rad: f64,
    /// Estimated velocity, rad/s.
    pub vel_rad_s: f64,
    /// Estimated total disturbance as a torque, `f_hat / b0`, N m. Compensate with
    /// `c = disturbance_nm`.
    pub disturbance_nm: f64,
}

/// Third-order linear ESO on the angle (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Eso {
    cfg: EsoConfig,
    /// `[l1, l2, l3]` (1, 1/s, 1/s^2).
    gains: [f64; 3],
    pole: f64,
    /// `[q, q', f]`: rad, rad/s, rad/s^2.
    x: [f64; 3],
    rejected: u64,
}

impl Eso {
    /// An observer at rest at angle 0.
    pub fn new(cfg: EsoConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        let t = cfg.period_s;
        let wt = TWO_PI * cfg.observer_bandwidth_hz * t;
        let p = (-wt).exp();
        // 1 - p without cancellation for small w_o T.
        let one_minus_p = -(-wt).exp_m1();
        let gains = [
            1.0 - p * p * p,
            1.5 * one_minus_p * one_minus_p * (1.0 + p) / t,
            one_minus_p * one_minus_p * one_minus_p / (t * t),
        ];
        Ok(Self {
            cfg,
            gains,
            pole: p,
            x: [0.0; 3],
            rejected: 0,
        })
    }

    /// Restart at angle `pos_rad`, velocity `vel_rad_s`, disturbance 0 (non-finite
    /// values are taken as 0).
    pub fn reset(&mut self, pos_rad: f64, vel_rad_s: f64) {
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.x = [fin(pos_rad), fin(vel_rad_s), 0.0];
        self.rejected = 0;
    }

    /// One period: `pos_meas_rad` sampled now, `applied_torque_nm` the torque the plant
    /// received over the last period (the full input, after saturation).
    pub fn step(&mut self, pos_meas_rad: f64, applied_torque_nm: f64) -> EsoOutput {
        if !pos_meas_rad.is_finite() || !applied_torque_nm.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            return self.output();
        }
        let t = self.cfg.period_s;
        let [q, v, f] = self.x;
        let acc = f + self.cfg.b0_per_kg_m2 * applied_torque_nm;
        // Predict with the exact ZOH model.
        let q_bar = q + t * v + 0.5 * t * t * acc;
        let v_bar = v + t * acc;
        // Correct with the current measurement.
        let innov = pos_meas_rad - q_bar;
        let [l1, l2, l3] = self.gains;
        let x = [q_bar + l1 * innov, v_bar + l2 * innov, f + l3 * innov];
        if !x.iter().all(|v| v.is_finite()) {
            // Finite but absurd inputs that overflow: treated like a non-finite input.
            self.rejected = self.rejected.saturating_add(1);
            return self.output();
        }
        self.x = x;
        self.output()
    }

    /// The current estimate.
    pub fn output(&self) -> EsoOutput {
        EsoOutput {
            pos_rad: self.x[0],
            vel_rad_s: self.x[1],
            disturbance_nm: self.x[2] / self.cfg.b0_per_kg_m2,
        }
    }

    /// The discrete observer poles, all `exp(-w_o T)` by design (the eigenvalues of
    /// `(I - L C) Phi` for the gains of [`Eso::gains`]).
    pub fn observer_poles(&self) -> [f64; 3] {
        [self.pole; 3]
    }

    /// The correction gains `[l1, l2 (1/s), l3 (1/s^2)]` applied to the angle innovation.
    pub fn gains(&self) -> [f64; 3] {
        self.gains
    }

    /// The configuration in force.
    pub fn config(&self) -> &EsoConfig {
        &self.cfg
    }

    /// Non-finite inputs rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}
