//! `--realtime` end to end: the loop runs on its own thread against the wall clock and
//! the summary carries the wall-clock statistics. No timing bound is asserted (the
//! machine is shared); the jitter numbers are measured by hand (docs/performance.md).

use servolab::bundled;
use servolab::run::{RunOptions, run};

/// A short paced run completes every tick, reports `clock: realtime`, one jitter
/// sample per tick and a real-time factor near 1 (the wall clock, not simulated time,
/// set the pace: 200 ticks of 1 ms cannot take less than 0.2 s).
#[test]
fn realtime_run_fills_the_wall_clock_stats() {
    let (cfg, file) = bundled::default_config();
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-realtime-unused"),
        realtime: true,
        duration_s: Some(0.2),
        seed: None,
        write_files: false,
    };
    let r = run(&cfg, &file, &opts, &|| false).unwrap();
    let l = &r.summary.loop_stats;
    assert_eq!(r.summary.status, "completed");
    assert_eq!(l.clock, "realtime");
    assert_eq!(l.ticks, 200);
    assert!(l.loop_wall_s >= 0.2, "paced: {} s", l.loop_wall_s);
    let j = l.jitter_us.expect("jitter is reported with --realtime");
    // quantiles are 1-us bin upper edges, the max is exact
    assert!(j.p50 <= j.p99 && j.p99 <= j.p999 && j.p999 <= j.max.floor() + 1.0);
    assert!(r.summary.realtime_factor <= 1.0 + 1e-9);
    assert!(l.overruns <= l.ticks);
}

/// An interrupt seen by the caller's thread reaches the loop thread: the run stops
/// early with status "interrupted".
#[test]
fn realtime_run_stops_on_interrupt() {
    let (cfg, file) = bundled::default_config();
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-realtime-unused"),
        realtime: true,
        duration_s: Some(10.0),
        seed: None,
        write_files: false,
    };
    let t0 = std::time::Instant::now();
    let flag = move || t0.elapsed().as_secs_f64() > 0.1;
    let r = run(&cfg, &file, &opts, &flag).unwrap();
    assert_eq!(r.summary.status, "interrupted");
    assert!(r.summary.loop_stats.ticks < 10_000);
}
