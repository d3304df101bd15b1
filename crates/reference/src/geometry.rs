//! Tool-path geometry: lines and circular arcs (exact), polynomial curves (splines,
//! blends, the tool image of joint moves), and [`PathGeometry`], the commanded path of a
//! reference as a [`ToolPath`] (contour distance and arc length along the path).
//!
//! ## Contour distance and arc length
//! The contour error of a tool point `p` is the distance from `p` to the nearest point of
//! the commanded path: in closed form for lines (the clamped orthogonal projection) and
//! arcs (`| |p - c| - r |` inside the arc's angular range, else the nearer end point);
//! for polynomial curves the nearest point is found by sampling and safeguarded Newton
//! steps on `(c(u) - p) . c'(u) = 0`. `along_m` is the arc length from the start of the
//! path to that nearest point (5-point Gauss-Legendre on the curves), so that the lag is
//! the difference of two `along_m`.
//!
//! The search is local: it starts at the segment the reference reports active (the
//! `hint`), whose distance `d0` bounds the answer, and scans neighbouring segments
//! whose arc-length range lies within `1.5 d0` of it (at least the two neighbours, at
//! most 256 on each side), skipping every piece whose bounding circle is farther than the
//! best distance so far. A path that comes back near itself (a star's crossing) is so
//! measured against the part being traversed, not against a far part that happens to
//! lie close.

use servolab_loop::reference::{PathLocation, ToolPath};

use crate::poly::Poly5;

pub(crate) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
pub(crate) fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}
pub(crate) fn scale(a: [f64; 2], k: f64) -> [f64; 2] {
    [a[0] * k, a[1] * k]
}
pub(crate) fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
pub(crate) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}
pub(crate) fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}
pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    norm(sub(a, b))
}

/// A point of a primitive: position, unit tangent and curvature vector `dT/ds`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PrimPoint {
    /// Position, m.
    pub p_m: [f64; 2],
    /// Unit tangent in the direction of travel.
    pub tangent: [f64; 2],
    /// Curvature vector `dT/ds` (towards the centre of an arc, length `1/r`), 1/m.
    pub curvature_per_m: [f64; 2],
}

/// A straight line from `from_m` to `to_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Start, m.
    pub from_m: [f64; 2],
    /// End, m.
    pub to_m: [f64; 2],
    dir: [f64; 2],
    len: f64,
}

impl Line {
    /// The line between two distinct finite points; `None` if they coincide.
    pub fn new(from_m: [f64; 2], to_m: [f64; 2]) -> Option<Self> {
        let d = sub(to_m, from_m);
        let len = norm(d);
        (len > 0.0 && len.is_finite()).then(|| Line {
            from_m,
            to_m,
            dir: scale(d, 1.0 / len),
            len,
        })
    }

    /// The point at arc length `s` (the end points exactly at `0` and `len`).
    #[inline]
    pub fn eval(&self, s: f64) -> PrimPoint {
        let p_m = if s <= 0.0 {
            self.from_m
        } else if s >= self.len {
            self.to_m
        } else {
            add(self.from_m, scale(self.dir, s))
        };
        PrimPoint {
            p_m,
            tangent: self.dir,
            curvature_per_m: [0.0; 2],
        }
    }

    /// Distance from `p` and arc length of the nearest point.
    #[inline]
    pub fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        let u = dot(sub(p, self.from_m), self.dir).clamp(0.0, self.len);
        (dist(p, add(self.from_m, scale(self.dir, u))), u)
    }
}

/// A circular arc of `sweep_rad` (positive counter-clockwise) around `centre_m`, from
/// `from_m` to `to_m`; `|sweep_rad| >= 2 pi` is a full circle (or more turns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arc {
    /// Centre, m.
    pub centre_m: [f64; 2],
    /// Radius, m.
    pub radius_m: f64,
    /// Angle of the start point seen from the centre, rad.
    pub start_angle_rad: f64,
    /// Signed angle swept, rad (counter-clockwise positive).
    pub sweep_rad: f64,
    /// Start, m.
    pub from_m: [f64; 2],
    /// End, m.
    pub to_m: [f64; 2],
}

/// Why an arc cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub struct ArcError(pub String);

impl Arc {
    fn with_centre(from_m: [f64; 2], to_m: [f64; 2], centre_m: [f64; 2], ccw: bool) -> Self {
        let r = dist(from_m, centre_m);
        let d0 = sub(from_m, centre_m);
        let d1 = sub(to_m, centre_m);
        let a0 = d0[1].atan2(d0[0]);
        let a1 = d1[1].atan2(d1[0]);
        let tau = std::f64::consts::TAU;
        let mut sweep = if ccw {
            (a1 - a0).rem_euclid(tau)
        } else {
            -(a0 - a1).rem_euclid(tau)
        };
        if from_m == to_m || sweep == 0.0 {
            sweep = if ccw { tau } else { -tau };
        }
        Arc {
            centre_m,
            radius_m: r,
            start_angle_rad: a0,
            sweep_rad: sweep,
            from_m,
            to_m,
        }
    }

