//! Margins and the largest stable box of observer gains.

use super::model::LoopModel;

/// A projection box of observer gains, `[p, i, d]` per entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainBox {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
    /// Entries the observer uses (its `gamma_type`).
    pub active: [bool; 3],
}

/// What "stable with margin" means for [`stable_with_margin`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarginTarget {
    /// Gain margin on the observer, as a factor (>= 1; 2 = 6 dB): the loop must stay
    /// stable when the observer's adaptive gains are multiplied by any factor in
    /// `[1, g]` (the robust term and the feedback law unchanged).
    pub gain_factor: f64,
    /// Largest allowed spectral radius of the closed loop (<= 1; below 1 asks for a
    /// minimum decay per tick).
    pub max_spectral_radius: f64,
    /// Smallest allowed damping ratio of the oscillatory closed-loop poles (0: none).
    /// A loop whose feedback law alone is less damped is held to the feedback's own
    /// damping instead (the observer must not make it worse).
    pub min_damping_ratio: f64,
}

impl MarginTarget {
    /// Bare stability: factor 1, spectral radius below 1.
    pub const STABLE: MarginTarget = MarginTarget {
        gain_factor: 1.0,
        max_spectral_radius: 1.0,
        min_damping_ratio: 0.0,
    };

    /// The default target of `gamma_max = "auto"` and of `validate`: 6 dB of gain margin
    /// on the observer's gains, and a damping ratio of at least 0.3 at the gains
    /// themselves.
    pub const DEFAULT: MarginTarget = MarginTarget {
        gain_factor: 2.0,
        max_spectral_radius: 1.0,
        min_damping_ratio: 0.3,
    };
}

/// Gain factors checked for a target: `g^(i/4)`, `i = 0..=4`.
fn gain_factors(target: &MarginTarget) -> [f64; 5] {
    core::array::from_fn(|i| target.gain_factor.max(1.0).powf(f64::from(i as u8) / 4.0))
}

/// Whether `model` meets `target`: with the observer's gains multiplied by every checked
/// factor in `[1, g]` (5 points, log-spaced), the spectral radius is below
/// `max_spectral_radius`.
pub fn stable_with_margin(model: &LoopModel, target: &MarginTarget) -> bool {
    meets_above(model, target, damping_floor(model, target))
}

/// The damping ratio the observer's loop must keep under `target` (`None`: no damping
/// target): the target's, or the feedback law's own less 1e-6 where that is lower. It
/// does not depend on the observer's gains, so a search over gains computes it once.
fn damping_floor(model: &LoopModel, target: &MarginTarget) -> Option<f64> {
    (target.min_damping_ratio > 0.0).then(|| {
        let alone = LoopModel {
            observer: None,
            ..*model
        }
        .min_damping_ratio();
        target.min_damping_ratio.min(alone - 1e-6)
    })
}

/// [`stable_with_margin`] with the damping floor ([`damping_floor`]) given.
fn meets_above(model: &LoopModel, target: &MarginTarget, floor: Option<f64>) -> bool {
    let rho_max = target.max_spectral_radius.min(1.0 - 1e-9);
    let gains = model.observer.map_or([0.0; 3], |o| o.gains);
    // At the gains themselves (factor 1) the radius and the damping come from one
    // decomposition; the larger factors are tried from the largest, where a box that
    // misses the margin fails first (the verdict is the same in any order).
    let rho_1 = match floor {
        Some(zeta_min) => {
            let (rho, zeta) = model.spectral_radius_and_damping();
            if zeta < zeta_min {
                return false;
            }
            rho
        }
        None => model.spectral_radius(),
    };
    rho_1 < rho_max
        && gain_factors(target)[1..]
            .iter()
            .rev()
            .all(|&k| model.with_gains(gains.map(|g| k * g)).spectral_radius() < rho_max)
}

/// Whether `model` with each of the observer gain vectors `points` meets `target` (the
/// same answer as [`stable_with_margin`] at each, in any order). Stops at the first
/// that does not; `points` are tried from the last, which for [`box_vertices`] and
/// [`box_grid`] is the upper corner, where a box that is too large fails first.
fn all_meet(model: &LoopModel, points: &[[f64; 3]], target: &MarginTarget) -> bool {
    let floor = damping_floor(model, target);
    points
        .iter()
        .rev()
        .all(|g| meets_above(&model.with_gains(*g), target, floor))
}

