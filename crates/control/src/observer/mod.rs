//! The adaptive open-loop disturbance observer of the seed paper (Eqs. 4 and 9-34), in
//! the consistent reading of `docs/algorithm.md` (which follows the seed notes).
//!
//! # Structure (per axis)
//! * The plant receives `tau = u + tau_ff - c`: `u` the feedback controller's output,
//!   `tau_ff` friction compensation (arm only), `c` this observer's compensation.
//! * A nominal plant, driven by `u` ONLY (no friction, no `c`), is integrated inside the
//!   observer at the sample period. The error state is `x_e = [y_pos - y_pos_n,
//!   y_vel - y_vel_n]`.
//! * `c = u_hat_d + u_rc` with `u_hat_d = Gamma . E(y_e)` (Eq. 9) and the backstepping
//!   robust term `u_rc = -B_r^+ A_k,lower x_e` (Eq. 32/34 with `Z2 = x_e2 - alpha1`),
//!   which places the error dynamics at `x_e' = A_k x_e` (plus the part of the mismatch
//!   `Gamma . E` must take up).
//! * Adaptive law (Eq. 18, sign corrected): `Gamma' = +eta (B_r^T P x_e) E`, with `P`
//!   the solution of `A_k^T P + P A_k = -Q`, then the projection onto
//!   `[Gamma_min, Gamma_max]` (Eq. 19) in its discrete form (forward Euler, then clamp:
//!   [`projection_step`]). [`AdaptationSign::Paper`] keeps the paper's printed minus for
//!   comparison studies; with `adaptive = false` the gains stay at their initial values
//!   and the observer is the fixed-gain open-loop observer of Eq. 4.
//!
//! [`MotorObserver`] is the single-axis case (the paper's Sec. 4.1, velocity control);
//! [`ArmObserver`] the two-joint case (Sec. 4.2, position control, nominal inertia
//! matrix `M_r(q)`, block-diagonal `P`).
//!
//! # Calling convention
//! Call `reset` with the measured state before the first `step` (bumpless start: the
//! nominal model starts where the plant is). Each `step` takes the measurement at tick `k`
//! and the feedback output `u_k` that will be applied (with `-c_k`) over `[k, k+1]`; it
//! returns `c_k` and advances the nominal model over the same interval with `u_k`. Steps
//! never allocate or panic; a non-finite input returns
//! [`ControlError::NonFiniteInput`] and leaves the state unchanged.

mod arm;
mod motor;

pub use arm::{ArmObserver, ArmObserverConfig, ArmObserverOutput};
pub(crate) use motor::MotorZoh;
pub use motor::{MotorObserver, MotorObserverConfig, MotorOutput, ObserverOutput};

use serde::{Deserialize, Serialize};

use crate::ControlError;
use crate::lyapunov::solve_continuous_lyapunov;

/// Which entries of the error vector `E = [E_p, E_i, E_d]` the compensation uses
/// (the paper's `Gamma_p`, `Gamma_pi` or `Gamma_pid`, Eq. 9).
///
/// Inactive entries have their gain held at zero (and their bounds are ignored).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum GammaType {
    /// Proportional only: `u_hat_d = Gamma_p E_p`.
    P,
    /// Proportional + integral: `Gamma_p E_p + Gamma_i E_i` (the paper's motor case).
    Pi,
    /// Proportional + integral + derivative (the paper's arm case).
    Pid,
}

impl GammaType {
    /// Which of `[P, I, D]` are used.
    pub fn active(self) -> [bool; 3] {
        match self {
            GammaType::P => [true, false, false],
            GammaType::Pi => [true, true, false],
            GammaType::Pid => [true, true, true],
        }
    }
}

/// Sign of the adaptive law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum AdaptationSign {
    /// `Gamma' = +eta (B_r^T P x_e) E`: the sign for which the cross terms of the
    /// Lyapunov derivative cancel (see `docs/algorithm.md`). The project's default.
    Corrected,
    /// `Gamma' = -eta (x_e^T P B_r) E` as printed in Eq. 18: a sign slip in the paper,
    /// kept only to reproduce the comparison "works, but worse".
    Paper,
}

impl AdaptationSign {
    /// `+1` or `-1`.
    pub fn factor(self) -> f64 {
        match self {
            AdaptationSign::Corrected => 1.0,
            AdaptationSign::Paper => -1.0,
        }
    }
}

/// Whether every value is finite, in one test: `v - v` is `0.0` for a finite `v` and
/// NaN for an infinite or NaN one, and a sum with a NaN in it is NaN. The same answer
/// as `values.iter().all(|v| v.is_finite())`, with one compare for all of them.
#[inline(always)]
// `v - v` is the test itself (0 for a finite value, NaN for any other).
#[allow(clippy::eq_op)]
pub(crate) fn all_finite<const N: usize>(values: [f64; N]) -> bool {
    let mut z = 0.0;
    for v in values {
        z += v - v;
    }
    z == 0.0
}

