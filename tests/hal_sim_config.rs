//! The simulated card's configuration: defaults, file format (TOML), refusal of unknown
//! keys, validation errors that name the field, and `configure` refusing a
//! `CardConfig` that does not match the card's capabilities.

mod hal_common;

use hal_common::Inertia;
use servolab_hal::{CardConfig, CardState, DacSpec, Error as _, ErrorKind, MotionCard};
use servolab_hal_sim::{
    AmplifierFaultAt, EncoderGlitch, FaultPlan, GlitchMode, MissedTicks, SimCard, SimCardConfig,
    SimError,
};

/// The defaults are the paper's rig: 10000 counts/rev, 32-bit counters, 16-bit DAC
/// over +-10 V, no delay, no faults; the capabilities report them.
#[test]
fn defaults_describe_the_paper_rig() {
    let c = SimCardConfig::default();
    assert_eq!(c.counts_per_rev, 10_000);
    assert_eq!(c.encoder_counter_bits, 32);
    assert_eq!((c.dac_bits, c.dac_range_v), (16, 10.0));
    assert_eq!(c.transport_delay_ticks, 0);
    assert_eq!(c.faults, FaultPlan::default());
    let card = SimCard::new(Inertia::new(2, 1.0), c).unwrap();
    let caps = card.capabilities();
    assert_eq!(caps.axes, 2);
    assert_eq!(caps.counts_per_rev[..3], [10_000, 10_000, 0]);
    assert_eq!(
        caps.dac,
        DacSpec {
            bits: 16,
            range_v: 10.0
        }
    );
    assert_eq!(card.state(), CardState::Unconfigured);
}

/// A TOML file with some keys and a fault plan parses; omitted keys take defaults.
#[test]
fn toml_config_parses_with_defaults() {
    let text = r#"
        encoder_counter_bits = 16
        torque_constant_nm_per_v = [0.38, 0.19]
        seed = 42
        [faults.amplifier_fault]
        axis = 1
        tick = 500
        [faults.encoder_glitch]
        axis = 0
        tick = 10
        counts = -3
        mode = "slip"
        [faults.missed_ticks]
        at_tick = 7
        count = 2
    "#;
    let c: SimCardConfig = toml::from_str(text).unwrap();
    assert_eq!(c.encoder_counter_bits, 16);
    assert_eq!(c.counts_per_rev, 10_000);
    assert_eq!(c.torque_constant_nm_per_v, vec![0.38, 0.19]);
    assert_eq!(
        c.faults.amplifier_fault,
        Some(AmplifierFaultAt { axis: 1, tick: 500 })
    );
    assert_eq!(
        c.faults.encoder_glitch,
        Some(EncoderGlitch {
            axis: 0,
            tick: 10,
            counts: -3,
            mode: GlitchMode::Slip
        })
    );
    assert_eq!(
        c.faults.missed_ticks,
        Some(MissedTicks {
            at_tick: 7,
            count: 2
        })
    );
    assert_eq!(c.faults.stuck_encoder, None);
    c.validate(2).unwrap();
    // and it round-trips through JSON and TOML (unset faults are left out)
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<SimCardConfig>(&json).unwrap(), c);
    let text = toml::to_string(&c).unwrap();
    assert!(!text.contains("stuck_encoder"), "{text}");
    assert_eq!(toml::from_str::<SimCardConfig>(&text).unwrap(), c);
}

/// A misspelt key is an error, at the top level and inside the fault plan, never a
/// silently ignored setting.
#[test]
fn unknown_keys_are_refused() {
    for text in [
        "counts_per_revolution = 4096",
        "[faults]\namp_fault = { axis = 0, tick = 3 }",
        "[faults.amplifier_fault]\naxis = 0\ntick = 3\nseverity = 2",
        "[faults.encoder_glitch]\naxis = 0\ntick = 3\ncounts = 1\nmode = \"sometimes\"",
    ] {
        assert!(
            toml::from_str::<SimCardConfig>(text).is_err(),
            "accepted: {text}"
        );
    }
}

