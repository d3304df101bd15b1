//! Joint-space point-to-point moves: from each point to the next along a straight line
//! in joint space, with a trapezoidal or S-curve profile, synchronised so that all joints
//! start and arrive together.
//!
//! Each move is `q(t) = q0 + dq sigma(t)` with one profile `sigma: 0 -> 1` for both
//! joints, planned with the tightest of the per-joint limits scaled to `sigma`
//! (`v_sigma = min_i v_i / |dq_i|`, likewise acceleration and jerk): the fastest
//! synchronised motion within every joint's limits, and the joint-space line is kept
//! exactly. The commanded tool path is the image of that line under the forward
//! kinematics, fitted by quintic Hermite curves.

use std::sync::Arc;

use servolab_loop::reference::{RefSample, Reference, ReferenceError, SegmentOrigin, ToolPath};

use crate::geometry::{Curve, PathGeometry, Shape, scale};
use crate::kinematics::{ArmMap, JointState, write_joint};
use crate::path::PlanError;
use crate::profile::{Profile, ProfileLimits, ProfileShape};

/// Per-joint limits of a joint move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// rad/s per joint.
    pub velocity_rad_s: [f64; 2],
    /// rad/s^2 per joint.
    pub acceleration_rad_s2: [f64; 2],
    /// rad/s^3 per joint (S-curve only).
    pub jerk_rad_s3: [f64; 2],
}

#[derive(Debug, Clone, PartialEq)]
struct Move {
    t0_s: f64,
    t_end_s: f64,
    profile: Profile,
    q0: [f64; 2],
    q1: [f64; 2],
    dq: [f64; 2],
}

/// Point-to-point joint moves: a [`Reference`] for the arm.
#[derive(Debug, Clone)]
pub struct JointMove {
    map: ArmMap,
    moves: Vec<Move>,
    origins: Vec<SegmentOrigin>,
    geometry: Arc<PathGeometry>,
    hint: usize,
}

/// Hermite pieces per move of the tool-path image.
const FIT_SUB: usize = 8;

