//! First-order low-pass filter and the encoder-difference velocity estimator.
//!
//! ## Discretisation
//! [`LowPass1`] is the exact zero-order-hold solution of `tau y' = x - y`
//! (`tau = 1 / (2 pi f_c)`) over one period, with the sample `x_k` taken as the value the
//! input held over the interval that has *just ended*, `[t_{k-1}, t_k]`:
//!
//! ```text
//! y_k = a y_{k-1} + (1 - a) x_k,     a = exp(-2 pi f_c T)
//! ```
//!
//! The pole is exactly `exp(-w_c T)` and the DC gain exactly 1 at any rate. Reading the
//! sample as belonging to the interval just ended (rather than the one about to start,
//! which gives `y_{k+1} = a y_k + (1 - a) x_k` and one extra period of delay) is the right
//! reading for the velocity estimator: the backward difference `(p_k - p_{k-1}) / T` *is*
//! the mean velocity over `[t_{k-1}, t_k]`.
//!
//! ## Non-finite input
//! A non-finite input leaves the state untouched, the last output is returned again, and
//! a counter ([`LowPass1::non_finite_inputs`]) is incremented so a supervisor can flag it.

use crate::error::ControlError;

/// Check that `value` is finite and strictly positive, naming `field` otherwise.
pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64, ControlError> {
    if !value.is_finite() {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!("must be finite, got {value}"),
        });
    }
    if value <= 0.0 {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!("must be > 0, got {value}"),
        });
    }
    Ok(value)
}

/// Check that `value` is finite and non-negative, naming `field` otherwise.
pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<f64, ControlError> {
    if !value.is_finite() {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!("must be finite, got {value}"),
        });
    }
    if value < 0.0 {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!("must be >= 0, got {value}"),
        });
    }
    Ok(value)
}

/// Check that a limit is strictly positive and not NaN (`+inf` means "no limit").
pub(crate) fn limit(field: &'static str, value: f64) -> Result<f64, ControlError> {
    if value.is_nan() || value <= 0.0 {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!("must be > 0 (f64::INFINITY for no limit), got {value}"),
        });
    }
    Ok(value)
}

/// Check that a filter bandwidth is positive and below the Nyquist frequency `1 / (2 T)`.
pub(crate) fn below_nyquist(
    field: &'static str,
    freq_hz: f64,
    period_s: f64,
) -> Result<f64, ControlError> {
    positive(field, freq_hz)?;
    let nyquist_hz = 0.5 / period_s;
    if freq_hz >= nyquist_hz {
        return Err(ControlError::InvalidParameter {
            field,
            problem: format!(
                "{freq_hz} Hz is at or above the Nyquist frequency {nyquist_hz} Hz of the sample period"
            ),
        });
    }
    Ok(freq_hz)
}

/// A first-order low-pass filter, exact ZOH discretisation (pole `exp(-2 pi f_c T)`,
/// unity DC gain). See the module docs for the timing convention.
#[derive(Debug, Clone, PartialEq)]
pub struct LowPass1 {
    /// Pole of the discrete filter, `exp(-2 pi f_c T)`.
    pole: f64,
    /// Filter output (and state).
    y: f64,
    /// Number of non-finite inputs rejected since construction or reset.
    rejected: u64,
}

impl LowPass1 {
    /// A filter with cut-off `cutoff_hz` (> 0, below Nyquist) sampled every `period_s` (> 0),
    /// starting at output 0.
    pub fn new(cutoff_hz: f64, period_s: f64) -> Result<Self, ControlError> {
        positive("period_s", period_s)?;
        below_nyquist("cutoff_hz", cutoff_hz, period_s)?;
        Ok(Self {
            pole: (-2.0 * core::f64::consts::PI * cutoff_hz * period_s).exp(),
            y: 0.0,
            rejected: 0,
        })
    }

    /// Set the output (and state) to `y` (non-finite `y` resets to 0) and clear the
    /// rejected-input counter.
    pub fn reset(&mut self, y: f64) {
        self.y = if y.is_finite() { y } else { 0.0 };
        self.rejected = 0;
    }