/// Each out-of-range field is refused by `SimCard::new` with kind Config and an error
/// that names the field.
#[test]
fn validation_names_the_field() {
    let base = SimCardConfig::default;
    let cases: Vec<(&str, SimCardConfig)> = vec![
        (
            "counts_per_rev",
            SimCardConfig {
                counts_per_rev: 0,
                ..base()
            },
        ),
        (
            "encoder_counter_bits",
            SimCardConfig {
                encoder_counter_bits: 0,
                ..base()
            },
        ),
        (
            "encoder_counter_bits",
            SimCardConfig {
                encoder_counter_bits: 33,
                ..base()
            },
        ),
        (
            "dac_bits",
            SimCardConfig {
                dac_bits: 1,
                ..base()
            },
        ),
        (
            "dac_bits",
            SimCardConfig {
                dac_bits: 25,
                ..base()
            },
        ),
        (
            "dac_range_v",
            SimCardConfig {
                dac_range_v: 0.0,
                ..base()
            },
        ),
        (
            "dac_range_v",
            SimCardConfig {
                dac_range_v: f64::NAN,
                ..base()
            },
        ),
        (
            "torque_constant_nm_per_v",
            SimCardConfig {
                torque_constant_nm_per_v: vec![],
                ..base()
            },
        ),
        (
            "torque_constant_nm_per_v",
            SimCardConfig {
                torque_constant_nm_per_v: vec![1.0, 1.0, 1.0],
                ..base()
            },
        ),
        (
            "torque_constant_nm_per_v",
            SimCardConfig {
                torque_constant_nm_per_v: vec![1.0, -1.0],
                ..base()
            },
        ),
        (
            "transport_delay_ticks",
            SimCardConfig {
                transport_delay_ticks: 10_001,
                ..base()
            },
        ),
        (
            "faults.amplifier_fault.axis",
            SimCardConfig {
                faults: FaultPlan {
                    amplifier_fault: Some(AmplifierFaultAt { axis: 2, tick: 1 }),
                    ..FaultPlan::default()
                },
                ..base()
            },
        ),
        (
            "faults.missed_ticks.count",
            SimCardConfig {
                faults: FaultPlan {
                    missed_ticks: Some(MissedTicks {
                        at_tick: 1,
                        count: 0,
                    }),
                    ..FaultPlan::default()
                },
                ..base()
            },
        ),
        (
            "faults.missed_ticks.at_tick",
            SimCardConfig {
                faults: FaultPlan {
                    missed_ticks: Some(MissedTicks {
                        at_tick: 0,
                        count: 1,
                    }),
                    ..FaultPlan::default()
                },
                ..base()
            },
        ),
    ];
    for (field, config) in cases {
        let err = SimCard::new(Inertia::new(2, 1.0), config).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Config);
        assert!(
            matches!(err, SimError::InvalidConfig { field: f, .. } if f == field),
            "{field}: {err}"
        );
        assert!(err.to_string().contains(field), "{err}");
    }
}

/// `configure` refuses a `CardConfig` that does not match the capabilities, naming the
/// field, and leaves the card unconfigured.
#[test]
fn configure_names_the_mismatched_field() {
    let mut card = SimCard::new(Inertia::new(1, 1.0), SimCardConfig::default()).unwrap();
    let good = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
    let mut cpr = good;
    cpr.counts_per_rev[0] = 8192;
    let mut dac = good;
    dac.dac.bits = 12;
    for (field, cfg) in [
        ("axes", CardConfig { axes: 2, ..good }),
        (
            "period_ns",
            CardConfig {
                period_ns: 500,
                ..good
            },
        ),
        ("counts_per_rev", cpr),
        ("dac", dac),
        (
            "watchdog_ticks",
            CardConfig {
                watchdog_ticks: 0,
                ..good
            },
        ),
    ] {
        let err = card.configure(&cfg).unwrap_err();
        assert_eq!(err, SimError::CapabilityMismatch { field });
        assert_eq!(err.kind(), ErrorKind::Config);
        assert_eq!(card.state(), CardState::Unconfigured);
    }
    card.configure(&good).unwrap();
}
