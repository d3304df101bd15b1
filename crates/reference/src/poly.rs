//! Polynomials of degree at most five in a local variable, the quintic Hermite
//! interpolant, and piecewise polynomials with a cached interval search.
//!
//! Everything a reference evaluates per tick goes through [`Poly5::eval`] (Horner, no
//! allocation) and [`Piecewise::locate`] (a cached index moved by one step at a time,
//! so a monotone sweep costs O(1) per call).

/// `c0 + c1 x + ... + c5 x^5`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Poly5(pub [f64; 6]);

/// A polynomial's value and first three derivatives at one point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PolyPoint {
    /// Value.
    pub f: f64,
    /// First derivative.
    pub d1: f64,
    /// Second derivative.
    pub d2: f64,
    /// Third derivative.
    pub d3: f64,
}

impl Poly5 {
    /// The constant `c`.
    pub fn constant(c: f64) -> Self {
        Poly5([c, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    /// Value at `x`.
    #[inline]
    pub fn value(&self, x: f64) -> f64 {
        let c = &self.0;
        ((((c[5] * x + c[4]) * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]
    }

    /// First derivative at `x`.
    #[inline]
    pub fn d1(&self, x: f64) -> f64 {
        let c = &self.0;
        (((5.0 * c[5] * x + 4.0 * c[4]) * x + 3.0 * c[3]) * x + 2.0 * c[2]) * x + c[1]
    }

    /// Value and the first three derivatives at `x`.
    #[inline]
    pub fn eval(&self, x: f64) -> PolyPoint {
        let c = &self.0;
        PolyPoint {
            f: self.value(x),
            d1: self.d1(x),
            d2: ((20.0 * c[5] * x + 12.0 * c[4]) * x + 6.0 * c[3]) * x + 2.0 * c[2],
            d3: (60.0 * c[5] * x + 24.0 * c[4]) * x + 6.0 * c[3],
        }
    }

    /// The fourth derivative at `x`.
    pub fn d4(&self, x: f64) -> f64 {
        120.0 * self.0[5] * x + 24.0 * self.0[4]
    }

    /// `int_0^x p(u) du`.
    #[inline]
    pub fn integral(&self, x: f64) -> f64 {
        let c = &self.0;
        (((((c[5] / 6.0 * x + c[4] / 5.0) * x + c[3] / 4.0) * x + c[2] / 3.0) * x + c[1] / 2.0) * x
            + c[0])
            * x
    }

    /// The same curve in the variable `u = x / h` (`q(u) = p(h u)`).
    pub fn rescaled(&self, h: f64) -> Self {
        let mut out = self.0;
        let mut hk = 1.0;
        for c in &mut out {
            *c *= hk;
            hk *= h;
        }
        Poly5(out)
    }

    /// The quintic on `x` in `[0, h]` with value, slope and curvature `(y0, d0, dd0)` at
    /// `x = 0` and `(y1, d1, dd1)` at `x = h` (the quintic Hermite interpolant).
    pub fn hermite(y0: f64, d0: f64, dd0: f64, y1: f64, d1: f64, dd1: f64, h: f64) -> Self {
        let dy = y1 - y0;
        let h2 = h * h;
        let c3 = (20.0 * dy - (8.0 * d1 + 12.0 * d0) * h - (3.0 * dd0 - dd1) * h2) / (2.0 * h2 * h);
        let c4 = (-30.0 * dy + (14.0 * d1 + 16.0 * d0) * h + (3.0 * dd0 - 2.0 * dd1) * h2)
            / (2.0 * h2 * h2);
        let c5 = (12.0 * dy - 6.0 * (d1 + d0) * h - (dd0 - dd1) * h2) / (2.0 * h2 * h2 * h);
        Poly5([y0, d0, 0.5 * dd0, c3, c4, c5])
    }
}

/// A function made of polynomial pieces: piece `i` holds on `[knots[i], knots[i+1])` in
/// the local variable `x = t - knots[i]`. Before the first knot the first piece's start
/// value holds, after the last knot its end value (with zero derivatives).
#[derive(Debug, Clone, PartialEq)]
pub struct Piecewise {
    knots: Vec<f64>,
    pieces: Vec<Poly5>,
    end_value: f64,
}

impl Piecewise {
    /// Pieces on the intervals between `knots` (`pieces.len() + 1 == knots.len()`,
    /// knots strictly increasing: checked by the callers that build one).
    pub fn new(knots: Vec<f64>, pieces: Vec<Poly5>) -> Self {
        debug_assert_eq!(knots.len(), pieces.len() + 1);
        let n = pieces.len();
        let end_value = if n == 0 {
            0.0
        } else {
            pieces[n - 1].value(knots[n] - knots[n - 1])
        };
        Piecewise {
            knots,
            pieces,
            end_value,
        }
    }

    /// The same with the value held after the last knot given exactly (an
    /// interpolated end point, not the last piece's rounded value there).
    pub fn with_end_value(mut self, end_value: f64) -> Self {
        self.end_value = end_value;
        self
    }

    /// The knots.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The pieces.
    pub fn pieces(&self) -> &[Poly5] {
        &self.pieces
    }

    /// Index of the piece holding `t` (clamped to the first and last piece), found from
    /// `hint` by stepping: O(1) for a monotone sweep.
    #[inline]
    pub fn locate(&self, t: f64, hint: usize) -> usize {
        let n = self.pieces.len();
        let mut i = hint.min(n.saturating_sub(1));
        while i > 0 && t < self.knots[i] {
            i -= 1;
        }
        while i + 1 < n && t >= self.knots[i + 1] {
            i += 1;
        }
        i
    }

    /// Value and derivatives at `t`; `hint` is updated to the piece used. Outside the
    /// knots the end values hold with zero derivatives.
    #[inline]
    pub fn eval(&self, t: f64, hint: &mut usize) -> PolyPoint {
        let n = self.pieces.len();
        if n == 0 {
            return PolyPoint::default();
        }
        if t <= self.knots[0] {
            *hint = 0;
            return PolyPoint {
                f: self.pieces[0].0[0],
                ..PolyPoint::default()
            };
        }
        if t >= self.knots[n] {
            *hint = n - 1;
            return PolyPoint {
                f: self.end_value,
                ..PolyPoint::default()
            };
        }
        let i = self.locate(t, *hint);
        *hint = i;
        self.pieces[i].eval(t - self.knots[i])
    }
}
