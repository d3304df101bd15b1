//! Motion along a Cartesian tool path of lines and arcs, with a velocity profile, and the
//! commanded path as a [`ToolPath`].
//!
//! ## Planning
//! Consecutive segments that meet tangentially (the turn between them at most
//! `tangent_tolerance_rad`) form a *chain*, traversed by one rest-to-rest profile along
//! its arc length `s`. On arcs the chain's speed is also held to `sqrt(a r)`, so that the
//! centripetal acceleration `v^2 / r` stays within the acceleration limit. Between
//! chains (at corners):
//!
//! * `exact_stop`: the tool comes to rest at the corner (and dwells `dwell_s`), then
//!   the next chain starts;
//! * `blend`: the next chain starts when the previous one begins to decelerate (the two
//!   overlap for `min(ramp_k, ramp_k+1)`), and the commanded point is the sum of both
//!   displacements. The corner is rounded inside the angle; position, velocity and (with
//!   the S-curve) acceleration are continuous through it. With the same acceleration and
//!   jerk on both sides the speed never exceeds the larger of the two chains' speeds, and
//!   the acceleration vector `a1 + a2` never exceeds `2 sin(theta/2)` times the profile's
//!   acceleration at a turn of `theta` (the jerk vector `2 max(sin, cos)(theta/2)` times
//!   the profile's jerk, as the two jerks may have either sign): the planner divides the
//!   acceleration and the jerk by the largest of these factors over the corners (and by
//!   at least 1), so the limits hold in the blends of a polygon too.
//!
//! ## Evaluation
//! `sample` finds the active chain and segment from the last ones (cached), evaluates
//! the profile in closed form and the segment at `s`, and maps
//! `p, p' = T s', p'' = T s'' + K s'^2` (unit tangent `T`, curvature vector `K`) through
//! the inverse kinematics. No allocation, no `atan2` on the path (only inside the arm's
//! inverse kinematics).
//!
//! The commanded path ([`PathGeometry`]) holds the segments exactly, trimmed where a
//! blend takes over; each blend is a chain of quintic Hermite curves fitted to the
//! blended motion between the profiles' phase boundaries (where, on lines, it is itself a
//! cubic in time and so reproduced exactly).

use std::sync::Arc as Shared;

use serde::{Deserialize, Serialize};
use servolab_loop::reference::{RefSample, Reference, ReferenceError, SegmentOrigin, ToolPath};

use crate::geometry::{Curve, PathGeometry, Primitive, Shape, add, cross, dot, scale, sub};
use crate::kinematics::{ArmMap, ToolState};
use crate::profile::{Profile, ProfileLimits, ProfileShape};

/// How consecutive moves meet at a corner (a join that is not tangent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Corners {
    /// Stop at every corner (then dwell `dwell_s`): the tool follows the programmed
    /// path exactly.
    #[default]
    ExactStop,
    /// Overlap the deceleration of one move with the acceleration of the next: no stop,
    /// the corner is rounded.
    Blend,
}

/// A programmed segment of a path.
#[derive(Debug, Clone, PartialEq)]
pub struct PathSegment {
    /// Its geometry.
    pub prim: Primitive,
    /// Largest speed on it (a G-code feed), m/s (`INFINITY`: the profile's limit).
    pub speed_limit_m_s: f64,
    /// Where it was programmed, for messages.
    pub origin: SegmentOrigin,
}

/// How a path is traversed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSettings {
    /// Profile shape.
    pub shape: ProfileShape,
    /// Limits along the path: m/s, m/s^2, m/s^3.
    pub limits: ProfileLimits,
    /// Corners.
    pub corners: Corners,
    /// Rest at each exact stop, s.
    pub dwell_s: f64,
    /// A join turning by at most this much is tangent (no corner), rad.
    pub tangent_tolerance_rad: f64,
}

/// A planning failure: the segment (index into the programmed segments) or the limit
/// at fault.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanError {
    /// The programmed segment at fault, if one is.
    pub segment: Option<usize>,
    /// Which limit (`velocity`, `acceleration`, `jerk`) when a limit is at fault, else
    /// empty.
    pub field: &'static str,
    /// What is wrong.
    pub problem: String,
}

