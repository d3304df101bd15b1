//! A card implemented in another thread behind channels (the example
//! `examples/channel_card.rs`, which a driver author can copy) runs bundled experiments
//! through the public API:
//! * in lock-step its `timeseries.csv` is byte-identical to the in-process `sim`
//!   backend's, for the circle and for the motor;
//! * free-running on the wall clock, with a host that stalls 1-5 ms now and then, the
//!   run completes, counts the ticks it missed and still covers exactly its duration.

#[path = "../examples/channel_card.rs"]
mod example;

use std::path::PathBuf;

use example::{HostStalls, Pacing, run_experiment};
use servolab::bundled;
use servolab::run::{RunOptions, run};

fn out(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servolab-channel-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Lock-step through the channel card gives the same bytes as the in-process card.
#[test]
fn lock_step_is_byte_identical_to_the_in_process_card() {
    // Every trait call is a round trip between two threads (three per tick): the motor's
    // 100 kHz run is kept to 10 000 ticks.
    for (name, duration_s) in [
        ("circle-pi-friction-proposed", 2.0),
        ("motor-pi-proposed-80hz", 0.1),
    ] {
        let mut cfg = bundled::load(name).unwrap().unwrap();
        cfg.scenario.metrics_start_s = cfg.scenario.metrics_start_s.min(0.05);
        let file = bundled::label(name);
        let (a, b) = (out(&format!("{name}-sim")), out(&format!("{name}-channel")));
        let opts = |dir: &PathBuf| RunOptions {
            duration_s: Some(duration_s),
            ..RunOptions::new(dir)
        };
        let sim = run(&cfg, &file, &opts(&a), &|| false).unwrap();
        let chan = run_experiment(&cfg, &file, Pacing::LockStep, None, &opts(&b)).unwrap();
        assert_eq!(sim.summary.status, "completed", "{name}");
        assert_eq!(chan.summary.status, "completed", "{name}");
        let ca = std::fs::read(a.join("timeseries.csv")).unwrap();
        let cb = std::fs::read(b.join("timeseries.csv")).unwrap();
        assert!(ca.len() > 1000, "{name}: a real CSV");
        assert!(
            ca == cb,
            "{name}: the channel card's CSV differs from the in-process card's ({} vs {})",
            a.display(),
            b.display()
        );
        assert_eq!(sim.summary.metrics, chan.summary.metrics, "{name}");
        let _ = std::fs::remove_dir_all(&a);
        let _ = std::fs::remove_dir_all(&b);
    }
}

/// Free-running on the wall clock, with the host stalling 1-5 ms every 250 ticks: the
/// run completes, the ticks the host missed are counted (about the stalled time in
/// periods), and the run still covers exactly its duration in card time (rows + missed
/// ticks = planned periods), not more.
#[test]
fn free_running_survives_host_stalls_and_respects_the_duration() {
    let name = "circle-pi-friction-proposed";
    let mut cfg = bundled::load(name).unwrap().unwrap();
    // A wall-clock card needs a watchdog longer than the host's worst stall (5 ms at
    // 1 kHz is 5 silent periods: the bundled 5-tick watchdog would bite), and budgets
    // for the misses.
    cfg.card.watchdog_ticks = 20;
    cfg.supervisor.max_missed_ticks = Some(10);
    cfg.supervisor.max_missed_ticks_per_s = Some(100);
    let dir = out("free");
    let opts = RunOptions {
        duration_s: Some(2.0),
        ..RunOptions::new(&dir)
    };
    let t0 = std::time::Instant::now();
    let r = run_experiment(
        &cfg,
        &bundled::label(name),
        Pacing::FreeRunning,
        Some(HostStalls { every: 250 }),
        &opts,
    )
    .unwrap();
    let wall = t0.elapsed().as_secs_f64();
    let l = &r.summary.loop_stats;
    assert_eq!(r.summary.status, "completed", "{:?}", r.summary.fault);
    assert!(
        l.missed_ticks >= 8,
        "7 stalls of 1-5 ms: {} missed",
        l.missed_ticks
    );
    assert_eq!(
        l.ticks + l.missed_ticks,
        2000,
        "rows {} + missed {}",
        l.ticks,
        l.missed_ticks
    );
    assert!((r.summary.metrics.window_s[1] - 2.0).abs() < 1e-9);
    assert!(wall >= 2.0, "paced by the wall clock: {wall} s");
    let rows = std::fs::read_to_string(dir.join("timeseries.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(
        rows as u64,
        l.ticks + 1,
        "a row per executed tick, plus the header"
    );
    // The tracking stays sane despite the stalls.
    let c = r.summary.metrics.contour_error_um.unwrap();
    assert!(c.rms < 20.0, "contour RMS {} um", c.rms);
    let _ = std::fs::remove_dir_all(&dir);
}
