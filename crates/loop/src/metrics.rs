//! Error statistics accumulated online (no storage): mean absolute value (AIAE), RMS and
//! maximum of a signal over the metrics window.

/// Running statistics of |x|.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorStats {
    sum_abs: f64,
    sum_sq: f64,
    max_abs: f64,
    n: u64,
}

impl ErrorStats {
    /// Add one sample.
    pub fn push(&mut self, x: f64) {
        let a = x.abs();
        self.sum_abs += a;
        self.sum_sq += a * a;
        if a > self.max_abs {
            self.max_abs = a;
        }
        self.n += 1;
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Time-mean of |x| (the paper's AIAE for uniformly sampled x); `None` when empty.
    pub fn mean_abs(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum_abs / self.n as f64)
    }

    /// Root mean square; `None` when empty.
    pub fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }

    /// Largest |x|; `None` when empty.
    pub fn max_abs(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max_abs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For a square wave of amplitude a, mean |x| = rms = max = a; for a sine sampled
    /// over whole periods, rms = a / sqrt 2 and mean |x| = 2a / pi; an empty window has
    /// no value at all (not zero).
    #[test]
    fn known_signals() {
        let mut s = ErrorStats::default();
        for k in 0..100 {
            s.push(if k % 2 == 0 { 3.0 } else { -3.0 });
        }
        assert_eq!(
            (s.mean_abs(), s.rms(), s.max_abs()),
            (Some(3.0), Some(3.0), Some(3.0))
        );
        let mut s = ErrorStats::default();
        let n = 100_000;
        for k in 0..n {
            s.push(2.0 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).sin());
        }
        assert!((s.rms().unwrap() - 2.0 / 2f64.sqrt()).abs() < 1e-9);
        assert!((s.mean_abs().unwrap() - 4.0 / std::f64::consts::PI).abs() < 1e-6);
        let empty = ErrorStats::default();
        assert_eq!(
            (empty.rms(), empty.mean_abs(), empty.max_abs()),
            (None, None, None)
        );
    }
}