    /// Filter one sample `x` (the input over the period just ended) and return the output.
    /// A non-finite `x` is rejected: the state is held and the last output returned.
    pub fn step(&mut self, x: f64) -> f64 {
        if !x.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            return self.y;
        }
        // y_k = a y_{k-1} + (1 - a) x_k, written as a correction so y stays exactly at x
        // for a constant input (no rounding drift of the DC gain).
        self.y = x + self.pole * (self.y - x);
        self.y
    }

    /// The current output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// The discrete pole `exp(-2 pi f_c T)`.
    pub fn pole(&self) -> f64 {
        self.pole
    }

    /// Non-finite inputs rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}

/// Velocity from an encoder angle: the backward difference `(p_k - p_{k-1}) / T` (the
/// exact mean velocity over the period just ended) through a [`LowPass1`].
///
/// The filter removes the quantisation noise of the difference (one encoder count per
/// period is `2 pi / counts / T` rad/s, large at 1 kHz); its cut-off (about 150 Hz for
/// the arm cascade) sets the phase lag the velocity loop must tolerate.
///
/// A non-finite angle is rejected (held estimate, counter incremented); the next finite
/// angle is differenced against the last finite one over the true elapsed time, so a
/// dropped sample does not produce a velocity spike.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityEstimator {
    filter: LowPass1,
    period_s: f64,
    prev_pos_rad: f64,
    /// Periods elapsed since `prev_pos_rad` was taken (1 normally; more after rejections).
    periods_since_prev: u32,
    rejected: u64,
}

impl VelocityEstimator {
    /// An estimator with filter cut-off `cutoff_hz` (> 0, below Nyquist) at period
    /// `period_s` (> 0), starting at angle 0 and velocity 0.
    pub fn new(cutoff_hz: f64, period_s: f64) -> Result<Self, ControlError> {
        Ok(Self {
            filter: LowPass1::new(cutoff_hz, period_s)?,
            period_s,
            prev_pos_rad: 0.0,
            periods_since_prev: 1,
            rejected: 0,
        })
    }

    /// Restart at angle `pos_rad` at rest (velocity estimate 0): the next update
    /// differences against `pos_rad`, so a re-zeroed or re-homed encoder gives no spike.
    /// A non-finite `pos_rad` is taken as 0.
    pub fn reset(&mut self, pos_rad: f64) {
        self.reset_with_velocity(pos_rad, 0.0);
    }

    /// Restart at angle `pos_rad` moving at `vel_rad_s` (bumpless hand-over to a moving axis).
    pub fn reset_with_velocity(&mut self, pos_rad: f64, vel_rad_s: f64) {
        self.prev_pos_rad = if pos_rad.is_finite() { pos_rad } else { 0.0 };
        self.filter.reset(vel_rad_s);
        self.periods_since_prev = 1;
        self.rejected = 0;
    }

