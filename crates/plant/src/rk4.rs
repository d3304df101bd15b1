//! Classic fixed-step fourth-order Runge-Kutta over a fixed-size state.
//!
//! Fixed step (not adaptive) on purpose: a sampled servo loop needs the plant advanced
//! by exactly one control period, deterministically, with the same work every tick.
//! Accuracy is bought with sub-steps per tick (a plant setting), and the state is a
//! `[f64; N]` on the stack so a step never allocates.

/// One RK4 step of `x' = f(t, x)` from `(t_s, x)` over `h_s` seconds.
///
/// `f` is called four times, at `t_s`, `t_s + h/2` (twice) and `t_s + h`, so a
/// time-varying input evaluated inside `f` is sampled at the stage times.
#[inline]
pub fn rk4_step<const N: usize>(
    mut f: impl FnMut(f64, &[f64; N]) -> [f64; N],
    t_s: f64,
    x: &[f64; N],
    h_s: f64,
) -> [f64; N] {
    let k1 = f(t_s, x);
    rk4_step_with_k1(f, t_s, x, &k1, h_s)
}

/// [`rk4_step`] with the first stage `k1 = f(t_s, x)` supplied by the caller (who often
/// has it for free from work done at the step start); `f` is then called three times,
/// at `t_s + h/2` (twice) and `t_s + h`. Same result as [`rk4_step`] for the same `k1`.
#[inline]
pub fn rk4_step_with_k1<const N: usize>(
    mut f: impl FnMut(f64, &[f64; N]) -> [f64; N],
    t_s: f64,
    x: &[f64; N],
    k1: &[f64; N],
    h_s: f64,
) -> [f64; N] {
    let half = 0.5 * h_s;
    let x2 = axpy(x, half, k1);
    let k2 = f(t_s + half, &x2);
    let x3 = axpy(x, half, &k2);
    let k3 = f(t_s + half, &x3);
    let x4 = axpy(x, h_s, &k3);
    let k4 = f(t_s + h_s, &x4);
    let sixth = h_s / 6.0;
    let mut out = *x;
    for i in 0..N {
        out[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    out
}

/// `x + a y`, element-wise.
#[inline]
fn axpy<const N: usize>(x: &[f64; N], a: f64, y: &[f64; N]) -> [f64; N] {
    let mut out = *x;
    for i in 0..N {
        out[i] += a * y[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RK4 on x' = -x has global error O(h^4): halving h cuts the error ~16x.
    #[test]
    fn fourth_order_convergence_on_decay() {
        let err = |steps: usize| {
            let h = 1.0 / steps as f64;
            let mut x = [1.0_f64];
            let mut t = 0.0;
            for _ in 0..steps {
                x = rk4_step(|_, x| [-x[0]], t, &x, h);
                t += h;
            }
            (x[0] - (-1.0_f64).exp()).abs()
        };
        let ratio = err(10) / err(20);
        assert!((14.0..18.0).contains(&ratio), "ratio {ratio}");
    }

    /// Supplying k1 gives bit-identical results to computing it inside.
    #[test]
    fn supplied_k1_matches() {
        let f = |t: f64, x: &[f64; 2]| [x[1], -x[0] + t.sin()];
        let x = [0.3, -0.2];
        let k1 = f(0.1, &x);
        assert_eq!(
            rk4_step(f, 0.1, &x, 0.01),
            rk4_step_with_k1(f, 0.1, &x, &k1, 0.01)
        );
    }

    /// Time-varying input: x' = cos(t) integrates to sin(t); stage times must be right.
    #[test]
    fn stage_times_are_used() {
        let steps = 100;
        let h = 1.0 / steps as f64;
        let mut x = [0.0_f64];
        let mut t = 0.0;
        for _ in 0..steps {
            x = rk4_step(|t, _| [t.cos()], t, &x, h);
            t += h;
        }
        assert!((x[0] - 1.0_f64.sin()).abs() < 1e-10);
    }
}
