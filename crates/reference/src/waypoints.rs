//! Waypoint files: points in joint or Cartesian coordinates, time-stamped or traversed
//! at a feed rate, interpolated by a cubic or quintic spline (continuous acceleration).
//!
//! ## The CSV schema
//! A header line names the columns, units in the names; then one row per waypoint:
//!
//! | columns | meaning |
//! |---|---|
//! | `t_s` or `t_ms` | time stamp (optional; strictly increasing, `>= 0`) |
//! | `x_m, y_m` or `x_mm, y_mm` | a Cartesian tool point in the arm's base frame |
//! | `q1_rad, q2_rad` or `q1_deg, q2_deg` | joint angles |
//!
//! Exactly one of the coordinate pairs. With a time column the spline runs in time
//! (clamped at rest at both ends: zero velocity, and for the quintic zero acceleration);
//! the tool holds the first point before the first stamp and the last point after the
//! last. Without one the spline runs in the chord length between the points (its end
//! tangents along the first and last chord) and is traversed from rest to rest by one
//! profile at the feed rate of the spec (`m/s` for Cartesian points, `rad/s` of
//! joint-space chord for joint points).

use std::sync::Arc;

use servolab_loop::reference::{RefSample, Reference, ReferenceError, SegmentOrigin, ToolPath};

use crate::csv::{CsvError, Table};
use crate::geometry::{Curve, PathGeometry, Shape, dist, norm, scale, sub};
use crate::kinematics::{ArmMap, JointState, ToolState, write_joint};
use crate::poly::Piecewise;
use crate::profile::{Profile, ProfileLimits, ProfileShape};
use crate::spline::{SplineOrder, interpolate};

/// Whether waypoints are tool points or joint angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Space {
    /// Cartesian tool points, m.
    Cartesian,
    /// Joint angles, rad.
    Joint,
}

/// Waypoints read from a file (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointTable {
    /// Coordinate space.
    pub space: Space,
    /// Time stamps, s (`None`: feed-rate file).
    pub times_s: Option<Vec<f64>>,
    /// Points (m or rad).
    pub points: Vec<[f64; 2]>,
    /// File line of each point.
    pub lines: Vec<u32>,
}

/// Read waypoints from a parsed CSV table; errors name the line (and the column).
pub fn read_table(t: &Table) -> Result<WaypointTable, Vec<CsvError>> {
    let hdr = Some(t.header_line);
    let err = |line: Option<u32>, p: String| vec![CsvError { line, problem: p }];
    let mut used = Vec::new();
    let time = match (t.column("t_s"), t.column("t_ms")) {
        (Some(_), Some(_)) => return Err(err(hdr, "both `t_s` and `t_ms` given".into())),
        (Some(i), None) => Some((i, 1.0)),
        (None, Some(i)) => Some((i, 1e-3)),
        (None, None) => None,
    };
    let pair = |a: &str, b: &str| t.column(a).zip(t.column(b));
    let cands = [
        (Space::Cartesian, pair("x_m", "y_m"), 1.0, "x_m,y_m"),
        (Space::Cartesian, pair("x_mm", "y_mm"), 1e-3, "x_mm,y_mm"),
        (Space::Joint, pair("q1_rad", "q2_rad"), 1.0, "q1_rad,q2_rad"),
        (
            Space::Joint,
            pair("q1_deg", "q2_deg"),
            std::f64::consts::PI / 180.0,
            "q1_deg,q2_deg",
        ),
    ];
    let found: Vec<_> = cands.iter().filter(|c| c.1.is_some()).collect();
    if found.len() != 1 {
        return Err(err(
            hdr,
            format!(
                "the header `{}` must name exactly one coordinate pair of x_m,y_m / x_mm,y_mm / q1_rad,q2_rad / q1_deg,q2_deg (and optionally t_s or t_ms)",
                t.columns.join(",")
            ),
        ));
    }
    let (space, Some((ia, ib)), k, _) = *found[0] else {
        return Err(err(hdr, "no coordinate columns".into()));
    };
    used.extend([ia, ib]);
    if let Some((i, _)) = time {
        used.push(i);
    }
    for (i, c) in t.columns.iter().enumerate() {
        if !used.contains(&i) {
            return Err(err(hdr, format!("unknown column `{c}`")));
        }
    }
    let mut errors = Vec::new();
    let mut times = time.map(|_| Vec::with_capacity(t.rows.len()));
    let mut points = Vec::with_capacity(t.rows.len());
    let mut lines = Vec::with_capacity(t.rows.len());
    for (line, row) in &t.rows {
        if let (Some(ts), Some((i, kt))) = (&mut times, time) {
            let v = row[i] * kt;
            if v < 0.0 {
                errors.push(CsvError {
                    line: Some(*line),
                    problem: format!("time stamp {v} s is negative"),
                });
            }
            if let Some(&last) = ts.last()
                && v <= last
            {
                errors.push(CsvError {
                    line: Some(*line),
                    problem: format!(
                        "time stamp {v} s is not after the previous one ({last} s): time stamps must increase"
                    ),
                });
            }
            ts.push(v);
        }
        points.push([row[ia] * k, row[ib] * k]);
        lines.push(*line);
    }
    if points.len() < 2 {
        errors.push(CsvError {
            line: lines.first().copied(),
            problem: format!("needs at least two waypoints, got {}", points.len()),
        });
    }
    if errors.is_empty() {
        Ok(WaypointTable {
            space,
            times_s: times,
            points,
            lines,
        })
    } else {
        Err(errors)
    }
}