    /// The arc from `from_m` to `to_m` around `centre_m` (centre form), counter-clockwise
    /// if `ccw`. The end point must lie on the circle through the start within
    /// `tolerance_m`; the centre is then moved onto the chord's perpendicular bisector
    /// (by at most that much) so that both end points lie exactly on the arc. Equal end
    /// points give a full circle.
    pub fn from_centre(
        from_m: [f64; 2],
        to_m: [f64; 2],
        centre_m: [f64; 2],
        ccw: bool,
        tolerance_m: f64,
    ) -> Result<Self, ArcError> {
        let r0 = dist(from_m, centre_m);
        let r1 = dist(to_m, centre_m);
        if !(r0 > 0.0 && r0.is_finite() && r1.is_finite()) {
            return Err(ArcError(format!(
                "the centre {centre_m:?} m coincides with the start point (radius 0)"
            )));
        }
        if (r0 - r1).abs() > tolerance_m {
            return Err(ArcError(format!(
                "the end point is {:.3e} m from the centre but the start is {:.3e} m (they differ by more than {tolerance_m:e} m)",
                r1, r0
            )));
        }
        let centre = if from_m == to_m {
            centre_m
        } else {
            let mid = scale(add(from_m, to_m), 0.5);
            let chord = sub(to_m, from_m);
            let n = scale([-chord[1], chord[0]], 1.0 / norm(chord));
            add(mid, scale(n, dot(sub(centre_m, mid), n)))
        };
        Ok(Arc::with_centre(from_m, to_m, centre, ccw))
    }

    /// The arc of radius `|radius_m|` from `from_m` to `to_m` (radius form, as G-code's
    /// `R`): `radius_m > 0` takes the arc of at most half a turn, `< 0` the longer one.
    pub fn from_radius(
        from_m: [f64; 2],
        to_m: [f64; 2],
        radius_m: f64,
        ccw: bool,
        tolerance_m: f64,
    ) -> Result<Self, ArcError> {
        let chord = sub(to_m, from_m);
        let c = norm(chord);
        let r = radius_m.abs();
        if !(r > 0.0 && r.is_finite()) {
            return Err(ArcError(format!(
                "radius {radius_m} m must be finite and non-zero"
            )));
        }
        if c == 0.0 {
            return Err(ArcError(
                "the radius form cannot give a full circle (end point equals the start); give the centre"
                    .into(),
            ));
        }
        if c > 2.0 * r + tolerance_m {
            return Err(ArcError(format!(
                "the end point is {c:.3e} m from the start, more than the diameter {:.3e} m",
                2.0 * r
            )));
        }
        let h = (r * r - 0.25 * c * c).max(0.0).sqrt();
        let left = [-chord[1] / c, chord[0] / c];
        // travelling counter-clockwise, the centre of the shorter arc lies to the left
        let side = if ccw == (radius_m > 0.0) { 1.0 } else { -1.0 };
        let centre = add(scale(add(from_m, to_m), 0.5), scale(left, side * h));
        Ok(Arc::with_centre(from_m, to_m, centre, ccw))
    }

    /// A full circle (times `revolutions`) starting and ending at `from_m`.
    pub fn circle(
        from_m: [f64; 2],
        centre_m: [f64; 2],
        ccw: bool,
        revolutions: f64,
    ) -> Result<Self, ArcError> {
        let r = dist(from_m, centre_m);
        if !(r > 0.0 && r.is_finite()) {
            return Err(ArcError(
                "the centre coincides with the start point (radius 0)".into(),
            ));
        }
        if !(revolutions > 0.0 && revolutions.is_finite()) {
            return Err(ArcError(format!(
                "revolutions must be > 0, got {revolutions}"
            )));
        }
        let d0 = sub(from_m, centre_m);
        let a0 = d0[1].atan2(d0[0]);
        let sweep = std::f64::consts::TAU * revolutions * if ccw { 1.0 } else { -1.0 };
        let mut arc = Arc {
            centre_m,
            radius_m: r,
            start_angle_rad: a0,
            sweep_rad: sweep,
            from_m,
            to_m: from_m,
        };
        if revolutions.fract() != 0.0 {
            arc.to_m = arc.point_at_angle(a0 + sweep);
        }
        Ok(arc)
    }

