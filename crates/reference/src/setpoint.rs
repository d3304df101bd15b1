//! The motor's velocity set-point with a smooth ramp from zero (the paper's motor
//! experiment, Sec. 4.1), and the `velocity_setpoint` kind of
//! [`crate::ReferenceSpec`].

use servolab_control::AXES;
use servolab_loop::reference::{RefSample, Reference, ReferenceError};

use crate::{smoothstep, smoothstep_integral};

/// Velocity set-point with an optional smooth ramp from zero, on axis 0. Its position
/// reference is the exact integral of the velocity from the measured start position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocitySetpoint {
    /// Final velocity, rad/s.
    pub velocity_rad_s: f64,
    /// Ramp duration, s (0 = a step at t = 0).
    pub ramp_s: f64,
    /// Position at `t = 0`, rad (set by [`Reference::start`]).
    pub start_pos_rad: f64,
}

impl VelocitySetpoint {
    /// A set-point of `velocity_rad_s` reached by a smooth ramp of `ramp_s`.
    pub fn new(velocity_rad_s: f64, ramp_s: f64) -> Self {
        VelocitySetpoint {
            velocity_rad_s,
            ramp_s,
            start_pos_rad: 0.0,
        }
    }

    /// Reference velocity at `t_s`, rad/s.
    pub fn velocity_rad_s(&self, t_s: f64) -> f64 {
        if self.ramp_s <= 0.0 {
            self.velocity_rad_s
        } else {
            self.velocity_rad_s * smoothstep(t_s / self.ramp_s)
        }
    }

    /// Reference acceleration at `t_s`, rad/s^2 (`v 6x(1-x)/T_r` on the ramp).
    pub fn acceleration_rad_s2(&self, t_s: f64) -> f64 {
        if self.ramp_s <= 0.0 || !(0.0..self.ramp_s).contains(&t_s) {
            0.0
        } else {
            let x = t_s / self.ramp_s;
            self.velocity_rad_s * 6.0 * x * (1.0 - x) / self.ramp_s
        }
    }

    /// Position reference at `t_s`: the exact integral of the velocity, rad.
    pub fn position_rad(&self, t_s: f64) -> f64 {
        let t = t_s.max(0.0);
        let v = self.velocity_rad_s;
        let moved = if self.ramp_s <= 0.0 {
            v * t
        } else if t < self.ramp_s {
            v * self.ramp_s * smoothstep_integral(t / self.ramp_s)
        } else {
            v * (0.5 * self.ramp_s + (t - self.ramp_s))
        };
        self.start_pos_rad + moved
    }
}

impl Reference for VelocitySetpoint {
    fn axes(&self) -> usize {
        1
    }

    fn start(&mut self, measured_pos_rad: &[f64; AXES]) -> Result<(), ReferenceError> {
        self.start_pos_rad = measured_pos_rad[0];
        Ok(())
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        out.setpoint.pos_rad[0] = self.position_rad(t_s);
        out.setpoint.vel_rad_s[0] = self.velocity_rad_s(t_s);
        out.setpoint.acc_rad_s2[0] = self.acceleration_rad_s2(t_s);
        out.tool_m = [f64::NAN; 2];
        out.segment = 0;
        Ok(())
    }

    fn motion_end_s(&self) -> f64 {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The set-point ramp starts at zero, ends at the set-point and never overshoots.
    #[test]
    fn setpoint_ramp_monotone() {
        let s = VelocitySetpoint::new(100.0, 0.1);
        assert_eq!(s.velocity_rad_s(0.0), 0.0);
        assert_eq!(s.velocity_rad_s(0.2), 100.0);
        let mut last = 0.0;
        for k in 0..200 {
            let v = s.velocity_rad_s(k as f64 * 1e-3);
            assert!(v >= last && v <= 100.0);
            last = v;
        }
    }
}
