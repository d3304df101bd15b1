//! Error statistics accumulated online (no storage): mean absolute value (AIAE), RMS and
//! maximum of a signal over the metrics window.

use serde::Serialize;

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

    /// Time-mean of |x| (the paper's AIAE for uniformly sampled x); 0 when empty.
    pub fn mean_abs(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum_abs / self.n as f64
        }
    }

    /// Root mean square; 0 when empty.
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }

    /// Largest |x|.
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }

    /// `{rms, aiae, max}` scaled by `scale` (e.g. 1e6 for metres to micrometres).
    pub fn contour(&self, scale: f64) -> ContourMetrics {
        ContourMetrics {
            rms: self.rms() * scale,
            aiae: self.mean_abs() * scale,
            max: self.max_abs() * scale,
        }
    }

    /// `{rms, max}`.
    pub fn rms_max(&self) -> RmsMax {
        RmsMax {
            rms: self.rms(),
            max: self.max_abs(),
        }
    }
}

/// Contour-error metrics, micrometres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ContourMetrics {
    /// Root mean square.
    pub rms: f64,
    /// Average of the integral of the absolute error (time-mean of |e|).
    pub aiae: f64,
    /// Maximum.
    pub max: f64,
}

/// RMS and maximum of an error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct RmsMax {
    /// Root mean square.
    pub rms: f64,
    /// Maximum of the absolute value.
    pub max: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For a square wave of amplitude a, mean |x| = rms = max = a; for a sine sampled
    /// over whole periods, rms = a / sqrt 2 and mean |x| = 2a / pi.
    #[test]
    fn known_signals() {
        let mut s = ErrorStats::default();
        for k in 0..100 {
            s.push(if k % 2 == 0 { 3.0 } else { -3.0 });
        }
        assert_eq!((s.mean_abs(), s.rms(), s.max_abs()), (3.0, 3.0, 3.0));
        let mut s = ErrorStats::default();
        let n = 100_000;
        for k in 0..n {
            s.push(2.0 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).sin());
        }
        assert!((s.rms() - 2.0 / 2f64.sqrt()).abs() < 1e-9);
        assert!((s.mean_abs() - 4.0 / std::f64::consts::PI).abs() < 1e-6);
        assert_eq!(ErrorStats::default().rms(), 0.0);
    }
}