    fn point_at_angle(&self, a: f64) -> [f64; 2] {
        let (s, c) = a.sin_cos();
        [
            self.centre_m[0] + self.radius_m * c,
            self.centre_m[1] + self.radius_m * s,
        ]
    }

    /// Arc length, m.
    pub fn length_m(&self) -> f64 {
        self.radius_m * self.sweep_rad.abs()
    }

    /// The point at arc length `s` (the end points exactly at `0` and the length).
    #[inline]
    pub fn eval(&self, s: f64) -> PrimPoint {
        let sg = self.sweep_rad.signum();
        let len = self.length_m();
        let s = s.clamp(0.0, len);
        let a = self.start_angle_rad + sg * s / self.radius_m;
        let (sn, cs) = a.sin_cos();
        let p_m = if s == 0.0 {
            self.from_m
        } else if s == len {
            self.to_m
        } else {
            [
                self.centre_m[0] + self.radius_m * cs,
                self.centre_m[1] + self.radius_m * sn,
            ]
        };
        PrimPoint {
            p_m,
            tangent: [-sg * sn, sg * cs],
            curvature_per_m: [-cs / self.radius_m, -sn / self.radius_m],
        }
    }

    /// Distance from `p` and arc length of the nearest point (on the first turn of a
    /// full circle).
    #[inline]
    pub fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        let d = sub(p, self.centre_m);
        let rho = norm(d);
        if rho == 0.0 {
            return (self.radius_m, 0.0);
        }
        let tau = std::f64::consts::TAU;
        let sg = self.sweep_rad.signum();
        let delta = (sg * (d[1].atan2(d[0]) - self.start_angle_rad)).rem_euclid(tau);
        if delta <= self.sweep_rad.abs() {
            ((rho - self.radius_m).abs(), delta * self.radius_m)
        } else {
            let (d0, d1) = (dist(p, self.from_m), dist(p, self.to_m));
            if d0 <= d1 {
                (d0, 0.0)
            } else {
                (d1, self.length_m())
            }
        }
    }

    /// Whether the point `q` of the arc's circle lies within the arc's angular range.
    fn contains(&self, q: [f64; 2]) -> bool {
        let d = sub(q, self.centre_m);
        let sg = self.sweep_rad.signum();
        let delta =
            (sg * (d[1].atan2(d[0]) - self.start_angle_rad)).rem_euclid(std::f64::consts::TAU);
        delta <= self.sweep_rad.abs() + 1e-12
    }

    /// The part of the arc between arc lengths `s0 < s1`.
    pub fn trimmed(&self, s0: f64, s1: f64) -> Arc {
        let sg = self.sweep_rad.signum();
        Arc {
            start_angle_rad: self.start_angle_rad + sg * s0 / self.radius_m,
            sweep_rad: sg * (s1 - s0) / self.radius_m,
            from_m: self.eval(s0).p_m,
            to_m: self.eval(s1).p_m,
            ..*self
        }
    }
}

/// A line or an arc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    /// A straight line.
    Line(Line),
    /// A circular arc or full circle.
    Arc(Arc),
}

impl Primitive {
    /// Length, m.
    pub fn length_m(&self) -> f64 {
        match self {
            Primitive::Line(l) => l.len,
            Primitive::Arc(a) => a.length_m(),
        }
    }

    /// Start point, m.
    pub fn from_m(&self) -> [f64; 2] {
        match self {
            Primitive::Line(l) => l.from_m,
            Primitive::Arc(a) => a.from_m,
        }
    }

    /// End point, m.
    pub fn to_m(&self) -> [f64; 2] {
        match self {
            Primitive::Line(l) => l.to_m,
            Primitive::Arc(a) => a.to_m,
        }
    }

    /// Point, tangent and curvature at arc length `s`.
    #[inline]
    pub fn eval(&self, s: f64) -> PrimPoint {
        match self {
            Primitive::Line(l) => l.eval(s),
            Primitive::Arc(a) => a.eval(s),
        }
    }

    /// Curvature `1/r` (0 for a line), 1/m.
    pub fn curvature_per_m(&self) -> f64 {
        match self {
            Primitive::Line(_) => 0.0,
            Primitive::Arc(a) => 1.0 / a.radius_m,
        }
    }

    /// The part between arc lengths `s0 < s1`.
    pub fn trimmed(&self, s0: f64, s1: f64) -> Primitive {
        match self {
            Primitive::Line(l) => match Line::new(l.eval(s0).p_m, l.eval(s1).p_m) {
                Some(t) => Primitive::Line(t),
                None => *self,
            },
            Primitive::Arc(a) => Primitive::Arc(a.trimmed(s0, s1)),
        }
    }