#[derive(Debug, Clone, PartialEq)]
struct Seg {
    prim: Primitive,
    /// Arc length of the segment's start within its chain, m.
    s0: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Chain {
    t0_s: f64,
    /// `t0_s + profile.duration_s()`, s.
    t_end_s: f64,
    profile: Profile,
    first: usize,
    end: usize,
    start_m: [f64; 2],
    end_m: [f64; 2],
    length_m: f64,
}

/// A tool path traversed with a profile: a [`Reference`] for the arm.
#[derive(Debug, Clone)]
pub struct CartesianPath {
    map: ArmMap,
    segs: Vec<Seg>,
    chains: Vec<Chain>,
    origins: Vec<SegmentOrigin>,
    blend: bool,
    motion_end_s: f64,
    geometry: Shared<PathGeometry>,
    chain_hint: usize,
    seg_hint: [usize; 2],
}

/// The turn from direction `a` to direction `b`, rad in `[0, pi]`.
fn turn(a: [f64; 2], b: [f64; 2]) -> f64 {
    cross(a, b).atan2(dot(a, b)).abs()
}

/// Sub-pieces per phase interval of a blend curve.
const BLEND_SUB: usize = 4;

impl CartesianPath {
    /// Plan the motion from `segments[0]`'s start through all segments (each must start
    /// where the previous ends), with the reachable workspace of `map.arm` checked
    /// exactly on every segment.
    pub fn plan(
        map: ArmMap,
        segments: Vec<PathSegment>,
        settings: PathSettings,
    ) -> Result<Self, Vec<PlanError>> {
        let mut errors = Vec::new();
        if segments.is_empty() {
            return Err(vec![PlanError {
                segment: None,
                field: "",
                problem: "the path has no segment".into(),
            }]);
        }
        let (rmin, rmax) = map.arm.reach_m();
        for (i, s) in segments.iter().enumerate() {
            let (lo, hi) = s.prim.radial_range_m();
            if hi > rmax * (1.0 + 1e-12) || lo < rmin * (1.0 - 1e-12) {
                errors.push(PlanError {
                    segment: Some(i),
                    field: "",
                    problem: format!(
                        "leaves the reachable workspace: its points lie {lo:.6}..{hi:.6} m from the base, the arm reaches {rmin:.6}..{rmax:.6} m"
                    ),
                });
            }
            if s.speed_limit_m_s.is_nan() || s.speed_limit_m_s <= 0.0 {
                errors.push(PlanError {
                    segment: Some(i),
                    field: "",
                    problem: format!("speed limit {} m/s must be > 0", s.speed_limit_m_s),
                });
            }
        }
        let lim = settings.limits;
        // chains of tangent joins
        let mut bounds = vec![0usize];
        let mut corner_turns = Vec::new();
        for i in 1..segments.len() {
            let a = &segments[i - 1].prim;
            let b = &segments[i].prim;
            let th = turn(a.eval(a.length_m()).tangent, b.eval(0.0).tangent);
            if th > settings.tangent_tolerance_rad {
                bounds.push(i);
                corner_turns.push(th);
            }
        }
        bounds.push(segments.len());
        let blend = settings.corners == Corners::Blend && bounds.len() > 2;
        // in a blend the decelerating and the accelerating move add: acceleration
        // |a1 T1 + a2 T2| <= 2 a sin(theta/2) (fixed signs), jerk
        // <= 2 j max(sin, cos)(theta/2) (either sign)
        let (acc_factor, jerk_factor) = if blend {
            corner_turns.iter().fold((1.0f64, 1.0f64), |(fa, fj), th| {
                let (s, c) = (0.5 * th).sin_cos();
                (fa.max(2.0 * s), fj.max(2.0 * s.max(c)))
            })
        } else {
            (1.0, 1.0)
        };
        let mut segs = Vec::with_capacity(segments.len());
        let mut chains = Vec::with_capacity(bounds.len() - 1);
        let mut t0 = 0.0;
        for w in bounds.windows(2) {
            let (first, end) = (w[0], w[1]);
            let mut s0 = 0.0;
            let mut v = lim.velocity_per_s;
            for s in &segments[first..end] {
                segs.push(Seg { prim: s.prim, s0 });
                s0 += s.prim.length_m();
                v = v.min(s.speed_limit_m_s);
                let k = s.prim.curvature_per_m();
                if k > 0.0 {
                    v = v.min((lim.acceleration_per_s2 / k).sqrt());
                }
            }
            let limits = ProfileLimits {
                velocity_per_s: v,
                acceleration_per_s2: lim.acceleration_per_s2 / acc_factor,
                jerk_per_s3: lim.jerk_per_s3 / jerk_factor,
            };
            let profile = match Profile::plan(s0, settings.shape, limits) {
                Ok(p) => p,
                Err(e) => {
                    errors.push(PlanError {
                        segment: if e.field == "velocity" {
                            Some(first)
                        } else {
                            None
                        },
                        field: e.field,
                        problem: e.problem,
                    });
                    Profile::zero()
                }
            };
            if let Some(prev) = chains.last() {
                let prev: &Chain = prev;
                t0 = if blend {
                    let tau = prev.profile.ramp_s().min(profile.ramp_s());
                    prev.t_end_s - tau
                } else {
                    prev.t_end_s + settings.dwell_s.max(0.0)
                };
            }
            chains.push(Chain {
                t0_s: t0,
                t_end_s: t0 + profile.duration_s(),
                profile,
                first,
                end,
                start_m: segments[first].prim.from_m(),
                end_m: segments[end - 1].prim.to_m(),
                length_m: s0,
            });
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let motion_end_s = chains[chains.len() - 1].t_end_s;
        let mut path = CartesianPath {
            map,
            segs,
            chains,
            origins: segments.into_iter().map(|s| s.origin).collect(),
            blend,
            motion_end_s,
            geometry: Shared::new(PathGeometry::new(1, Vec::new())),
            chain_hint: 0,
            seg_hint: [0; 2],
        };
        path.geometry = Shared::new(path.build_geometry());
        Ok(path)
    }

    /// Tool state of chain `k` at `t_s`, and the segment it is on.
    #[inline]
    fn chain_eval(&self, k: usize, t_s: f64, hint: &mut usize) -> (ToolState, usize) {
        let c = &self.chains[k];
        let tau = t_s - c.t0_s;
        if t_s >= c.t_end_s {
            *hint = c.end - 1;
            return (
                ToolState {
                    p_m: c.end_m,
                    ..ToolState::default()
                },
                c.end - 1,
            );
        }
        let pp = c.profile.eval(tau);
        let mut j = (*hint).clamp(c.first, c.end - 1);
        while j > c.first && pp.pos < self.segs[j].s0 {
            j -= 1;
        }
        while j + 1 < c.end && pp.pos >= self.segs[j + 1].s0 {
            j += 1;
        }
        *hint = j;
        let pt = self.segs[j].prim.eval(pp.pos - self.segs[j].s0);
        let v2 = pp.vel * pp.vel;
        (
            ToolState {
                p_m: pt.p_m,
                v_m_s: scale(pt.tangent, pp.vel),
                a_m_s2: add(scale(pt.tangent, pp.acc), scale(pt.curvature_per_m, v2)),
            },
            j,
        )
    }

    /// The commanded tool state and segment at `t_s`, from the hints.
    #[inline]
    fn tool_at(
        &self,
        t_s: f64,
        chain_hint: &mut usize,
        seg_hint: &mut [usize; 2],
    ) -> (ToolState, usize) {
        let t = t_s.max(0.0);
        let n = self.chains.len();
        let mut k = (*chain_hint).min(n - 1);
        while k + 1 < n && t >= self.chains[k + 1].t0_s {
            k += 1;
        }
        while k > 0 && t < self.chains[k].t0_s {
            k -= 1;
        }
        *chain_hint = k;
        let (mut st, seg) = self.chain_eval(k, t, &mut seg_hint[0]);
        if self.blend && k > 0 {
            let prev = &self.chains[k - 1];
            if t < prev.t_end_s {
                let (p2, _) = self.chain_eval(k - 1, t, &mut seg_hint[1]);
                st.p_m = add(st.p_m, sub(p2.p_m, prev.end_m));
                st.v_m_s = add(st.v_m_s, p2.v_m_s);
                st.a_m_s2 = add(st.a_m_s2, p2.a_m_s2);
            }
        }
        (st, seg)
    }

    /// The commanded tool state at `t_s` (no cache; for planning and tests).
    pub fn tool_state(&self, t_s: f64) -> (ToolState, usize) {
        let mut k = 0;
        let mut s = [0; 2];
        self.tool_at(t_s, &mut k, &mut s)
    }

    /// The end point of the path, m.
    pub fn end_m(&self) -> [f64; 2] {
        self.chains[self.chains.len() - 1].end_m
    }

    /// Number of chains (moves between corners).
    pub fn moves(&self) -> usize {
        self.chains.len()
    }

    /// Start and end time of move `k`, s.
    pub fn move_span_s(&self, k: usize) -> (f64, f64) {
        let c = &self.chains[k];
        (c.t0_s, c.t_end_s)
    }

    /// The commanded path geometry.
    pub fn geometry(&self) -> &PathGeometry {
        &self.geometry
    }

    fn build_geometry(&self) -> PathGeometry {
        let mut pieces: Vec<(u32, Shape)> = Vec::new();
        let n = self.chains.len();
        for k in 0..n {
            let c = &self.chains[k];
            let mut s_in = 0.0;
            let mut s_out = c.length_m;
            let mut blend_in = None;
            if self.blend && k > 0 {
                let prev = &self.chains[k - 1];
                let end_prev = prev.t_end_s;
                if end_prev > c.t0_s {
                    s_in = c.profile.eval(end_prev - c.t0_s).pos;
                    blend_in = Some((c.t0_s, end_prev));
                }
            }
            if self.blend && k + 1 < n {
                let next = &self.chains[k + 1];
                if c.t_end_s > next.t0_s {
                    s_out = c.profile.eval(next.t0_s - c.t0_s).pos;
                }
            }
            for j in c.first..c.end {
                if j == c.first
                    && let Some((ta, tb)) = blend_in
                {
                    for shape in self.blend_curves(k, ta, tb) {
                        pieces.push((j as u32, shape));
                    }
                }
                let seg = &self.segs[j];
                let len = seg.prim.length_m();
                let lo = (s_in - seg.s0).max(0.0);
                let hi = (s_out - seg.s0).min(len);
                if hi - lo > 1e-12 * len.max(1e-3) {
                    let prim = if lo <= 0.0 && hi >= len {
                        seg.prim
                    } else {
                        seg.prim.trimmed(lo, hi)
                    };
                    pieces.push((j as u32, Shape::Prim(prim)));
                }
            }
        }
        PathGeometry::new(self.segs.len() as u32, pieces)
    }

    /// Quintic Hermite curves through the blended motion between `ta` and `tb` (chain
    /// `k` starting while `k - 1` decelerates).
    fn blend_curves(&self, k: usize, ta: f64, tb: f64) -> Vec<Shape> {
        let mut knots = vec![ta, tb];
        for (c, t0) in [
            (&self.chains[k], self.chains[k].t0_s),
            (&self.chains[k - 1], self.chains[k - 1].t0_s),
        ] {
            for b in c.profile.breakpoints_s() {
                let t = t0 + b;
                if t > ta && t < tb {
                    knots.push(t);
                }
            }
        }
        knots.sort_by(f64::total_cmp);
        knots.dedup_by(|a, b| (*a - *b).abs() <= 1e-12);
        // between phase boundaries a blend of two lines is a cubic in time, which one
        // quintic Hermite reproduces; arcs are fitted piecewise
        let lines_only = [&self.chains[k - 1], &self.chains[k]].iter().all(|c| {
            self.segs[c.first..c.end]
                .iter()
                .all(|s| matches!(s.prim, Primitive::Line(_)))
        });
        let sub = if lines_only { 1 } else { BLEND_SUB };
        let mut out = Vec::new();
        for w in knots.windows(2) {
            let (a, b) = (w[0], w[1]);
            for i in 0..sub {
                let t0 = a + (b - a) * i as f64 / sub as f64;
                let t1 = if i + 1 == sub {
                    b
                } else {
                    a + (b - a) * (i + 1) as f64 / sub as f64
                };
                let h = t1 - t0;
                let (s0, _) = self.tool_state(t0);
                let (s1, _) = self.tool_state(t1);
                // one-sided accelerations inside the piece (the trapezoid's steps at
                // the phase boundaries)
                let (s0r, _) = self.tool_state(t0 + 1e-9 * h);
                let (s1l, _) = self.tool_state(t1 - 1e-9 * h);
                let end = |s: &ToolState, a: [f64; 2]| [s.p_m, scale(s.v_m_s, h), scale(a, h * h)];
                out.push(Shape::Curve(Box::new(Curve::hermite(
                    end(&s0, s0r.a_m_s2),
                    end(&s1, s1l.a_m_s2),
                ))));
            }
        }
        out
    }
}

impl Reference for CartesianPath {
    fn axes(&self) -> usize {
        2
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let mut k = self.chain_hint;
        let mut s = self.seg_hint;
        let (st, seg) = self.tool_at(t_s, &mut k, &mut s);
        self.chain_hint = k;
        self.seg_hint = s;
        self.map.write_tool(t_s, &st, seg as u32, out)
    }

