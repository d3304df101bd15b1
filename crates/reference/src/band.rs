//! A banded linear solver (Gaussian elimination with partial pivoting), for the spline
//! systems: O(n) in the number of unknowns for a fixed bandwidth.

/// A square matrix with `kl` sub-diagonals and `ku` super-diagonals, stored by rows with
/// room for the fill-in of partial pivoting (`ku + kl` super-diagonals).
#[derive(Debug, Clone)]
pub(crate) struct Band {
    n: usize,
    kl: usize,
    /// Stored width of a row: `kl` to the left of the diagonal, `ku + kl` to the right.
    w: usize,
    a: Vec<f64>,
}

impl Band {
    /// An `n x n` zero matrix of the given bandwidths.
    pub(crate) fn new(n: usize, kl: usize, ku: usize) -> Self {
        let w = 2 * kl + ku + 1;
        Band {
            n,
            kl,
            w,
            a: vec![0.0; n * w],
        }
    }

    fn idx(&self, r: usize, c: usize) -> Option<usize> {
        // column c sits at offset c + kl - r in row r
        let off = (c + self.kl).checked_sub(r)?;
        (off < self.w && r < self.n && c < self.n).then_some(r * self.w + off)
    }

    /// Add `v` to entry `(r, c)` (ignored outside the band: the callers stay inside).
    pub(crate) fn add(&mut self, r: usize, c: usize, v: f64) {
        if let Some(i) = self.idx(r, c) {
            self.a[i] += v;
        }
    }

    fn get(&self, r: usize, c: usize) -> f64 {
        self.idx(r, c).map_or(0.0, |i| self.a[i])
    }

    fn set(&mut self, r: usize, c: usize, v: f64) {
        if let Some(i) = self.idx(r, c) {
            self.a[i] = v;
        }
    }

    /// Solve `A x = b` in place of `b`; `None` when the matrix is singular.
    pub(crate) fn solve(mut self, b: &mut [f64]) -> Option<()> {
        let n = self.n;
        let kl = self.kl;
        let right = self.w - kl - 1; // super-diagonals after fill-in
        for k in 0..n {
            // pivot among rows k..=k+kl
            let last = (k + kl).min(n - 1);
            let mut p = k;
            let mut best = self.get(k, k).abs();
            for r in k + 1..=last {
                let v = self.get(r, k).abs();
                if v > best {
                    best = v;
                    p = r;
                }
            }
            if best.is_nan() || best <= 0.0 || best.is_infinite() {
                return None;
            }
            let cmax = (k + right).min(n - 1);
            if p != k {
                for c in k..=cmax {
                    let (x, y) = (self.get(k, c), self.get(p, c));
                    self.set(k, c, y);
                    self.set(p, c, x);
                }
                b.swap(k, p);
            }
            let piv = self.get(k, k);
            for r in k + 1..=last {
                let f = self.get(r, k) / piv;
                if f == 0.0 {
                    continue;
                }
                self.set(r, k, 0.0);
                for c in k + 1..=cmax {
                    let v = self.get(r, c) - f * self.get(k, c);
                    self.set(r, c, v);
                }
                b[r] -= f * b[k];
            }
        }
        for k in (0..n).rev() {
            let cmax = (k + right).min(n - 1);
            let mut s = b[k];
            for (c, bc) in b.iter().enumerate().take(cmax + 1).skip(k + 1) {
                s -= self.get(k, c) * bc;
            }
            b[k] = s / self.get(k, k);
            if !b[k].is_finite() {
                return None;
            }
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A banded system with a zero leading pivot (which needs pivoting) is solved to
    /// rounding: the residual of the solution is below 1e-12.
    #[test]
    fn solves_with_pivoting() {
        let n = 9;
        let mut m = Band::new(n, 2, 2);
        let mut dense = vec![vec![0.0; n]; n];
        for r in 0..n {
            for c in r.saturating_sub(2)..=(r + 2).min(n - 1) {
                let v = if r == c && r == 0 {
                    0.0
                } else {
                    ((r * 7 + c * 3) % 11) as f64 - 4.0
                };
                m.add(r, c, v);
                dense[r][c] = v;
            }
        }
        let x_true: Vec<f64> = (0..n).map(|i| i as f64 * 0.5 - 1.0).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|r| (0..n).map(|c| dense[r][c] * x_true[c]).sum())
            .collect();
        m.solve(&mut b).unwrap();
        for i in 0..n {
            assert!(
                (b[i] - x_true[i]).abs() < 1e-12,
                "{i}: {} vs {}",
                b[i],
                x_true[i]
            );
        }
    }

    /// A singular system is reported, not solved into infinities.
    #[test]
    fn singular_is_none() {
        let mut m = Band::new(2, 1, 1);
        m.add(0, 0, 1.0);
        m.add(0, 1, 2.0);
        m.add(1, 0, 2.0);
        m.add(1, 1, 4.0);
        assert!(m.solve(&mut [1.0, 2.0]).is_none());
    }
}
