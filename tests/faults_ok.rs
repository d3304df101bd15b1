//! The degradations under `configs/faults/ok-*.toml` must not trip: each run completes
//! with complete files, and the degradation is visible in its outputs (the log lines are
//! checked through the binary in `crates/cli/tests/faults_cli.rs`).

mod faults_support;

use faults_support::*;

/// Run `ok-<name>` and check what every completed run must satisfy; returns the summary.
fn run_ok(name: &str) -> serde_json::Value {
    let (cfg, file) = load_fault_config(name);
    let out = scratch(name);
    run_to(&cfg, &file, &out);
    assert_eq!(out, scratch_path(name));
    let s = read_summary(&out);
    assert_summary_complete(&s);
    assert_eq!(s["status"], "completed", "{name}: {s}");
    // The run ends by card time: the ticks executed and the ticks the card missed
    // cover exactly the planned periods (a late host does not stretch the duration).
    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    let missed = s["loop"]["missed_ticks"].as_u64().unwrap();
    assert_eq!(ticks + missed, s["loop"]["ticks_planned"].as_u64().unwrap());
    assert_eq!(Csv::read(&out).rows.len() as u64, ticks, "{name}: rows");
    s
}

/// The same config with every injected fault removed, as a baseline.
fn clean_summary(name: &str) -> serde_json::Value {
    let (mut cfg, file) = load_fault_config(name);
    cfg.card.sim.as_mut().unwrap().faults = Default::default();
    let out = scratch(&format!("{name}-clean"));
    run_to(&cfg, &file, &out);
    read_summary(&out)
}

/// One extra tick of command latency completes, and costs contour accuracy: the RMS
/// contour error (true state) is clearly above that of the same run without it.
#[test]
fn added_latency_completes_and_degrades_the_contour() {
    let s = run_ok("ok-added-latency");
    let clean = clean_summary("ok-added-latency");
    let rms = |s: &serde_json::Value| {
        s["metrics"]["contour_error_true_um"]["rms"]
            .as_f64()
            .unwrap()
    };
    assert!(
        rms(&s) > 2.0 * rms(&clean),
        "latency {} um vs clean {} um",
        rms(&s),
        rms(&clean)
    );
    assert_eq!(s["loop"]["saturated_ticks"], 0);
}

/// A set-point step saturates the drive briefly: saturated ticks are counted, they are a
/// small part of the run (brief), they are the CSV rows flagged `saturated`, and the run
/// completes.
#[test]
fn brief_dac_saturation_completes_and_is_counted() {
    let s = run_ok("ok-brief-dac-saturation");
    let csv = Csv::read(&scratch_path("ok-brief-dac-saturation"));
    let flagged = csv
        .rows
        .iter()
        .filter(|r| r[csv.col("saturated")] == 1.0)
        .count();
    let sat = s["loop"]["saturated_ticks"].as_u64().unwrap();
    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    assert!(sat > 0, "no saturation counted");
    assert!(
        sat * 100 < ticks,
        "{sat} of {ticks} ticks saturated: not brief"
    );
    assert_eq!(flagged as u64, sat);
}

/// One missed tick, tolerated by `max_missed_ticks = 1`, is counted and does not trip.
#[test]
fn tolerated_missed_tick_completes_and_is_counted() {
    let s = run_ok("ok-missed-tick");
    assert_eq!(s["loop"]["missed_ticks"], 1);
    let clean = clean_summary("ok-missed-tick");
    assert_eq!(clean["loop"]["missed_ticks"], 0);
    // Both runs cover the same card time (3 s): the one with the missed tick has one
    // row fewer, not a period more.
    assert_eq!(s["metrics"]["window_s"], clean["metrics"]["window_s"]);
    assert_eq!(
        s["loop"]["ticks"].as_u64().unwrap() + 1,
        clean["loop"]["ticks"].as_u64().unwrap()
    );
}
