//! The industrial position/velocity cascade of one joint: the paper's "PI" baseline
//! (Table 3).
//!
//! ## Structure
//! ```text
//! e      = q_ref - q_meas
//! v_cmd  = sat_v( v_ref + Kp_pos e + Ki_pos int e )      (velocity feed-forward + position P[I])
//! v_est  = LowPass1[ (q_k - q_{k-1}) / T ]                 (encoder difference, ~150 Hz)
//! torque = VelocityPi(v_cmd, v_est)                        (saturated, anti-windup)
//! ```
//! A bare position PI on an inertia has no damping and is unstable; the inner velocity
//! loop supplies the damping, as in every servo drive. With the trajectory velocity fed
//! forward, a pure P position loop already tracks a ramp with zero steady-state error:
//! at constant velocity the velocity PI's integrator carries whatever torque the motion
//! needs (zero for a pure inertia, `B v` with viscous friction), so `v_est = v_cmd`, and
//! `v_cmd = v_ref` forces `e = 0`.
//!
//! ## Anti-windup
//! The velocity PI uses conditional integration (see [`crate::pi`]). The position
//! integrator (when `ki_pos_per_s2 > 0`) uses the same rule one level up: it is frozen
//! while the velocity command is clamped at `velocity_limit_rad_s`, or while the torque
//! is saturated, in the direction the position error pushes; it is also held within
//! `+-velocity_limit_rad_s`.
//!
//! ## Non-finite input
//! A non-finite reference or measurement (or finite inputs so large that a gain product
//! overflows) holds the last torque (and increments [`Cascade::non_finite_inputs`]); the
//! velocity estimator bridges a dropped angle over the true elapsed time.

use serde::{Deserialize, Serialize};

use crate::error::ControlError;
use crate::filter::{VelocityEstimator, below_nyquist, limit, non_negative, positive};
use crate::pi::{VelocityPi, VelocityPiConfig};

const TWO_PI: f64 = 2.0 * core::f64::consts::PI;

/// Configuration of a [`Cascade`] (one joint; joint-side units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeConfig {
    /// Position-loop proportional gain, (rad/s)/rad = 1/s (>= 0). About `2 pi f_pos`.
    pub kp_pos_per_s: f64,
    /// Position-loop integral gain, (rad/s)/(rad s) = 1/s^2 (>= 0; 0 = P only, the default
    /// of [`CascadeConfig::from_bandwidths`]).
    pub ki_pos_per_s2: f64,
    /// Velocity-loop proportional gain, N m s/rad (>= 0).
    pub kp_vel_nm_s_per_rad: f64,
    /// Velocity-loop integral gain, N m/rad (>= 0).
    pub ki_vel_nm_per_rad: f64,
    /// Cut-off of the first-order filter on the encoder-difference velocity, Hz
    /// (> 0, below Nyquist; about 150 Hz at 1 kHz).
    pub velocity_filter_hz: f64,
    /// Clamp on the velocity command, rad/s (> 0; `f64::INFINITY` for none).
    pub velocity_limit_rad_s: f64,
    /// Clamp on the output torque, N m (> 0; `f64::INFINITY` for none).
    pub torque_limit_nm: f64,
    /// Sample period, s (> 0).
    pub period_s: f64,
}

impl CascadeConfig {
    /// Gains from loop bandwidths against the (diagonal) joint inertia `inertia_kg_m2`.
    ///
    /// Tuning rule:
    /// * velocity loop: `kp_vel = 2 pi f_v J` puts the crossover of `kp_vel / (J s)` at
    ///   `f_v`; `ki_vel = kp_vel * 2 pi f_v / 4` puts the PI zero at a quarter of the
    ///   crossover, where it costs `atan(1/4) = 14 deg` of phase. At 1 kHz with a 150 Hz
    ///   velocity filter and 30 Hz crossover the filter costs another 11 deg and the
    ///   1.5-period loop delay (latched command + ZOH) 16 deg: about 49 deg margin is left.
    /// * position loop: `kp_pos = 2 pi f_p`, P only (`ki_pos = 0`): with velocity
    ///   feed-forward a ramp is tracked without a position integrator. Keep `f_p` at or
    ///   below about `f_v / 4` so the loops stay separated (6 Hz over 30 Hz for the arm).
    /// * `velocity_limit_rad_s = f64::INFINITY`: set it afterwards if wanted.
    ///
    /// The result is not validated here; [`Cascade::new`] does that.
    pub fn from_bandwidths(
        inertia_kg_m2: f64,
        pos_bw_hz: f64,
        vel_bw_hz: f64,
        velocity_filter_hz: f64,
        torque_limit_nm: f64,
        period_s: f64,
    ) -> Self {
        let w_v = TWO_PI * vel_bw_hz;
        let kp_vel = w_v * inertia_kg_m2;
        Self {
            kp_pos_per_s: TWO_PI * pos_bw_hz,
            ki_pos_per_s2: 0.0,
            kp_vel_nm_s_per_rad: kp_vel,
            ki_vel_nm_per_rad: kp_vel * w_v / 4.0,
            velocity_filter_hz,
            velocity_limit_rad_s: f64::INFINITY,
            torque_limit_nm,
            period_s,
        }
    }