    fn motion_end_s(&self) -> f64 {
        self.motion_end_s
    }

    fn tool_path(&self) -> Option<Shared<dyn ToolPath>> {
        Some(self.geometry.clone())
    }

    fn segments(&self) -> u32 {
        self.segs.len() as u32
    }

    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        self.origins.get(segment as usize).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Arc, Line, dist, norm};
    use servolab_plant::{ArmParams, Elbow};

    fn map() -> ArmMap {
        ArmMap {
            arm: ArmParams::paper(),
            elbow: Elbow::Down,
        }
    }

    fn line(a: [f64; 2], b: [f64; 2]) -> PathSegment {
        PathSegment {
            prim: Primitive::Line(Line::new(a, b).unwrap()),
            speed_limit_m_s: f64::INFINITY,
            origin: SegmentOrigin::default(),
        }
    }

    fn arc(a: [f64; 2], b: [f64; 2], c: [f64; 2], ccw: bool) -> PathSegment {
        PathSegment {
            prim: Primitive::Arc(Arc::from_centre(a, b, c, ccw, 1e-9).unwrap()),
            speed_limit_m_s: f64::INFINITY,
            origin: SegmentOrigin::default(),
        }
    }

    /// A square of side 0.1 m around (0.25, 0) m, counter-clockwise from (0.2, -0.05).
    fn square() -> Vec<PathSegment> {
        let p = [
            [0.2, -0.05],
            [0.3, -0.05],
            [0.3, 0.05],
            [0.2, 0.05],
            [0.2, -0.05],
        ];
        p.windows(2).map(|w| line(w[0], w[1])).collect()
    }