/// The vertices of the box `[lo, hi]` over the entries `active` (inactive entries 0).
pub fn box_vertices(lo: [f64; 3], hi: [f64; 3], active: [bool; 3]) -> Vec<[f64; 3]> {
    let mut out = vec![[0.0; 3]];
    for i in 0..3 {
        if !active[i] {
            continue;
        }
        let mut next = Vec::with_capacity(out.len() * 2);
        for v in &out {
            for x in [lo[i], hi[i]] {
                let mut w = *v;
                w[i] = x;
                if !next.contains(&w) {
                    next.push(w);
                }
            }
        }
        out = next;
    }
    out
}

/// The verdict on one gain box.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxVerdict {
    /// Every vertex meets the target.
    pub ok: bool,
    /// The largest spectral radius over the vertices (nominal plant gain).
    pub worst_spectral_radius: f64,
}

/// Check every vertex of the box `[lo, hi]` (active entries) against `target`.
pub fn check_box(
    model: &LoopModel,
    lo: [f64; 3],
    hi: [f64; 3],
    active: [bool; 3],
    target: &MarginTarget,
) -> BoxVerdict {
    let mut ok = true;
    let mut worst = 0.0_f64;
    let floor = damping_floor(model, target);
    for v in box_vertices(lo, hi, active) {
        let m = model.with_gains(v);
        worst = worst.max(m.spectral_radius());
        ok &= meets_above(&m, target, floor);
    }
    BoxVerdict {
        ok,
        worst_spectral_radius: worst,
    }
}

/// Most halvings of a bisection: 0.1 % of the start after ten, 2^-40 of it after forty.
const BISECTION_STEPS: usize = 40;

/// Bisection between `pass` (meets `ok`) and `fail` (does not), on either side of it:
/// halves until `close(pass, fail)` or [`BISECTION_STEPS`] halvings, and returns the last
/// value that passed.
fn bisect(
    mut pass: f64,
    mut fail: f64,
    close: impl Fn(f64, f64) -> bool,
    mut ok: impl FnMut(f64) -> bool,
) -> f64 {
    for _ in 0..BISECTION_STEPS {
        if close(pass, fail) {
            break;
        }
        let mid = 0.5 * (pass + fail);
        if ok(mid) {
            pass = mid;
        } else {
            fail = mid;
        }
    }
    pass
}

/// Where to search for the largest box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxSearch {
    /// Lower corner of the box (kept fixed), per entry.
    pub gamma_min: [f64; 3],
    /// Direction of the upper corner: the box is `[min(gamma_min, s dir), s dir]`.
    pub direction: [f64; 3],
    /// Active entries (the observer's `gamma_type`).
    pub active: [bool; 3],
    /// Largest scale tried.
    pub max_scale: f64,
}

/// The largest scale `s` in `[0, max_scale]` for which every vertex of
/// `[min(gamma_min, s dir), s dir]` meets `target` (bisection to 0.1 %, assuming the
/// stable set of scales is an interval from 0). `None`: not even `s = 0` does (the lower
/// corner or the loop without observer gains is already past the target).
pub fn largest_box_scale(
    model: &LoopModel,
    search: &BoxSearch,
    target: &MarginTarget,
) -> Option<f64> {
    let ok = |s: f64| {
        let hi = search.direction.map(|d| s * d);
        let lo = [0, 1, 2].map(|i| search.gamma_min[i].min(hi[i]));
        all_meet(model, &box_vertices(lo, hi, search.active), target)
    };
    if !ok(0.0) {
        return None;
    }
    if ok(search.max_scale) {
        return Some(search.max_scale);
    }
    // relative tolerance, and a bounded number of halvings: when only s = 0 passes, hi
    // would otherwise halve down through the subnormals (a thousand box checks)
    Some(bisect(
        0.0,
        search.max_scale,
        |lo, hi| hi - lo <= 1e-3 * hi,
        ok,
    ))
}