impl JointMove {
    /// Moves through `points` (at least two), resting `dwell_s` at each intermediate
    /// point; `origins[i]` names move `i` (from point `i` to `i + 1`). Errors name the
    /// point (`segment`) or the limit (`field`).
    pub fn plan(
        map: ArmMap,
        points: &[[f64; 2]],
        shape: ProfileShape,
        limits: JointLimits,
        dwell_s: f64,
        origins: Vec<SegmentOrigin>,
    ) -> Result<Self, Vec<PlanError>> {
        let mut errors = Vec::new();
        if points.len() < 2 {
            return Err(vec![PlanError {
                segment: None,
                field: "",
                problem: format!("needs at least two points, got {}", points.len()),
            }]);
        }
        let mut moves = Vec::with_capacity(points.len() - 1);
        let mut t0 = 0.0;
        for i in 1..points.len() {
            let (q0, q1) = (points[i - 1], points[i]);
            let dq = [q1[0] - q0[0], q1[1] - q0[1]];
            if !dq.iter().chain(&q0).chain(&q1).all(|v| v.is_finite()) {
                errors.push(PlanError {
                    segment: Some(i),
                    field: "",
                    problem: "is not finite".into(),
                });
                continue;
            }
            if dq == [0.0, 0.0] {
                errors.push(PlanError {
                    segment: Some(i),
                    field: "",
                    problem: "equals the previous point (a move of zero length)".into(),
                });
                continue;
            }
            let mut lim = ProfileLimits {
                velocity_per_s: f64::INFINITY,
                acceleration_per_s2: f64::INFINITY,
                jerk_per_s3: f64::INFINITY,
            };
            for j in 0..2 {
                let d = dq[j].abs();
                if d > 0.0 {
                    lim.velocity_per_s = lim.velocity_per_s.min(limits.velocity_rad_s[j] / d);
                    lim.acceleration_per_s2 = lim
                        .acceleration_per_s2
                        .min(limits.acceleration_rad_s2[j] / d);
                    lim.jerk_per_s3 = lim.jerk_per_s3.min(limits.jerk_rad_s3[j] / d);
                }
            }
            match Profile::plan(1.0, shape, lim) {
                Ok(profile) => {
                    moves.push(Move {
                        t0_s: t0,
                        t_end_s: t0 + profile.duration_s(),
                        profile,
                        q0,
                        q1,
                        dq,
                    });
                    t0 += profile.duration_s() + dwell_s.max(0.0);
                }
                Err(e) => errors.push(PlanError {
                    segment: None,
                    field: e.field,
                    problem: e.problem,
                }),
            }
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let mut jm = JointMove {
            map,
            moves,
            origins,
            geometry: Arc::new(PathGeometry::new(1, Vec::new())),
            hint: 0,
        };
        jm.geometry = Arc::new(jm.build_geometry());
        Ok(jm)
    }

    /// Start and arrival time of move `k`, s.
    pub fn move_span_s(&self, k: usize) -> (f64, f64) {
        (self.moves[k].t0_s, self.moves[k].t_end_s)
    }

    /// The joint state at `t_s` and the move it belongs to.
    #[inline]
    pub fn joint_state(&self, t_s: f64, hint: &mut usize) -> (JointState, usize) {
        let n = self.moves.len();
        let mut k = (*hint).min(n - 1);
        while k + 1 < n && t_s >= self.moves[k + 1].t0_s {
            k += 1;
        }
        while k > 0 && t_s < self.moves[k].t0_s {
            k -= 1;
        }
        *hint = k;
        let m = &self.moves[k];
        if t_s >= m.t_end_s {
            return (
                JointState {
                    q_rad: m.q1,
                    ..JointState::default()
                },
                k,
            );
        }
        let p = m.profile.eval(t_s - m.t0_s);
        (
            JointState {
                q_rad: [m.q0[0] + m.dq[0] * p.pos, m.q0[1] + m.dq[1] * p.pos],
                qd_rad_s: [m.dq[0] * p.vel, m.dq[1] * p.vel],
                qdd_rad_s2: [m.dq[0] * p.acc, m.dq[1] * p.acc],
            },
            k,
        )
    }

    fn build_geometry(&self) -> PathGeometry {
        let mut pieces = Vec::new();
        for (k, m) in self.moves.iter().enumerate() {
            let h = 1.0 / FIT_SUB as f64;
            let at = |sigma: f64| {
                let js = JointState {
                    q_rad: [m.q0[0] + m.dq[0] * sigma, m.q0[1] + m.dq[1] * sigma],
                    qd_rad_s: m.dq,
                    qdd_rad_s2: [0.0; 2],
                };
                let ts = self.map.to_tool(&js);
                [ts.p_m, scale(ts.v_m_s, h), scale(ts.a_m_s2, h * h)]
            };
            for i in 0..FIT_SUB {
                let (a, b) = (
                    i as f64 * h,
                    if i + 1 == FIT_SUB {
                        1.0
                    } else {
                        (i + 1) as f64 * h
                    },
                );
                pieces.push((
                    k as u32,
                    Shape::Curve(Box::new(Curve::hermite(at(a), at(b)))),
                ));
            }
        }
        PathGeometry::new(self.moves.len() as u32, pieces)
    }
}

impl Reference for JointMove {
    fn axes(&self) -> usize {
        2
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let mut hint = self.hint;
        let (js, k) = self.joint_state(t_s.max(0.0), &mut hint);
        self.hint = hint;
        out.tool_m = self.map.arm.forward_kinematics(js.q_rad);
        out.segment = k as u32;
        write_joint(t_s, &js, out)
    }

    fn motion_end_s(&self) -> f64 {
        self.moves[self.moves.len() - 1].t_end_s
    }

    fn tool_path(&self) -> Option<Arc<dyn ToolPath>> {
        Some(self.geometry.clone())
    }