    /// Take the angle sampled now and return the filtered velocity, rad/s.
    pub fn update(&mut self, pos_rad: f64) -> f64 {
        if !pos_rad.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            self.periods_since_prev = self.periods_since_prev.saturating_add(1);
            return self.filter.output();
        }
        let elapsed_s = self.period_s * f64::from(self.periods_since_prev);
        let raw_rad_s = (pos_rad - self.prev_pos_rad) / elapsed_s;
        self.prev_pos_rad = pos_rad;
        self.periods_since_prev = 1;
        self.filter.step(raw_rad_s)
    }

    /// `periods` servo periods passed without a sample (the card missed ticks): the
    /// next update differences over the true elapsed time instead of one period, so a
    /// late host sees the mean velocity of the gap, not a spike of `1 + periods` times it.
    pub fn skip_periods(&mut self, periods: u64) {
        let n = u32::try_from(periods).unwrap_or(u32::MAX);
        self.periods_since_prev = self.periods_since_prev.saturating_add(n);
    }

    /// The current velocity estimate, rad/s.
    pub fn velocity_rad_s(&self) -> f64 {
        self.filter.output()
    }

    /// Non-finite angles (or differences that overflow) rejected since construction or
    /// the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
            .saturating_add(self.filter.non_finite_inputs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pole is exp(-w T) and a step response follows 1 - a^k exactly.
    #[test]
    fn lowpass_step_response_is_exact_zoh() {
        let (fc, t) = (150.0, 1e-3);
        let mut f = LowPass1::new(fc, t).unwrap();
        let a = (-2.0 * core::f64::consts::PI * fc * t).exp();
        assert!((f.pole() - a).abs() < 1e-15);
        for k in 1..=20 {
            let y = f.step(1.0);
            let expect = 1.0 - a.powi(k);
            assert!((y - expect).abs() < 1e-12, "k={k}: {y} vs {expect}");
        }
    }

    /// A ramp in angle is differentiated exactly (the filter has unity DC gain).
    #[test]
    fn velocity_of_a_ramp_converges_to_its_slope() {
        let t = 1e-3;
        let mut v = VelocityEstimator::new(150.0, t).unwrap();
        v.reset(0.3);
        let mut est = 0.0;
        for k in 1..=200 {
            est = v.update(0.3 + 2.5 * t * f64::from(k));
        }
        assert!((est - 2.5).abs() < 1e-9, "{est}");
    }

    /// A dropped (NaN) sample neither propagates nor makes a spike at the next sample.
    #[test]
    fn dropped_sample_is_bridged_over_the_true_elapsed_time() {
        let t = 1e-3;
        let mut v = VelocityEstimator::new(150.0, t).unwrap();
        v.reset_with_velocity(0.0, 1.0);
        let mut p = 0.0;
        for _ in 0..10 {
            p += t;
            v.update(p);
        }
        p += t;
        let held = v.update(f64::NAN);
        assert!(held.is_finite());
        assert_eq!(v.non_finite_inputs(), 1);
        p += t;
        let after = v.update(p);
        assert!((after - 1.0).abs() < 1e-9, "{after}");
    }

    /// Periods the card skipped (no sample at all) are spanned by the next difference:
    /// a constant-velocity axis still reads its velocity, not `1 + missed` times it.
    #[test]
    fn missed_periods_are_spanned_by_the_next_difference() {
        let t = 1e-3;
        let mut v = VelocityEstimator::new(150.0, t).unwrap();
        v.reset_with_velocity(0.0, 2.0);
        let mut p = 0.0;
        for _ in 0..10 {
            p += 2.0 * t;
            v.update(p);
        }
        // Four periods pass unseen, then the fifth is sampled.
        v.skip_periods(4);
        p += 5.0 * 2.0 * t;
        let after = v.update(p);
        assert!((after - 2.0).abs() < 1e-9, "{after}");
        // Without the notice the same gap reads as a five-fold spike (filtered).
        let mut w = VelocityEstimator::new(150.0, t).unwrap();
        w.reset_with_velocity(0.0, 2.0);
        let mut q = 0.0;
        for _ in 0..10 {
            q += 2.0 * t;
            w.update(q);
        }
        q += 5.0 * 2.0 * t;
        assert!(w.update(q) > 3.0);
    }

    /// Constructors name the bad field.
    #[test]
    fn bad_parameters_are_rejected_naming_the_field() {
        for (fc, t, field) in [
            (f64::NAN, 1e-3, "cutoff_hz"),
            (-1.0, 1e-3, "cutoff_hz"),
            (600.0, 1e-3, "cutoff_hz"),
            (10.0, 0.0, "period_s"),
            (10.0, f64::INFINITY, "period_s"),
        ] {
            match LowPass1::new(fc, t) {
                Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected error on {field}, got {other:?}"),
            }
        }
    }
}