    /// Check every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ControlError> {
        positive("period_s", self.period_s)?;
        non_negative("kp_pos_per_s", self.kp_pos_per_s)?;
        non_negative("ki_pos_per_s2", self.ki_pos_per_s2)?;
        non_negative("kp_vel_nm_s_per_rad", self.kp_vel_nm_s_per_rad)?;
        non_negative("ki_vel_nm_per_rad", self.ki_vel_nm_per_rad)?;
        below_nyquist("velocity_filter_hz", self.velocity_filter_hz, self.period_s)?;
        limit("velocity_limit_rad_s", self.velocity_limit_rad_s)?;
        limit("torque_limit_nm", self.torque_limit_nm)?;
        Ok(())
    }

    fn velocity_pi(&self) -> VelocityPiConfig {
        VelocityPiConfig {
            kp_nm_s_per_rad: self.kp_vel_nm_s_per_rad,
            ki_nm_per_rad: self.ki_vel_nm_per_rad,
            torque_limit_nm: self.torque_limit_nm,
            period_s: self.period_s,
        }
    }
}

/// What one cascade step produces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CascadeOutput {
    /// Torque command (the feedback `u`), N m, saturated.
    pub torque_nm: f64,
    /// Filtered encoder-difference velocity, rad/s.
    pub velocity_est_rad_s: f64,
    /// Velocity command into the velocity PI (after its clamp), rad/s.
    pub velocity_cmd_rad_s: f64,
    /// Whether the velocity command or the torque was clipped this step.
    pub saturated: bool,
}

/// Position/velocity cascade of one joint (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    cfg: CascadeConfig,
    vel_est: VelocityEstimator,
    vel_pi: VelocityPi,
    /// `Ki_pos * integral of e`, rad/s.
    pos_integral_rad_s: f64,
    last: CascadeOutput,
    rejected: u64,
}

