//! Properties of the continuous Lyapunov solver `A^T P + P A = -Q`.

use proptest::prelude::*;
use servolab_control::ControlError;
use servolab_control::lyapunov::{residual, solve_continuous_lyapunov};

/// Build a Hurwitz matrix `A = -(B B^T + eps I) + S` with `S` skew-symmetric: its symmetric
/// part is negative definite, so every eigenvalue has real part <= -eps.
fn hurwitz<const N: usize>(b: &[[f64; N]; N], s: &[[f64; N]; N], eps: f64) -> [[f64; N]; N] {
    let mut a = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let bbt: f64 = (0..N).map(|k| b[i][k] * b[j][k]).sum();
            let skew = s[i][j] - s[j][i];
            a[i][j] = -bbt + skew - if i == j { eps } else { 0.0 };
        }
    }
    a
}

/// `Q = C C^T + I`: symmetric positive definite.
fn spd<const N: usize>(c: &[[f64; N]; N]) -> [[f64; N]; N] {
    let mut q = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            q[i][j] =
                (0..N).map(|k| c[i][k] * c[j][k]).sum::<f64>() + if i == j { 1.0 } else { 0.0 };
        }
    }
    q
}

fn mat<const N: usize>() -> impl Strategy<Value = [[f64; N]; N]> {
    proptest::array::uniform::<_, N>(proptest::array::uniform::<_, N>(-2.0..2.0f64))
}

fn is_symmetric<const N: usize>(p: &[[f64; N]; N]) -> bool {
    (0..N).all(|i| (0..N).all(|j| p[i][j] == p[j][i]))
}

proptest! {
    /// On random Hurwitz A (n = 2, 3, 4) and random SPD Q the solution satisfies the
    /// equation to a residual below 1e-9 and is symmetric.
    #[test]
    fn residual_small_on_random_hurwitz_2(b in mat::<2>(), s in mat::<2>(), c in mat::<2>(), eps in 0.05..2.0f64) {
        let (a, q) = (hurwitz(&b, &s, eps), spd(&c));
        let p = solve_continuous_lyapunov(&a, &q).unwrap();
        prop_assert!(residual(&a, &p, &q) < 1e-9, "residual {}", residual(&a, &p, &q));
        prop_assert!(is_symmetric(&p));
    }

    /// Same property for n = 3.
    #[test]
    fn residual_small_on_random_hurwitz_3(b in mat::<3>(), s in mat::<3>(), c in mat::<3>(), eps in 0.05..2.0f64) {
        let (a, q) = (hurwitz(&b, &s, eps), spd(&c));
        let p = solve_continuous_lyapunov(&a, &q).unwrap();
        prop_assert!(residual(&a, &p, &q) < 1e-9, "residual {}", residual(&a, &p, &q));
        prop_assert!(is_symmetric(&p));
    }

    /// Same property for n = 4.
    #[test]
    fn residual_small_on_random_hurwitz_4(b in mat::<4>(), s in mat::<4>(), c in mat::<4>(), eps in 0.05..2.0f64) {
        let (a, q) = (hurwitz(&b, &s, eps), spd(&c));
        let p = solve_continuous_lyapunov(&a, &q).unwrap();
        prop_assert!(residual(&a, &p, &q) < 1e-9, "residual {}", residual(&a, &p, &q));
        prop_assert!(is_symmetric(&p));
    }

    /// Flipping the sign of a Hurwitz A (all eigenvalues now in the right half-plane)
    /// is always rejected as not Hurwitz.
    #[test]
    fn anti_hurwitz_rejected(b in mat::<3>(), s in mat::<3>(), eps in 0.05..2.0f64) {
        let mut a = hurwitz(&b, &s, eps);
        for row in a.iter_mut() { for x in row.iter_mut() { *x = -*x; } }
        let r = solve_continuous_lyapunov(&a, &spd(&[[0.0; 3]; 3]));
        prop_assert!(matches!(r, Err(ControlError::NotHurwitz(_))), "{:?}", r);
    }
}

/// The paper's motor case (Sec. 4.1): A_k = [[0, 1], [-2, -10]], Q = diag(4, 4) gives
/// P = [[10.6, 1], [1, 0.3]].
#[test]
fn paper_motor_p() {
    let a = [[0.0, 1.0], [-2.0, -10.0]];
    let q = [[4.0, 0.0], [0.0, 4.0]];
    let p = solve_continuous_lyapunov(&a, &q).unwrap();
    let want = [[10.6, 1.0], [1.0, 0.3]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((p[i][j] - want[i][j]).abs() < 1e-12, "{p:?}");
        }
    }
}