/// A type-2 tracking velocity estimator on the encoder angle: the current observer of a
/// double integrator `[q, v]` (constant velocity between samples) with both discrete
/// poles at `p = exp(-2 pi f T)`:
///
/// ```text
/// xbar  = [q_hat + T v_hat, v_hat]
/// r     = q_k - xbar_1
/// x_hat = xbar + [l1, l2] r,      l1 = 1 - p^2,  l2 = (1 - p)^2 / T
/// ```
///
/// `(I - L C) Phi` has trace `2 - l1 - l2 T = 2p` and determinant `1 - l1 = p^2`. A ramp
/// is tracked with zero error (type 2), so at low frequency the estimate has almost no
/// lag, where a first-order filter on the encoder difference lags by `1 / (2 pi f_c)`.
/// No model torque is used: the estimator needs nothing but the angle.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingVelocity {
    l1: f64,
    l2_per_s: f64,
    period_s: f64,
    q_hat_rad: f64,
    v_hat_rad_s: f64,
    /// Periods since the last accepted angle (1 normally).
    periods_since: u32,
    rejected: u64,
}

impl TrackingVelocity {
    /// An estimator with bandwidth `bandwidth_hz` (> 0, below Nyquist) at `period_s`.
    pub fn new(bandwidth_hz: f64, period_s: f64) -> Result<Self, ControlError> {
        positive("period_s", period_s)?;
        below_nyquist("bandwidth_hz", bandwidth_hz, period_s)?;
        let [l1, l2_per_s] = Self::gains(bandwidth_hz, period_s);
        Ok(Self {
            l1,
            l2_per_s,
            period_s,
            q_hat_rad: 0.0,
            v_hat_rad_s: 0.0,
            periods_since: 1,
            rejected: 0,
        })
    }

    /// The gains `[l1, l2]` (l2 in 1/s) for a bandwidth and period.
    pub fn gains(bandwidth_hz: f64, period_s: f64) -> [f64; 2] {
        let p = (-2.0 * core::f64::consts::PI * bandwidth_hz * period_s).exp();
        [1.0 - p * p, (1.0 - p) * (1.0 - p) / period_s]
    }

    /// Restart at `pos_rad` moving at `vel_rad_s` (non-finite values taken as 0).
    pub fn reset(&mut self, pos_rad: f64, vel_rad_s: f64) {
        let f = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.q_hat_rad = f(pos_rad);
        self.v_hat_rad_s = f(vel_rad_s);
        self.periods_since = 1;
        self.rejected = 0;
    }

    /// Take the angle sampled now, return the velocity estimate, rad/s. A non-finite
    /// angle is rejected (the estimate held; the next angle is predicted over the gap).
    pub fn update(&mut self, pos_rad: f64) -> f64 {
        if !pos_rad.is_finite() {
            self.rejected = self.rejected.saturating_add(1);
            self.periods_since = self.periods_since.saturating_add(1);
            return self.v_hat_rad_s;
        }
        let n = f64::from(self.periods_since);
        let q_bar = self.q_hat_rad + n * self.period_s * self.v_hat_rad_s;
        let r = pos_rad - q_bar;
        let q_new = q_bar + self.l1 * r;
        let v_new = self.v_hat_rad_s + self.l2_per_s * r / n;
        if !(q_new.is_finite() && v_new.is_finite()) {
            self.rejected = self.rejected.saturating_add(1);
            return self.v_hat_rad_s;
        }
        self.q_hat_rad = q_new;
        self.v_hat_rad_s = v_new;
        self.periods_since = 1;
        self.v_hat_rad_s
    }

    /// `periods` periods passed without a sample.
    pub fn skip_periods(&mut self, periods: u64) {
        let n = u32::try_from(periods).unwrap_or(u32::MAX);
        self.periods_since = self.periods_since.saturating_add(n);
    }

    /// The current estimate, rad/s.
    pub fn velocity_rad_s(&self) -> f64 {
        self.v_hat_rad_s
    }

    /// This estimator's gains `[l1, l2]` (l2 in 1/s).
    pub fn gain_pair(&self) -> [f64; 2] {
        [self.l1, self.l2_per_s]
    }

    /// Angles rejected since construction or the last reset.
    pub fn non_finite_inputs(&self) -> u64 {
        self.rejected
    }
}
