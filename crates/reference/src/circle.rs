//! The arm's circle: the tool on a circle in the base frame with a smooth start from
//! rest, a cruise of whole or fractional revolutions and a smooth stop; the reference
//! of the paper's experiment (Sec. 4.2), and the `circle` kind of
//! [`crate::ReferenceSpec`].
//!
//! Its positions, velocities and tool points are exactly those of the first servolab
//! releases (the bundled circle results depend on them, and a test holds them to a
//! frozen copy bit for bit). Joint accelerations were added later, from the phase's
//! derivative and `J^-1 (p'' - J' q')`; no controller read them before.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use servolab_control::AXES;
use servolab_loop::reference::{PathLocation, RefSample, Reference, ReferenceError, ToolPath};
use servolab_plant::{ArmParams, Elbow, KinematicsError};

use crate::kinematics::ArmMap;
use crate::kinematics_error;
use crate::{smoothstep, smoothstep_integral};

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
    /// Whether [`Reference::sample`] computes the joint accelerations (zeros when not:
    /// see [`Reference::set_acceleration_needed`]).
    acceleration: bool,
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
            acceleration: true,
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

    /// Angular acceleration along the circle at `t_s`, rad/s^2 (the derivative of the
    /// speed of [`CircleTrajectory::phase`]).
    pub fn phase_acceleration(&self, t_s: f64) -> f64 {
        let (w, tr) = (self.omega_rad_s, self.ramp_s);
        let t = t_s.max(0.0);
        if tr <= 0.0 {
            return 0.0;
        }
        if t < tr {
            let x = t / tr;
            w * 6.0 * x * (1.0 - x) / tr
        } else if t < tr + self.cruise_s {
            0.0
        } else {
            let td = t - tr - self.cruise_s;
            if td < tr {
                let x = td / tr;
                -w * 6.0 * x * (1.0 - x) / tr
            } else {
                0.0
            }
        }
    }

    /// Joint accelerations at `t_s` for the point `p` of [`CircleTrajectory::at`] at the
    /// same time, rad/s^2: `J^-1 (p'' - J' q')` with `p''` the tangential and centripetal
    /// acceleration of the tool on the circle (zero at the elbow singularity, like the
    /// joint velocities there).
    pub fn joint_acceleration_rad_s2(&self, t_s: f64, p: &CirclePoint) -> [f64; 2] {
        let (_, phid) = self.phase(t_s);
        self.joint_acceleration_at(phid, self.phase_acceleration(t_s), p)
    }

    /// [`CircleTrajectory::joint_acceleration_rad_s2`] at a known angular speed `phid`
    /// and acceleration `phidd` along the circle.
    fn joint_acceleration_at(&self, phid: f64, phidd: f64, p: &CirclePoint) -> [f64; 2] {
        let cx = p.tool_m[0] - self.centre_m[0];
        let cy = p.tool_m[1] - self.centre_m[1];
        // p = c + (cx, cy): p'' = phi'' (-cy, cx) - phi'^2 (cx, cy)
        let acc = [
            -phidd * cy - phid * phid * cx,
            phidd * cx - phid * phid * cy,
        ];
        let map = ArmMap {
            arm: self.arm,
            elbow: self.elbow,
        };
        if p.qd_rad_s == [0.0, 0.0] && phid != 0.0 {
            // the velocities were not computed (singular Jacobian)
            return [0.0, 0.0];
        }
        map.joint_acceleration(p.tool_m, p.qd_rad_s, acc)
    }

    /// The reference at `t_s`. Fails only if the circle leaves the workspace (checked at
    /// validation for every point, so a validated trajectory never fails here).
    pub fn at(&self, t_s: f64) -> Result<CirclePoint, KinematicsError> {
        let (phi, phid) = self.phase(t_s);
        self.at_phase(phi, phid)
    }

    /// [`CircleTrajectory::at`] for the angle `phi` travelled and the angular speed
    /// `phid` along the circle.
    fn at_phase(&self, phi: f64, phid: f64) -> Result<CirclePoint, KinematicsError> {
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
    fn length_m(&self) -> f64 {
        std::f64::consts::TAU * self.radius_m
    }

    fn closed_length_m(&self, _segment: u32) -> Option<f64> {
        Some(std::f64::consts::TAU * self.radius_m)
    }

    fn point_m(&self, along_m: f64) -> [f64; 2] {
        let a = self.start_angle_rad + along_m / self.radius_m;
        [
            self.centre_m[0] + self.radius_m * a.cos(),
            self.centre_m[1] + self.radius_m * a.sin(),
        ]
    }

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

impl Reference for CircleTrajectory {
    fn axes(&self) -> usize {
        2
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        // The phase once for the point and its acceleration.
        let (phi, phid) = self.phase(t_s);
        let p = self
            .at_phase(phi, phid)
            .map_err(|e| kinematics_error(t_s, e))?;
        out.setpoint.pos_rad = p.q_rad;
        out.setpoint.vel_rad_s = p.qd_rad_s;
        out.setpoint.acc_rad_s2 = [0.0; AXES];
        if self.acceleration {
            let acc = self.joint_acceleration_at(phid, self.phase_acceleration(t_s), &p);
            out.setpoint.acc_rad_s2[..2].copy_from_slice(&acc);
        }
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

    fn set_acceleration_needed(&mut self, needed: bool) {
        self.acceleration = needed;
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

    /// A circle told that no one reads its accelerations writes the same positions,
    /// velocities and tool points bit for bit with zero accelerations (in the ramps too,
    /// where they are not zero), and computes them again once told they are needed.
    #[test]
    fn accelerations_skipped_only_when_not_needed() {
        let mut c =
            CircleTrajectory::new(ArmParams::paper(), &path([0.25, 0.0], 2.0, 1.0, 0.5, 0.3));
        let ts = [0.0, 0.1, 0.25, 0.7, 1.3, 2.6, 2.9, 4.0];
        let sample = |c: &mut CircleTrajectory, t: f64| {
            let mut s = RefSample::default();
            c.sample(t, &mut s).unwrap();
            s
        };
        let full: Vec<RefSample> = ts.iter().map(|&t| sample(&mut c, t)).collect();
        assert!(full[1].setpoint.acc_rad_s2.iter().any(|a| a.abs() > 1e-3));
        c.set_acceleration_needed(false);
        for (&t, f) in ts.iter().zip(&full) {
            let s = sample(&mut c, t);
            assert_eq!(s.setpoint.pos_rad, f.setpoint.pos_rad);
            assert_eq!(s.setpoint.vel_rad_s, f.setpoint.vel_rad_s);
            assert_eq!((s.tool_m, s.segment), (f.tool_m, f.segment));
            assert_eq!(s.setpoint.acc_rad_s2, [0.0; AXES]);
        }
        c.set_acceleration_needed(true);
        for (&t, f) in ts.iter().zip(&full) {
            assert_eq!(&sample(&mut c, t), f);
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

    /// The joint acceleration is the time derivative of the joint velocity (central
    /// differences), through the ramps and the cruise.
    #[test]
    fn acceleration_is_derivative_of_velocity() {
        let mut t =
            CircleTrajectory::new(ArmParams::paper(), &path([0.25, 0.0], 2.0, 0.5, 0.4, 0.3));
        let h = 1e-6;
        let mut out = RefSample::default();
        for k in 0..160 {
            let tt = 0.013 + k as f64 * 0.01;
            t.sample(tt, &mut out).unwrap();
            let (a, b) = (t.at(tt - h).unwrap(), t.at(tt + h).unwrap());
            for j in 0..2 {
                let fd = (b.qd_rad_s[j] - a.qd_rad_s[j]) / (2.0 * h);
                let got = out.setpoint.acc_rad_s2[j];
                assert!(
                    (fd - got).abs() < 1e-5 * (1.0 + got.abs()),
                    "t={tt} j={j}: {fd} vs {got}"
                );
            }
        }
    }

    /// Positions, velocities and tool points of the reference are bit-identical to a
    /// frozen copy of the original implementation (the bundled circle results depend
    /// on them), on a grid of 1 ms over the whole motion and after it.
    #[test]
    fn bit_identical_to_frozen_original() {
        let cases = [
            path([0.25, 0.0], 2.0, 1.0, 0.5, 0.0),
            path([0.25, 0.05], 1.0, 2.5, 0.0, 0.7),
            path([0.2, -0.03], 3.0, 0.25, 1.0, -1.0),
        ];
        for c in &cases {
            let mut r = CircleTrajectory::new(ArmParams::paper(), c);
            let f = frozen::Frozen::new(ArmParams::paper(), c);
            let mut out = RefSample::default();
            let n = ((r.motion_end_s() + 0.5) / 1e-3) as usize;
            for k in 0..=n {
                let t = k as f64 * 1e-3;
                r.sample(t, &mut out).unwrap();
                let (tool, q, qd) = f.at(t);
                assert_eq!(out.tool_m, tool, "t={t}");
                assert_eq!(out.setpoint.pos_rad, q, "t={t}");
                assert_eq!(out.setpoint.vel_rad_s, qd, "t={t}");
                assert_eq!(out.segment, 0);
            }
        }
    }

    /// A verbatim copy of the circle as first released (phase and `at`), kept to hold
    /// the implementation to it.
    mod frozen {
        use servolab_plant::{ArmParams, Elbow};

        fn smoothstep(x: f64) -> f64 {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        }
        fn smoothstep_integral(x: f64) -> f64 {
            let x = x.clamp(0.0, 1.0);
            x * x * x - 0.5 * x * x * x * x
        }

        pub struct Frozen {
            arm: ArmParams,
            elbow: Elbow,
            centre_m: [f64; 2],
            radius_m: f64,
            omega_rad_s: f64,
            ramp_s: f64,
            cruise_s: f64,
            start_angle_rad: f64,
        }

        impl Frozen {
            pub fn new(arm: ArmParams, path: &super::CirclePath) -> Self {
                Frozen {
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

            fn phase(&self, t_s: f64) -> (f64, f64) {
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

            pub fn at(&self, t_s: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
                let (phi, phid) = self.phase(t_s);
                let a = self.start_angle_rad + phi;
                let (s, c) = a.sin_cos();
                let tool_m = [
                    self.centre_m[0] + self.radius_m * c,
                    self.centre_m[1] + self.radius_m * s,
                ];
                let tool_m_s = [-self.radius_m * s * phid, self.radius_m * c * phid];
                let q_rad = self.arm.inverse_kinematics(tool_m, self.elbow).unwrap();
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
                (tool_m, q_rad, qd_rad_s)
            }
        }
    }
}
