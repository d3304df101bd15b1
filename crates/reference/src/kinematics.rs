//! Tool space to joint space and back, with velocities and accelerations, for the
//! two-link arm:
//!
//! ```text
//! q = IK(p)            q' = J^-1 p'          q'' = J^-1 (p'' - J' q')
//! p = FK(q)            p' = J q'             p'' = J q'' + J' q'
//! J' q' = -[l1 c1 w1^2 + l2 c12 w12^2,  l1 s1 w1^2 + l2 s12 w12^2],  w12 = q1' + q2'
//! ```
//!
//! (`J' q'` is written out here from the link lengths: the plant crate has the
//! Jacobian but not its derivative.)

use servolab_control::AXES;
use servolab_loop::reference::{RefSample, ReferenceError};
use servolab_plant::{ArmParams, Elbow, KinematicsError};

/// Below this `|det J|` (m^2) the joint velocities of a tool motion are not computed
/// (set to zero, as the circle reference always did): the arm is at its elbow
/// singularity, which validation rejects before a run.
const DET_MIN_M2: f64 = 1e-12;

/// The arm and elbow a Cartesian reference maps through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMap {
    /// The arm's kinematics (link lengths).
    pub arm: ArmParams,
    /// The inverse-kinematics branch.
    pub elbow: Elbow,
}

/// Joint positions, velocities and accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState {
    /// rad.
    pub q_rad: [f64; 2],
    /// rad/s.
    pub qd_rad_s: [f64; 2],
    /// rad/s^2.
    pub qdd_rad_s2: [f64; 2],
}

/// Tool position, velocity and acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ToolState {
    /// m.
    pub p_m: [f64; 2],
    /// m/s.
    pub v_m_s: [f64; 2],
    /// m/s^2.
    pub a_m_s2: [f64; 2],
}

impl ArmMap {
    /// `J'(q, q') q'`, m/s^2.
    #[inline]
    pub fn jdot_qd(&self, q_rad: [f64; 2], qd_rad_s: [f64; 2]) -> [f64; 2] {
        let (l1, l2) = (self.arm.links[0].length_m, self.arm.links[1].length_m);
        let (s1, c1) = q_rad[0].sin_cos();
        let (s12, c12) = (q_rad[0] + q_rad[1]).sin_cos();
        let w1 = qd_rad_s[0] * qd_rad_s[0];
        let w12 = (qd_rad_s[0] + qd_rad_s[1]) * (qd_rad_s[0] + qd_rad_s[1]);
        [
            -(l1 * c1 * w1 + l2 * c12 * w12),
            -(l1 * s1 * w1 + l2 * s12 * w12),
        ]
    }