/// How a feed-rate file is traversed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedLaw {
    /// Profile shape along the chord-length parameter.
    pub shape: ProfileShape,
    /// Feed (speed), acceleration and jerk limits along the path (m or rad per s...).
    pub limits: ProfileLimits,
}

/// Waypoints interpolated by splines: a [`Reference`] for the arm.
#[derive(Debug, Clone)]
pub struct WaypointPath {
    map: ArmMap,
    space: Space,
    x: Piecewise,
    y: Piecewise,
    law: Option<Profile>,
    motion_end_s: f64,
    origins: Vec<SegmentOrigin>,
    geometry: Arc<PathGeometry>,
    hint: usize,
}

/// Hermite pieces per interval of a joint-space file's tool path.
const FIT_SUB: usize = 16;

impl WaypointPath {
    /// Interpolate `table` by `order`; a feed-rate file needs `feed`. `origin(i)` names
    /// the interval from point `i` to `i + 1`. Errors name the line.
    pub fn new(
        map: ArmMap,
        table: &WaypointTable,
        order: SplineOrder,
        feed: Option<FeedLaw>,
        origin: impl Fn(usize) -> SegmentOrigin,
    ) -> Result<Self, Vec<CsvError>> {
        let pts = &table.points;
        let n = pts.len();
        let xs: Vec<f64> = pts.iter().map(|p| p[0]).collect();
        let ys: Vec<f64> = pts.iter().map(|p| p[1]).collect();
        let line = |i: usize| Some(table.lines[i]);
        let fail = |l: Option<u32>, p: String| {
            vec![CsvError {
                line: l,
                problem: p,
            }]
        };
        if table.space == Space::Cartesian {
            let (rmin, rmax) = map.arm.reach_m();
            for (i, p) in pts.iter().enumerate() {
                let r = norm(*p);
                if r > rmax || r < rmin {
                    return Err(fail(
                        line(i),
                        format!(
                            "the point {p:?} m is {r:.6} m from the base, outside the reach {rmin:.6}..{rmax:.6} m"
                        ),
                    ));
                }
            }
        }
        let (knots, law, start, end) = match (&table.times_s, feed) {
            (Some(ts), _) => (ts.clone(), None, [(0.0, 0.0); 2], [(0.0, 0.0); 2]),
            (None, None) => {
                return Err(fail(
                    Some(table.lines[0].saturating_sub(1).max(1)),
                    "the file has no time column, so the spec must give a feed rate".into(),
                ));
            }
            (None, Some(f)) => {
                let mut u = vec![0.0; n];
                for i in 1..n {
                    let c = dist(pts[i], pts[i - 1]);
                    if c == 0.0 {
                        return Err(fail(
                            line(i),
                            "repeats the previous point: a feed-rate file needs distinct consecutive points".into(),
                        ));
                    }
                    u[i] = u[i - 1] + c;
                }
                let d0 = scale(sub(pts[1], pts[0]), 1.0 / u[1]);
                let dn = scale(sub(pts[n - 1], pts[n - 2]), 1.0 / (u[n - 1] - u[n - 2]));
                let total = u[n - 1];
                (
                    u,
                    Some((f, total)),
                    [(d0[0], 0.0), (d0[1], 0.0)],
                    [(dn[0], 0.0), (dn[1], 0.0)],
                )
            }
        };
        let sx = interpolate(order, &knots, &xs, start[0], end[0]);
        let sy = interpolate(order, &knots, &ys, start[1], end[1]);
        let (Some(x), Some(y)) = (sx, sy) else {
            return Err(fail(
                None,
                "the spline through the waypoints could not be solved".into(),
            ));
        };
        let law = match law {
            None => None,
            Some((f, total)) => {
                // the tool's speed is |P'(u)| u': hold its largest value to the feed
                let mut smax: f64 = 1.0;
                for i in 0..n - 1 {
                    let h = knots[i + 1] - knots[i];
                    for k in 0..=16 {
                        let tau = h * k as f64 / 16.0;
                        let v = [x.pieces()[i].d1(tau), y.pieces()[i].d1(tau)];
                        smax = smax.max(norm(v));
                    }
                }
                let lim = ProfileLimits {
                    velocity_per_s: f.limits.velocity_per_s / smax,
                    acceleration_per_s2: f.limits.acceleration_per_s2 / smax,
                    jerk_per_s3: f.limits.jerk_per_s3 / smax,
                };
                Some(Profile::plan(total, f.shape, lim).map_err(|e| {
                    fail(
                        None,
                        format!("{} of the feed profile: {}", e.field, e.problem),
                    )
                })?)
            }
        };
        let motion_end_s = match &law {
            Some(p) => p.duration_s(),
            None => knots[n - 1],
        };
        let mut w = WaypointPath {
            map,
            space: table.space,
            x,
            y,
            law,
            motion_end_s,
            origins: (0..n - 1).map(origin).collect(),
            geometry: Arc::new(PathGeometry::new(1, Vec::new())),
            hint: 0,
        };
        w.geometry = Arc::new(w.build_geometry());
        Ok(w)
    }

