//! Continuous-time Lyapunov equation `A^T P + P A = -Q` for small matrices.
//!
//! The adaptive open-loop observer needs the `P` of its Lyapunov function
//! `V = x_e^T P x_e / 2 + ...` (see `docs/algorithm.md`): `P` weights the error state in
//! the adaptation signal `B_r^T P x_e`. It is solved once, at construction, so this module
//! favours clarity and robust error reporting over speed, and it may allocate.
//!
//! # Method
//! With column-major vectorisation, `vec(A^T P) = (I ⊗ A^T) vec(P)` and
//! `vec(P A) = (A^T ⊗ I) vec(P)`, so the equation is the `N^2 x N^2` linear system
//! `(I ⊗ A^T + A^T ⊗ I) vec(P) = -vec(Q)`, solved by LU with partial pivoting. Its matrix
//! has eigenvalues `λ_i + λ_j`, so it is non-singular whenever `A` is Hurwitz. For the
//! `N <= 4` this project uses (64 unknowns at most) this is cheap and exact to rounding;
//! for large `N` a Bartels–Stewart solver would be the right tool.
//!
//! # Checks
//! * `A` and `Q` finite.
//! * `Q` symmetric (to a relative `1e-12`) and positive definite (Cholesky succeeds).
//! * `A` Hurwitz: every eigenvalue (real Schur form) has real part below
//!   `-HURWITZ_MARGIN * max(1, ‖A‖_F)`. The margin rejects matrices that are marginally
//!   stable to rounding, e.g. a double integrator, whose computed eigenvalues can land
//!   `±1e-8` off the axis.
//! * The solution `P` is symmetrised and checked positive definite: with `Q > 0` this holds
//!   if and only if `A` is Hurwitz, so it is an independent second check of the first.
//!
//! # Example
//! ```
//! use servolab_control::lyapunov::{residual, solve_continuous_lyapunov};
//! // The paper's motor case: A_k = [[0, 1], [-2, -10]], Q = diag(4, 4).
//! let a = [[0.0, 1.0], [-2.0, -10.0]];
//! let q = [[4.0, 0.0], [0.0, 4.0]];
//! let p = solve_continuous_lyapunov(&a, &q).unwrap();
//! assert!((p[0][0] - 10.6).abs() < 1e-12 && (p[0][1] - 1.0).abs() < 1e-12);
//! assert!(residual(&a, &p, &q) < 1e-12);
//! ```

use nalgebra::{DMatrix, DVector};

use crate::ControlError;

/// Relative margin by which every eigenvalue of `A` must lie left of the imaginary axis,
/// scaled by `max(1, ‖A‖_F)`.
pub const HURWITZ_MARGIN: f64 = 1e-9;

/// Relative tolerance on the asymmetry of `Q`: `|q_ij - q_ji| <= tol * max(1, max |q|)`.
const SYMMETRY_TOL: f64 = 1e-12;

/// Iteration cap for the Schur decomposition (nalgebra's default is "no cap").
const SCHUR_MAX_ITER: usize = 10_000;

/// Solve `A^T P + P A = -Q` for the symmetric positive definite `P`.
///
/// Matrices are row-major arrays: `a[i][j]` is row `i`, column `j`.
///
/// # Errors
/// * [`ControlError::InvalidParameter`] (`field` `"a"` or `"q"`) if an entry is not finite.
/// * [`ControlError::NotPositiveDefinite`] if `Q` is not symmetric positive definite, or
///   (should rounding defeat the Hurwitz test) if the computed `P` is not.
/// * [`ControlError::NotHurwitz`] if an eigenvalue of `A` is not strictly in the left
///   half-plane (see the module docs for the margin) or its eigenvalues cannot be computed.
/// * [`ControlError::Singular`] if the Kronecker system cannot be solved.
pub fn solve_continuous_lyapunov<const N: usize>(
    a: &[[f64; N]; N],
    q: &[[f64; N]; N],
) -> Result<[[f64; N]; N], ControlError> {
    check_finite(a, "a")?;
    check_finite(q, "q")?;
    check_spd(q, "Q")?;
    check_hurwitz(a)?;

    let n = N;
    let nn = n * n;
    // Unknown k = i + j n is P[i][j] (column-major vec). Row r = i + j n of the system is
    // the (i, j) entry of A^T P + P A = sum_k a[k][i] P[k][j] + sum_k P[i][k] a[k][j].
    let mut kron = DMatrix::<f64>::zeros(nn, nn);
    let mut rhs = DVector::<f64>::zeros(nn);
    for j in 0..n {
        for i in 0..n {
            let row = i + j * n;
            for k in 0..n {
                kron[(row, k + j * n)] += a[k][i];
                kron[(row, i + k * n)] += a[k][j];
            }
            rhs[row] = -q[i][j];
        }
    }
    let lu = kron.lu();
    let sol = lu.solve(&rhs).ok_or_else(|| {
        ControlError::Singular(
            "Lyapunov Kronecker system (A has eigenvalues summing to zero)".into(),
        )
    })?;

    let mut p = [[0.0; N]; N];
    for (i, row) in p.iter_mut().enumerate() {
        for (j, pij) in row.iter_mut().enumerate() {
            // Symmetrise: the exact solution is symmetric, rounding is not.
            *pij = 0.5 * (sol[i + j * n] + sol[j + i * n]);
        }
    }
    if p.iter().flatten().any(|x| !x.is_finite()) {
        return Err(ControlError::Singular(
            "Lyapunov solution is not finite (A is near-singular)".into(),
        ));
    }
    check_spd(&p, "P (solution)")?;
    Ok(p)
}