    /// Smallest and largest distance of the primitive's points from the origin (the arm's
    /// base), m: exact.
    pub fn radial_range_m(&self) -> (f64, f64) {
        match self {
            Primitive::Line(l) => {
                let (d, _) = l.nearest([0.0, 0.0]);
                (d, norm(l.from_m).max(norm(l.to_m)))
            }
            Primitive::Arc(a) => {
                let (dmin, _) = a.nearest([0.0, 0.0]);
                let rc = norm(a.centre_m);
                let ends = norm(a.from_m).max(norm(a.to_m));
                let far = if rc == 0.0 {
                    a.radius_m
                } else if a.contains(add(a.centre_m, scale(a.centre_m, a.radius_m / rc))) {
                    rc + a.radius_m
                } else {
                    ends
                };
                (dmin, far.max(ends))
            }
        }
    }
}

/// 5-point Gauss-Legendre on `[0, 1]`: nodes and weights.
const GL_X: [f64; 5] = [
    0.046_910_077_030_668_0,
    0.230_765_344_947_158_5,
    0.5,
    0.769_234_655_052_841_5,
    0.953_089_922_969_332,
];
const GL_W: [f64; 5] = [
    0.118_463_442_528_094_5,
    0.239_314_335_249_683_2,
    0.284_444_444_444_444_4,
    0.239_314_335_249_683_2,
    0.118_463_442_528_094_5,
];

/// Sub-intervals of a curve's arc-length table.
const CURVE_TABLE: usize = 8;
/// Samples of a curve's nearest-point search.
const CURVE_SAMPLES: usize = 8;

/// A plane curve `c(u) = (x(u), y(u))`, `u` in `[0, 1]`, each coordinate a quintic.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    x: Poly5,
    y: Poly5,
    cum: [f64; CURVE_TABLE + 1],
    pub(crate) bound_c: [f64; 2],
    pub(crate) bound_r: f64,
}

impl Curve {
    /// The curve of the coordinate polynomials `x(u)`, `y(u)` on `[0, 1]`.
    pub fn new(x: Poly5, y: Poly5) -> Self {
        let mut c = Curve {
            x,
            y,
            cum: [0.0; CURVE_TABLE + 1],
            bound_c: [0.0; 2],
            bound_r: 0.0,
        };
        for k in 0..CURVE_TABLE {
            let a = k as f64 / CURVE_TABLE as f64;
            let b = (k + 1) as f64 / CURVE_TABLE as f64;
            c.cum[k + 1] = c.cum[k] + c.gl(a, b);
        }
        // bounding circle: every point lies within half a sub-arc of a sample
        let n = 2 * CURVE_SAMPLES;
        let pts: Vec<[f64; 2]> = (0..=n).map(|k| c.point(k as f64 / n as f64)).collect();
        let mut centre = [0.0; 2];
        for p in &pts {
            centre = add(centre, *p);
        }
        centre = scale(centre, 1.0 / pts.len() as f64);
        let far = pts.iter().map(|p| dist(*p, centre)).fold(0.0, f64::max);
        let sub_arc = (0..n)
            .map(|k| c.gl(k as f64 / n as f64, (k + 1) as f64 / n as f64))
            .fold(0.0, f64::max);
        c.bound_c = centre;
        c.bound_r = far + 0.5 * sub_arc * (1.0 + 1e-9) + 1e-15;
        c
    }

    /// The quintic Hermite curve between two points given with their first and second
    /// derivatives with respect to the curve's parameter scaled to `[0, 1]`.
    pub fn hermite(p0: [[f64; 2]; 3], p1: [[f64; 2]; 3]) -> Self {
        let coord = |i: usize| {
            Poly5::hermite(
                p0[0][i], p0[1][i], p0[2][i], p1[0][i], p1[1][i], p1[2][i], 1.0,
            )
        };
        Curve::new(coord(0), coord(1))
    }

    #[inline]
    fn point(&self, u: f64) -> [f64; 2] {
        [self.x.value(u), self.y.value(u)]
    }

    #[inline]
    fn speed(&self, u: f64) -> f64 {
        self.x.d1(u).hypot(self.y.d1(u))
    }

    fn gl(&self, a: f64, b: f64) -> f64 {
        let h = b - a;
        let mut s = 0.0;
        for i in 0..5 {
            s += GL_W[i] * self.speed(a + h * GL_X[i]);
        }
        s * h
    }

    /// Arc length, m.
    pub fn length_m(&self) -> f64 {
        self.cum[CURVE_TABLE]
    }

    /// Arc length from `u = 0` to `u`, m.
    #[inline]
    pub fn along_m(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let k = ((u * CURVE_TABLE as f64) as usize).min(CURVE_TABLE - 1);
        self.cum[k] + self.gl(k as f64 / CURVE_TABLE as f64, u)
    }

