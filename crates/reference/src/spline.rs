//! Interpolating splines with continuous acceleration: the clamped cubic spline (C2) and
//! the quintic spline (C4), both with the end slopes given (and for the quintic the end
//! curvatures too), solved by a banded elimination in O(n).

use serde::{Deserialize, Serialize};

use crate::band::Band;
use crate::poly::{Piecewise, Poly5};

/// Which spline interpolates the waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum SplineOrder {
    /// Cubic spline: position, velocity and acceleration continuous at every waypoint;
    /// the end velocities are given (zero for a move from rest), the end accelerations
    /// are what the spline needs.
    #[default]
    Cubic,
    /// Quintic spline: continuous up to the fourth derivative (so jerk is continuous
    /// too); the end velocities and accelerations are given (zero from rest to rest).
    Quintic,
}

/// The spline of `order` through `(t[i], y[i])` (`t` strictly increasing, at least two
/// points) with slope and curvature `start = (dy, ddy)` at `t[0]` and `end` at the last
/// knot (the cubic uses the slopes only). `None` when the system is singular (it is not
/// for strictly increasing knots) or the input is not finite.
pub fn interpolate(
    order: SplineOrder,
    t: &[f64],
    y: &[f64],
    start: (f64, f64),
    end: (f64, f64),
) -> Option<Piecewise> {
    let n = t.len();
    if n < 2 || y.len() != n {
        return None;
    }
    if t.windows(2)
        .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        || !y.iter().chain(t).all(|v| v.is_finite())
    {
        return None;
    }
    let pieces = match order {
        SplineOrder::Cubic => cubic(t, y, start.0, end.0)?,
        SplineOrder::Quintic => quintic(t, y, start, end)?,
    };
    Some(Piecewise::new(t.to_vec(), pieces).with_end_value(y[n - 1]))
}

/// Clamped cubic: unknown second derivatives `M_i` (tridiagonal system).
fn cubic(t: &[f64], y: &[f64], v0: f64, vn: f64) -> Option<Vec<Poly5>> {
    let n = t.len() - 1; // intervals
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let slope: Vec<f64> = (0..n).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    let mut m = Band::new(n + 1, 1, 1);
    let mut b = vec![0.0; n + 1];
    m.add(0, 0, 2.0 * h[0]);
    m.add(0, 1, h[0]);
    b[0] = 6.0 * (slope[0] - v0);
    for i in 1..n {
        m.add(i, i - 1, h[i - 1]);
        m.add(i, i, 2.0 * (h[i - 1] + h[i]));
        m.add(i, i + 1, h[i]);
        b[i] = 6.0 * (slope[i] - slope[i - 1]);
    }
    m.add(n, n - 1, h[n - 1]);
    m.add(n, n, 2.0 * h[n - 1]);
    b[n] = 6.0 * (vn - slope[n - 1]);
    m.solve(&mut b)?;
    Some(
        (0..n)
            .map(|i| {
                let (mi, mj) = (b[i], b[i + 1]);
                let c1 = slope[i] - h[i] * (2.0 * mi + mj) / 6.0;
                Poly5([y[i], c1, 0.5 * mi, (mj - mi) / (6.0 * h[i]), 0.0, 0.0])
            })
            .collect(),
    )
}

/// Third and fourth derivatives at both ends of the quintic Hermite piece of length `h`,
/// as linear maps of `(y0, v0, a0, y1, v1, a1)`: `[d3(0), d4(0), d3(h), d4(h)]`.
fn end_derivative_maps(h: f64) -> [[f64; 6]; 4] {
    let mut out = [[0.0; 6]; 4];
    for k in 0..6 {
        let mut e = [0.0; 6];
        e[k] = 1.0;
        let p = Poly5::hermite(e[0], e[1], e[2], e[3], e[4], e[5], h);
        out[0][k] = p.eval(0.0).d3;
        out[1][k] = p.d4(0.0);
        out[2][k] = p.eval(h).d3;
        out[3][k] = p.d4(h);
    }
    out
}

