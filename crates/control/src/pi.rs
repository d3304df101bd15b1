//! Velocity PI with output saturation and conditional-integration anti-windup.
//!
//! ## Law
//! With `e_k = w_ref,k - w_k`:
//!
//! ```text
//! I_k = I_{k-1} + Ki T e_k          (backward Euler: C(z) = Kp + Ki T z / (z - 1))
//! u_k = sat(Kp e_k + I_k)
//! ```
//!
//! The integrator state `I` is kept in N m (it is `Ki * integral of e`, not the bare
//! integral of `e`), so changing `Ki` with [`VelocityPi::set_gains`] leaves the output
//! where it was: gain changes are bumpless.
//!
//! ## Anti-windup: conditional integration (clamping)
//! The integrator is advanced only when doing so does not push the output further into
//! saturation: the update is skipped when the unsaturated output `Kp e + I + Ki T e` is
//! beyond a limit *and* `e` has the sign that drives it further out. In addition the
//! integrator itself is held within the output limits. So while the actuator is
//! saturated the integrator stops (no wind-up), and as soon as the error changes sign it
//! integrates again from a value that is at most one limit away: recovery without the
//! long overshoot of a wound-up integrator. Conditional integration was chosen over
//! back-calculation because it has no extra tracking gain to tune and keeps the
//! integrator exactly unchanged while saturated, which is easy to test and to reason
//! about.
//!
//! The limits are `+-torque_limit_nm` for [`VelocityPi::step`]; when other terms share
//! the actuator (friction feed-forward, disturbance compensation), [`VelocityPi::step_within`]
//! takes the head-room that is left so the anti-windup sees the real saturation.
//!
//! ## Non-finite input
//! A non-finite reference or measurement (or an error so large that a gain product
//! overflows) leaves the state unchanged, returns the last output again and increments
//! [`VelocityPi::non_finite_inputs`].

use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::filter::{limit, non_negative, positive};

/// Configuration of a [`VelocityPi`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityPiConfig {
    /// Proportional gain on the velocity error, N m s/rad (>= 0). Paper, motor case: 2.
    pub kp_nm_s_per_rad: f64,
    /// Integral gain, N m/rad (N m per rad of integrated velocity error, >= 0; 0 = P only).
    /// Paper, motor case: 0.8.
    pub ki_nm_per_rad: f64,
    /// Symmetric output limit, N m (> 0; `f64::INFINITY` for none).
    pub torque_limit_nm: f64,
    /// Sample period, s (> 0).
    pub period_s: f64,
}

impl VelocityPiConfig {
    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ControlError> {
        non_negative("kp_nm_s_per_rad", self.kp_nm_s_per_rad)?;
        non_negative("ki_nm_per_rad", self.ki_nm_per_rad)?;
        limit("torque_limit_nm", self.torque_limit_nm)?;
        positive("period_s", self.period_s)?;
        Ok(())
    }
}

/// A discrete velocity PI controller with anti-windup (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityPi {
    cfg: VelocityPiConfig,
    /// `Ki * integral of e`, N m.
    integral_nm: f64,
    output_nm: f64,
    /// +1 clipped high, -1 clipped low, 0 not clipped (last step).
    saturation: i8,
    rejected: u64,
}

