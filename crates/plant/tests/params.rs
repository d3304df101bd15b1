//! Parameter validation, config (serde) shape, and the disturbance generators.

use servolab_plant::{
    ArmParams, Disturbance, DisturbanceSource, DisturbanceTerm, LuGreParams, Motor, MotorParams,
    Plant, PlantError, Stribeck, TwoLinkArm,
};

fn field_of(e: PlantError) -> String {
    match e {
        PlantError::InvalidParameter { field, .. } => field,
        other => panic!("unexpected {other:?}"),
    }
}

/// The paper's defaults are valid.
#[test]
fn paper_defaults_validate() {
    ArmParams::paper().validate().unwrap();
    MotorParams::paper().validate().unwrap();
    LuGreParams::paper_joint1().validate().unwrap();
    LuGreParams::paper_joint2().validate().unwrap();
}

/// Each kind of invalid parameter is rejected, and the error names the field path.
#[test]
fn invalid_parameters_are_rejected_with_field_names() {
    let cases: Vec<(ArmParams, &str)> = vec![
        (
            {
                let mut p = ArmParams::paper();
                p.links[1].mass_kg = -1.0;
                p
            },
            "links[1].mass_kg",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.links[0].length_m = 0.0;
                p
            },
            "links[0].length_m",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.links[0].com_m = f64::NAN;
                p
            },
            "links[0].com_m",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.drives[0].gear_ratio = 0.0;
                p
            },
            "drives[0].gear_ratio",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.drives[1].rotor_inertia_kg_m2 = f64::INFINITY;
                p
            },
            "drives[1].rotor_inertia_kg_m2",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.drives[1].friction.as_mut().unwrap().sigma0_nm_per_rad = 0.0;
                p
            },
            "drives[1].friction.sigma0_nm_per_rad",
        ),
        (
            {
                let mut p = ArmParams::paper();
                let f = p.drives[0].friction.as_mut().unwrap();
                f.stiction_nm = 0.5 * f.coulomb_nm;
                p
            },
            "drives[0].friction.stiction_nm",
        ),
        (
            {
                let mut p = ArmParams::paper();
                p.drives[0].friction.as_mut().unwrap().stribeck = Stribeck::Gaussian {
                    velocity_rad_s: 0.0,
                };
                p
            },
            "drives[0].friction.stribeck.velocity_rad_s",
        ),
        (
            {
                // Massless, inertia-free arm: M(q) singular.
                let mut p = ArmParams::paper();
                for l in &mut p.links {
                    l.mass_kg = 0.0;
                    l.inertia_kg_m2 = 0.0;
                }
                for d in &mut p.drives {
                    d.rotor_inertia_kg_m2 = 0.0;
                }
                p
            },
            "links",
        ),
    ];
    for (p, field) in cases {
        let err = TwoLinkArm::new(p, [Disturbance::None; 2], 4).unwrap_err();
        let msg = err.to_string();
        assert_eq!(field_of(err), field, "{msg}");
        assert!(msg.contains(field));
    }
    let err = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 0).unwrap_err();
    assert_eq!(field_of(err), "substeps");
    // the upper bound keeps the work per tick bounded
    let err = TwoLinkArm::new(
        ArmParams::paper(),
        [Disturbance::None; 2],
        servolab_plant::MAX_SUBSTEPS + 1,
    )
    .unwrap_err();
    assert_eq!(field_of(err), "substeps");
    assert!(
        TwoLinkArm::new(
            ArmParams::paper(),
            [Disturbance::None; 2],
            servolab_plant::MAX_SUBSTEPS
        )
        .is_ok()
    );
    let err = Motor::new(
        MotorParams {
            inertia_kg_m2: 0.0,
            viscous_nm_s_per_rad: 1e-4,
        },
        Disturbance::None,
        1,
    )
    .unwrap_err();
    assert_eq!(field_of(err), "inertia_kg_m2");
    let err = Motor::new(
        MotorParams {
            inertia_kg_m2: 1e-4,
            viscous_nm_s_per_rad: -1e-4,
        },
        Disturbance::None,
        1,
    )
    .unwrap_err();
    assert_eq!(field_of(err), "viscous_nm_s_per_rad");
}