    /// Distance from `p` to the curve and the parameter of the nearest point: the best
    /// of 9 samples, a golden-section search in the two sample intervals around it,
    /// then Newton steps on `(c(u) - p) . c'(u) = 0` kept only while they get closer.
    pub fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        let d2 = |u: f64| {
            let d = sub(self.point(u), p);
            dot(d, d)
        };
        let n = CURVE_SAMPLES;
        let mut best_u = 0.0;
        let mut best = f64::INFINITY;
        for k in 0..=n {
            let u = k as f64 / n as f64;
            let v = d2(u);
            if v < best {
                best = v;
                best_u = u;
            }
        }
        let step = 1.0 / n as f64;
        let (mut a, mut b) = ((best_u - step).max(0.0), (best_u + step).min(1.0));
        const G: f64 = 0.618_033_988_749_894_9;
        let mut x1 = b - G * (b - a);
        let mut x2 = a + G * (b - a);
        let (mut f1, mut f2) = (d2(x1), d2(x2));
        for _ in 0..10 {
            if f1 <= f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                x1 = b - G * (b - a);
                f1 = d2(x1);
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                x2 = a + G * (b - a);
                f2 = d2(x2);
            }
        }
        let (mut u, mut f) = if f1 <= f2 { (x1, f1) } else { (x2, f2) };
        if best < f {
            (u, f) = (best_u, best);
        }
        for _ in 0..6 {
            let px = self.x.eval(u);
            let py = self.y.eval(u);
            let e = [px.f - p[0], py.f - p[1]];
            let g = e[0] * px.d1 + e[1] * py.d1;
            let gp = px.d1 * px.d1 + py.d1 * py.d1 + e[0] * px.d2 + e[1] * py.d2;
            if gp.is_nan() || gp <= 0.0 || g == 0.0 {
                break;
            }
            let next = (u - g / gp).clamp(0.0, 1.0);
            let fn_ = d2(next);
            if fn_ >= f {
                break;
            }
            (u, f) = (next, fn_);
        }
        (f.sqrt(), u)
    }
}

/// One piece of a commanded path.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A primitive (exact distance).
    Prim(Primitive),
    /// A polynomial curve (projection).
    Curve(Box<Curve>),
}