/// Quintic: unknown `(v_i, a_i)` at every knot; the ends are fixed by identity rows,
/// the interior by continuity of the third and fourth derivatives.
fn quintic(t: &[f64], y: &[f64], start: (f64, f64), end: (f64, f64)) -> Option<Vec<Poly5>> {
    let n = t.len() - 1;
    let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let maps: Vec<[[f64; 6]; 4]> = h.iter().map(|&hi| end_derivative_maps(hi)).collect();
    let size = 2 * (n + 1);
    let mut m = Band::new(size, 3, 3);
    let mut b = vec![0.0; size];
    m.add(0, 0, 1.0);
    b[0] = start.0;
    m.add(1, 1, 1.0);
    b[1] = start.1;
    m.add(2 * n, 2 * n, 1.0);
    b[2 * n] = end.0;
    m.add(2 * n + 1, 2 * n + 1, 1.0);
    b[2 * n + 1] = end.1;
    for i in 1..n {
        let (l, r) = (&maps[i - 1], &maps[i]);
        let scale = 0.5 * (h[i - 1] + h[i]);
        for (row, (end_l, start_r), pow) in [(2 * i, (2usize, 0usize), 3), (2 * i + 1, (3, 1), 4)] {
            let s = scale.powi(pow);
            // left piece: (y_{i-1}, v_{i-1}, a_{i-1}, y_i, v_i, a_i) at its end ...
            let cl = &l[end_l];
            // ... minus the right piece (y_i, v_i, a_i, y_{i+1}, v_{i+1}, a_{i+1}) at its start
            let cr = &r[start_r];
            m.add(row, 2 * (i - 1), s * cl[1]);
            m.add(row, 2 * (i - 1) + 1, s * cl[2]);
            m.add(row, 2 * i, s * (cl[4] - cr[1]));
            m.add(row, 2 * i + 1, s * (cl[5] - cr[2]));
            m.add(row, 2 * (i + 1), -s * cr[4]);
            m.add(row, 2 * (i + 1) + 1, -s * cr[5]);
            b[row] = -s * (cl[0] * y[i - 1] + cl[3] * y[i] - cr[0] * y[i] - cr[3] * y[i + 1]);
        }
    }
    m.solve(&mut b)?;
    Some(
        (0..n)
            .map(|i| {
                Poly5::hermite(
                    y[i],
                    b[2 * i],
                    b[2 * i + 1],
                    y[i + 1],
                    b[2 * i + 2],
                    b[2 * i + 3],
                    h[i],
                )
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knots() -> (Vec<f64>, Vec<f64>) {
        // uneven spacing (ratios up to ~8) and a sign change in the data
        let t = vec![0.0, 0.1, 0.35, 0.4, 1.2, 1.5, 2.0];
        let y = vec![0.0, 0.02, -0.01, 0.03, 0.05, 0.04, 0.0];
        (t, y)
    }

    /// The quintic Hermite piece takes the given value, slope and curvature at both ends.
    #[test]
    fn hermite_matches_end_data() {
        let p = Poly5::hermite(1.0, -2.0, 3.0, 0.5, 0.25, -1.5, 0.7);
        let a = p.eval(0.0);
        let b = p.eval(0.7);
        for (got, want) in [
            (a.f, 1.0),
            (a.d1, -2.0),
            (a.d2, 3.0),
            (b.f, 0.5),
            (b.d1, 0.25),
            (b.d2, -1.5),
        ] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    /// Both splines pass through every knot, meet the end conditions, and are continuous
    /// in value, first and second derivative at every interior knot; the quintic is also
    /// continuous in the third and fourth derivative.
    #[test]
    fn splines_interpolate_with_continuity() {
        let (t, y) = knots();
        for order in [SplineOrder::Cubic, SplineOrder::Quintic] {
            let s = interpolate(order, &t, &y, (0.0, 0.0), (0.0, 0.0)).unwrap();
            let p = s.pieces();
            assert!(p[0].eval(0.0).d1.abs() < 1e-12);
            let hn = t[t.len() - 1] - t[t.len() - 2];
            assert!(p[p.len() - 1].eval(hn).d1.abs() < 1e-12);
            if order == SplineOrder::Quintic {
                assert!(p[0].eval(0.0).d2.abs() < 1e-12);
                assert!(p[p.len() - 1].eval(hn).d2.abs() < 1e-12);
            }
            for i in 0..p.len() {
                let h = t[i + 1] - t[i];
                assert!((p[i].value(0.0) - y[i]).abs() < 1e-15);
                assert!((p[i].value(h) - y[i + 1]).abs() < 1e-12, "{order:?} {i}");
            }
            for i in 1..p.len() {
                let h = t[i] - t[i - 1];
                let (l, r) = (p[i - 1].eval(h), p[i].eval(0.0));
                let scale = 1.0 / h.min(t[i + 1] - t[i]);
                assert!((l.d1 - r.d1).abs() < 1e-10 * scale, "{order:?} v at {i}");
                assert!(
                    (l.d2 - r.d2).abs() < 1e-9 * scale * scale,
                    "{order:?} a at {i}"
                );
                if order == SplineOrder::Quintic {
                    assert!((l.d3 - r.d3).abs() < 1e-7 * scale.powi(3), "jerk at {i}");
                    let (l4, r4) = (p[i - 1].d4(h), p[i].d4(0.0));
                    assert!((l4 - r4).abs() < 1e-6 * scale.powi(4), "snap at {i}");
                }
            }
        }
    }

    /// A spline reproduces a polynomial of its own degree exactly (the cubic a cubic
    /// with matching end slopes), so the systems are assembled right.
    #[test]
    fn reproduces_polynomials() {
        let f = |x: f64| 0.3 - x + 2.0 * x * x - 0.5 * x * x * x;
        let df = |x: f64| -1.0 + 4.0 * x - 1.5 * x * x;
        let ddf = |x: f64| 4.0 - 3.0 * x;
        let t = [0.0, 0.3, 0.5, 1.1, 2.0];
        let y: Vec<f64> = t.iter().map(|&x| f(x)).collect();
        for order in [SplineOrder::Cubic, SplineOrder::Quintic] {
            let s = interpolate(order, &t, &y, (df(0.0), ddf(0.0)), (df(2.0), ddf(2.0))).unwrap();
            let mut hint = 0;
            for k in 0..=200 {
                let x = k as f64 * 0.01;
                let v = s.eval(x, &mut hint);
                assert!((v.f - f(x)).abs() < 1e-12, "{order:?} at {x}");
            }
        }
    }

    /// Bad input is refused, not solved: non-increasing knots, NaN, a single point.
    #[test]
    fn refuses_bad_input() {
        let z = (0.0, 0.0);
        assert!(interpolate(SplineOrder::Cubic, &[0.0, 1.0, 1.0], &[0.0; 3], z, z).is_none());
        assert!(interpolate(SplineOrder::Quintic, &[0.0, 1.0], &[0.0, f64::NAN], z, z).is_none());
        assert!(interpolate(SplineOrder::Cubic, &[0.0], &[0.0], z, z).is_none());
    }
}
