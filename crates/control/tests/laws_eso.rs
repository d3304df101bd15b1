//! Linear ESO: observer poles from the gains, constant-disturbance estimate, LADRC
//! compensation, input checks.

mod laws_support;

use laws_support::Inertia;
use nalgebra::{Matrix3, Vector3};
use servolab_control::ControlError;
use servolab_control::cascade::{Cascade, CascadeConfig};
use servolab_control::eso::{Eso, EsoConfig};

/// A field name and a way to spoil that field.
type Spoil<C> = (&'static str, fn(&mut C));

const J: f64 = 0.105;

fn cfg(bw_hz: f64, period_s: f64) -> EsoConfig {
    EsoConfig {
        b0_per_kg_m2: 1.0 / J,
        observer_bandwidth_hz: bw_hz,
        period_s,
    }
}

/// The closed observer matrix `(I - L C) Phi`, built here from the reported gains and
/// the ZOH model of a double integrator with a constant third state.
fn observer_matrix(gains: [f64; 3], t: f64) -> Matrix3<f64> {
    let phi = Matrix3::new(1.0, t, 0.5 * t * t, 0.0, 1.0, t, 0.0, 0.0, 1.0);
    let l = Vector3::new(gains[0], gains[1], gains[2]);
    let lc = Matrix3::from_columns(&[l, Vector3::zeros(), Vector3::zeros()]);
    (Matrix3::identity() - lc) * phi
}

/// The eigenvalues of the closed observer matrix computed from the gains are where
/// `observer_poles` says, `exp(-w_o T)` (triple), for several bandwidths and rates; and
/// the characteristic polynomial is `(z - p)^3` to rounding.
#[test]
fn observer_poles_are_where_designed() {
    for (bw, t) in [
        (50.0, 1e-3),
        (200.0, 1e-3),
        (20.0, 1e-4),
        (1000.0, 1e-5),
        (400.0, 1e-3),
    ] {
        let eso = Eso::new(cfg(bw, t)).unwrap();
        let p = (-2.0 * std::f64::consts::PI * bw * t).exp();
        assert_eq!(eso.observer_poles(), [p; 3]);
        let m = observer_matrix(eso.gains(), t);
        // Characteristic polynomial z^3 + c2 z^2 + c1 z + c0 from trace, principal minors
        // and determinant, against (z - p)^3 = z^3 - 3p z^2 + 3p^2 z - p^3.
        let minor = |i: usize, j: usize| m[(i, i)] * m[(j, j)] - m[(i, j)] * m[(j, i)];
        let c2 = -m.trace();
        let c1 = minor(0, 1) + minor(0, 2) + minor(1, 2);
        let c0 = -m.determinant();
        for (got, want) in [(c2, -3.0 * p), (c1, 3.0 * p * p), (c0, -p * p * p)] {
            assert!((got - want).abs() < 1e-12, "bw {bw} T {t}: {got} vs {want}");
        }
        // All three eigenvalues equal p, even as a Jordan block: (M - pI)^3 = 0. Scale the
        // state to [q, T q', T^2 f] first so the entries are O(1).
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, t, t * t));
        let s_inv = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0 / t, 1.0 / (t * t)));
        let ms = s * m * s_inv;
        let n = ms - Matrix3::identity() * p;
        assert!(
            (n * n * n).amax() < 1e-12,
            "bw {bw} T {t}: (M - pI)^3 = {}",
            n * n * n
        );
        // A numerical eigen-solver agrees, loosely: a triple root moves by about the cube
        // root of the solver's backward error.
        for ev in ms.complex_eigenvalues().iter() {
            assert!(
                (ev.re - p).hypot(ev.im) < 1e-3,
                "bw {bw} T {t}: eigenvalue {ev} vs {p}"
            );
        }
    }
}

/// At fast rates the discrete gains approach `T [3 w_o, 3 w_o^2, w_o^3]`, the continuous
/// ESO's (a check of the derivation independent of the pole placement).
#[test]
fn gains_approach_the_continuous_design_at_fast_rates() {
    let (bw, t) = (10.0, 1e-6);
    let w = 2.0 * std::f64::consts::PI * bw;
    let g = Eso::new(cfg(bw, t)).unwrap().gains();
    for (got, cont) in g.iter().zip([3.0 * w * t, 3.0 * w * w * t, w * w * w * t]) {
        assert!((got / cont - 1.0).abs() < 1e-3, "{got} vs {cont}");
    }
}

