//! The card's input delay, measured through the trait: how many periods pass between
//! the write of a torque command and the period over which the drive applies it.
//!
//! During the latency experiment ([`crate::Schedule::latency`]) a joint slides at
//! constant velocity in closed loop while a pseudo-random binary torque of a few per
//! cent of its limit is added to the loop's command, one value per tick. A torque `u`
//! written at tick `k` and applied (held) over the period `[k + d, k + d + 1]` first moves
//! the encoder's centred second difference `a_m = q_{m+1} - 2 q_m + q_{m-1}` at `m = k + d`:
//! nothing the torque does can show earlier. For a pure inertia `J` the response is
//! `T^2 u / (2 J)` at `m = k + d` and again at `k + d + 1`; the sliding friction's fast
//! part (the bristles' damping `sigma1` and `sigma2`) takes some of the second off, so the
//! first lag carries the largest response (`h_d`).
//!
//! The response `h_j` of `a_m` to the applied torque `u_{m-j}` (lags `0..=L`, with an
//! intercept) is fitted by **instrumental variables**, with the dither `r_{m-j}` as the
//! instruments: `h = (Z^T X)^-1 Z^T a`, `X` the applied torques, `Z` the dithers. Plain
//! least squares on `u` would be biased, because the loop's feedback part of `u` is
//! computed from the same quantised encoder readings that make up `a_m` (the classic
//! bias of closed-loop identification); regressing on the dither alone would fit the
//! whole closed loop's response, whose slow tail (the position loop's) is longer than
//! any short fit and stays in the residual as noise. The dither is exogenous and white,
//! so the estimate is consistent, and the plant's own response to torque is short. The
//! delay is the first lag whose response reaches half the largest; the lags before it
//! must be near zero (their largest magnitude relative to `h_d` is the `precursor`, a
//! quality figure). Only encoder counts, the DAC's quantised output and the commanded
//! dither are used, as on a rig.

use crate::controller::Row;
use crate::map::{Geometry, window};
use crate::schedule::LatencyPlan;

/// One axis' measured input delay.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyEstimate {
    /// The axis (0-based).
    pub axis: usize,
    /// Periods between the write of a command and the period over which it is applied,
    /// ticks (0 for a card that applies a command over the period after its write).
    /// The card's `transport_delay_ticks`; the observer's `nominal_input_delay_ticks`.
    pub delay_ticks: usize,
    /// The fitted response `h_j` of the second difference to the applied torque, joint
    /// rad per joint N m, for lags `j = 0..=max_lag`.
    pub response_rad_per_nm: Vec<f64>,
    /// Largest `|h_j|` before the delay relative to `h_d` (0 when `d = 0`): near 0 when
    /// nothing responds before the delay, as it must.
    pub precursor: f64,
    /// Samples in the fit.
    pub samples: usize,
}

/// Largest precursor for a usable estimate.
pub const MAX_PRECURSOR: f64 = 0.2;

impl LatencyEstimate {
    /// Why the estimate is not to be trusted (empty: it passes).
    pub fn issues(&self) -> Vec<String> {
        let mut v = Vec::new();
        let a = self.axis + 1;
        let peak = self
            .response_rad_per_nm
            .get(self.delay_ticks)
            .copied()
            .unwrap_or(f64::NAN);
        if !(peak.is_finite() && peak > 0.0) {
            v.push(format!(
                "axis {a}: the latency response has no positive peak ({peak:.3e} rad per N m): check the torque and encoder signs"
            ));
        } else if !crate::at_most(self.precursor, MAX_PRECURSOR) {
            v.push(format!(
                "axis {a}: the latency response is not clean (before lag {} it reaches {:.0} % of the peak, at most {:.0} % allowed): raise latency_dither_fraction or latency_measure_s",
                self.delay_ticks,
                100.0 * self.precursor,
                100.0 * MAX_PRECURSOR
            ));
        }
        v
    }
}

/// Solve the `n x n` system `a x = b` (row-major) by Gaussian elimination with partial
/// pivoting; `None` if it is singular to working precision.
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for col in 0..n {
        let piv =
            (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        if a[piv * n + col].abs() <= 1e-13 * scale {
            return None;
        }
        if piv != col {
            for k in 0..n {
                a.swap(piv * n + k, col * n + k);
            }
            b.swap(piv, col);
        }
        for i in col + 1..n {
            let f = a[i * n + col] / a[col * n + col];
            if f != 0.0 {
                for k in col..n {
                    a[i * n + k] -= f * a[col * n + k];
                }
                b[i] -= f * b[col];
            }
        }
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    Some(b)
}

/// Estimate the delay of `plan`'s axis from the recorded `rows` (lags `0..=max_lag`).
/// `None` with too few contiguous samples or a singular fit.
pub(crate) fn estimate(
    rows: &[Row],
    plan: &LatencyPlan,
    g: &Geometry,
    max_lag: usize,
) -> Option<LatencyEstimate> {
    let ax = plan.axis;
    let n = max_lag + 2; // intercept + lags 0..=max_lag
    let mut ztx = vec![0.0; n * n];
    let mut zty = vec![0.0; n];
    let mut x = vec![0.0; n];
    let mut z = vec![0.0; n];
    let mut samples = 0usize;
    for [t0, t1] in plan.windows_s {
        let w = window(rows, g.period_s, t0, t1);
        // m needs rows m - max_lag ..= m + 1, all contiguous in seq
        for i in max_lag..w.len().saturating_sub(1) {
            let span = &w[i - max_lag..=i + 1];
            if span[span.len() - 1].seq - span[0].seq != span.len() as u64 - 1 {
                continue; // a missed tick inside: the differences would span a gap
            }
            let c = |r: &Row| r.counts[ax] as f64 * g.rad_per_count[ax];
            let y = c(&w[i + 1]) - 2.0 * c(&w[i]) + c(&w[i - 1]);
            x[0] = 1.0;
            z[0] = 1.0;
            for j in 0..=max_lag {
                x[j + 1] = w[i - j].applied_nm[ax];
                z[j + 1] = w[i - j].dither_nm[ax];
            }
            for r in 0..n {
                zty[r] += z[r] * y;
                for s in 0..n {
                    ztx[r * n + s] += z[r] * x[s];
                }
            }
            samples += 1;
        }
    }
    if samples < 10 * n {
        return None;
    }
    let beta = solve(ztx, zty, n)?;
    let h: Vec<f64> = beta[1..].to_vec();
    let peak = h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let d = h.iter().position(|&v| v >= 0.5 * peak).unwrap_or(0);
    let precursor = h[..d].iter().map(|v| v.abs()).fold(0.0, f64::max) / h[d];
    Some(LatencyEstimate {
        axis: ax,
        delay_ticks: d,
        response_rad_per_nm: h,
        precursor,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Elimination with pivoting solves a small system to rounding (a zero leading
    /// entry included), and refuses a singular one.
    #[test]
    fn solves_and_refuses_singular() {
        let a = vec![0.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let x = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[i * 3 + j] * x[j]).sum())
            .collect();
        let got = solve(a, b, 3).unwrap();
        for i in 0..3 {
            assert!((got[i] - x[i]).abs() < 1e-12, "{got:?}");
        }
        assert!(solve(vec![1.0, 1.0, 1.0, 1.0], vec![1.0, 1.0], 2).is_none());
    }
}
