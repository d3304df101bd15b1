//! LuGre friction: steady state, the bristle bound, stiff sets, step convergence.

use proptest::prelude::*;
use servolab_plant::lugre::bristle_step;
use servolab_plant::{LuGre, LuGreParams, Stribeck};

/// The classic stiff set of Canudas de Wit et al. (1995), read in rotary units.
fn stiff() -> LuGreParams {
    LuGreParams {
        sigma0_nm_per_rad: 1e5,
        sigma1_nm_s_per_rad: 316.0,
        sigma2_nm_s_per_rad: 0.4,
        coulomb_nm: 1.0,
        stiction_nm: 1.5,
        stribeck: Stribeck::Gaussian {
            velocity_rad_s: 0.001,
        },
    }
}

/// At constant velocity the friction settles at `s(v) sgn(v) + sigma2 v`, with `s`
/// written out here from the paper's Eq. 37 (and the Gaussian option), independently of
/// the library's `stribeck_nm`.
#[test]
fn steady_state_equals_stribeck_plus_viscous() {
    let sets = [
        LuGreParams::paper_joint1(),
        LuGreParams::paper_joint2(),
        stiff(),
    ];
    for p in sets {
        for v in [-300.0, -5.0, -0.02, 1e-3, 0.4, 12.0, 250.0] {
            let s = match p.stribeck {
                Stribeck::Exponential { alpha_s_per_rad } => {
                    p.coulomb_nm
                        + (p.stiction_nm - p.coulomb_nm) * (-alpha_s_per_rad * f64::abs(v)).exp()
                }
                Stribeck::Gaussian { velocity_rad_s } => {
                    p.coulomb_nm
                        + (p.stiction_nm - p.coulomb_nm) * (-(v / velocity_rad_s).powi(2)).exp()
                }
            };
            let expected = s * f64::signum(v) + p.sigma2_nm_s_per_rad * v;
            let mut f = LuGre::new(p);
            // The exact update allows long intervals: 1e4 s is many bristle time
            // constants even for the paper's soft bristles at 1 mrad/s.
            let mut last = 0.0;
            for _ in 0..200 {
                last = f.step(v, 50.0);
            }
            assert!(
                (last - expected).abs() <= 1e-9 * expected.abs(),
                "v = {v}: {last} vs {expected}"
            );
            assert!((p.steady_state_nm(v) - expected).abs() <= 1e-12 * expected.abs());
            assert!((f.friction_nm(v) - expected).abs() <= 1e-9 * expected.abs());
            assert!(
                (f.z_rad() - s * v.signum() / p.sigma0_nm_per_rad).abs() < 1e-9 * f.z_rad().abs()
            );
        }
    }
}

/// At rest the bristle neither moves nor releases: `z` is held and the friction is the
/// spring force `sigma0 z`.
#[test]
fn zero_velocity_holds_deflection() {
    let p = LuGreParams::paper_joint1();
    let mut f = LuGre::new(p);
    f.set_z_rad(0.1);
    for _ in 0..10 {
        let force = f.step(0.0, 1e-3);
        assert_eq!(force, p.sigma0_nm_per_rad * 0.1);
    }
    assert_eq!(f.z_rad(), 0.1);
    // set_z_rad clamps into the admissible band.
    f.set_z_rad(10.0);
    assert_eq!(f.z_rad(), p.max_deflection_rad());
}

fn params_strategy() -> impl Strategy<Value = LuGreParams> {
    (
        -2.0f64..6.0,  // log10 sigma0
        0.0f64..400.0, // sigma1
        0.0f64..1.0,   // sigma2
        1e-3f64..2.0,  // Fc
        0.0f64..2.0,   // Fs - Fc
        prop_oneof![
            (0.0f64..10.0).prop_map(|a| Stribeck::Exponential { alpha_s_per_rad: a }),
            (1e-4f64..10.0).prop_map(|v| Stribeck::Gaussian { velocity_rad_s: v }),
        ],
    )
        .prop_map(|(ls0, s1, s2, fc, dfs, stribeck)| LuGreParams {
            sigma0_nm_per_rad: 10f64.powf(ls0),
            sigma1_nm_s_per_rad: s1,
            sigma2_nm_s_per_rad: s2,
            coulomb_nm: fc,
            stiction_nm: fc + dfs,
            stribeck,
        })
}