impl Shape {
    /// The point at arc length `s` from the piece's start (clamped to the piece).
    /// Non-realtime: on a curve the arc length is inverted by bisection.
    fn point_at(&self, s: f64) -> [f64; 2] {
        match self {
            Shape::Prim(p) => p.eval(s).p_m,
            Shape::Curve(c) => {
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if c.along_m(mid) < s {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                c.point(0.5 * (lo + hi))
            }
        }
    }

    fn length_m(&self) -> f64 {
        match self {
            Shape::Prim(p) => p.length_m(),
            Shape::Curve(c) => c.length_m(),
        }
    }

    /// A lower bound of the distance from `p` (cheap).
    #[inline]
    fn lower_bound(&self, p: [f64; 2]) -> f64 {
        match self {
            Shape::Prim(Primitive::Line(l)) => {
                dist(p, scale(add(l.from_m, l.to_m), 0.5)) - 0.5 * l.len
            }
            Shape::Prim(Primitive::Arc(a)) => (dist(p, a.centre_m) - a.radius_m).abs(),
            Shape::Curve(c) => dist(p, c.bound_c) - c.bound_r,
        }
    }

    /// Distance and arc length (from the piece's start) of the nearest point.
    #[inline]
    fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        match self {
            Shape::Prim(Primitive::Line(l)) => l.nearest(p),
            Shape::Prim(Primitive::Arc(a)) => a.nearest(p),
            Shape::Curve(c) => {
                let (d, u) = c.nearest(p);
                (d, c.along_m(u))
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Piece {
    shape: Shape,
    along0_m: f64,
}

/// Segments scanned at most on each side of the hint.
const MAX_SCAN: usize = 256;

/// The commanded path of a reference: pieces in path order, grouped by the reference
/// segment they belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct PathGeometry {
    pieces: Vec<Piece>,
    /// Pieces of segment `i`: `first[i]..first[i + 1]`.
    first: Vec<usize>,
    /// Arc-length range of each segment, m.
    range: Vec<[f64; 2]>,
    closed: Vec<Option<f64>>,
    total_m: f64,
}

impl PathGeometry {
    /// The path of `segments` segments from `(segment, shape)` pieces in path order
    /// (segment indices non-decreasing, each `< segments`; a segment may have none).
    pub fn new(segments: u32, pieces: Vec<(u32, Shape)>) -> Self {
        let n = segments.max(1) as usize;
        let mut out = Vec::with_capacity(pieces.len());
        let mut first = vec![0usize; n + 1];
        let mut range = vec![[0.0; 2]; n];
        let mut closed = vec![None; n];
        let mut along = 0.0;
        let mut seg = 0usize;
        let mut count = vec![0usize; n];
        for (s, shape) in pieces {
            let s = (s as usize).min(n - 1);
            while seg < s {
                seg += 1;
                first[seg] = out.len();
                range[seg] = [along, along];
            }
            count[s] += 1;
            if let Shape::Prim(Primitive::Arc(a)) = &shape
                && a.sweep_rad.abs() >= std::f64::consts::TAU * (1.0 - 1e-12)
            {
                closed[s] = Some(std::f64::consts::TAU * a.radius_m);
            }
            let len = shape.length_m();
            out.push(Piece {
                shape,
                along0_m: along,
            });
            along += len;
            range[s][1] = along;
        }
        while seg + 1 < n {
            seg += 1;
            first[seg] = out.len();
            range[seg] = [along, along];
        }
        first[n] = out.len();
        for i in 0..n {
            if count[i] != 1 {
                closed[i] = None;
            }
        }
        PathGeometry {
            pieces: out,
            first,
            range,
            closed,
            total_m: along,
        }
    }

    /// Arc-length range of segment `i`, m.
    pub fn segment_range_m(&self, i: u32) -> [f64; 2] {
        self.range[(i as usize).min(self.range.len() - 1)]
    }

    #[inline]
    fn scan_segment(&self, i: usize, p: [f64; 2], best: &mut PathLocation) {
        let pieces = &self.pieces[self.first[i]..self.first[i + 1]];
        // the piece most likely nearest first, so that the others' bounds reject them
        let mut first = None;
        let mut lb_min = best.contour_m;
        for (k, piece) in pieces.iter().enumerate() {
            let lb = piece.shape.lower_bound(p);
            if lb < lb_min {
                lb_min = lb;
                first = Some(k);
            }
        }
        let Some(k0) = first else {
            return;
        };
        let order = core::iter::once(k0).chain((0..pieces.len()).filter(move |&k| k != k0));
        for k in order {
            let piece = &pieces[k];
            if piece.shape.lower_bound(p) >= best.contour_m {
                continue;
            }
            let (d, s) = piece.shape.nearest(p);
            if d < best.contour_m {
                *best = PathLocation {
                    contour_m: d,
                    segment: i as u32,
                    along_m: piece.along0_m + s,
                };
            }
        }
    }
}

impl ToolPath for PathGeometry {
    fn segments(&self) -> u32 {
        self.range.len() as u32
    }

    fn locate(&self, p_m: [f64; 2], hint: u32) -> PathLocation {
        let n = self.range.len();
        let h = (hint as usize).min(n - 1);
        let mut best = PathLocation {
            contour_m: f64::INFINITY,
            segment: h as u32,
            along_m: self.range[h][0],
        };
        self.scan_segment(h, p_m, &mut best);
        let reach = 1.5 * best.contour_m + 1e-9;
        let (lo, hi) = (self.range[h][0] - reach, self.range[h][1] + reach);
        let mut j = h;
        let mut k = 0;
        while j > 0 && k < MAX_SCAN {
            j -= 1;
            k += 1;
            if k > 1 && self.range[j][1] < lo {
                break;
            }
            self.scan_segment(j, p_m, &mut best);
        }
        let mut j = h;
        let mut k = 0;
        while j + 1 < n && k < MAX_SCAN {
            j += 1;
            k += 1;
            if k > 1 && self.range[j][0] > hi {
                break;
            }
            self.scan_segment(j, p_m, &mut best);
        }
        if !best.contour_m.is_finite() {
            best.contour_m = f64::NAN;
        }
        best
    }

    fn length_m(&self) -> f64 {
        self.total_m
    }

    fn closed_length_m(&self, segment: u32) -> Option<f64> {
        self.closed.get(segment as usize).copied().flatten()
    }

    fn point_m(&self, along_m: f64) -> [f64; 2] {
        if !along_m.is_finite() || self.pieces.is_empty() {
            return [f64::NAN; 2];
        }
        // the last piece starting at or before `along_m`
        let k = self
            .pieces
            .partition_point(|p| p.along0_m <= along_m)
            .saturating_sub(1);
        let piece = &self.pieces[k];
        piece.shape.point_at(along_m - piece.along0_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The contour distance to a line is the closed form: the perpendicular distance
    /// inside the line's span, the distance to the nearer end outside it; `along` is the
    /// projection's arc length.
    #[test]
    fn line_distance_closed_form() {
        let l = Line::new([0.2, -0.05], [0.3, -0.05]).unwrap();
        let g = PathGeometry::new(1, vec![(0, Shape::Prim(Primitive::Line(l)))]);
        for k in 0..=40 {
            let x = 0.15 + k as f64 * 0.005;
            for y in [-0.06, -0.05, -0.0401] {
                let loc = g.locate([x, y], 0);
                let want = if x < 0.2 {
                    ((x - 0.2f64).powi(2) + (y + 0.05f64).powi(2)).sqrt()
                } else if x > 0.3 {
                    ((x - 0.3f64).powi(2) + (y + 0.05f64).powi(2)).sqrt()
                } else {
                    (y + 0.05f64).abs()
                };
                assert!((loc.contour_m - want).abs() < 1e-15, "{x} {y}");
                assert!((loc.along_m - (x.clamp(0.2, 0.3) - 0.2)).abs() < 1e-15);
            }
        }
    }

    /// The contour distance to an arc is `| |p - c| - r |` inside the arc's angular range
    /// and the distance to the nearer end outside it; `along` is `r` times the angle from
    /// the start. Checked for both directions.
    #[test]
    fn arc_distance_closed_form() {
        let c = [0.25, 0.0];
        let r = 0.05;
        for ccw in [true, false] {
            // quarter arc from angle 0 to +pi/2 (ccw) or to -pi/2 (cw)
            let to = if ccw { [0.25, 0.05] } else { [0.25, -0.05] };
            let a = Arc::from_centre([0.30, 0.0], to, c, ccw, 1e-9).unwrap();
            assert!((a.sweep_rad.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
            let g = PathGeometry::new(1, vec![(0, Shape::Prim(Primitive::Arc(a)))]);
            for k in 0..72 {
                let th = k as f64 * 5f64.to_radians();
                for rho in [0.03, 0.049, 0.05, 0.07] {
                    let p = [c[0] + rho * th.cos(), c[1] + rho * th.sin()];
                    let rel = if ccw { th } else { -th }.rem_euclid(std::f64::consts::TAU);
                    let loc = g.locate(p, 0);
                    let inside = rel <= std::f64::consts::FRAC_PI_2 + 1e-12;
                    let want = if inside {
                        (rho - r).abs()
                    } else {
                        dist(p, a.from_m).min(dist(p, a.to_m))
                    };
                    assert!((loc.contour_m - want).abs() < 1e-14, "{ccw} {th} {rho}");
                    if inside {
                        assert!((loc.along_m - r * rel).abs() < 1e-12);
                    }
                }
            }
        }
    }

    /// The radius form picks the shorter arc for `r > 0` and the longer for `r < 0`, in
    /// either direction, with both end points on the circle.
    #[test]
    fn radius_form_picks_arc() {
        let (a, b) = ([0.3, 0.0], [0.25, 0.05]);
        for ccw in [true, false] {
            let short = Arc::from_radius(a, b, 0.05, ccw, 1e-9).unwrap();
            let long = Arc::from_radius(a, b, -0.05, ccw, 1e-9).unwrap();
            assert!(short.sweep_rad.abs() <= std::f64::consts::PI + 1e-12);
            assert!(long.sweep_rad.abs() > std::f64::consts::PI);
            assert_eq!(short.sweep_rad > 0.0, ccw);
            for arc in [short, long] {
                assert!((dist(arc.centre_m, a) - 0.05).abs() < 1e-15);
                assert!((dist(arc.centre_m, b) - 0.05).abs() < 1e-15);
                let e = arc.eval(arc.length_m());
                assert_eq!(e.p_m, b);
            }
        }
        assert!(Arc::from_radius(a, [0.5, 0.0], 0.05, true, 1e-9).is_err());
    }

    /// A centre that does not put both end points on one circle is refused; one within
    /// the tolerance is moved onto the bisector so that both end points are on the arc.
    #[test]
    fn centre_form_tolerance() {
        assert!(Arc::from_centre([0.3, 0.0], [0.25, 0.051], [0.25, 0.0], true, 1e-4).is_err());
        let a = Arc::from_centre([0.3, 0.0], [0.25, 0.05 + 1e-7], [0.25, 0.0], true, 1e-6).unwrap();
        assert!((dist(a.centre_m, a.from_m) - dist(a.centre_m, a.to_m)).abs() < 1e-15);
    }

    /// The distance to a polynomial curve agrees with a brute-force search over 200001
    /// points of the curve, and `along` with the brute-force chord sum.
    #[test]
    fn curve_projection_matches_brute_force() {
        let c = Curve::hermite(
            [[0.2, 0.0], [0.05, 0.02], [0.0, 0.05]],
            [[0.25, 0.04], [0.01, 0.06], [-0.02, 0.0]],
        );
        let n = 200_000;
        let pts: Vec<[f64; 2]> = (0..=n).map(|k| c.point(k as f64 / n as f64)).collect();
        let mut cum = vec![0.0; n + 1];
        for k in 1..=n {
            cum[k] = cum[k - 1] + dist(pts[k], pts[k - 1]);
        }
        assert!((cum[n] - c.length_m()).abs() < 1e-9);
        for (i, p) in [
            [0.21, 0.02],
            [0.24, 0.01],
            [0.19, -0.01],
            [0.3, 0.05],
            [0.22, 0.03],
        ]
        .into_iter()
        .enumerate()
        {
            let (d, u) = c.nearest(p);
            let (kb, db) = pts
                .iter()
                .enumerate()
                .map(|(k, q)| (k, dist(*q, p)))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            assert!(d <= db + 1e-12 && d > db - 1e-9, "{i}: {d} vs {db}");
            assert!((c.along_m(u) - cum[kb]).abs() < 1e-6, "{i}");
        }
    }

    /// `point_m` inverts `locate`: on a path of a line, an arc and a curve, the point at
    /// arc length `s` lies on the path (contour 0) and is located back at `s`; off the
    /// path, a tool point's nearest point is `point_m` of its location, at the contour
    /// distance from it.
    #[test]
    fn point_m_is_the_located_point() {
        let l = Line::new([0.2, 0.0], [0.25, 0.0]).unwrap();
        let a = Arc::from_centre([0.25, 0.0], [0.3, 0.05], [0.25, 0.05], true, 1e-9).unwrap();
        let c = Curve::hermite(
            [[0.3, 0.05], [0.0, 0.05], [0.0, 0.0]],
            [[0.28, 0.12], [-0.03, 0.04], [0.0, 0.0]],
        );
        let g = PathGeometry::new(
            3,
            vec![
                (0, Shape::Prim(Primitive::Line(l))),
                (1, Shape::Prim(Primitive::Arc(a))),
                (2, Shape::Curve(Box::new(c))),
            ],
        );
        let n = 300;
        for k in 0..=n {
            let s = g.length_m() * k as f64 / n as f64;
            let p = g.point_m(s);
            let seg = (k * 3 / (n + 1)) as u32;
            let loc = g.locate(p, seg);
            assert!(loc.contour_m < 1e-9, "{s}: {}", loc.contour_m);
            assert!((loc.along_m - s).abs() < 1e-6, "{s}: {}", loc.along_m);
        }
        for p in [[0.22, 0.001], [0.31, 0.03], [0.29, 0.1]] {
            let loc = g.locate(p, 1);
            let q = g.point_m(loc.along_m);
            assert!((dist(p, q) - loc.contour_m).abs() < 1e-9, "{p:?}");
        }
        assert!(g.point_m(f64::NAN)[0].is_nan());
    }

    /// Along a path of many short segments, a point lagging several segments behind the
    /// hint is still located on the right segment with the right arc length.
    #[test]
    fn locate_scans_behind_the_hint() {
        let mut pieces = Vec::new();
        for i in 0..100 {
            let x0 = 0.2 + i as f64 * 1e-4;
            let l = Line::new([x0, 0.0], [x0 + 1e-4, 0.0]).unwrap();
            pieces.push((i as u32, Shape::Prim(Primitive::Line(l))));
        }
        let g = PathGeometry::new(100, pieces);
        // tool at x = 0.2005 (segment 5), 1 um off the path; reference at segment 40
        let loc = g.locate([0.2005 + 5e-6, 1e-6], 40);
        assert_eq!(loc.segment, 5);
        assert!((loc.contour_m - 1e-6).abs() < 1e-15);
        assert!((loc.along_m - 5.05e-4).abs() < 1e-12);
    }

    /// The exact radial range of an arc that crosses the line through the base and its
    /// centre (both extremes inside the arc) and of a line.
    #[test]
    fn radial_range_exact() {
        let full = Arc::circle([0.30, 0.0], [0.25, 0.0], true, 1.0).unwrap();
        let (lo, hi) = Primitive::Arc(full).radial_range_m();
        assert!((lo - 0.20).abs() < 1e-15 && (hi - 0.30).abs() < 1e-15);
        let l = Line::new([0.1, -0.1], [0.1, 0.1]).unwrap();
        let (lo, hi) = Primitive::Line(l).radial_range_m();
        assert!((lo - 0.1).abs() < 1e-15 && (hi - 0.02f64.sqrt()).abs() < 1e-15);
    }
}