impl VelocityPi {
    /// A controller at rest (integrator 0, output 0).
    pub fn new(cfg: VelocityPiConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            integral_nm: 0.0,
            output_nm: 0.0,
            saturation: 0,
            rejected: 0,
        })
    }

    /// Clear the integrator, the output, the saturation flag and the rejected-input count.
    pub fn reset(&mut self) {
        self.integral_nm = 0.0;
        self.output_nm = 0.0;
        self.saturation = 0;
        self.rejected = 0;
    }

    /// One period: torque in N m, saturated to `+-torque_limit_nm`.
    pub fn step(&mut self, vel_ref_rad_s: f64, vel_meas_rad_s: f64) -> f64 {
        let l = self.cfg.torque_limit_nm;
        self.step_within(vel_ref_rad_s, vel_meas_rad_s, -l, l)
    }

    /// One period with the output kept within `[lower_nm, upper_nm]` intersected with
    /// `+-torque_limit_nm`: use it when other terms share the actuator, passing the
    /// head-room they leave (e.g. `upper = limit - tau_ff + c`). Bounds that are NaN or
    /// cross after the intersection are rejected like a non-finite input.
    pub fn step_within(
        &mut self,
        vel_ref_rad_s: f64,
        vel_meas_rad_s: f64,
        lower_nm: f64,
        upper_nm: f64,
    ) -> f64 {
        let lo = lower_nm.max(-self.cfg.torque_limit_nm);
        let hi = upper_nm.min(self.cfg.torque_limit_nm);
        let e = vel_ref_rad_s - vel_meas_rad_s;
        // `e` is NaN/inf for any non-finite input; `!(lo <= hi)` catches NaN bounds too.
        if !e.is_finite() || lo.is_nan() || hi.is_nan() || lo > hi {
            self.rejected = self.rejected.saturating_add(1);
            return self.output_nm;
        }
        let p_nm = self.cfg.kp_nm_s_per_rad * e;
        let candidate_nm = self.integral_nm + self.cfg.ki_nm_per_rad * self.cfg.period_s * e;
        if !(p_nm.is_finite() && candidate_nm.is_finite()) {
            // A finite but absurd error that overflows a gain product.
            self.rejected = self.rejected.saturating_add(1);
            return self.output_nm;
        }
        let unsat_nm = p_nm + candidate_nm;
        let winds_up = (unsat_nm > hi && e > 0.0) || (unsat_nm < lo && e < 0.0);
        if !winds_up {
            // The integrator alone never holds more than the actuator can deliver.
            self.integral_nm = candidate_nm.clamp(lo.min(0.0), hi.max(0.0));
        }
        let u_nm = p_nm + self.integral_nm;
        self.output_nm = u_nm.clamp(lo, hi);
        self.saturation = if u_nm > hi {
            1
        } else if u_nm < lo {
            -1
        } else {
            0
        };
        self.output_nm
    }

    /// `+1` if the last output was clipped at its upper bound, `-1` at its lower, else 0.
    pub(crate) fn saturation_sign(&self) -> i8 {
        self.saturation
    }

    /// The integrator state `Ki * integral of e`, N m.
    pub fn integral_nm(&self) -> f64 {
        self.integral_nm
    }

    /// Preset the integrator (bumpless hand-over from another controller: set it to the
    /// torque that was being applied). Clamped to the limits; non-finite values ignored.
    pub fn set_integral_nm(&mut self, integral_nm: f64) {
        if integral_nm.is_finite() {
            let l = self.cfg.torque_limit_nm;
            self.integral_nm = integral_nm.clamp(-l, l);
        }
    }

    /// Change the gains without a bump (the integrator is in N m, so the output is
    /// continuous). Rejects negative or non-finite gains, naming the field.
    pub fn set_gains(
        &mut self,
        kp_nm_s_per_rad: f64,
        ki_nm_per_rad: f64,
    ) -> Result<(), ControlError> {
        non_negative("kp_nm_s_per_rad", kp_nm_s_per_rad)?;
        non_negative("ki_nm_per_rad", ki_nm_per_rad)?;
        self.cfg.kp_nm_s_per_rad = kp_nm_s_per_rad;
        self.cfg.ki_nm_per_rad = ki_nm_per_rad;
        Ok(())
    }

    /// The last output, N m.
    pub fn output_nm(&self) -> f64 {
        self.output_nm
    }

    /// Whether the last output was clipped by a limit.
    pub fn saturated(&self) -> bool {
        self.saturation != 0
    }

    /// The configuration in force (with gains as last set).
    pub fn config(&self) -> &VelocityPiConfig {
        &self.cfg
    }

    /// Non-finite inputs rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}