    /// The square with corners rounded to 10 mm: lines and quarter arcs meeting
    /// tangentially.
    fn rounded_square() -> Vec<PathSegment> {
        let (x0, x1, y0, y1, r) = (0.2, 0.3, -0.05, 0.05, 0.01);
        vec![
            line([x0 + r, y0], [x1 - r, y0]),
            arc([x1 - r, y0], [x1, y0 + r], [x1 - r, y0 + r], true),
            line([x1, y0 + r], [x1, y1 - r]),
            arc([x1, y1 - r], [x1 - r, y1], [x1 - r, y1 - r], true),
            line([x1 - r, y1], [x0 + r, y1]),
            arc([x0 + r, y1], [x0, y1 - r], [x0 + r, y1 - r], true),
            line([x0, y1 - r], [x0, y0 + r]),
            arc([x0, y0 + r], [x0 + r, y0], [x0 + r, y0 + r], true),
        ]
    }

    fn settings(shape: ProfileShape, corners: Corners) -> PathSettings {
        PathSettings {
            shape,
            limits: ProfileLimits {
                velocity_per_s: 0.05,
                acceleration_per_s2: 0.5,
                jerk_per_s3: 20.0,
            },
            corners,
            dwell_s: 0.0,
            tangent_tolerance_rad: 1e-3,
        }
    }