/// The paper's arm case per joint: A_k = [[0, 1], [-0.5, -0.7]], Q = 50 I gives
/// P = [[88.571, 50], [50, 107.143]] (exactly 620/7, 50, 750/7).
#[test]
fn paper_arm_p_per_joint() {
    let a = [[0.0, 1.0], [-0.5, -0.7]];
    let q = [[50.0, 0.0], [0.0, 50.0]];
    let p = solve_continuous_lyapunov(&a, &q).unwrap();
    let want = [[620.0 / 7.0, 50.0], [50.0, 750.0 / 7.0]];
    for i in 0..2 {
        for j in 0..2 {
            assert!((p[i][j] - want[i][j]).abs() < 1e-10, "{p:?}");
        }
    }
    assert!((p[0][0] - 88.571).abs() < 1e-3 && (p[1][1] - 107.143).abs() < 1e-3);
}

/// The arm's 4x4 block form A_k = [[0, I], [K1, K2]], K1 = -0.5 I, K2 = -0.7 I,
/// Q = 50 I4 (state order [e1, e2, e1', e2']) gives P = [[p11 I, p12 I], [p12 I, p22 I]]:
/// the joints decouple, so the per-joint solve is enough.
#[test]
fn paper_arm_p_block_form() {
    let mut a = [[0.0; 4]; 4];
    a[0][2] = 1.0;
    a[1][3] = 1.0;
    a[2][0] = -0.5;
    a[3][1] = -0.5;
    a[2][2] = -0.7;
    a[3][3] = -0.7;
    let mut q = [[0.0; 4]; 4];
    for (i, row) in q.iter_mut().enumerate() {
        row[i] = 50.0;
    }
    let p = solve_continuous_lyapunov(&a, &q).unwrap();
    let (p11, p12, p22) = (620.0 / 7.0, 50.0, 750.0 / 7.0);
    let mut want = [[0.0; 4]; 4];
    for j in 0..2 {
        want[j][j] = p11;
        want[j][j + 2] = p12;
        want[j + 2][j] = p12;
        want[j + 2][j + 2] = p22;
    }
    for i in 0..4 {
        for j in 0..4 {
            assert!((p[i][j] - want[i][j]).abs() < 1e-10, "{p:?}");
        }
    }
    assert!(residual(&a, &p, &q) < 1e-9);
}

/// Non-Hurwitz matrices are rejected: an unstable pole, a marginal (undamped) oscillator,
/// and a double integrator.
#[test]
fn non_hurwitz_rejected() {
    let q = [[1.0, 0.0], [0.0, 1.0]];
    for a in [
        [[0.0, 1.0], [2.0, -1.0]],  // real eigenvalues 1 and -2
        [[0.0, 1.0], [-4.0, 0.0]],  // +-2i, on the axis
        [[0.0, 1.0], [0.0, 0.0]],   // double zero
        [[0.0, 1.0], [-2.0, 10.0]], // the paper's A_k with the damping sign flipped
    ] {
        let r = solve_continuous_lyapunov(&a, &q);
        assert!(
            matches!(r, Err(ControlError::NotHurwitz(_))),
            "{a:?}: {r:?}"
        );
    }
}

/// Q that is not symmetric positive definite is rejected: indefinite, semi-definite,
/// negative, asymmetric.
#[test]
fn non_spd_q_rejected() {
    let a = [[0.0, 1.0], [-2.0, -10.0]];
    for q in [
        [[1.0, 0.0], [0.0, -1.0]],
        [[1.0, 1.0], [1.0, 1.0]],
        [[-4.0, 0.0], [0.0, -4.0]],
        [[4.0, 1.0], [0.0, 4.0]],
    ] {
        let r = solve_continuous_lyapunov(&a, &q);
        assert!(
            matches!(r, Err(ControlError::NotPositiveDefinite(_))),
            "{q:?}: {r:?}"
        );
    }
}

/// Non-finite entries are reported, naming the argument.
#[test]
fn non_finite_rejected() {
    let q = [[1.0, 0.0], [0.0, 1.0]];
    let r = solve_continuous_lyapunov(&[[f64::NAN, 1.0], [-2.0, -10.0]], &q);
    assert!(
        matches!(r, Err(ControlError::InvalidParameter { field: "a", .. })),
        "{r:?}"
    );
    let r = solve_continuous_lyapunov(
        &[[0.0, 1.0], [-2.0, -10.0]],
        &[[f64::INFINITY, 0.0], [0.0, 1.0]],
    );
    assert!(
        matches!(r, Err(ControlError::InvalidParameter { field: "q", .. })),
        "{r:?}"
    );
}

/// The residual is zero-sensitive: a perturbed solution has a visibly larger residual
/// (so the residual test above can fail).
#[test]
fn residual_detects_wrong_solution() {
    let a = [[0.0, 1.0], [-2.0, -10.0]];
    let q = [[4.0, 0.0], [0.0, 4.0]];
    let mut p = solve_continuous_lyapunov(&a, &q).unwrap();
    assert!(residual(&a, &p, &q) < 1e-12);
    p[0][0] += 1e-6;
    assert!(residual(&a, &p, &q) > 1e-7);
}