    /// The spline's point and its first two derivatives in time at `t_s`, and the
    /// interval.
    #[inline]
    fn state(&self, t_s: f64, hint: &mut usize) -> ([[f64; 2]; 3], usize) {
        let (u, ud, udd) = match &self.law {
            None => (t_s, 1.0, 0.0),
            Some(p) => {
                let q = p.eval(t_s);
                (q.pos, q.vel, q.acc)
            }
        };
        let mut h = *hint;
        let px = self.x.eval(u, &mut h);
        let py = self.y.eval(u, &mut h);
        *hint = h;
        let d1 = [px.d1 * ud, py.d1 * ud];
        let d2 = [px.d2 * ud * ud + px.d1 * udd, py.d2 * ud * ud + py.d1 * udd];
        ([[px.f, py.f], d1, d2], h)
    }

    fn build_geometry(&self) -> PathGeometry {
        let knots = self.x.knots();
        let n = knots.len() - 1;
        let mut pieces = Vec::new();
        for i in 0..n {
            let h = knots[i + 1] - knots[i];
            match self.space {
                Space::Cartesian => {
                    let cx = self.x.pieces()[i].rescaled(h);
                    let cy = self.y.pieces()[i].rescaled(h);
                    pieces.push((i as u32, Shape::Curve(Box::new(Curve::new(cx, cy)))));
                }
                Space::Joint => {
                    let hs = h / FIT_SUB as f64;
                    let at = |tau: f64| {
                        let (px, py) = (self.x.pieces()[i].eval(tau), self.y.pieces()[i].eval(tau));
                        let js = JointState {
                            q_rad: [px.f, py.f],
                            qd_rad_s: [px.d1, py.d1],
                            qdd_rad_s2: [px.d2, py.d2],
                        };
                        let ts = self.map.to_tool(&js);
                        [ts.p_m, scale(ts.v_m_s, hs), scale(ts.a_m_s2, hs * hs)]
                    };
                    for k in 0..FIT_SUB {
                        let a = k as f64 * hs;
                        let b = if k + 1 == FIT_SUB {
                            h
                        } else {
                            (k + 1) as f64 * hs
                        };
                        pieces.push((
                            i as u32,
                            Shape::Curve(Box::new(Curve::hermite(at(a), at(b)))),
                        ));
                    }
                }
            }
        }
        PathGeometry::new(n as u32, pieces)
    }
}

