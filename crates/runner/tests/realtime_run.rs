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
        keep_series: false,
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
        keep_series: false,
    };
    let t0 = std::time::Instant::now();
    let flag = move || t0.elapsed().as_secs_f64() > 0.1;
    let r = run(&cfg, &file, &opts, &flag).unwrap();
    assert_eq!(r.summary.status, "interrupted");
    assert!(r.summary.loop_stats.ticks < 10_000);
}

/// A paced run with files reports the recorder's ring: its capacity, a high-water mark
/// within it and at least the rows of one block hand-off (the loop handed every row to
/// the writer thread), and the time-series file holds every tick. A run in simulated
/// time does not report the ring.
#[test]
fn realtime_run_reports_the_ring_high_water_mark() {
    let (cfg, file) = bundled::default_config();
    let out = std::env::temp_dir().join(format!("servolab-realtime-ring-{}", std::process::id()));
    let opts = RunOptions {
        realtime: true,
        duration_s: Some(0.6),
        ..RunOptions::new(&out)
    };
    let r = run(&cfg, &file, &opts, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    let ring = r
        .summary
        .loop_stats
        .record_ring
        .expect("the ring is reported with --realtime");
    assert!(
        ring.capacity_rows >= servolab::record::BLOCK_ROWS,
        "{ring:?}"
    );
    assert!(ring.high_water_rows <= ring.capacity_rows, "{ring:?}");
    assert!(
        ring.high_water_rows >= servolab::record::BLOCK_ROWS,
        "{ring:?}"
    );
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 601);
    let simulated = run(
        &cfg,
        &file,
        &RunOptions {
            duration_s: Some(0.1),
            ..RunOptions::new(&out)
        },
        &|| false,
    )
    .unwrap();
    assert_eq!(simulated.summary.loop_stats.record_ring, None);
    let _ = std::fs::remove_dir_all(&out);
}