/// The largest scale `s` for which the single gain vector `s dir` meets `target`
/// (bisection to 0.1 %): the stability boundary along a ray of fixed gains.
pub fn largest_gain_scale(
    model: &LoopModel,
    dir: [f64; 3],
    max_scale: f64,
    target: &MarginTarget,
) -> Option<f64> {
    let floor = damping_floor(model, target);
    let ok = |s: f64| meets_above(&model.with_gains(dir.map(|d| s * d)), target, floor);
    if !ok(0.0) {
        return None;
    }
    if ok(max_scale) {
        return Some(max_scale);
    }
    Some(bisect(0.0, max_scale, |lo, hi| hi - lo <= 1e-3 * hi, ok))
}

/// The points of the box `[lo, hi]` over the entries `active` on a grid of `levels`
/// evenly spaced values per entry (2: the vertices; 3: the vertices, the edge and face
/// midpoints and the centre), inactive entries 0.
pub fn box_grid(lo: [f64; 3], hi: [f64; 3], active: [bool; 3], levels: usize) -> Vec<[f64; 3]> {
    let levels = levels.max(2);
    let mut out = vec![[0.0; 3]];
    for i in 0..3 {
        if !active[i] {
            continue;
        }
        let mut next = Vec::with_capacity(out.len() * levels);
        for v in &out {
            for k in 0..levels {
                let t = k as f64 / (levels - 1) as f64;
                let mut w = *v;
                w[i] = lo[i] + t * (hi[i] - lo[i]);
                if !next.contains(&w) {
                    next.push(w);
                }
            }
        }
        out = next;
    }
    out
}

/// Whether every point of the `levels`-grid of the box `[lo, hi]` ([`box_grid`]) meets
/// `target` for every model of `models` (the same loop at several plant inertias, e.g.
/// an uncertainty range).
pub fn box_meets_target(
    models: &[LoopModel],
    lo: [f64; 3],
    hi: [f64; 3],
    active: [bool; 3],
    levels: usize,
    target: &MarginTarget,
) -> bool {
    let points = box_grid(lo, hi, active, levels);
    models.iter().all(|m| all_meet(m, &points, target))
}

/// Most passes of [`grow_box_entries`] over the entries.
const GROWTH_PASSES: usize = 8;

/// Grid levels per entry [`grow_box_entries`] checks: the vertices and three points between.
/// (A box grown in one entry far past the others can miss the target inside while its
/// vertices meet it: measured on the circle's joint 1 at two ticks, the damping ratio
/// along `Gamma_i` dips below 0.3 between the vertices; a grid of 5 catches it.)
pub const GROWTH_GRID_LEVELS: usize = 5;

/// Grow the upper corner of the box `[lo, hi]`, one entry at a time, to a box that meets
/// `target` and in which no entry can grow alone: in the order p, i, d (active entries
/// only), each entry's upper bound is raised, the others held, to the largest value up to
/// `max_hi` that still meets the target on the box's [`GROWTH_GRID_LEVELS`]-grid for every
/// model of `models` (bisection to 0.1 %, assuming the values that do form an interval);
/// the passes repeat until no entry grows by more than 0.1 % (at most 8). `hi` must
/// meet the target itself (it is returned unchanged otherwise).
pub fn grow_box_entries(
    models: &[LoopModel],
    lo: [f64; 3],
    hi: [f64; 3],
    active: [bool; 3],
    target: &MarginTarget,
    max_hi: [f64; 3],
) -> [f64; 3] {
    let mut hi = hi;
    let meets = |h: [f64; 3]| box_meets_target(models, lo, h, active, GROWTH_GRID_LEVELS, target);
    if !meets(hi) {
        return hi;
    }
    for _ in 0..GROWTH_PASSES {
        let mut grew = false;
        for i in 0..3 {
            if !active[i] || hi[i] <= 0.0 {
                continue;
            }
            let ok = |x: f64| {
                let mut h = hi;
                h[i] = x;
                meets(h)
            };
            let b = max_hi[i].max(hi[i]);
            let a = if ok(b) {
                b
            } else {
                bisect(hi[i], b, |a, b| b - a <= 1e-3 * a, ok)
            };
            if a > hi[i] * (1.0 + 1e-3) {
                grew = true;
            }
            hi[i] = a;
        }
        if !grew {
            break;
        }
    }
    hi
}