impl Reference for WaypointPath {
    fn axes(&self) -> usize {
        2
    }

    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        let mut hint = self.hint;
        let ([p, d1, d2], seg) = self.state(t_s.max(0.0), &mut hint);
        self.hint = hint;
        match self.space {
            Space::Cartesian => {
                let ts = ToolState {
                    p_m: p,
                    v_m_s: d1,
                    a_m_s2: d2,
                };
                self.map.write_tool(t_s, &ts, seg as u32, out)
            }
            Space::Joint => {
                let js = JointState {
                    q_rad: p,
                    qd_rad_s: d1,
                    qdd_rad_s2: d2,
                };
                out.tool_m = self.map.arm.forward_kinematics(p);
                out.segment = seg as u32;
                write_joint(t_s, &js, out)
            }
        }
    }

    fn motion_end_s(&self) -> f64 {
        self.motion_end_s
    }

    fn tool_path(&self) -> Option<Arc<dyn ToolPath>> {
        Some(self.geometry.clone())
    }

    fn segments(&self) -> u32 {
        self.origins.len() as u32
    }

    fn segment_origin(&self, segment: u32) -> Option<SegmentOrigin> {
        self.origins.get(segment as usize).cloned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csv::parse;
    use servolab_plant::{ArmParams, Elbow};

    fn map() -> ArmMap {
        ArmMap {
            arm: ArmParams::paper(),
            elbow: Elbow::Down,
        }
    }

    const CART: &str = "t_s,x_mm,y_mm\n0,250,0\n0.5,270,20\n1.2,250,40\n1.5,230,20\n2.5,250,0\n";

    fn build(text: &str, order: SplineOrder, feed: Option<FeedLaw>) -> WaypointPath {
        let t = read_table(&parse(text).unwrap()).unwrap();
        WaypointPath::new(map(), &t, order, feed, |_| SegmentOrigin::default()).unwrap()
    }

    /// A time-stamped spline passes through every waypoint at its time stamp, and its
    /// tool position, velocity and acceleration are continuous at every waypoint (the
    /// segment joins): the jump across a join over 2 ns is below 1e-6 of the scale.
    #[test]
    fn timestamped_passes_waypoints_with_continuous_acceleration() {
        for order in [SplineOrder::Cubic, SplineOrder::Quintic] {
            let w = build(CART, order, None);
            let ts = [0.0, 0.5, 1.2, 1.5, 2.5];
            let pts = [
                [0.25, 0.0],
                [0.27, 0.02],
                [0.25, 0.04],
                [0.23, 0.02],
                [0.25, 0.0],
            ];
            let mut hint = 0;
            for (t, p) in ts.iter().zip(pts) {
                let ([q, _, _], _) = w.state(*t, &mut hint);
                assert!(dist(q, p) < 1e-15, "{order:?} {t}");
            }
            for &t in &ts[1..4] {
                let e = 1e-9;
                let (a, sa) = w.state(t - e, &mut hint);
                let (b, sb) = w.state(t + e, &mut hint);
                assert_eq!(sa + 1, sb, "the join at {t} changes segment");
                assert!(dist(a[0], b[0]) < 1e-9);
                assert!(dist(a[1], b[1]) < 1e-6 * 0.1, "v at {t}");
                assert!(
                    dist(a[2], b[2]) < 1e-6,
                    "{order:?} a at {t}: {:?} {:?}",
                    a[2],
                    b[2]
                );
            }
            // at rest at both ends, exactly at the last point after the end
            let ([_, v0, _], _) = w.state(0.0, &mut hint);
            assert_eq!(v0, [0.0, 0.0]);
            let ([p, v, a], _) = w.state(3.0, &mut hint);
            assert_eq!((p, v, a), ([0.25, 0.0], [0.0, 0.0], [0.0, 0.0]));
        }
    }

    /// A feed-rate file is traversed from rest to rest within the feed (the tool's speed
    /// never exceeds it), ends exactly at the last point, and the commanded tool point
    /// lies on the commanded path.
    #[test]
    fn feed_rate_within_feed_and_on_path() {
        let text = "x_m,y_m\n0.25,0\n0.27,0.02\n0.25,0.04\n0.23,0.02\n";
        let feed = FeedLaw {
            shape: ProfileShape::SCurve,
            limits: ProfileLimits {
                velocity_per_s: 0.02,
                acceleration_per_s2: 0.2,
                jerk_per_s3: 5.0,
            },
        };
        let mut w = build(text, SplineOrder::Quintic, Some(feed));
        let g = w.tool_path().unwrap();
        let mut out = RefSample::default();
        let mut hint = 0;
        let end = w.motion_end_s();
        for k in 0..=1000 {
            let t = end * k as f64 / 1000.0;
            let ([_, v, _], _) = w.state(t, &mut hint);
            assert!(norm(v) <= 0.02 * (1.0 + 1e-12));
            w.sample(t, &mut out).unwrap();
            let c = g.contour_error_m(out.tool_m, out.segment);
            assert!(c < 1e-12, "t={t} seg={} {c}", out.segment);
        }
        let ([p, _, _], _) = w.state(end, &mut hint);
        assert_eq!(p, [0.23, 0.02]);
    }

    /// Joint-space files: the joint angles pass through the waypoints (degrees converted)
    /// and the tool path holds the forward kinematics of the reference.
    #[test]
    fn joint_file_in_degrees() {
        let text = "t_ms,q1_deg,q2_deg\n0,0,60\n400,20,70\n1000,-10,90\n";
        let mut w = build(text, SplineOrder::Cubic, None);
        let mut out = RefSample::default();
        w.sample(0.4, &mut out).unwrap();
        assert!((out.setpoint.pos_rad[0] - 20f64.to_radians()).abs() < 1e-15);
        assert!((out.setpoint.pos_rad[1] - 70f64.to_radians()).abs() < 1e-15);
        let g = w.tool_path().unwrap();
        for k in 0..=500 {
            w.sample(k as f64 * 2e-3, &mut out).unwrap();
            let c = g.contour_error_m(out.tool_m, out.segment);
            assert!(c < 1e-9, "k={k} seg={} {c}", out.segment);
        }
    }

    /// Non-monotonic time stamps, unknown columns, two coordinate pairs and a single
    /// point are errors naming the line.
    #[test]
    fn bad_files_name_the_line() {
        let e = read_table(&parse("t_s,x_m,y_m\n0,0.25,0\n0.5,0.26,0\n0.5,0.27,0\n").unwrap())
            .unwrap_err();
        assert_eq!(e[0].line, Some(4));
        assert!(e[0].problem.contains("increase"));
        let e =
            read_table(&parse("t_s,x_m,y_m,z_m\n0,0.25,0,0\n1,0.26,0,0\n").unwrap()).unwrap_err();
        assert!(e[0].problem.contains("z_m") && e[0].line == Some(1));
        let e =
            read_table(&parse("x_m,y_m,q1_rad,q2_rad\n0,0,0,0\n1,1,1,1\n").unwrap()).unwrap_err();
        assert_eq!(e[0].line, Some(1));
        let e = read_table(&parse("# a\nx_m,y_m\n0.25,0\n").unwrap()).unwrap_err();
        assert_eq!(e[0].line, Some(3));
    }
}