/// Largest absolute entry of `A^T P + P A + Q`: zero for an exact solution.
///
/// Non-finite inputs give a non-finite (or NaN) result.
pub fn residual<const N: usize>(a: &[[f64; N]; N], p: &[[f64; N]; N], q: &[[f64; N]; N]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..N {
        for j in 0..N {
            let mut r = q[i][j];
            for k in 0..N {
                r += a[k][i] * p[k][j] + p[i][k] * a[k][j];
            }
            if r.is_nan() {
                return f64::NAN;
            }
            worst = worst.max(r.abs());
        }
    }
    worst
}

/// Check that every eigenvalue of `a` has real part below the Hurwitz margin.
///
/// # Errors
/// [`ControlError::NotHurwitz`] naming the offending eigenvalue, or if the eigenvalues
/// cannot be computed.
pub fn check_hurwitz<const N: usize>(a: &[[f64; N]; N]) -> Result<(), ControlError> {
    check_finite(a, "a")?;
    if N == 0 {
        return Ok(());
    }
    let m = DMatrix::<f64>::from_fn(N, N, |i, j| a[i][j]);
    let scale = m.norm().max(1.0);
    let schur =
        nalgebra::linalg::Schur::try_new(m, f64::EPSILON, SCHUR_MAX_ITER).ok_or_else(|| {
            ControlError::NotHurwitz("eigenvalue computation (Schur) did not converge".into())
        })?;
    let bound = -HURWITZ_MARGIN * scale;
    for lambda in schur.complex_eigenvalues().iter() {
        if lambda.re.is_nan() || lambda.re >= bound {
            return Err(ControlError::NotHurwitz(format!(
                "eigenvalue {:.6e}{:+.6e}i is not in the open left half-plane",
                lambda.re, lambda.im
            )));
        }
    }
    Ok(())
}

/// Check that `m` is symmetric and positive definite; `name` goes into the error.
///
/// # Errors
/// [`ControlError::NotPositiveDefinite`] saying which property fails.
pub fn check_spd<const N: usize>(m: &[[f64; N]; N], name: &str) -> Result<(), ControlError> {
    if m.iter().flatten().any(|x| !x.is_finite()) {
        return Err(ControlError::NotPositiveDefinite(format!(
            "{name} has a non-finite entry"
        )));
    }
    let scale = m.iter().flatten().fold(1.0_f64, |s, x| s.max(x.abs()));
    for (i, row) in m.iter().enumerate() {
        for (j, &mij) in row.iter().enumerate().skip(i + 1) {
            let mji = m[j][i];
            if (mij - mji).abs() > SYMMETRY_TOL * scale {
                return Err(ControlError::NotPositiveDefinite(format!(
                    "{name} is not symmetric: [{i}][{j}] = {mij} but [{j}][{i}] = {mji}"
                )));
            }
        }
    }
    let dm = DMatrix::<f64>::from_fn(N, N, |i, j| m[i][j]);
    if N > 0 && nalgebra::linalg::Cholesky::new(dm).is_none() {
        return Err(ControlError::NotPositiveDefinite(format!(
            "{name} is not positive definite (Cholesky failed)"
        )));
    }
    Ok(())
}

fn check_finite<const N: usize>(
    m: &[[f64; N]; N],
    field: &'static str,
) -> Result<(), ControlError> {
    match m.iter().flatten().find(|x| !x.is_finite()) {
        Some(x) => Err(ControlError::InvalidParameter {
            field,
            problem: format!("entry {x} is not finite"),
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two-dimensional case against the closed form for a companion matrix
    /// `[[0, 1], [-k1, -k2]]` with `Q = q I`: `p12 = q / (2 k1)`,
    /// `p22 = (q + 2 p12) / (2 k2)`, `p11 = k2 p12 + k1 p22`.
    #[test]
    fn companion_closed_form() {
        for &(k1, k2, qq) in &[(2.0, 10.0, 4.0), (0.5, 0.7, 50.0), (3.0, 0.2, 1.5)] {
            let p = solve_continuous_lyapunov(&[[0.0, 1.0], [-k1, -k2]], &[[qq, 0.0], [0.0, qq]])
                .unwrap();
            let p12 = qq / (2.0 * k1);
            let p22 = (qq + 2.0 * p12) / (2.0 * k2);
            let p11 = k2 * p12 + k1 * p22;
            let tol = 1e-12 * p11.max(p22);
            assert!((p[0][1] - p12).abs() < tol, "{p:?}");
            assert!((p[1][1] - p22).abs() < tol, "{p:?}");
            assert!((p[0][0] - p11).abs() < tol, "{p:?}");
        }
    }

    /// A double integrator (eigenvalues exactly 0) is rejected as not Hurwitz.
    #[test]
    fn double_integrator_rejected() {
        let r = solve_continuous_lyapunov(&[[0.0, 1.0], [0.0, 0.0]], &[[1.0, 0.0], [0.0, 1.0]]);
        assert!(matches!(r, Err(ControlError::NotHurwitz(_))), "{r:?}");
    }
}
