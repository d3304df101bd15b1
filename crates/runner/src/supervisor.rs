//! The safety supervisor around the controller: what a drive's or a CNC's motion
//! supervisor does every servo tick.
//!
//! * Torque saturation per axis (a limit, not a trip; saturated ticks are counted).
//! * Joint position and velocity limits (trip).
//! * Following error with a speed-scaled limit, as LinuxCNC's `MIN_FERROR`/`FERROR`:
//!   `limit = min + (max - min) * min(1, |v_ref| / v_scale)` (trip).
//! * Encoder plausibility: a jump of more counts than the axis can move in one tick (trip,
//!   `encoder_fault`).
//! * A non-finite command (trip).
//!
//! All checks are allocation-free and run in a fixed order, so the first limit crossed
//! is the one reported.

use crate::config::SupervisorSection;
use crate::controller::AXES;

/// Why the supervisor stopped the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trip {
    /// Following error over the speed-scaled limit.
    FollowingError {
        /// Axis.
        axis: usize,
        /// |q_ref - q_meas|, rad.
        error_rad: f64,
        /// The limit in force, rad.
        limit_rad: f64,
    },
    /// Joint position outside its limits.
    PositionLimit {
        /// Axis.
        axis: usize,
        /// Measured position, rad.
        pos_rad: f64,
    },
    /// Joint velocity over its limit.
    VelocityLimit {
        /// Axis.
        axis: usize,
        /// Estimated velocity, rad/s.
        vel_rad_s: f64,
    },
    /// An encoder moved more in one tick than is physically plausible.
    EncoderJump {
        /// Axis.
        axis: usize,
        /// Counts moved in one tick.
        step_counts: i64,
    },
    /// The controller produced a non-finite command.
    NonFiniteCommand {
        /// Axis.
        axis: usize,
    },
}

impl Trip {
    /// Stable kind name for `summary.json`.
    pub fn kind(&self) -> &'static str {
        match self {
            Trip::FollowingError { .. } => "following_error",
            Trip::PositionLimit { .. } => "position_limit",
            Trip::VelocityLimit { .. } => "velocity_limit",
            Trip::EncoderJump { .. } => "encoder_fault",
            Trip::NonFiniteCommand { .. } => "non_finite_command",
        }
    }

    /// A human-readable message.
    pub fn message(&self) -> String {
        match *self {
            Trip::FollowingError {
                axis,
                error_rad,
                limit_rad,
            } => format!(
                "axis {axis}: following error {error_rad:.6} rad exceeds the limit {limit_rad:.6} rad"
            ),
            Trip::PositionLimit { axis, pos_rad } => {
                format!("axis {axis}: position {pos_rad:.6} rad outside its limits")
            }
            Trip::VelocityLimit { axis, vel_rad_s } => {
                format!("axis {axis}: velocity {vel_rad_s:.4} rad/s over its limit")
            }
            Trip::EncoderJump { axis, step_counts } => format!(
                "axis {axis}: encoder moved {step_counts} counts in one tick (implausible: glitch or broken line)"
            ),
            Trip::NonFiniteCommand { axis } => {
                format!("axis {axis}: controller produced a non-finite torque command")
            }
        }
    }
}

/// Supervisor state: limits and counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    axes: usize,
    torque_limit_nm: [f64; AXES],
    position_limit_rad: [[f64; 2]; AXES],
    velocity_limit_rad_s: [f64; AXES],
    fe_min_rad: f64,
    fe_max_rad: f64,
    fe_speed_rad_s: f64,
    max_step_counts: u64,
    /// Ticks in which at least one axis was saturated.
    pub saturated_ticks: u64,
    /// Largest following error seen per axis, rad.
    pub max_following_error_rad: [f64; AXES],
}

impl Supervisor {
    /// A supervisor for `axes` axes from a validated config section.
    pub fn new(cfg: &SupervisorSection, axes: usize) -> Self {
        let mut s = Supervisor {
            axes,
            torque_limit_nm: [0.0; AXES],
            position_limit_rad: [[f64::NEG_INFINITY, f64::INFINITY]; AXES],
            velocity_limit_rad_s: [f64::INFINITY; AXES],
            fe_min_rad: cfg.following_error_min_rad,
            fe_max_rad: cfg.following_error_max_rad,
            fe_speed_rad_s: cfg.following_error_speed_rad_s,
            max_step_counts: cfg.max_encoder_step_counts,
            saturated_ticks: 0,
            max_following_error_rad: [0.0; AXES],
        };
        for a in 0..axes.min(AXES) {
            s.torque_limit_nm[a] = cfg.torque_limit_nm[a];
            s.position_limit_rad[a] = cfg.position_limit_rad[a];
            s.velocity_limit_rad_s[a] = cfg.velocity_limit_rad_s[a];
        }
        s
    }

    /// Following-error limit at a commanded speed, rad.
    pub fn following_error_limit_rad(&self, vel_ref_rad_s: f64) -> f64 {
        let x = if self.fe_speed_rad_s > 0.0 {
            (vel_ref_rad_s.abs() / self.fe_speed_rad_s).min(1.0)
        } else {
            1.0
        };
        self.fe_min_rad + (self.fe_max_rad - self.fe_min_rad) * x
    }