/// Tolerance of [`clip_box_to_target`]'s searches, on a log-shrink `ln(reference / top)`:
/// 0.1 % of a gain.
const CLIP_TOLERANCE: f64 = 1e-3;

/// Log-shrink standing for "down to `gamma_min`" on an entry whose lower bound is 0
/// (`e^-30` of the reference, far below anything the target resolves).
const CLIP_FLOOR_SHRINK: f64 = 30.0;

/// Angle steps of the direction search, rad: the first on the vertices, the first on the
/// grid (from the vertices' direction), the last of both.
const CLIP_ANGLE_STEPS: [f64; 3] = [0.25, 0.06, 0.02];

/// Most moves of one direction search.
const CLIP_SEARCH_MOVES: usize = 40;

/// First bracket around a known value in the clip's bisections, in log-shrink.
const CLIP_BRACKET: f64 = 0.01;

/// [`box_meets_target`] for a search that checks many boxes of the same models: the same
/// verdict, with the feedback's own damping computed once per model and the grid point
/// that failed last checked first (in a bisection about half the boxes fail, mostly at
/// the same point).
struct GridCheck<'a> {
    models: &'a [LoopModel],
    /// Each model's damping floor ([`damping_floor`]).
    floor: Vec<Option<f64>>,
    lo: [f64; 3],
    active: [bool; 3],
    levels: usize,
    target: &'a MarginTarget,
    last_fail: core::cell::Cell<Option<(usize, usize)>>,
}

impl<'a> GridCheck<'a> {
    fn new(
        models: &'a [LoopModel],
        lo: [f64; 3],
        active: [bool; 3],
        levels: usize,
        target: &'a MarginTarget,
    ) -> Self {
        GridCheck {
            models,
            floor: models.iter().map(|m| damping_floor(m, target)).collect(),
            lo,
            active,
            levels,
            target,
            last_fail: core::cell::Cell::new(None),
        }
    }

    fn meets(&self, hi: [f64; 3]) -> bool {
        self.meets_box(self.lo, hi)
    }

    /// The same check for the box `[lo, hi]` (its lower corner other than `self.lo`).
    fn meets_box(&self, lo: [f64; 3], hi: [f64; 3]) -> bool {
        let points = box_grid(lo, hi, self.active, self.levels);
        let ok = |m: usize, k: usize| {
            meets_above(
                &self.models[m].with_gains(points[k]),
                self.target,
                self.floor[m],
            )
        };
        let first = self
            .last_fail
            .get()
            .filter(|&(m, k)| m < self.models.len() && k < points.len());
        if let Some((m, k)) = first
            && !ok(m, k)
        {
            return false;
        }
        for m in 0..self.models.len() {
            for k in 0..points.len() {
                if first != Some((m, k)) && !ok(m, k) {
                    self.last_fail.set(Some((m, k)));
                    return false;
                }
            }
        }
        true
    }
}

/// Variables of the clip's search: the log-shrinks of the upper corner,
/// `x_i = ln(reference_i / top_i)` (indices 0..3), and of the lower corner,
/// `x_{3+i} = ln(floor_i / gamma_min_i)` (3..6, free only for [`clip_box_inside`]).
type Shrinks = [f64; 6];

/// The log-shrinks of [`clip_box_to_target`] (and [`clip_box_inside`]) over their free
/// variables, and rays of them by their angles.
struct ShrinkSpace {
    reference: [f64; 3],
    lo: [f64; 3],
    /// Free variables (indices into [`Shrinks`]).
    free: Vec<usize>,
    /// Largest log-shrink per variable (the corner moved all the way to the other
    /// corner's original value).
    cap: Shrinks,
}

impl ShrinkSpace {
    fn top(&self, x: Shrinks) -> [f64; 3] {
        [0, 1, 2].map(|i| {
            if x[i] >= self.cap[i] {
                self.lo[i]
            } else {
                (self.reference[i] * (-x[i]).exp()).max(self.lo[i])
            }
        })
    }

