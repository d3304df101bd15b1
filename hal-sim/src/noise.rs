//! The card's seeded noise source.
//!
//! SplitMix64 (Steele, Lea, Flood 2014) for uniform bits, and the Irwin-Hall sum of
//! twelve uniforms for an approximately standard normal variate. The sum needs only
//! additions, so the same seed gives bit-identical noise on every platform (no `ln` or
//! `cos` from the system math library), and it is bounded at 6 sigma, which keeps a
//! noise draw from ever looking like a wrapped counter.

/// Seeded, allocation-free noise generator.
#[derive(Debug, Clone)]
pub(crate) struct NoiseSource {
    state: u64,
}

impl NoiseSource {
    /// A stream for `seed`. The seed is offset by a fixed constant so that a plant
    /// disturbance seeded with the same number (also SplitMix64) draws a different
    /// stream.
    pub(crate) fn new(seed: u64) -> Self {
        NoiseSource {
            state: seed ^ 0x6A09_E667_F3BC_C909,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Approximately N(0, 1): the sum of 12 uniforms has mean 6 and variance 1.
    pub(crate) fn standard_normal(&mut self) -> f64 {
        let mut sum = 0.0;
        for _ in 0..12 {
            sum += self.uniform();
        }
        sum - 6.0
    }
}

#[cfg(test)]
mod tests {
    use super::NoiseSource;

    /// The variate has mean ~0 and variance ~1 and never leaves +-6.
    #[test]
    fn standard_normal_moments_and_bounds() {
        let mut n = NoiseSource::new(42);
        let count = 200_000;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for _ in 0..count {
            let x = n.standard_normal();
            assert!(x.abs() <= 6.0);
            sum += x;
            sum_sq += x * x;
        }
        let mean = sum / f64::from(count);
        let var = sum_sq / f64::from(count) - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }

    /// Same seed, same stream; different seeds, different streams.
    #[test]
    fn seeded() {
        let draw = |seed| {
            let mut n = NoiseSource::new(seed);
            [
                n.standard_normal(),
                n.standard_normal(),
                n.standard_normal(),
            ]
        };
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
    }
}