/// One step of the discrete projection (Eq. 19): forward Euler of the adaptive law, then
/// a clamp onto `[gamma_min, gamma_max]`.
///
/// Why this is the discrete form of `Proj`: inside the box the update is plain forward
/// Euler, as `Proj` is the identity there; on a face with the rate pointing out, the gain
/// stays on the face (the rate is zeroed); on a face with the rate pointing in, the gain
/// leaves it. An overshoot past a face within one step is cut at the face, which is what
/// the continuous law would have done during that step.
///
/// Requires `gamma_min <= gamma_max` (checked by the configs' `validate`). Written with
/// `max`/`min` rather than `f64::clamp` so it cannot panic; the result is always inside
/// the box, even for a NaN rate (which lands on `gamma_min`; the observers never pass one,
/// as they check their inputs first).
#[inline]
pub fn projection_step(
    gamma: f64,
    rate_per_s: f64,
    period_s: f64,
    gamma_min: f64,
    gamma_max: f64,
) -> f64 {
    (gamma + period_s * rate_per_s)
        .max(gamma_min)
        .min(gamma_max)
}

/// The adaptive law and backstepping robust term, shared by [`MotorObserver`] and
/// [`ArmObserver`]: one per-axis target error dynamics `A_k`, one `Q` (hence one `P`),
/// one adaptation rate, sign and structure for every axis. The gain boxes are per axis
/// and live in each observer's config.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct AdaptiveLawConfig {
    /// Which entries of `E` are used. Paper: [`GammaType::Pi`] (motor),
    /// [`GammaType::Pid`] (arm).
    pub gamma_type: GammaType,
    /// `true`: adapt the gains (Eqs. 18-19); `false`: the fixed-gain observer of Eq. 4
    /// with `Gamma = gamma_init`.
    pub adaptive: bool,
    /// Adaptation rate `eta` (`>= 0`), in units that make `eta (B_r^T P x_e) E_i` a gain
    /// rate of entry `i`. Paper: 10 (motor), 100 (arm).
    pub adaptation_rate: f64,
    /// Sign of the adaptive law; [`AdaptationSign::Corrected`] unless reproducing the
    /// paper's slip.
    pub adaptation_sign: AdaptationSign,
    /// Add the backstepping robust term `u_rc` (Eq. 34 for the motor, 33 for the arm,
    /// read with `Z2 = x_e2 - alpha1`).
    pub robust_term: bool,
    /// Lower row `[a21, a22]` of the per-axis target error dynamics
    /// `A_k = [[0, 1], [a21, a22]]` (for the arm, the diagonals of `K1`, `K2`), 1/s^2
    /// and 1/s; must make `A_k` Hurwitz. Paper: `[-2, -10]` (motor), `[-0.5, -0.7]` (arm).
    pub a_k_lower_row: [f64; 2],
    /// Per-axis `Q` of `A_k^T P + P A_k = -Q` (symmetric positive definite). Paper:
    /// `diag(4, 4)` (motor), `50 I` (arm).
    pub q_lyapunov: [[f64; 2]; 2],
    /// Backstepping constant `c1`, 1/s (`> 0`). Paper: 10 (motor), 0.3 (arm). With the
    /// consistent reading `Z2 = x_e2 - alpha1`, `alpha1 = -c1 Z1`, it cancels out of
    /// `u_rc` (kept so the code follows the paper term by term; see `docs/algorithm.md`).
    pub backstepping_c1_per_s: f64,
}

impl AdaptiveLawConfig {
    /// Check the law's fields and solve for the per-axis Lyapunov matrix `P`; the error
    /// names the offending field. The one place the observers' `P` is computed.
    pub fn validated_p(&self) -> Result<[[f64; 2]; 2], ControlError> {
        check_scalar("adaptation_rate", self.adaptation_rate, false)?;
        check_scalar("backstepping_c1_per_s", self.backstepping_c1_per_s, true)?;
        solve_p(self.a_k_lower_row, self.q_lyapunov)
    }
}

/// The lower row `[a21, a22]` of the per-axis `A_k = [[0, 1], [a21, a22]]` as a matrix.
pub(crate) fn a_k_matrix(lower_row: [f64; 2]) -> [[f64; 2]; 2] {
    [[0.0, 1.0], lower_row]
}