/// Invalid disturbances are rejected, naming the plant-level path.
#[test]
fn invalid_disturbances_are_rejected() {
    let bad_random = Disturbance::Random {
        std_nm: 1.0,
        bandwidth_hz: 0.0,
        seed: 1,
    };
    let err = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None, bad_random], 4).unwrap_err();
    assert_eq!(field_of(err), "disturbance[1].bandwidth_hz");
    let sum = Disturbance::sum(&[
        DisturbanceTerm::None,
        DisturbanceTerm::Step {
            amplitude_nm: 1.0,
            start_s: 0.0,
        },
        DisturbanceTerm::Sine {
            amplitude_nm: 1.0,
            frequency_hz: f64::NAN,
            phase_rad: 0.0,
        },
    ])
    .unwrap();
    let err = Motor::new(MotorParams::paper(), sum, 1).unwrap_err();
    assert_eq!(field_of(err), "disturbance.terms[2].frequency_hz");
    let err = Disturbance::sum(&[DisturbanceTerm::None; 5]).unwrap_err();
    assert_eq!(field_of(err), "terms");
}

/// Configs read from TOML: every field named with its unit, friction optional,
/// disturbances tagged by `kind`, and unknown keys rejected (a typo is an error).
#[test]
fn toml_configs_parse_and_reject_unknown_fields() {
    let text = r#"
        [[links]]
        length_m = 0.24
        mass_kg = 2.35
        com_m = 0.1557
        inertia_kg_m2 = 0.01238
        [[links]]
        length_m = 0.16
        mass_kg = 0.751
        com_m = 0.0981
        inertia_kg_m2 = 0.00187
        [[drives]]
        gear_ratio = 50.0
        rotor_inertia_kg_m2 = 0.67e-4
        [drives.friction]
        sigma0_nm_per_rad = 0.18535
        sigma1_nm_s_per_rad = 0.011494
        sigma2_nm_s_per_rad = 0.00070987
        coulomb_nm = 0.044398
        stiction_nm = 0.05078
        stribeck = { kind = "exponential", alpha_s_per_rad = 0.11953 }
        [[drives]]
        gear_ratio = 50.0
        rotor_inertia_kg_m2 = 0.42e-4
    "#;
    let p: ArmParams = toml::from_str(text).unwrap();
    assert_eq!(p.links, ArmParams::paper().links);
    assert_eq!(p.drives[0], ArmParams::paper().drives[0]);
    assert_eq!(p.drives[1].friction, None);
    let typo = text.replace("coulomb_nm", "columb_nm");
    assert!(toml::from_str::<ArmParams>(&typo).is_err());

    let d: Disturbance = toml::from_str(
        r#"
        kind = "sum"
        terms = [
            { kind = "sine", amplitude_nm = 15.0, frequency_hz = 10.0, phase_rad = 0.0 },
            { kind = "random", std_nm = 0.1, bandwidth_hz = 50.0, seed = 7 },
        ]
    "#,
    )
    .unwrap();
    let t = d.terms();
    assert_eq!(
        t[0],
        DisturbanceTerm::Sine {
            amplitude_nm: 15.0,
            frequency_hz: 10.0,
            phase_rad: 0.0
        }
    );
    assert!(matches!(t[1], DisturbanceTerm::Random { seed: 7, .. }));
    assert_eq!(t[2], DisturbanceTerm::None);
    assert!(
        toml::from_str::<Disturbance>(
            "kind = \"sine\"\namplitude_nm = 1.0\nfrequency_hz = 2.0\nphase_rad = 0.0\nextra = 1"
        )
        .is_err()
    );
    // Round trip.
    let back: Disturbance = toml::from_str(&toml::to_string(&d).unwrap()).unwrap();
    assert_eq!(back, d);
}

fn random_series(seed: u64, n: usize) -> Vec<f64> {
    let mut src = DisturbanceSource::new(Disturbance::Random {
        std_nm: 0.5,
        bandwidth_hz: 100.0,
        seed,
    })
    .unwrap();
    (0..n)
        .map(|k| {
            let v = src.torque_nm(k as f64 * 1e-3);
            src.end_tick(1e-3);
            v
        })
        .collect()
}