impl Cascade {
    /// A cascade at rest at angle 0.
    pub fn new(cfg: CascadeConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            vel_est: VelocityEstimator::new(cfg.velocity_filter_hz, cfg.period_s)?,
            vel_pi: VelocityPi::new(cfg.velocity_pi())?,
            pos_integral_rad_s: 0.0,
            last: CascadeOutput::default(),
            rejected: 0,
        })
    }

    /// Restart at rest at the measured angle `pos_meas_rad`: integrators cleared, the
    /// velocity estimator re-seeded so the next difference is taken against
    /// `pos_meas_rad` (no velocity spike from a re-homed or re-zeroed encoder). The first
    /// step with `pos_ref = pos_meas_rad`, `vel_ref = 0` and an unmoved axis gives 0 N m.
    pub fn reset(&mut self, pos_meas_rad: f64) {
        self.reset_moving(pos_meas_rad, 0.0, 0.0);
    }

    /// Bumpless hand-over to an axis already moving at `vel_rad_s` under `torque_nm`
    /// (e.g. from another controller): the velocity estimate starts at `vel_rad_s` and the
    /// velocity integrator at `torque_nm`, so the first step on the reference continues
    /// the torque instead of jumping.
    pub fn reset_moving(&mut self, pos_meas_rad: f64, vel_rad_s: f64, torque_nm: f64) {
        let vel = if vel_rad_s.is_finite() {
            vel_rad_s
        } else {
            0.0
        };
        self.vel_est.reset_with_velocity(pos_meas_rad, vel);
        self.vel_pi.reset();
        self.vel_pi.set_integral_nm(torque_nm);
        self.pos_integral_rad_s = 0.0;
        self.last = CascadeOutput {
            torque_nm: self.vel_pi.integral_nm(),
            velocity_est_rad_s: vel,
            velocity_cmd_rad_s: vel,
            saturated: false,
        };
        self.rejected = 0;
    }

    /// One period with the torque limited to `+-torque_limit_nm`.
    pub fn step(
        &mut self,
        pos_ref_rad: f64,
        vel_ref_rad_s: f64,
        pos_meas_rad: f64,
    ) -> CascadeOutput {
        let l = self.cfg.torque_limit_nm;
        self.step_within(pos_ref_rad, vel_ref_rad_s, pos_meas_rad, -l, l)
    }

    /// One period with the torque kept within `[lower_nm, upper_nm]` (intersected with
    /// `+-torque_limit_nm`): pass the head-room left by friction feed-forward and
    /// disturbance compensation so both anti-windups see the real actuator limit.
    pub fn step_within(
        &mut self,
        pos_ref_rad: f64,
        vel_ref_rad_s: f64,
        pos_meas_rad: f64,
        lower_nm: f64,
        upper_nm: f64,
    ) -> CascadeOutput {
        // The estimator handles a non-finite angle itself (held, bridged next time).
        let v_est = self.vel_est.update(pos_meas_rad);
        let e = pos_ref_rad - pos_meas_rad;
        if !e.is_finite() || !vel_ref_rad_s.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            self.last.velocity_est_rad_s = v_est;
            return self.last;
        }
        let vlim = self.cfg.velocity_limit_rad_s;
        let candidate = self.pos_integral_rad_s + self.cfg.ki_pos_per_s2 * self.cfg.period_s * e;
        let v_unsat = vel_ref_rad_s + self.cfg.kp_pos_per_s * e + candidate;
        if !v_unsat.is_finite() {
            // Finite but absurd inputs that overflow a gain product: reject like NaN.
            self.rejected = self.rejected.saturating_add(1);
            self.last.velocity_est_rad_s = v_est;
            return self.last;
        }
        let v_cmd = v_unsat.clamp(-vlim, vlim);
        let rejected_before = self.vel_pi.non_finite_inputs();
        let torque = self.vel_pi.step_within(v_cmd, v_est, lower_nm, upper_nm);
        if self.vel_pi.non_finite_inputs() != rejected_before {
            // Bad bounds: the PI held its output; count it here too.
            self.rejected = self.rejected.saturating_add(1);
        }
        // Freeze the position integrator while either clamp acts in the direction `e`
        // pushes (positive e asks for more positive velocity, hence torque).
        let e_sign: i8 = if e > 0.0 {
            1
        } else if e < 0.0 {
            -1
        } else {
            0
        };
        let vel_clip: i8 = if v_unsat > vlim {
            1
        } else if v_unsat < -vlim {
            -1
        } else {
            0
        };
        let torque_clip = self.vel_pi.saturation_sign();
        let winds_up = e_sign != 0 && (vel_clip == e_sign || torque_clip == e_sign);
        if !winds_up {
            self.pos_integral_rad_s = candidate.clamp(-vlim, vlim);
        }
        self.last = CascadeOutput {
            torque_nm: torque,
            velocity_est_rad_s: v_est,
            velocity_cmd_rad_s: v_cmd,
            saturated: vel_clip != 0 || torque_clip != 0,
        };
        self.last
    }

    /// `periods` servo periods passed without a sample (see
    /// [`VelocityEstimator::skip_periods`]).
    pub fn skip_periods(&mut self, periods: u64) {
        self.vel_est.skip_periods(periods);
    }

    /// The last output.
    pub fn output(&self) -> CascadeOutput {
        self.last
    }

    /// The configuration in force.
    pub fn config(&self) -> &CascadeConfig {
        &self.cfg
    }

    /// The velocity PI's integrator, N m.
    pub fn velocity_integral_nm(&self) -> f64 {
        self.vel_pi.integral_nm()
    }

    /// The position integrator `Ki_pos * integral of e`, rad/s.
    pub fn position_integral_rad_s(&self) -> f64 {
        self.pos_integral_rad_s
    }

    /// Steps rejected for a non-finite input (or crossed bounds) since construction or
    /// the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}