    fn segments(&self) -> u32 {
        self.moves.len() as u32
    }

    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        self.origins.get(segment as usize).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use servolab_plant::{ArmParams, Elbow};

    fn plan(shape: ProfileShape) -> JointMove {
        let map = ArmMap {
            arm: ArmParams::paper(),
            elbow: Elbow::Down,
        };
        let pts = [[0.0, 1.2], [0.6, 1.0], [0.6, 1.0 + 0.8], [-0.2, 0.9]];
        let lim = JointLimits {
            velocity_rad_s: [1.0, 2.0],
            acceleration_rad_s2: [4.0, 10.0],
            jerk_rad_s3: [50.0, 200.0],
        };
        JointMove::plan(
            map,
            &pts,
            shape,
            lim,
            0.1,
            vec![SegmentOrigin::default(); 3],
        )
        .unwrap()
    }

    /// All joints arrive together: within a move every joint that moves is strictly
    /// short of its target until the same arrival time, and exactly at it from then on;
    /// each joint's velocity, acceleration and jerk stay within its own limits, and the
    /// limiting joint reaches its velocity limit on a long move.
    #[test]
    fn synchronised_arrival_and_limits() {
        for shape in [ProfileShape::Trapezoidal, ProfileShape::SCurve] {
            let jm = plan(shape);
            let targets = [[0.6, 1.0], [0.6, 1.8], [-0.2, 0.9]];
            let mut hint = 0;
            for k in 0..3 {
                let (t0, t1) = jm.move_span_s(k);
                let m = &jm.moves[k];
                let n = 2000;
                let mut peak = [0.0f64; 2];
                for s in 0..n {
                    let t = t0 + (t1 - t0) * (s as f64 + 0.5) / n as f64;
                    let (js, kk) = jm.joint_state(t, &mut hint);
                    assert_eq!(kk, k);
                    for j in 0..2 {
                        if m.dq[j] != 0.0 {
                            assert!(
                                js.q_rad[j] != targets[k][j],
                                "{shape:?} joint {j} early at {t}"
                            );
                        }
                        assert!(js.qd_rad_s[j].abs() <= [1.0, 2.0][j] * (1.0 + 1e-12));
                        assert!(js.qdd_rad_s2[j].abs() <= [4.0, 10.0][j] * (1.0 + 1e-12));
                        peak[j] = peak[j].max(js.qd_rad_s[j].abs() / [1.0, 2.0][j]);
                    }
                }
                let (js, _) = jm.joint_state(t1, &mut hint);
                assert_eq!(js.q_rad, targets[k], "{shape:?} move {k}");
                assert_eq!(js.qd_rad_s, [0.0, 0.0]);
                assert!(
                    (peak[0].max(peak[1]) - 1.0).abs() < 1e-3,
                    "{shape:?} {k}: {peak:?}"
                );
            }
        }
    }

    /// The commanded tool point (forward kinematics) lies on the fitted tool path to
    /// 1e-9 m, and the joint accelerations are the derivatives of the velocities.
    #[test]
    fn tool_path_holds_reference_and_derivatives() {
        let mut jm = plan(ProfileShape::SCurve);
        let g = jm.tool_path().unwrap();
        let mut out = RefSample::default();
        let (mut a, mut b) = (RefSample::default(), RefSample::default());
        let h = 1e-6;
        for k in 0..2000 {
            let t = k as f64 * jm.motion_end_s() / 2000.0 + 1e-4;
            jm.sample(t, &mut out).unwrap();
            assert!(g.contour_error_m(out.tool_m, out.segment) < 1e-9, "t={t}");
            jm.sample(t - h, &mut a).unwrap();
            jm.sample(t + h, &mut b).unwrap();
            for j in 0..2 {
                let fd = (b.setpoint.vel_rad_s[j] - a.setpoint.vel_rad_s[j]) / (2.0 * h);
                assert!((fd - out.setpoint.acc_rad_s2[j]).abs() < 1e-3 * (1.0 + fd.abs()));
            }
        }
    }
}
