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
fn gain_factors(target: &MarginTarget) -> impl Iterator<Item = f64> + '_ {
    (0..=4).map(move |i| target.gain_factor.max(1.0).powf(f64::from(i) / 4.0))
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
    if let Some(zeta_min) = floor
        && model.min_damping_ratio() < zeta_min
    {
        return false;
    }
    gain_factors(target).all(|k| model.with_gains(gains.map(|g| k * g)).spectral_radius() < rho_max)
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
    let (mut lo, mut hi) = (0.0, search.max_scale);
    // relative tolerance, and a bounded number of halvings: when only s = 0 passes, hi
    // would otherwise halve down through the subnormals (a thousand box checks)
    for _ in 0..BISECTION_STEPS {
        if hi - lo <= 1e-3 * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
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
    let (mut lo, mut hi) = (0.0, max_scale);
    for _ in 0..BISECTION_STEPS {
        if hi - lo <= 1e-3 * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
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
            let (mut a, mut b) = (hi[i], max_hi[i].max(hi[i]));
            if ok(b) {
                a = b;
            } else {
                for _ in 0..BISECTION_STEPS {
                    if b - a <= 1e-3 * a {
                        break;
                    }
                    let mid = 0.5 * (a + b);
                    if ok(mid) {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
            }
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