/// The random disturbance is deterministic per seed, differs between seeds, has the
/// configured stationary standard deviation and the first-order low-pass correlation
/// `exp(-2 pi fc dt)` at lag one.
#[test]
fn random_disturbance_statistics_and_determinism() {
    let n = 200_000;
    let a = random_series(42, n);
    assert_eq!(a, random_series(42, n));
    assert_ne!(a[..100], random_series(43, n)[..100]);
    let mean = a.iter().sum::<f64>() / n as f64;
    let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    let std = var.sqrt();
    assert!((std - 0.5).abs() < 0.02, "std {std}");
    assert!(mean.abs() < 0.02, "mean {mean}");
    let lag1 = a
        .windows(2)
        .map(|w| (w[0] - mean) * (w[1] - mean))
        .sum::<f64>()
        / (n - 1) as f64
        / var;
    let expected = (-2.0 * std::f64::consts::PI * 100.0 * 1e-3).exp();
    assert!(
        (lag1 - expected).abs() < 0.02,
        "lag-1 correlation {lag1} vs {expected}"
    );
}

/// A random disturbance is held constant across one `advance` and the same seed gives
/// bit-identical plant trajectories.
#[test]
fn random_disturbance_in_plant_is_deterministic() {
    let run = || {
        let d = Disturbance::Random {
            std_nm: 0.01,
            bandwidth_hz: 20.0,
            seed: 9,
        };
        let mut m = Motor::new(MotorParams::paper(), d, 4).unwrap();
        let mut out = Vec::new();
        for _ in 0..1000 {
            let held = m.disturbance_torque_nm(0);
            m.advance(1e-3, &[0.0]);
            out.push((held, m.velocity_rad_s()));
        }
        out
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    // Held per tick: with zero viscous change over one tick the velocity increment is
    // the held torque times dt / J (up to the B term).
    let p = MotorParams::paper();
    for w in a.windows(2) {
        let dv = w[1].1 - w[0].1;
        let expected = (w[1].0 - p.viscous_nm_s_per_rad * w[0].1) * 1e-3 / p.inertia_kg_m2;
        assert!((dv - expected).abs() < 1e-3 * expected.abs() + 1e-9);
    }
}

/// Step and sine evaluate as specified; a sum adds its terms.
#[test]
fn deterministic_terms_evaluate_as_specified() {
    let src = DisturbanceSource::new(
        Disturbance::sum(&[
            DisturbanceTerm::Step {
                amplitude_nm: 2.0,
                start_s: 0.5,
            },
            DisturbanceTerm::Sine {
                amplitude_nm: 1.0,
                frequency_hz: 4.0,
                phase_rad: 0.25,
            },
        ])
        .unwrap(),
    )
    .unwrap();
    for t in [0.0, 0.2, 0.4999, 0.5, 0.77] {
        let step = if t >= 0.5 { 2.0 } else { 0.0 };
        let sine = (2.0 * std::f64::consts::PI * 4.0 * t + 0.25).sin();
        assert!((src.torque_nm(t) - step - sine).abs() < 1e-15);
    }
    assert!(DisturbanceSource::new(Disturbance::None).unwrap().is_none());
}

/// The per-tick sampler (sines by angle-addition recurrence) agrees with direct
/// evaluation at every stage time of a tick, late in a run where `w t` is large. At
/// t = 1000 s the phase `w t ~ 5e5 rad` itself is only known to ~1e-10 rad (one ulp),
/// so the two agree to `A * 1e-10` per rad of rounding, ~1e-9 N m here, not better.
#[test]
fn sampler_matches_direct_evaluation() {
    let src = DisturbanceSource::new(
        Disturbance::sum(&[
            DisturbanceTerm::Sine {
                amplitude_nm: 15.0,
                frequency_hz: 80.0,
                phase_rad: 0.3,
            },
            DisturbanceTerm::Step {
                amplitude_nm: 1.0,
                start_s: 1000.0005,
            },
        ])
        .unwrap(),
    )
    .unwrap();
    let (t0, dt) = (1000.0, 1.25e-4);
    let mut s = src.sampler(t0, dt);
    for k in 0..9 {
        let t = t0 + f64::from(k) * dt;
        let (a, b) = (s.next_nm(), src.torque_nm(t));
        assert!((a - b).abs() < 1e-8, "k {k}: {a} vs {b}");
    }
}