    /// The box of `x`: its lower corner raised (never above its upper corner), and its
    /// upper corner.
    fn corners(&self, x: Shrinks) -> ([f64; 3], [f64; 3]) {
        let hi = self.top(x);
        let lo = [0, 1, 2].map(|i| {
            if x[3 + i] > 0.0 {
                (self.lo[i] * x[3 + i].exp()).min(hi[i])
            } else {
                self.lo[i]
            }
        });
        (lo, hi)
    }

    fn meets(&self, check: &GridCheck<'_>, x: Shrinks) -> bool {
        let (lo, hi) = self.corners(x);
        check.meets_box(lo, hi)
    }

    /// The unit direction of the angles on the sphere of the free variables
    /// (hyperspherical coordinates, every angle in `[0, pi/2]`: the non-negative orthant).
    fn direction(&self, ang: &[f64]) -> Vec<f64> {
        let m = self.free.len();
        // u_k = sin a_0 ... sin a_{k-1} cos a_k, the last the product of all the sines.
        let mut u = Vec::with_capacity(m);
        let mut sines = 1.0;
        for a in &ang[..m.saturating_sub(1)] {
            u.push(sines * a.cos());
            sines *= a.sin();
        }
        if m > 0 {
            u.push(sines);
        }
        u
    }

    /// The angles of the common shrink (every free variable alike).
    fn common_angles(&self) -> Vec<f64> {
        let m = self.free.len();
        (0..m.saturating_sub(1))
            .map(|k| {
                if k + 2 == m {
                    core::f64::consts::FRAC_PI_4
                } else {
                    (1.0 / ((m - k) as f64).sqrt()).acos()
                }
            })
            .collect()
    }

    /// The point at `t` along the unit direction `u`, capped.
    fn point(&self, u: &[f64], t: f64) -> Shrinks {
        let mut x = [0.0; 6];
        for (k, &i) in self.free.iter().enumerate() {
            x[i] = (t * u[k]).min(self.cap[i]);
        }
        x
    }

    /// Where the ray along `u` is capped in every variable it moves.
    fn t_max(&self, u: &[f64]) -> f64 {
        self.free
            .iter()
            .zip(u)
            .filter(|(_, uk)| **uk > 1e-12)
            .map(|(&i, uk)| self.cap[i] / uk)
            .fold(0.0, f64::max)
    }

    /// Bisection on the ray between `a` (misses) and `b` (meets): the smallest `t`
    /// meeting the target, to the tolerance.
    fn bisect(&self, check: &GridCheck<'_>, u: &[f64], a: f64, b: f64) -> f64 {
        bisect(
            b,
            a,
            |b, a| b - a <= CLIP_TOLERANCE,
            |t| self.meets(check, self.point(u, t)),
        )
    }

    /// The smallest `t` meeting the target along `u`, given one `b` that meets it
    /// (the bracket is tried just below it first).
    fn below(&self, check: &GridCheck<'_>, u: &[f64], b: f64) -> f64 {
        let below = b - CLIP_BRACKET;
        if below <= 0.0 {
            self.bisect(check, u, 0.0, b)
        } else if self.meets(check, self.point(u, below)) {
            self.bisect(check, u, 0.0, below)
        } else {
            self.bisect(check, u, below, b)
        }
    }

    /// The `t` at which the ray's point is `goal` from 0 (the norm grows with `t`;
    /// capped entries stop growing): its end if it never gets that far.
    fn t_at_norm(&self, u: &[f64], goal: f64) -> f64 {
        let (mut a, mut b) = (0.0, self.t_max(u));
        if norm(self.point(u, b)) <= goal {
            return b;
        }
        while b - a > 1e-9 * b.max(1.0) {
            let mid = 0.5 * (a + b);
            if norm(self.point(u, mid)) <= goal {
                a = mid;
            } else {
                b = mid;
            }
        }
        a
    }

