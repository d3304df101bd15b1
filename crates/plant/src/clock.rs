//! Simulated time with compensated summation.
//!
//! A plant's time is the sum of its `advance` steps. Summed naively, 1e6 steps of 10 us
//! drift by ~1e-11 s, which shifts the phase of an 80 Hz disturbance measurably against
//! a reference computed as `k T`. Neumaier's compensated sum keeps the total within a
//! rounding of the exact sum at the cost of a few additions per tick.

/// Compensated running sum of time steps, s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct SimClock {
    sum_s: f64,
    compensation_s: f64,
}

impl SimClock {
    /// Add one step.
    #[inline]
    pub(crate) fn advance(&mut self, dt_s: f64) {
        let t = self.sum_s + dt_s;
        if self.sum_s.abs() >= dt_s.abs() {
            self.compensation_s += (self.sum_s - t) + dt_s;
        } else {
            self.compensation_s += (dt_s - t) + self.sum_s;
        }
        self.sum_s = t;
    }

    /// Current time, s.
    #[inline]
    pub(crate) fn now_s(&self) -> f64 {
        self.sum_s + self.compensation_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1e6 steps of 1e-5 s sum to 10 s within one rounding.
    #[test]
    fn long_sum_is_exact_to_rounding() {
        let mut c = SimClock::default();
        for _ in 0..1_000_000 {
            c.advance(1e-5);
        }
        assert!(
            (c.now_s() - 10.0).abs() <= 2.0 * f64::EPSILON * 10.0,
            "{}",
            c.now_s()
        );
    }
}