    /// Check the feedback of one tick: encoder steps, position and velocity limits and
    /// following error (position reference vs measured position).
    pub fn check_feedback(
        &mut self,
        step_counts: &[i64; AXES],
        pos_rad: &[f64; AXES],
        vel_rad_s: &[f64; AXES],
        pos_ref_rad: &[f64; AXES],
        vel_ref_rad_s: &[f64; AXES],
        check_following: bool,
    ) -> Result<(), Trip> {
        for a in 0..self.axes {
            if step_counts[a].unsigned_abs() > self.max_step_counts {
                return Err(Trip::EncoderJump {
                    axis: a,
                    step_counts: step_counts[a],
                });
            }
            let [lo, hi] = self.position_limit_rad[a];
            if !(pos_rad[a] >= lo && pos_rad[a] <= hi) {
                return Err(Trip::PositionLimit {
                    axis: a,
                    pos_rad: pos_rad[a],
                });
            }
            if vel_rad_s[a].abs() > self.velocity_limit_rad_s[a] {
                return Err(Trip::VelocityLimit {
                    axis: a,
                    vel_rad_s: vel_rad_s[a],
                });
            }
            if check_following {
                let e = (pos_ref_rad[a] - pos_rad[a]).abs();
                if e > self.max_following_error_rad[a] {
                    self.max_following_error_rad[a] = e;
                }
                let limit = self.following_error_limit_rad(vel_ref_rad_s[a]);
                if e > limit {
                    return Err(Trip::FollowingError {
                        axis: a,
                        error_rad: e,
                        limit_rad: limit,
                    });
                }
            }
        }
        Ok(())
    }

    /// Saturate a torque command in place; trips on a non-finite value.
    pub fn limit_command(&mut self, torque_nm: &mut [f64; AXES]) -> Result<bool, Trip> {
        let mut saturated = false;
        for (a, t) in torque_nm.iter_mut().enumerate().take(self.axes) {
            if !t.is_finite() {
                return Err(Trip::NonFiniteCommand { axis: a });
            }
            let lim = self.torque_limit_nm[a];
            if t.abs() > lim {
                *t = t.clamp(-lim, lim);
                saturated = true;
            }
        }
        if saturated {
            self.saturated_ticks += 1;
        }
        Ok(saturated)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SupervisorSection {
        SupervisorSection {
            torque_limit_nm: vec![10.0, 5.0],
            position_limit_rad: vec![[-1.0, 1.0], [-2.0, 2.0]],
            velocity_limit_rad_s: vec![3.0, 3.0],
            following_error_min_rad: 0.01,
            following_error_max_rad: 0.05,
            following_error_speed_rad_s: 2.0,
            max_encoder_step_counts: 100,
            max_missed_ticks: 0,
        }
    }

    /// The following-error limit grows linearly with speed from MIN_FERROR to FERROR and
    /// stays at FERROR above the scaling speed.
    #[test]
    fn following_error_limit_scales_with_speed() {
        let s = Supervisor::new(&cfg(), 2);
        assert_eq!(s.following_error_limit_rad(0.0), 0.01);
        assert!((s.following_error_limit_rad(1.0) - 0.03).abs() < 1e-15);
        assert_eq!(s.following_error_limit_rad(-5.0), 0.05);
    }

    /// Saturation clamps to the per-axis limit and counts the tick; NaN trips.
    #[test]
    fn saturation_and_nan() {
        let mut s = Supervisor::new(&cfg(), 2);
        let mut t = [20.0, -7.0];
        assert!(s.limit_command(&mut t).unwrap());
        assert_eq!(t, [10.0, -5.0]);
        assert_eq!(s.saturated_ticks, 1);
        let mut t = [f64::NAN, 0.0];
        assert!(matches!(
            s.limit_command(&mut t),
            Err(Trip::NonFiniteCommand { axis: 0 })
        ));
    }

    /// Each feedback limit trips with its own kind.
    #[test]
    fn feedback_trips() {
        let mut s = Supervisor::new(&cfg(), 2);
        let z = [0.0; 2];
        assert!(s.check_feedback(&[0, 0], &z, &z, &z, &z, true).is_ok());
        assert_eq!(
            s.check_feedback(&[0, 101], &z, &z, &z, &z, true)
                .unwrap_err()
                .kind(),
            "encoder_fault"
        );
        assert_eq!(
            s.check_feedback(&[0, 0], &[1.5, 0.0], &z, &[1.5, 0.0], &z, true)
                .unwrap_err()
                .kind(),
            "position_limit"
        );
        assert_eq!(
            s.check_feedback(&[0, 0], &z, &[0.0, -4.0], &z, &z, true)
                .unwrap_err()
                .kind(),
            "velocity_limit"
        );
        assert_eq!(
            s.check_feedback(&[0, 0], &z, &z, &[0.02, 0.0], &z, true)
                .unwrap_err()
                .kind(),
            "following_error"
        );
        // not checked when disabled (the motor's velocity loop has no position reference)
        assert!(
            s.check_feedback(&[0, 0], &z, &z, &[0.02, 0.0], &z, false)
                .is_ok()
        );
    }
}