proptest! {
    /// `|z| <= Fs/sigma0` (to rounding) under arbitrary velocity profiles and steps,
    /// for arbitrary valid parameter sets, starting anywhere in the band; the bristle
    /// force stays within its bound `Fs (1 + 2 sigma1 / (sigma0 h))` and finite.
    #[test]
    fn bristle_deflection_stays_bounded(
        p in params_strategy(),
        z0_frac in -1.0f64..1.0,
        profile in prop::collection::vec((-1e3f64..1e3, -7.0f64..-1.0), 1..200),
    ) {
        prop_assert!(p.validate().is_ok());
        let zmax = p.max_deflection_rad();
        let mut f = LuGre::new(p);
        f.set_z_rad(z0_frac * zmax);
        for (v, log_dt) in profile {
            let dt = 10f64.powf(log_dt);
            let s = bristle_step(&p, f.z_rad(), v, dt);
            let force = f.step(v, dt);
            prop_assert!(f.z_rad().abs() <= zmax * (1.0 + 1e-12), "z {} > {}", f.z_rad(), zmax);
            let bound = p.stiction_nm * (1.0 + 2.0 * p.sigma1_nm_s_per_rad / (p.sigma0_nm_per_rad * dt));
            prop_assert!(s.bristle_nm.abs() <= bound * (1.0 + 1e-9));
            prop_assert!(force.is_finite());
        }
    }

    /// The slope reported by the exact update matches a central finite difference of the
    /// bristle force away from v = 0 (where B has a kink).
    #[test]
    fn bristle_slope_matches_finite_difference(
        p in params_strategy(),
        z_frac in -1.0f64..1.0,
        v in prop_oneof![-100.0f64..-1e-2, 1e-2f64..100.0],
        log_h in -5.0f64..-2.0,
    ) {
        let h = 10f64.powf(log_h);
        let z = z_frac * p.max_deflection_rad();
        let dv = 1e-6 * v.abs();
        let bp = bristle_step(&p, z, v + dv, h).bristle_nm;
        let bm = bristle_step(&p, z, v - dv, h).bristle_nm;
        let fd = (bp - bm) / (2.0 * dv);
        let an = bristle_step(&p, z, v, h).slope_nm_s_per_rad;
        let scale = (bp.abs() + bm.abs()) / dv * 1e-7 + 1e-6 * an.abs() + 1e-9;
        prop_assert!((fd - an).abs() <= scale, "fd {fd} vs analytic {an}");
    }
}

/// A stiff set stays finite and bounded at a plant sub-step (250 us), even when the
/// velocity jumps across zero every step, where `lambda h ~ 1e5`.
#[test]
fn stiff_set_finite_and_bounded_at_plant_step() {
    let p = stiff();
    let zmax = p.max_deflection_rad();
    let mut f = LuGre::new(p);
    let h = 250e-6;
    for k in 0..10_000 {
        let v = if k % 2 == 0 { 3.0 } else { -2.0 } * (1.5 + (k as f64 * 0.01).sin());
        let force = f.step(v, h);
        assert!(force.is_finite());
        assert!(f.z_rad().abs() <= zmax * (1.0 + 1e-12));
        // After a full-sliding sub-step the bristle sits at its steady deflection.
        let s = p.stribeck_nm(v);
        assert!((f.z_rad() - s * v.signum() / p.sigma0_nm_per_rad).abs() < 1e-12);
    }
}

/// Halving the step converges to the same trajectory: under a smooth prescribed velocity
/// (held at each interval's midpoint), the friction impulse over 1 s and the final `z`
/// change by ever smaller amounts. The paper's set converges at second order (ratio
/// ~4). The stiff set has bristle time constants (~10 us) below the step wherever the
/// velocity crosses zero, so there the convergence is at least first order.
#[test]
fn converges_when_step_halved() {
    for (p, max_ratio, final_tol) in [
        (LuGreParams::paper_joint1(), 0.3, 2e-7),
        (stiff(), 0.5, 5e-6),
    ] {
        let velocity = |t: f64| 0.8 * (2.0 * std::f64::consts::PI * 2.0 * t).sin() + 0.05;
        let run = |steps: usize| {
            let h = 1.0 / steps as f64;
            let mut f = LuGre::new(p);
            let mut impulse = 0.0;
            for k in 0..steps {
                impulse += f.step(velocity((k as f64 + 0.5) * h), h) * h;
            }
            (impulse, f.z_rad())
        };
        let results: Vec<(f64, f64)> = [500, 1000, 2000, 4000, 8000]
            .iter()
            .map(|&n| run(n))
            .collect();
        let d: Vec<f64> = results
            .windows(2)
            .map(|w| (w[0].0 - w[1].0).abs() + (w[0].1 - w[1].1).abs() * p.sigma0_nm_per_rad)
            .collect();
        for w in d.windows(2) {
            assert!(w[1] < max_ratio * w[0], "successive differences {d:?}");
        }
        let impulse_scale = p.coulomb_nm; // impulse over 1 s is of order Fc x 1 s
        assert!(d[d.len() - 1] < final_tol * impulse_scale, "{d:?}");
    }
}

/// Non-finite velocity or step leaves the state unchanged and returns a finite value.
#[test]
fn non_finite_input_is_not_propagated() {
    let mut f = LuGre::new(LuGreParams::paper_joint2());
    f.set_z_rad(0.05);
    assert!(f.step(f64::NAN, 1e-3).is_finite());
    assert!(f.step(1.0, f64::INFINITY).is_finite());
    assert!(f.step(1.0, -1.0).is_finite());
    assert_eq!(f.z_rad(), 0.05);
}
