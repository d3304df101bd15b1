//! LuGre friction compensation with the identified parameters (Table 2), reflected
//! through the transmission exactly like the plant's friction.
//!
//! ## Reflection through the gear
//! Table 2 is the drive-side friction map: it acts on the motor shaft, in motor radians.
//! A joint moving at `v` turns the motor at `N v`, and a motor-shaft torque reaches the
//! joint multiplied by `N`, so the friction seen at the joint is
//!
//! ```text
//! tau_f,joint = N * F_LuGre(N v_joint)
//! ```
//!
//! and the compensator adds `tau_ff = N * F_hat(N v)` (joint side, N m) to the plant input
//! (`tau = u + tau_ff - c`). The LuGre model itself is `servolab_plant::LuGre` (the same
//! exact-exponential bristle update as the plant), run with the *identified* parameters:
//! the true plant's friction differs (see the seed notes), and that mismatch is what the
//! disturbance observer is left to remove.
//!
//! ## Modes
//! * [`FrictionCompMode::FeedForward`]: the model is driven by the *desired* velocity.
//!   It needs no measurement, so it adds no noise and cannot destabilise the loop, but it
//!   is wrong whenever the axis does not follow the reference (start-up, saturation,
//!   stick-slip).
//! * [`FrictionCompMode::Observer`]: the model is driven by the *measured* velocity, the
//!   friction observer of Canudas de Wit, Olsson, Astrom and Lischinsky (IEEE TAC 1995):
//!   the unmeasurable bristle state is reconstructed by running its dynamics
//!   `z_hat' = v - sigma0 |v| z_hat / s(v)` on the measured `v`. Their observer adds a
//!   correction `-k e` driven by the tracking error; here `k = 0` (the open-loop copy of
//!   the bristle dynamics). It is still a convergent observer for an exact model: the
//!   bristle error `z - z_hat` obeys `e' = -sigma0 |v| e / s(v)`, which decays whenever
//!   the axis moves and is held at rest, and `|z_hat| <= Fs / sigma0` by construction.
//!   The tracking-error correction is left to the disturbance observer, which sees
//!   every remaining torque error anyway.
//!
//! ## Timing
//! The torque computed at tick `k` is applied over `[t_k, t_{k+1}]`, so the model is
//! advanced over that coming interval with the velocity known at `t_k` held, and its
//! interval-mean friction (what `LuGre::step` returns) is the feed-forward for it.
//!
//! ## Non-finite input
//! A non-finite value of the velocity the mode uses (desired for feed-forward, measured
//! for the observer) leaves the bristle state unchanged, returns the last output again
//! and increments [`FrictionCompensator::non_finite_inputs`]; the unused velocity is
//! ignored.

use serde::{Deserialize, Serialize};
use servolab_plant::{LuGre, LuGreParams};

use crate::error::ControlError;
use crate::filter::positive;

/// Which velocity drives the friction model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum FrictionCompMode {
    /// LuGre driven by the desired (reference) velocity.
    #[default]
    FeedForward,
    /// LuGre driven by the measured velocity (Canudas de Wit et al. 1995 friction
    /// observer, without its tracking-error correction; see the module docs).
    Observer,
}

/// Configuration of a [`FrictionCompensator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct FrictionCompConfig {
    /// Identified LuGre parameters on the motor shaft (motor rad, motor N m), e.g.
    /// `LuGreParams::paper_joint1()`.
    pub lugre: LuGreParams,
    /// Gear ratio `N`, motor rad per joint rad (> 0; 1 for a direct drive).
    pub gear_ratio: f64,
    /// Which velocity drives the model.
    pub mode: FrictionCompMode,
    /// Sample period, s (> 0).
    pub period_s: f64,
}

impl FrictionCompConfig {
    /// Check every field; the error names the first bad one (`lugre` for a LuGre
    /// parameter, with the sub-field in the message).
    pub fn validate(&self) -> Result<(), ControlError> {
        if let Err(e) = self.lugre.validate() {
            return Err(ControlError::InvalidParameter {
                field: "lugre",
                problem: e.to_string(),
            });
        }
        positive("gear_ratio", self.gear_ratio)?;
        positive("period_s", self.period_s)?;
        Ok(())
    }
}

/// LuGre friction compensation of one joint (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionCompensator {
    cfg: FrictionCompConfig,
    model: LuGre,
    output_nm: f64,
    rejected: u64,
}

impl FrictionCompensator {
    /// A compensator with relaxed bristles (`z_hat = 0`).
    pub fn new(cfg: FrictionCompConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            model: LuGre::new(cfg.lugre),
            output_nm: 0.0,
            rejected: 0,
        })
    }

    /// Relax the bristles, clear the output and the rejected-input count.
    pub fn reset(&mut self) {
        self.model.reset();
        self.output_nm = 0.0;
        self.rejected = 0;
    }

    /// One period: the joint-side friction torque to add over the coming period, N m
    /// (`N * F_hat(N v)`, with `v` the desired or measured joint velocity per the mode).
    pub fn step(&mut self, vel_des_rad_s: f64, vel_meas_rad_s: f64) -> f64 {
        let v_joint = match self.cfg.mode {
            FrictionCompMode::FeedForward => vel_des_rad_s,
            FrictionCompMode::Observer => vel_meas_rad_s,
        };
        if !v_joint.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            return self.output_nm;
        }
        let n = self.cfg.gear_ratio;
        self.output_nm = n * self.model.step(n * v_joint, self.cfg.period_s);
        self.output_nm
    }

    /// The last output, N m (joint side).
    pub fn output_nm(&self) -> f64 {
        self.output_nm
    }

    /// The model's bristle deflection estimate, motor rad.
    pub fn bristle_rad(&self) -> f64 {
        self.model.z_rad()
    }

    /// The configuration in force.
    pub fn config(&self) -> &FrictionCompConfig {
        &self.cfg
    }

    /// Non-finite inputs rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}