    /// The compass search on the angles from `angles` (its point `x` meeting the target,
    /// from 0 at `norm(x)`), steps from `step` halved down to the last of
    /// [`CLIP_ANGLE_STEPS`]: a neighbouring direction is taken when its ray meets the
    /// target nearer 0 than the best so far (one check decides it; the new point by
    /// bisection).
    fn search(
        &self,
        check: &GridCheck<'_>,
        mut angles: Vec<f64>,
        mut x: Shrinks,
        mut step: f64,
    ) -> (Vec<f64>, Shrinks) {
        let mut moves = 0;
        while step >= CLIP_ANGLE_STEPS[2] && moves < CLIP_SEARCH_MOVES && !angles.is_empty() {
            let mut moved = false;
            'neighbours: for k in 0..angles.len() {
                for sign in [-1.0, 1.0] {
                    let mut a = angles.clone();
                    a[k] = (a[k] + sign * step).clamp(0.0, core::f64::consts::FRAC_PI_2);
                    if a[k] == angles[k] {
                        continue;
                    }
                    let u = self.direction(&a);
                    let t_goal = self.t_at_norm(&u, norm(x) - CLIP_TOLERANCE);
                    if t_goal <= 0.0 || !self.meets(check, self.point(&u, t_goal)) {
                        continue;
                    }
                    x = self.point(&u, self.below(check, &u, t_goal));
                    angles = a;
                    moved = true;
                    break 'neighbours;
                }
            }
            if moved {
                moves += 1;
            } else {
                step *= 0.5;
            }
        }
        (angles, x)
    }

    /// Each log-shrink of `x` lowered alone to the smallest that meets the target. One
    /// pass is enough: lowering a later entry cannot make an earlier one lowerable.
    fn polish(&self, check: &GridCheck<'_>, mut x: Shrinks) -> Shrinks {
        for &i in &self.free {
            if x[i] <= 0.0 {
                continue;
            }
            let with = |s: f64| {
                let mut y = x;
                y[i] = s;
                y
            };
            let below = (x[i] - CLIP_BRACKET).max(0.0);
            let (a, b) = if self.meets(check, with(below)) {
                if below == 0.0 || self.meets(check, with(0.0)) {
                    x[i] = 0.0;
                    continue;
                }
                (0.0, below)
            } else {
                (below, x[i])
            };
            x[i] = bisect(
                b,
                a,
                |b, a| b - a <= CLIP_TOLERANCE,
                |t| self.meets(check, with(t)),
            );
        }
        x
    }
}

/// Euclidean norm.
fn norm(x: Shrinks) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The box `[lo, top]` with `top` the `reference` upper corner clipped to `target` with
/// the least change: among upper corners `lo <= top <= reference` (active entries) whose
/// box meets the target on its [`GROWTH_GRID_LEVELS`]-grid for every model of `models`
/// (the check [`grow_box_entries`] makes), the one with the least sum of squared
/// log-shrinks `sum_i ln(reference_i / top_i)^2` over the active entries. A reference
/// that meets the target is returned unchanged. `None`: not even `lo` itself meets the
/// target (no box inside the reference does).
///
/// Assumes, like the other searches here, that the boxes meeting the target are closed
/// under shrinking (a smaller box of one that meets it meets it too). The search looks
/// for the point `x` nearest 0 that meets the target, `x_i = ln(reference_i / top_i)`
/// between 0 and `ln(reference_i / lo_i)`:
/// 1. along the common shrink (every entry by the same factor: the reference's own scale
///    to the target), the smallest shrink meeting the target (bisection to 0.1 %);
/// 2. the direction of `x`, by its angles on the unit sphere, moved by a compass search
///    (steps 0.25 rad halved down to 0.02 rad) to the ray that meets the target nearest 0;
///    steps 1 and 2 first on the box's vertices alone (a sixteenth of the grid's points,
///    a necessary condition), then again on the grid from that direction (steps from
///    0.06 rad);
/// 3. that point polished entry by entry: each log-shrink lowered alone to the smallest
///    that still meets the target (bisection to 0.1 %), so no entry can be relaxed alone,
///    which the least change satisfies as well.
pub fn clip_box_to_target(
    models: &[LoopModel],
    lo: [f64; 3],
    reference: [f64; 3],
    active: [bool; 3],
    target: &MarginTarget,
) -> Option<[f64; 3]> {
    clip_box(models, lo, reference, active, target, false).map(|(_, hi)| hi)
}