    /// Exact stop on the square: the tool rests at every corner (zero velocity at the
    /// end of each move), each move ends exactly at its corner, the whole path ends
    /// exactly at the programmed end point, and every commanded point lies on the
    /// programmed square (contour distance of the reference itself below 1e-15 m).
    #[test]
    fn exact_stop_rests_at_corners_and_ends_exactly() {
        for shape in [ProfileShape::Trapezoidal, ProfileShape::SCurve] {
            let mut p =
                CartesianPath::plan(map(), square(), settings(shape, Corners::ExactStop)).unwrap();
            assert_eq!(p.moves(), 4);
            let corners = [[0.3, -0.05], [0.3, 0.05], [0.2, 0.05], [0.2, -0.05]];
            for (k, c) in corners.iter().enumerate() {
                let (_, end) = p.move_span_s(k);
                let (st, _) = p.tool_state(end);
                assert_eq!(st.p_m, *c, "{shape:?} corner {k}");
                assert_eq!(st.v_m_s, [0.0, 0.0]);
            }
            let mut out = RefSample::default();
            let end = p.motion_end_s();
            p.sample(end + 1.0, &mut out).unwrap();
            assert_eq!(out.tool_m, [0.2, -0.05]);
            assert_eq!(out.segment, 3);
            let g = p.tool_path().unwrap();
            let n = (end / 1e-3) as usize;
            for k in 0..=n {
                p.sample(k as f64 * 1e-3, &mut out).unwrap();
                assert!(g.contour_error_m(out.tool_m, out.segment) < 1e-15);
            }
        }
    }