/// Open loop on the exact nominal inertia with an arbitrary torque: a constant
/// disturbance is estimated exactly in steady state, and the state estimates converge.
#[test]
fn constant_disturbance_is_estimated() {
    let t = 1e-3;
    let mut eso = Eso::new(cfg(50.0, t)).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let d = -0.8;
    let mut tau_prev = 0.0;
    let mut out = eso.output();
    let mut w_now = 0.0;
    for k in 0..2000 {
        out = eso.step(plant.q_rad, tau_prev);
        w_now = plant.w_rad_s;
        let tau = 0.5 * (f64::from(k) * t * 9.0).sin();
        plant.step(tau + d, t);
        tau_prev = tau;
    }
    assert!(
        (out.disturbance_nm - d).abs() < 1e-9,
        "{}",
        out.disturbance_nm
    );
    assert!(
        (out.vel_rad_s - w_now).abs() < 1e-9,
        "{} vs {w_now}",
        out.vel_rad_s
    );
}

/// Compensating with `c = disturbance_nm` (tau = u - c) removes a constant load under a
/// P-only position loop (no integrator anywhere would otherwise leave an offset).
#[test]
fn ladrc_compensation_removes_constant_load() {
    let t = 1e-3;
    let mut cc = CascadeConfig::from_bandwidths(J, 6.0, 30.0, 150.0, 100.0, t);
    cc.ki_vel_nm_per_rad = 0.0; // no integral action: the ESO must do the work
    let mut cascade = Cascade::new(cc).unwrap();
    let mut eso = Eso::new(cfg(60.0, t)).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    let load = 3.0;
    let mut tau_prev = 0.0;
    for _ in 0..4000 {
        let est = eso.step(plant.q_rad, tau_prev);
        let u = cascade.step(0.5, 0.0, plant.q_rad).torque_nm;
        let tau = u - est.disturbance_nm;
        plant.step(tau + load, t);
        tau_prev = tau;
    }
    assert!(
        (plant.q_rad - 0.5).abs() < 1e-9,
        "offset {}",
        plant.q_rad - 0.5
    );
    // Without the compensation the same loop settles off target by load / (Kp_v Kp_p).
    let mut cascade = Cascade::new(cc).unwrap();
    let mut plant = Inertia::new(J, 0.0);
    for _ in 0..4000 {
        let u = cascade.step(0.5, 0.0, plant.q_rad).torque_nm;
        plant.step(u + load, t);
    }
    let offset = load / (cc.kp_vel_nm_s_per_rad * cc.kp_pos_per_s);
    assert!(
        (plant.q_rad - 0.5 - offset).abs() < 1e-6,
        "{} vs {offset}",
        plant.q_rad - 0.5
    );
}

/// A non-finite input holds the last estimate and is counted.
#[test]
fn non_finite_input_holds_last_estimate() {
    let mut eso = Eso::new(cfg(50.0, 1e-3)).unwrap();
    eso.reset(1.0, 0.5);
    let last = eso.step(1.0005, 0.1);
    assert_eq!(eso.step(f64::NAN, 0.0), last);
    assert_eq!(eso.step(1.001, f64::NEG_INFINITY), last);
    assert_eq!(eso.non_finite_inputs(), 2);
}

/// Every field is checked; the error names it.
#[test]
fn constructor_rejects_bad_parameters_naming_the_field() {
    let good = cfg(50.0, 1e-3);
    let cases: [Spoil<EsoConfig>; 6] = [
        ("b0_per_kg_m2", |c| c.b0_per_kg_m2 = 0.0),
        ("b0_per_kg_m2", |c| c.b0_per_kg_m2 = f64::NAN),
        ("observer_bandwidth_hz", |c| c.observer_bandwidth_hz = -5.0),
        ("observer_bandwidth_hz", |c| c.observer_bandwidth_hz = 500.0),
        ("period_s", |c| c.period_s = 0.0),
        ("period_s", |c| c.period_s = f64::NAN),
    ];
    for (field, spoil) in cases {
        let mut c = good;
        spoil(&mut c);
        match Eso::new(c) {
            Err(ControlError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
}
