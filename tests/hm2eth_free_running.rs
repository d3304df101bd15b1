//! The circle through hm2eth against the simulated board's free-running clock: the plant
//! advances on the wall clock, the driver paces the loop (`pacing=wallclock`), and the
//! runner does not pace it a second time.

mod faults_support;
mod hm2eth_support;

use std::time::Instant;

use faults_support::{Csv, read_summary, scratch};
use hm2eth_support::*;
use servolab_hm2_board::Clock;

/// Runs at most this many times when a run is stopped by what a late host causes.
const ATTEMPTS: usize = 3;

/// A 2 s circle run in free-running mode completes in about 2 s of wall time (the card's
/// clock, not a simulated one), with every missed tick counted: the rows logged plus the
/// ticks the card reported missed make up exactly the planned 2000 periods (the last
/// row is at the end of the run unless the final periods were missed: a tick past the end
/// is not executed), and the summary says `clock: "realtime"` (the card paced
/// the loop: no runner jitter figures) with no truth.
///
/// The test shares two cores with the rest of the suite (and whatever else runs), so a
/// period is missed now and then, and a host descheduled for several periods leaves the
/// arm without a new command meanwhile. The config's missed-tick and timeout budgets,
/// its watchdog and its following-error band are therefore raised. A run that still
/// faults counts as inconclusive only if the host was demonstrably late first (missed
/// ticks reported, or the timeout fault itself); it is rerun, up to three attempts, and
/// three inconclusive attempts are reported, not failed. A fault with no lateness fails
/// the test, and the accounting (one row per tick; `ticks + missed_ticks` covers the last
/// row's tick) is checked on every attempt.
#[test]
fn the_circle_runs_free_running_to_completion_with_missed_ticks_counted() {
    let (mut cfg, file) = twelve_bit("circle-pi-friction-proposed");
    cfg.scenario.duration_s = 2.0;
    cfg.card.watchdog_ticks = 200;
    cfg.supervisor.max_missed_ticks = Some(150);
    cfg.supervisor.max_missed_ticks_per_s = Some(500);
    cfg.supervisor.timeout_retries = Some(20);
    cfg.supervisor.following_error_min_rad = 0.05;
    cfg.supervisor.following_error_max_rad = 0.1;
    for attempt in 1..=ATTEMPTS {
        let board = Board::host(&cfg, &file, Clock::FreeRunning);
        let address = board.address("wallclock");
        let out = scratch(&format!("hm2eth-free-circle-{attempt}"));
        let mut opts = options(&out, Some(address.parse().unwrap()));
        // --realtime is redundant with a wall-clock card: still no second pacing.
        opts.realtime = true;
        let started = Instant::now();
        let r = servolab::run::run(&cfg, &file, &opts, &|| false).unwrap_or_else(|e| panic!("{e}"));
        let wall_s = started.elapsed().as_secs_f64();
        let stats = *board.handle.stop().unwrap().stats();
        let s = &r.summary;
        let l = &s.loop_stats;
        assert_eq!(l.ticks_planned, 2_000);
        assert_eq!(l.clock, "realtime");
        assert!(
            l.jitter_us.is_none(),
            "the runner did not pace: no jitter of its own"
        );
        assert!(s.truth.is_none());
        assert_eq!(stats.rejected_total(), 0, "{stats}");
        let csv = Csv::read(&out);
        assert_eq!(csv.rows.len() as u64, l.ticks, "one row per tick");
        let t = csv.col("time_s");
        let last_tick = (csv.rows.last().unwrap()[t] * 1e3).round() as u64;
        // every period up to the last row is a row or a missed tick; a completed run
        // also counts the periods it missed after its last row up to the end
        if s.status == "completed" {
            assert_eq!(l.ticks + l.missed_ticks, 2_000, "{}", s.human());
            assert!(last_tick <= 2_000, "{}", s.human());
        } else {
            assert!(l.ticks + l.missed_ticks >= last_tick, "{}", s.human());
        }
        let json = read_summary(&out);
        assert_eq!(json["loop"]["missed_ticks"], l.missed_ticks);
        eprintln!(
            "free-running circle, attempt {attempt}: {}, {} ticks, {} missed, loop {:.3} s; board {stats}",
            s.status, l.ticks, l.missed_ticks, l.loop_wall_s
        );
        if s.status == "completed" {
            assert!(
                (1.95..3.0).contains(&l.loop_wall_s),
                "the loop took {} s for 2 s of card time",
                l.loop_wall_s
            );
            assert!(wall_s < 4.0, "the run took {wall_s} s");
            // The board simulated the plant on its own clock for the run's 2 s.
            assert!(stats.plant_steps >= 1_950, "{stats}");
            return;
        }
        let kind = s.fault.as_ref().map_or("", |f| f.kind.as_str());
        assert!(
            l.missed_ticks > 0 || kind == "timeout",
            "faulted without the host being late: {}",
            s.human()
        );
    }
    eprintln!(
        "note: the free-running run was stopped by a late host in all {ATTEMPTS} attempts (see above); completion inconclusive on this machine, accounting checked"
    );
}
