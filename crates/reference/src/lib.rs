//! # servolab-reference
//!
//! References for servolab, each behind the loop's [`Reference`] trait: the motor's
//! velocity set-point and the arm's circle, mapped to joint space through the arm's
//! inverse kinematics.
//!
//! Both are pure functions of time (the set-point's position is the exact integral of
//! its velocity from the measured start), so a tick can be evaluated at any `t` without
//! history and the reference is bit-identical across runs.
#![deny(missing_docs)]

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use servolab_control::AXES;
use servolab_loop::reference::{PathLocation, RefSample, Reference, ReferenceError, ToolPath};
use servolab_plant::{ArmParams, Elbow, KinematicsError};

/// A smooth 0 -> 1 blend with zero slope at both ends: `3x^2 - 2x^3` (smoothstep), and its
/// integral. Used as the speed profile so that acceleration starts and ends at zero
/// (no step in the torque demand at the start of the circle).
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// `int_0^x smoothstep(u) du` for x in [0, 1].
fn smoothstep_integral(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x - 0.5 * x * x * x * x
}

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

/// A circle for the tool, in the arm's base frame, traversed with a smooth start from
/// rest, a cruise and a smooth stop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct CirclePath {
    /// Centre, m.
    pub centre_m: [f64; 2],
    /// Radius, m.
    pub radius_m: f64,
    /// Time per revolution at full speed, s.
    pub period_s: f64,
    /// Number of revolutions at full speed after the ramp.
    pub revolutions: f64,
    /// Duration of the smooth speed ramp from rest (and back to rest at the end), s.
    pub ramp_s: f64,
    /// Angle of the start point on the circle, rad (0 = +x side of the centre).
    pub start_angle_rad: f64,
    /// Inverse-kinematics branch.
    pub elbow: Elbow,
}

/// A point of the circle reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CirclePoint {
    /// Tool position, m.
    pub tool_m: [f64; 2],
    /// Tool velocity, m/s.
    pub tool_m_s: [f64; 2],
    /// Joint angles, rad.
    pub q_rad: [f64; 2],
    /// Joint velocities, rad/s.
    pub qd_rad_s: [f64; 2],
}

/// A circle traversed with a smooth start from rest, a cruise of whole or fractional
/// revolutions, and a smooth stop; the tool then holds its final point.
#[derive(Debug, Clone)]
pub struct CircleTrajectory {
    arm: ArmParams,
    elbow: Elbow,
    /// Centre, m.
    pub centre_m: [f64; 2],
    /// Radius, m.
    pub radius_m: f64,
    /// Cruise angular speed along the circle, rad/s.
    pub omega_rad_s: f64,
    /// Ramp duration, s.
    pub ramp_s: f64,
    /// Cruise duration, s.
    pub cruise_s: f64,
    /// Start angle on the circle, rad.
    pub start_angle_rad: f64,
}

impl CircleTrajectory {
    /// The circle `path` for `arm`.
    pub fn new(arm: ArmParams, path: &CirclePath) -> Self {
        CircleTrajectory {
            arm,
            elbow: path.elbow,
            centre_m: path.centre_m,
            radius_m: path.radius_m,
            omega_rad_s: 2.0 * std::f64::consts::PI / path.period_s,
            ramp_s: path.ramp_s.max(0.0),
            cruise_s: path.revolutions * path.period_s,
            start_angle_rad: path.start_angle_rad,
        }
    }

    /// Time at which the tool comes to rest, s.
    pub fn motion_end_s(&self) -> f64 {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// Angle travelled along the circle and angular speed at `t_s`.
    pub fn phase(&self, t_s: f64) -> (f64, f64) {
        let w = self.omega_rad_s;
        let tr = self.ramp_s;
        let t = t_s.max(0.0);
        if tr > 0.0 && t < tr {
            let x = t / tr;
            (w * tr * smoothstep_integral(x), w * smoothstep(x))
        } else if t < tr + self.cruise_s {
            let ramp_angle = if tr > 0.0 { w * tr * 0.5 } else { 0.0 };
            (ramp_angle + w * (t - tr), w)
        } else {
            let ramp_angle = if tr > 0.0 { w * tr * 0.5 } else { 0.0 };
            let base = ramp_angle + w * self.cruise_s;
            let td = t - tr - self.cruise_s;
            if tr > 0.0 && td < tr {
                // mirror of the ramp-up: speed w (1 - smoothstep(x))
                let x = td / tr;
                (
                    base + w * tr * (x - smoothstep_integral(x)),
                    w * (1.0 - smoothstep(x)),
                )
            } else {
                (base + ramp_angle, 0.0)
            }
        }
    }

    /// The reference at `t_s`. Fails only if the circle leaves the workspace (checked at
    /// validation for every point, so a validated trajectory never fails here).
    pub fn at(&self, t_s: f64) -> Result<CirclePoint, KinematicsError> {
        let (phi, phid) = self.phase(t_s);
        let a = self.start_angle_rad + phi;
        let (s, c) = a.sin_cos();
        let tool_m = [
            self.centre_m[0] + self.radius_m * c,
            self.centre_m[1] + self.radius_m * s,
        ];
        let tool_m_s = [-self.radius_m * s * phid, self.radius_m * c * phid];
        let q_rad = self.arm.inverse_kinematics(tool_m, self.elbow)?;
        let j = self.arm.jacobian(q_rad);
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let qd_rad_s = if det.abs() > 1e-12 {
            [
                (j[1][1] * tool_m_s[0] - j[0][1] * tool_m_s[1]) / det,
                (-j[1][0] * tool_m_s[0] + j[0][0] * tool_m_s[1]) / det,
            ]
        } else {
            [0.0, 0.0]
        };
        Ok(CirclePoint {
            tool_m,
            tool_m_s,
            q_rad,
            qd_rad_s,
        })
    }

    /// Tool point of joint angles `q_rad` (forward kinematics of the arm), m.
    pub fn forward_kinematics(&self, q_rad: [f64; 2]) -> [f64; 2] {
        self.arm.forward_kinematics(q_rad)
    }

    /// Contour error of a tool point: distance from the circle, m (`| |p - c| - R |`).
    pub fn contour_error_m(&self, p_m: [f64; 2]) -> f64 {
        self.circle().contour_error_m(p_m, 0)
    }

    /// The commanded circle as a tool path.
    pub fn circle(&self) -> CircleToolPath {
        CircleToolPath {
            centre_m: self.centre_m,
            radius_m: self.radius_m,
            start_angle_rad: self.start_angle_rad,
        }
    }
}

/// The commanded circle as a tool path: the contour error is `| |p - c| - R |`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleToolPath {
    /// Centre, m.
    pub centre_m: [f64; 2],
    /// Radius, m.
    pub radius_m: f64,
    /// Angle of the path's start on the circle, rad.
    pub start_angle_rad: f64,
}