    /// Tool velocity and acceleration through the inverse kinematics: the joint
    /// velocities and accelerations are the derivatives of the joint positions
    /// (central differences), everywhere on a blended S-curve square.
    #[test]
    fn joint_derivatives_consistent() {
        let mut p = CartesianPath::plan(
            map(),
            square(),
            settings(ProfileShape::SCurve, Corners::Blend),
        )
        .unwrap();
        let h = 1e-6;
        let mut a = RefSample::default();
        let mut b = RefSample::default();
        let mut m = RefSample::default();
        for k in 0..400 {
            let t = 0.0123 + k as f64 * p.motion_end_s() / 400.0;
            p.sample(t - h, &mut a).unwrap();
            p.sample(t + h, &mut b).unwrap();
            p.sample(t, &mut m).unwrap();
            for j in 0..2 {
                let v = (b.setpoint.pos_rad[j] - a.setpoint.pos_rad[j]) / (2.0 * h);
                let acc = (b.setpoint.vel_rad_s[j] - a.setpoint.vel_rad_s[j]) / (2.0 * h);
                assert!((v - m.setpoint.vel_rad_s[j]).abs() < 1e-6, "v t={t} j={j}");
                assert!(
                    (acc - m.setpoint.acc_rad_s2[j]).abs() < 1e-4,
                    "a t={t} j={j}"
                );
            }
        }
    }

    /// Blended corners with the S-curve: position, velocity and acceleration of the tool
    /// are continuous everywhere, in particular at the segment joins and through the
    /// blends (the change over 10 us is bounded by the limits times the step); the
    /// velocity and acceleration vectors never exceed the limits, jerk is bounded by
    /// the jerk limit; the tool never stops until the end, where it arrives exactly.
    #[test]
    fn blend_continuous_and_within_limits() {
        let st = settings(ProfileShape::SCurve, Corners::Blend);
        let p = CartesianPath::plan(map(), square(), st).unwrap();
        let (v, a, j) = (0.05, 0.5, 20.0);
        let h = 1e-5;
        let end = p.motion_end_s();
        let n = (end / h) as usize;
        let (mut last, _) = p.tool_state(0.0);
        let mut joins = 0;
        let mut last_seg = 0;
        for k in 1..=n {
            let t = k as f64 * h;
            let (s, seg) = p.tool_state(t);
            if seg != last_seg {
                joins += 1;
                last_seg = seg;
            }
            assert!(
                norm(s.v_m_s) <= v * (1.0 + 1e-9),
                "speed at {t}: {}",
                norm(s.v_m_s)
            );
            assert!(
                norm(s.a_m_s2) <= a * (1.0 + 1e-9),
                "acc at {t}: {}",
                norm(s.a_m_s2)
            );
            assert!(dist(s.p_m, last.p_m) <= v * h * (1.0 + 1e-9));
            assert!(dist(s.v_m_s, last.v_m_s) <= a * h * (1.0 + 1e-9));
            assert!(
                dist(s.a_m_s2, last.a_m_s2) <= j * h * (1.0 + 1e-6),
                "jerk at {t}"
            );
            if t > 0.01 && t < end - 0.01 {
                assert!(norm(s.v_m_s) > 0.0, "stopped at {t}");
            }
            last = s;
        }
        assert_eq!(joins, 3);
        assert_eq!(p.tool_state(end).0.p_m, [0.2, -0.05]);
    }

