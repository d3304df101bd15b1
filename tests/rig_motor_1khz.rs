//! The 1 kHz motor case with the 10000-count encoder (docs/algorithm.md section 12.5.2,
//! reproduce section 3.9.1): the robust observer configuration (tracking velocity, the
//! automatic box designed over +-25 % of the nominal inertia) gives a lower true
//! velocity-error RMS than PI + DOB at the DOB's best bandwidth (499 Hz, just below
//! Nyquist), and `validate` finds its box within the margin target on the true inertia.

use servolab::bundled;
use servolab::config::Config;
use servolab::overrides::{Override, parse_with};
use servolab::run::{RunOptions, run};

// The motor case's rig settings, as `reproduce` section 3.9.1 runs them (one source).
use servolab_report::RIG_MOTOR_SETTINGS as SETTINGS;

fn cfg(base: &str, extra: &[&str]) -> Config {
    let overrides: Vec<Override> = SETTINGS
        .iter()
        .chain(extra)
        .map(|s| s.parse().unwrap())
        .collect();
    parse_with(bundled::text(base).unwrap(), base, &overrides).unwrap_or_else(|e| panic!("{e}"))
}

fn velocity_rms_true(cfg: &Config) -> f64 {
    let opts = RunOptions {
        write_files: false,
        keep_series: false,
        ..RunOptions::new(std::env::temp_dir())
    };
    let r = run(cfg, "motor-1khz", &opts, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.metrics.velocity_error_true_rad_s.unwrap().rms
}

/// Measured: robust 5.96 rad/s against the DOB's 7.02 at 499 Hz (14.2 at 100 Hz).
#[test]
fn robust_observer_beats_the_dob_at_its_best_bandwidth() {
    let dob = velocity_rms_true(&cfg(
        "motor-pi-dob-10hz",
        &["controller.compensator.dob.bandwidth_hz=499.0"],
    ));
    let robust_cfg = cfg(
        "motor-pi-proposed-10hz",
        &[
            "controller.compensator.observer.gamma_min=[[0.06, 20.0]]",
            "controller.compensator.observer.gamma_init=[[0.06, 20.0]]",
            "controller.compensator.observer.gamma_max=\"auto\"",
            "controller.compensator.observer.auto_inertia_range=[0.8, 1.25]",
            "controller.compensator.observer.velocity_estimator={ tracking = { bandwidth_hz = 450.0 } }",
        ],
    );
    let d = servolab::validate::validate(&robust_cfg, "motor-1khz.toml").unwrap();
    assert!(
        !d.warnings
            .iter()
            .any(|w| w.contains("margin target") || w.contains("stability limit")),
        "{:?}",
        d.warnings
    );
    let robust = velocity_rms_true(&robust_cfg);
    assert!(robust < dob, "robust {robust:.2} vs DOB {dob:.2} rad/s");
}

/// With one tick of command latency the DOB completes only up to ~60 Hz (70 Hz and above
/// diverge); the robust configuration, with the predictor over the tick and the d = 0
/// automatic box (no automatic box meets the target at d = 1), stays below it.
/// Measured: robust 7.98 rad/s against the DOB's 20.96 at 60 Hz.
#[test]
fn robust_observer_beats_the_dob_with_one_tick_of_latency() {
    const DELAY: &str = "card.sim.transport_delay_ticks=1";
    let dob = velocity_rms_true(&cfg(
        "motor-pi-dob-10hz",
        &["controller.compensator.dob.bandwidth_hz=60.0", DELAY],
    ));
    let robust_at = |extra: &[&str]| {
        let mut sets = vec![
            "controller.compensator.observer.gamma_min=[[0.06, 20.0]]",
            "controller.compensator.observer.gamma_init=[[0.06, 20.0]]",
            "controller.compensator.observer.auto_inertia_range=[0.8, 1.25]",
            "controller.compensator.observer.velocity_estimator={ tracking = { bandwidth_hz = 450.0 } }",
        ];
        sets.extend_from_slice(extra);
        cfg("motor-pi-proposed-10hz", &sets)
    };
    // The box designed at d = 0 (what the reproduce row uses at d = 1).
    let at0 = robust_at(&["controller.compensator.observer.gamma_max=\"auto\""]);
    let exp = servolab::experiment::Experiment::from_config(&at0, "motor-1khz").unwrap();
    let gain_box = exp
        .controller
        .compensator()
        .and_then(|c| c.gain_box(0))
        .expect("the observer has a loop model");
    let max = format!(
        "controller.compensator.observer.gamma_max=[[{:?}, {:?}]]",
        gain_box.max[0], gain_box.max[1]
    );
    let robust = velocity_rms_true(&robust_at(&[
        &max,
        "controller.compensator.observer.predictor_ticks=1",
        DELAY,
    ]));
    assert!(
        robust < dob,
        "robust {robust:.2} vs DOB {dob:.2} rad/s at d = 1"
    );
}