/// Solve the per-axis Lyapunov equation, mapping its errors onto the config fields.
pub(crate) fn solve_p(
    a_k_lower_row: [f64; 2],
    q_lyapunov: [[f64; 2]; 2],
) -> Result<[[f64; 2]; 2], ControlError> {
    for (field, v) in [
        ("a_k_lower_row", a_k_lower_row[0]),
        ("a_k_lower_row", a_k_lower_row[1]),
    ] {
        if !v.is_finite() {
            return Err(ControlError::InvalidParameter {
                field,
                problem: format!("entry {v} is not finite"),
            });
        }
    }
    if q_lyapunov.iter().flatten().any(|v| !v.is_finite()) {
        return Err(ControlError::InvalidParameter {
            field: "q_lyapunov",
            problem: "an entry is not finite".into(),
        });
    }
    crate::lyapunov::check_spd(&q_lyapunov, "q_lyapunov").map_err(|e| {
        ControlError::InvalidParameter {
            field: "q_lyapunov",
            problem: e.to_string(),
        }
    })?;
    let a = a_k_matrix(a_k_lower_row);
    crate::lyapunov::check_hurwitz(&a).map_err(|e| ControlError::InvalidParameter {
        field: "a_k_lower_row",
        problem: format!("A_k = [[0, 1], {a_k_lower_row:?}] must be Hurwitz: {e}"),
    })?;
    solve_continuous_lyapunov(&a, &q_lyapunov).map_err(|e| ControlError::InvalidParameter {
        field: "a_k_lower_row",
        problem: format!("Lyapunov equation A_k^T P + P A_k = -Q: {e}"),
    })
}

/// Check one axis' gain box: finite, `min <= init <= max` for the active entries.
/// `names[i]` are the `(min, init, max)` field names of entry `i`.
pub(crate) fn check_gain_box(
    active: [bool; 3],
    gamma_min: [f64; 3],
    gamma_init: [f64; 3],
    gamma_max: [f64; 3],
    names: &[(&'static str, &'static str, &'static str); 3],
) -> Result<(), ControlError> {
    for i in 0..3 {
        if !active[i] {
            continue;
        }
        let (n_min, n_init, n_max) = names[i];
        for (field, v) in [
            (n_min, gamma_min[i]),
            (n_init, gamma_init[i]),
            (n_max, gamma_max[i]),
        ] {
            if !v.is_finite() {
                return Err(ControlError::InvalidParameter {
                    field,
                    problem: format!("{v} is not finite"),
                });
            }
        }
        if gamma_min[i] > gamma_max[i] {
            return Err(ControlError::InvalidParameter {
                field: n_min,
                problem: format!(
                    "lower bound {} is above the upper bound {n_max} = {}",
                    gamma_min[i], gamma_max[i]
                ),
            });
        }
        if !(gamma_min[i] <= gamma_init[i] && gamma_init[i] <= gamma_max[i]) {
            return Err(ControlError::InvalidParameter {
                field: n_init,
                problem: format!(
                    "{} is outside [{n_min}, {n_max}] = [{}, {}]",
                    gamma_init[i], gamma_min[i], gamma_max[i]
                ),
            });
        }
    }
    Ok(())
}

/// Check a scalar: finite and `> 0` (`strict`) or `>= 0`.
pub(crate) fn check_scalar(field: &'static str, v: f64, strict: bool) -> Result<(), ControlError> {
    let ok = v.is_finite() && if strict { v > 0.0 } else { v >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(ControlError::InvalidParameter {
            field,
            problem: format!(
                "must be finite and {} 0, got {v}",
                if strict { ">" } else { ">=" }
            ),
        })
    }
}

/// The initial gains with inactive entries forced to zero.
pub(crate) fn masked(active: [bool; 3], g: [f64; 3]) -> [f64; 3] {
    [
        if active[0] { g[0] } else { 0.0 },
        if active[1] { g[1] } else { 0.0 },
        if active[2] { g[2] } else { 0.0 },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inside the box the projection step is plain forward Euler.
    #[test]
    fn projection_interior_is_euler() {
        assert_eq!(projection_step(20.0, 3.0, 0.5, 10.0, 60.0), 21.5);
    }

    /// Pushed out of the box, the gain sits on the face; pushed back in, it leaves it.
    #[test]
    fn projection_faces() {
        assert_eq!(projection_step(60.0, 1e6, 1e-3, 10.0, 60.0), 60.0);
        assert_eq!(projection_step(10.0, -1e6, 1e-3, 10.0, 60.0), 10.0);
        assert!(projection_step(60.0, -1.0, 1e-3, 10.0, 60.0) < 60.0);
        assert!(projection_step(10.0, 1.0, 1e-3, 10.0, 60.0) > 10.0);
    }
}