    /// The commanded path of a blended square holds every commanded point: the contour
    /// distance of the reference itself is below 1e-9 m (the blend curves fit the
    /// blended motion), and the arc length along it grows with time.
    #[test]
    fn blend_geometry_holds_the_reference() {
        for shape in [ProfileShape::Trapezoidal, ProfileShape::SCurve] {
            let mut p =
                CartesianPath::plan(map(), square(), settings(shape, Corners::Blend)).unwrap();
            let g = p.tool_path().unwrap();
            let mut out = RefSample::default();
            let mut last_along = -1.0;
            let n = (p.motion_end_s() / 1e-3) as usize;
            for k in 0..=n {
                p.sample(k as f64 * 1e-3, &mut out).unwrap();
                let loc = g.locate(out.tool_m, out.segment);
                assert!(
                    loc.contour_m < 1e-9,
                    "{shape:?} t={}: {}",
                    k as f64 * 1e-3,
                    loc.contour_m
                );
                assert!(loc.along_m >= last_along - 1e-9);
                last_along = loc.along_m;
            }
            p.sample(p.motion_end_s(), &mut out).unwrap();
            let loc = g.locate(out.tool_m, out.segment);
            assert!((loc.along_m - g.length_m()).abs() < 1e-12);
        }
    }

    /// The rounded square is one move (tangent joins): it never stops between start and
    /// end, cruises at the speed the arcs allow (`sqrt(a r)` below the limit), keeps
    /// the centripetal acceleration within the limit, and ends exactly.
    #[test]
    fn tangent_joins_do_not_stop() {
        let mut st = settings(ProfileShape::SCurve, Corners::ExactStop);
        st.limits.acceleration_per_s2 = 0.1;
        let p = CartesianPath::plan(map(), rounded_square(), st).unwrap();
        assert_eq!(p.moves(), 1);
        let cruise = (0.1f64 * 0.01).sqrt();
        let end = p.motion_end_s();
        let mut peak: f64 = 0.0;
        for k in 1..2000 {
            let t = end * k as f64 / 2000.0;
            let (s, _) = p.tool_state(t);
            assert!(norm(s.v_m_s) > 0.0);
            assert!(norm(s.a_m_s2) <= 0.1 * (1.0 + 1e-9) * 2f64.sqrt());
            peak = peak.max(norm(s.v_m_s));
        }
        assert!((peak - cruise).abs() < 1e-12);
        let programmed_end = rounded_square()[7].prim.to_m();
        assert_eq!(p.tool_state(end).0.p_m, programmed_end);
    }

    /// A segment outside the arm's reach (0.04..0.40 m) is refused by planning, naming
    /// the segment.
    #[test]
    fn unreachable_segment_named() {
        let segs = vec![
            line([0.25, 0.0], [0.35, 0.0]),
            line([0.35, 0.0], [0.45, 0.0]),
        ];
        let e = CartesianPath::plan(
            map(),
            segs,
            settings(ProfileShape::Trapezoidal, Corners::Blend),
        )
        .unwrap_err();
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].segment, Some(1));
        assert!(e[0].problem.contains("reachable"), "{}", e[0].problem);
    }
}