impl ToolPath for CircleToolPath {
    fn segments(&self) -> u32 {
        1
    }

    fn locate(&self, p_m: [f64; 2], hint: u32) -> PathLocation {
        let dx = p_m[0] - self.centre_m[0];
        let dy = p_m[1] - self.centre_m[1];
        let angle = (dy.atan2(dx) - self.start_angle_rad).rem_euclid(std::f64::consts::TAU);
        PathLocation {
            contour_m: self.contour_error_m(p_m, hint),
            segment: 0,
            along_m: angle * self.radius_m,
        }
    }

    fn contour_error_m(&self, p_m: [f64; 2], _hint: u32) -> f64 {
        let dx = p_m[0] - self.centre_m[0];
        let dy = p_m[1] - self.centre_m[1];
        ((dx * dx + dy * dy).sqrt() - self.radius_m).abs()
    }
}

/// A [`KinematicsError`] at `t_s` as the loop's reference error.
pub fn kinematics_error(t_s: f64, e: KinematicsError) -> ReferenceError {
    match e {
        KinematicsError::Unreachable {
            distance_m,
            min_reach_m,
            max_reach_m,
        } => ReferenceError::Unreachable {
            t_s,
            distance_m,
            min_reach_m,
            max_reach_m,
        },
        _ => ReferenceError::NonFinite { t_s },
    }
}

impl Reference for CircleTrajectory {
    fn axes(&self) -> usize {
        2
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let p = self.at(t_s).map_err(|e| kinematics_error(t_s, e))?;
        out.setpoint.pos_rad = p.q_rad;
        out.setpoint.vel_rad_s = p.qd_rad_s;
        out.setpoint.acc_rad_s2 = [0.0; AXES];
        out.tool_m = p.tool_m;
        out.segment = 0;
        Ok(())
    }

    fn motion_end_s(&self) -> f64 {
        CircleTrajectory::motion_end_s(self)
    }

    fn tool_path(&self) -> Option<Arc<dyn ToolPath>> {
        Some(Arc::new(self.circle()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(
        centre_m: [f64; 2],
        period_s: f64,
        revolutions: f64,
        ramp_s: f64,
        start: f64,
    ) -> CirclePath {
        CirclePath {
            centre_m,
            radius_m: 0.05,
            period_s,
            revolutions,
            ramp_s,
            start_angle_rad: start,
            elbow: Elbow::Down,
        }
    }

    /// The speed profile is continuous at the ramp boundaries and the phase is its
    /// integral (checked by finite differences).
    #[test]
    fn phase_is_integral_of_speed_and_continuous() {
        let t = CircleTrajectory::new(ArmParams::paper(), &path([0.25, 0.0], 2.0, 1.5, 0.5, 0.0));
        let h = 1e-6;
        let mut tt = 0.0;
        while tt < t.motion_end_s() + 0.5 {
            let (p0, w0) = t.phase(tt);
            let (p1, _) = t.phase(tt + h);
            assert!(((p1 - p0) / h - w0).abs() < 1e-3 * t.omega_rad_s, "t={tt}");
            tt += 0.01;
        }
        let total = t.phase(1e3).0;
        let expect = t.omega_rad_s * (t.ramp_s + t.cruise_s);
        assert!((total - expect).abs() < 1e-9);
        assert_eq!(t.phase(1e3).1, 0.0);
    }

    /// Every reference point lies on the circle (contour error of the reference is zero)
    /// and its joint velocity maps back to the tool velocity through the Jacobian.
    #[test]
    fn reference_on_circle_and_consistent() {
        let t = CircleTrajectory::new(ArmParams::paper(), &path([0.25, 0.05], 2.0, 1.0, 0.3, 0.7));
        for k in 0..300 {
            let p = t.at(k as f64 * 0.01).unwrap();
            assert!(t.contour_error_m(p.tool_m) < 1e-12);
            let fk = t.arm.forward_kinematics(p.q_rad);
            assert!((fk[0] - p.tool_m[0]).abs() < 1e-12 && (fk[1] - p.tool_m[1]).abs() < 1e-12);
            let j = t.arm.jacobian(p.q_rad);
            let v = [
                j[0][0] * p.qd_rad_s[0] + j[0][1] * p.qd_rad_s[1],
                j[1][0] * p.qd_rad_s[0] + j[1][1] * p.qd_rad_s[1],
            ];
            assert!((v[0] - p.tool_m_s[0]).abs() < 1e-12 && (v[1] - p.tool_m_s[1]).abs() < 1e-12);
        }
    }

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