/// [`clip_box_to_target`] with both corners free: the box inside `[lo, reference]`
/// (active entries) that meets `target` on its [`GROWTH_GRID_LEVELS`]-grid for every
/// model of `models` with the least sum of squared log-changes of its bounds,
/// `sum_i ln(reference_i / top_i)^2 + ln(bottom_i / lo_i)^2`: an upper bound may fall
/// and a lower bound rise (a lower bound of 0 stays). Returns `(bottom, top)`; the box
/// `[lo, reference]` itself if it meets the target; `None` if `lo` does not (as for
/// [`clip_box_to_target`]). The same search, over up to six log-changes.
///
/// Why the lower corner: a box can miss the target at a vertex that mixes a low bound
/// with high ones (the paper's circle box at d = 0 misses the damping ratio at
/// `[Gamma_p,min, Gamma_i,max, Gamma_d,max]`), which raising that low bound mends at
/// less change than lowering the high ones.
pub fn clip_box_inside(
    models: &[LoopModel],
    lo: [f64; 3],
    reference: [f64; 3],
    active: [bool; 3],
    target: &MarginTarget,
) -> Option<([f64; 3], [f64; 3])> {
    clip_box(models, lo, reference, active, target, true)
}

/// [`clip_box_to_target`] (`floors` false: the lower corner stays `lo`) and
/// [`clip_box_inside`] (`floors` true).
fn clip_box(
    models: &[LoopModel],
    lo: [f64; 3],
    reference: [f64; 3],
    active: [bool; 3],
    target: &MarginTarget,
    floors: bool,
) -> Option<([f64; 3], [f64; 3])> {
    let grid = GridCheck::new(models, lo, active, GROWTH_GRID_LEVELS, target);
    if grid.meets(reference) {
        return Some((lo, reference));
    }
    let floor = [0, 1, 2].map(|i| if active[i] { lo[i] } else { reference[i] });
    if !grid.meets(floor) {
        return None;
    }
    let moves = |i: usize| active[i] && reference[i] > lo[i];
    let mut free: Vec<usize> = (0..3).filter(|&i| moves(i)).collect();
    if floors {
        free.extend((0..3).filter(|&i| moves(i) && lo[i] > 0.0).map(|i| 3 + i));
    }
    let range = |i: usize| {
        if lo[i] > 0.0 {
            (reference[i] / lo[i]).ln().max(0.0)
        } else {
            CLIP_FLOOR_SHRINK
        }
    };
    let space = ShrinkSpace {
        reference,
        lo,
        free,
        cap: [0, 1, 2, 3, 4, 5].map(|v| range(v % 3)),
    };
    if space.free.is_empty() {
        // Every active entry of the reference is at lo (unreachable after the checks
        // above, which then gave the same verdict).
        return Some((lo, floor));
    }
    // Steps 1 and 2 on the vertices: their common-shrink ray meets them at the latest
    // where every entry is at lo.
    let vertices = GridCheck::new(models, lo, active, 2, target);
    let angles = space.common_angles();
    let u = space.direction(&angles);
    let t = space.bisect(&vertices, &u, 0.0, space.t_max(&u));
    let (angles, x) = space.search(&vertices, angles, space.point(&u, t), CLIP_ANGLE_STEPS[0]);
    // ... and on the grid, from that direction: the grid's boundary lies beyond the
    // vertices' (t and past it, up to where the ray ends at lo).
    // (If that ray's end misses the grid, an entry it holds at the reference has to
    // shrink: start again from the common shrink, whose end is lo.)
    let (angles, u) = {
        let u = space.direction(&angles);
        if space.meets(&grid, space.point(&u, space.t_max(&u))) {
            (angles, u)
        } else {
            let a = space.common_angles();
            let u = space.direction(&a);
            (a, u)
        }
    };
    let t_end = space.t_max(&u);
    let t_v = norm(x).min(t_end);
    let t = if space.meets(&grid, space.point(&u, t_v)) {
        space.below(&grid, &u, t_v)
    } else {
        let above = t_v + CLIP_BRACKET;
        if above < t_end && space.meets(&grid, space.point(&u, above)) {
            space.bisect(&grid, &u, t_v, above)
        } else {
            space.bisect(&grid, &u, t_v, t_end)
        }
    };
    let (_, x) = space.search(&grid, angles, space.point(&u, t), CLIP_ANGLE_STEPS[1]);
    // Step 3.
    Some(space.corners(space.polish(&grid, x)))
}
