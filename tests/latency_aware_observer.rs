//! The latency-aware nominal model (an extension beyond the paper, docs/algorithm.md):
//! when the command path has a known transport delay of d ticks, delaying the feedback
//! output into the observer's nominal arm by the same d ticks makes the nominal arm see
//! the torque the real arm is receiving, and the circle tracks better than with the
//! paper's undelayed nominal model. Measured on the bundled default with one extra tick.

use servolab::bundled;
use servolab::run::{RunOptions, run};
use servolab_control::scheme::CompensatorSpec;

fn contour_rms_um(nominal_delay: u32) -> f64 {
    let mut cfg = bundled::load("circle-pi-friction-proposed")
        .unwrap()
        .unwrap();
    cfg.card.sim.as_mut().unwrap().transport_delay_ticks = 1;
    let Some(CompensatorSpec::Observer(o)) = cfg.controller.compensator.as_mut() else {
        panic!("the default runs the observer")
    };
    o.nominal_input_delay_ticks = nominal_delay;
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let r = run(&cfg, "latency", &opts, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.metrics.contour_error_um.unwrap().rms
}

/// With one tick of command latency, the latency-aware nominal model lowers the contour
/// RMS by at least 20 % against the paper's structure (measured: 42.1 -> 30.2 um).
#[test]
fn latency_aware_nominal_improves_tracking_under_latency() {
    let unaware = contour_rms_um(0);
    let aware = contour_rms_um(1);
    assert!(
        aware < 0.8 * unaware,
        "aware {aware:.2} um vs unaware {unaware:.2} um"
    );
}

/// The validator refuses a nominal delay beyond what the delay line holds.
#[test]
fn nominal_delay_beyond_the_line_is_refused() {
    let text = bundled::text("circle-pi-friction-proposed")
        .unwrap()
        .replacen(
            "[controller.compensator.observer.law]",
            "nominal_input_delay_ticks = 17\n\n[controller.compensator.observer.law]",
            1,
        );
    let cfg = servolab::config::parse(&text, "delay.toml").unwrap();
    let e = servolab::validate::validate(&cfg, "delay.toml").unwrap_err();
    assert!(
        e.0.iter()
            .any(|e| e.field == "controller.compensator.observer.nominal_input_delay_ticks"),
        "{e}"
    );
}