    /// Cosines and sines of `q1` and `q1 + q2` for the tool point `p` on this elbow, from
    /// the law of cosines (no trigonometry), and `det J = l1 l2 sin q2`; `None` at the
    /// elbow singularity (`|det J| <= 1e-12 m^2`) or at the base.
    #[inline]
    pub fn link_directions(&self, p: [f64; 2]) -> Option<([f64; 4], f64)> {
        let [x, y] = p;
        let (l1, l2) = (self.arm.links[0].length_m, self.arm.links[1].length_m);
        let r2 = x * x + y * y;
        let c2 = ((r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let s2_abs = (1.0 - c2 * c2).max(0.0).sqrt();
        let s2 = match self.elbow {
            servolab_plant::Elbow::Down => s2_abs,
            servolab_plant::Elbow::Up => -s2_abs,
        };
        let det = l1 * l2 * s2;
        if det.abs() <= DET_MIN_M2 || r2 == 0.0 {
            return None;
        }
        let (k1, k2) = (l1 + l2 * c2, l2 * s2);
        let (c1, s1) = ((x * k1 + y * k2) / r2, (y * k1 - x * k2) / r2);
        Some(([c1, s1, (x - l1 * c1) / l2, (y - l1 * s1) / l2], det))
    }

    /// `J^-1 (a - J' q')` at the tool point `p` with joint velocities `qd_rad_s`: the
    /// joint accelerations of a tool acceleration (zero at the singularity).
    #[inline]
    pub fn joint_acceleration(
        &self,
        p: [f64; 2],
        qd_rad_s: [f64; 2],
        a_m_s2: [f64; 2],
    ) -> [f64; 2] {
        let Some(([c1, s1, c12, s12], det)) = self.link_directions(p) else {
            return [0.0; 2];
        };
        let (l1, l2) = (self.arm.links[0].length_m, self.arm.links[1].length_m);
        let w1 = qd_rad_s[0] * qd_rad_s[0];
        let w12 = (qd_rad_s[0] + qd_rad_s[1]) * (qd_rad_s[0] + qd_rad_s[1]);
        let r = [
            a_m_s2[0] + l1 * c1 * w1 + l2 * c12 * w12,
            a_m_s2[1] + l1 * s1 * w1 + l2 * s12 * w12,
        ];
        let j = [[-p[1], -l2 * s12], [p[0], l2 * c12]];
        [
            (j[1][1] * r[0] - j[0][1] * r[1]) / det,
            (-j[1][0] * r[0] + j[0][0] * r[1]) / det,
        ]
    }

    /// Joint state of a tool state. The Jacobian and `J' q'` are formed from the tool
    /// point and the link directions, which follow from the law of cosines without
    /// trigonometry (`J = [[-y, -l2 s12], [x, l2 c12]]`); only the inverse kinematics'
    /// own `atan2`s give the angles.
    #[inline]
    pub fn to_joint(&self, tool: &ToolState) -> Result<JointState, KinematicsError> {
        let q = self.arm.inverse_kinematics(tool.p_m, self.elbow)?;
        let Some(([_, _, c12, s12], det)) = self.link_directions(tool.p_m) else {
            return Ok(JointState {
                q_rad: q,
                ..JointState::default()
            });
        };
        let [x, y] = tool.p_m;
        let l2 = self.arm.links[1].length_m;
        let j = [[-y, -l2 * s12], [x, l2 * c12]];
        let qd = [
            (j[1][1] * tool.v_m_s[0] - j[0][1] * tool.v_m_s[1]) / det,
            (-j[1][0] * tool.v_m_s[0] + j[0][0] * tool.v_m_s[1]) / det,
        ];
        Ok(JointState {
            q_rad: q,
            qd_rad_s: qd,
            qdd_rad_s2: self.joint_acceleration(tool.p_m, qd, tool.a_m_s2),
        })
    }

    /// Tool state of a joint state.
    #[inline]
    pub fn to_tool(&self, js: &JointState) -> ToolState {
        let j = self.arm.jacobian(js.q_rad);
        let jd = self.jdot_qd(js.q_rad, js.qd_rad_s);
        let mv = |v: [f64; 2]| {
            [
                j[0][0] * v[0] + j[0][1] * v[1],
                j[1][0] * v[0] + j[1][1] * v[1],
            ]
        };
        let a = mv(js.qdd_rad_s2);
        ToolState {
            p_m: self.arm.forward_kinematics(js.q_rad),
            v_m_s: mv(js.qd_rad_s),
            a_m_s2: [a[0] + jd[0], a[1] + jd[1]],
        }
    }

    /// Write the tool state `tool` of segment `segment` at `t_s` into `out`, through the
    /// inverse kinematics. The tool point and segment are written even when the point is
    /// unreachable (so that an error can name them).
    #[inline]
    pub fn write_tool(
        &self,
        t_s: f64,
        tool: &ToolState,
        segment: u32,
        out: &mut RefSample,
    ) -> Result<(), ReferenceError> {
        out.tool_m = tool.p_m;
        out.segment = segment;
        let js = self
            .to_joint(tool)
            .map_err(|e| crate::kinematics_error(t_s, e))?;
        write_joint(t_s, &js, out)
    }
}

/// Write a joint state into `out` (axes 0 and 1); non-finite values are an error.
#[inline]
pub fn write_joint(t_s: f64, js: &JointState, out: &mut RefSample) -> Result<(), ReferenceError> {
    let mut sp = out.setpoint;
    sp.pos_rad = [0.0; AXES];
    sp.vel_rad_s = [0.0; AXES];
    sp.acc_rad_s2 = [0.0; AXES];
    sp.pos_rad[..2].copy_from_slice(&js.q_rad);
    sp.vel_rad_s[..2].copy_from_slice(&js.qd_rad_s);
    sp.acc_rad_s2[..2].copy_from_slice(&js.qdd_rad_s2);
    out.setpoint = sp;
    let all = js.q_rad.iter().chain(&js.qd_rad_s).chain(&js.qdd_rad_s2);
    if all.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ReferenceError::NonFinite { t_s })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tool to joint and back is the identity for position, velocity and acceleration
    /// (so `J' q'` and the inverse are consistent), on both elbows.
    #[test]
    fn round_trip() {
        for elbow in [Elbow::Up, Elbow::Down] {
            let m = ArmMap {
                arm: ArmParams::paper(),
                elbow,
            };
            let tool = ToolState {
                p_m: [0.27, 0.04],
                v_m_s: [0.03, -0.02],
                a_m_s2: [0.4, 0.7],
            };
            let js = m.to_joint(&tool).unwrap();
            let back = m.to_tool(&js);
            for i in 0..2 {
                assert!((back.p_m[i] - tool.p_m[i]).abs() < 1e-15);
                assert!((back.v_m_s[i] - tool.v_m_s[i]).abs() < 1e-15);
                assert!((back.a_m_s2[i] - tool.a_m_s2[i]).abs() < 1e-13);
            }
        }
    }

    /// `J' q'` is the time derivative of `J q'` along a motion (finite differences).
    #[test]
    fn jdot_is_derivative() {
        let m = ArmMap {
            arm: ArmParams::paper(),
            elbow: Elbow::Down,
        };
        let q = |t: f64| [0.3 + 0.5 * t, 1.1 - 0.8 * t * t];
        let qd = |t: f64| [0.5, -1.6 * t];
        let t = 0.3;
        let h = 1e-6;
        let v = |t: f64| {
            let j = m.arm.jacobian(q(t));
            let w = qd(t);
            [
                j[0][0] * w[0] + j[0][1] * w[1],
                j[1][0] * w[0] + j[1][1] * w[1],
            ]
        };
        let (a, b) = (v(t - h), v(t + h));
        let fd = [(b[0] - a[0]) / (2.0 * h), (b[1] - a[1]) / (2.0 * h)];
        let j = m.arm.jacobian(q(t));
        let qdd = [0.0, -1.6];
        let jd = m.jdot_qd(q(t), qd(t));
        let exact = [
            j[0][0] * qdd[0] + j[0][1] * qdd[1] + jd[0],
            j[1][0] * qdd[0] + j[1][1] * qdd[1] + jd[1],
        ];
        assert!((fd[0] - exact[0]).abs() < 1e-7 && (fd[1] - exact[1]).abs() < 1e-7);
    }
}
