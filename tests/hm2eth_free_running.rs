//! The circle through hm2eth against the simulated board's free-running clock: the plant
//! advances on the wall clock, the driver paces the loop (`pacing=wallclock`), and the
//! runner does not pace it a second time.

mod faults_support;
mod hm2eth_support;

use std::time::Instant;

use faults_support::{Csv, read_summary, scratch};
use hm2eth_support::*;
use servolab_hm2_board::Clock;

/// A 2 s circle run in free-running mode completes in about 2 s of wall time (the card's
/// clock, not a simulated one), with every missed tick counted: the rows logged plus the
/// ticks the card reported missed make up exactly the planned 2000 periods, the last row
/// is at the end of the run, and the summary says `clock: "realtime"` (the card paced
/// the loop: no runner jitter figures) with no truth.
///
/// This test shares two cores with the rest of the suite, so a period is missed now and
/// then: the config's missed-tick budget and watchdog (`supervisor.max_missed_ticks`,
/// `card.watchdog_ticks`) are raised so that a busy machine does not fault the run; what
/// is checked is the accounting and the duration.
#[test]
fn the_circle_runs_free_running_to_completion_with_missed_ticks_counted() {
    let (mut cfg, file) = twelve_bit("circle-pi-friction-proposed");
    cfg.scenario.duration_s = 2.0;
    cfg.card.watchdog_ticks = 50;
    cfg.supervisor.max_missed_ticks = Some(40);
    cfg.supervisor.max_missed_ticks_per_s = Some(200);
    let board = Board::host(&cfg, &file, Clock::FreeRunning);
    let address = board.address("wallclock");
    let out = scratch("hm2eth-free-circle");
    let mut opts = options(&out, Some(address.parse().unwrap()));
    // --realtime is redundant with a wall-clock card: still no second pacing.
    opts.realtime = true;
    let started = Instant::now();
    let r = servolab::run::run(&cfg, &file, &opts, &|| false).unwrap_or_else(|e| panic!("{e}"));
    let wall_s = started.elapsed().as_secs_f64();
    let stats = *board.handle.stop().unwrap().stats();
    let s = &r.summary;
    assert_eq!(s.status, "completed", "{}", s.human());
    let l = &s.loop_stats;
    assert_eq!(l.ticks_planned, 2_000);
    assert_eq!(l.ticks + l.missed_ticks, l.ticks_planned, "{}", s.human());
    assert_eq!(l.clock, "realtime");
    assert!(
        l.jitter_us.is_none(),
        "the runner did not pace: no jitter of its own"
    );
    assert!(s.truth.is_none());
    assert!(
        (1.95..3.0).contains(&l.loop_wall_s),
        "the loop took {} s for 2 s of card time",
        l.loop_wall_s
    );
    assert!(wall_s < 4.0, "the run took {wall_s} s");
    let csv = Csv::read(&out);
    assert_eq!(csv.rows.len() as u64, l.ticks);
    let t = csv.col("time_s");
    assert_eq!(csv.rows.last().unwrap()[t], 2.0);
    let json = read_summary(&out);
    assert_eq!(json["loop"]["missed_ticks"], l.missed_ticks);
    // The board simulated the plant on its own clock for at least the run's 2 s.
    assert!(stats.plant_steps >= 1_950, "{stats}");
    assert_eq!(stats.rejected_total(), 0, "{stats}");
    eprintln!(
        "free-running circle: {} ticks, {} missed, loop {:.3} s, board {stats}",
        l.ticks, l.missed_ticks, l.loop_wall_s
    );
}
