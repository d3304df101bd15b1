//! Loop pacing: simulated time (no waiting) or the wall clock (`--realtime`).
//!
//! The wall-clock pacer keeps an absolute deadline grid `t0 + k T` on the monotonic
//! clock (no drift from accumulated sleep errors: a late wake-up delays one tick, not
//! every later one). It sleeps until `spin` before each deadline with an absolute-time
//! sleep (`clock_nanosleep(TIMER_ABSTIME)` on Linux, so a preemption between reading
//! the clock and going to sleep cannot push the wake-up later), then spins on the
//! clock to the deadline. The sleep's own wake-up latency (timer slack, scheduler) is
//! absorbed by the spin window; what remains is the lateness after the spin, which on
//! a shared Linux machine is a microsecond or so where a plain relative sleep gives
//! 50-100 us.
//!
//! The wake-up lateness of every tick goes into a fixed-size histogram (1 us bins up to
//! 100 ms, allocated once), so percentiles are exact to 1 us and recording costs no
//! allocation.
//!
//! The clock is a trait ([`PaceClock`]) so the deadline and overrun logic is tested
//! with a fake clock; [`MonotonicClock`] is the real one. This is the only module of the
//! loop that reads a clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// What the pacer does when a tick starts later than one period after its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrunPolicy {
    /// Drop the missed deadlines and re-align to the next future one.
    Skip,
    /// Keep the deadline grid and run late ticks back to back until caught up.
    CatchUp,
    /// As `skip`, but stop with a fault after `fault_after` overruns in a row, or once
    /// `fault_after` periods in a row were lost (one long stall counts every period it
    /// lost, not one overrun).
    Fault,
}

/// Histogram bins, 1 us each; the last bin collects everything later.
const BINS: usize = 100_000;

/// Wake-up lateness histogram, microsecond resolution.
#[derive(Debug, Clone)]
pub struct JitterHistogram {
    bins: Vec<u32>,
    count: u64,
    max_ns: u64,
}

impl Default for JitterHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl JitterHistogram {
    /// An empty histogram (allocates its bins once).
    pub fn new() -> Self {
        JitterHistogram {
            bins: vec![0; BINS],
            count: 0,
            max_ns: 0,
        }
    }

    /// Record one lateness, ns.
    pub fn record_ns(&mut self, late_ns: u64) {
        let bin = ((late_ns / 1000) as usize).min(BINS - 1);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(late_ns);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0..=1), us (upper edge of its bin); 0 when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            acc += u64::from(n);
            if acc >= target {
                return (i + 1) as f64;
            }
        }
        BINS as f64
    }

    /// Largest lateness, us.
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1000.0
    }
}

/// A monotonic clock the pacer can read and sleep on.
pub trait PaceClock {
    /// Time since an arbitrary fixed origin, ns; never decreases.
    fn now_ns(&mut self) -> u64;
    /// Block until `now_ns() >= t_ns` (or close after: the pacer spins the rest).
    /// Returns at once when `t_ns` has passed.
    fn sleep_until_ns(&mut self, t_ns: u64);
}

/// The system's monotonic clock (`CLOCK_MONOTONIC`, the clock `std::time::Instant`
/// reads), with absolute-deadline sleeps.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl PaceClock for MonotonicClock {
    fn now_ns(&mut self) -> u64 {
        crate::rt::monotonic_ns()
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        crate::rt::sleep_until_monotonic_ns(t_ns);
    }
}

/// What the pacer saw at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PaceEvent {
    /// This tick started more than one period late (at least one deadline missed).
    pub overrun: bool,
    /// Deadlines dropped to re-align (policy `skip`/`fault`).
    pub skipped: u64,
    /// Consecutive overruns reached the policy's fault threshold.
    pub fault: bool,
    /// How late the wake-up was, ns.
    pub late_ns: u64,
}

/// Paces the loop against a clock (the monotonic wall clock unless a test gives
/// another).
#[derive(Debug)]
pub struct WallPacer<C: PaceClock = MonotonicClock> {
    clock: C,
    period_ns: u64,
    spin_ns: u64,
    start_ns: u64,
    /// Absolute time of the next deadline, ns on the clock.
    next_deadline_ns: u64,
    policy: OverrunPolicy,
    fault_after: u32,
    consecutive_overruns: u32,
    /// Periods lost in the current run of overruns (reset by an on-time tick).
    consecutive_lost: u64,
    /// Wake-up lateness of every tick.
    pub jitter: JitterHistogram,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Deadlines dropped by the `skip`/`fault` policies.
    pub skipped_deadlines: u64,
    /// Servo periods lost by wall time: every period whose tick did not start within it.
    /// Under `skip`/`fault`, the dropped deadlines (a stall of `n` periods loses about
    /// `n`, however few overruns it makes); under
    /// `catch_up`, each tick that started more than one period late (no deadline is
    /// dropped, but each of those ran outside its period).
    pub missed_periods: u64,
    /// Where [`WallPacer::overruns`] is published for another thread (a progress
    /// display), stored at each overrun only.
    shared_overruns: Option<Arc<AtomicU64>>,
}

impl WallPacer<MonotonicClock> {
    /// A pacer on the monotonic clock with period `period_s`; the first deadline is one
    /// period from now (call [`WallPacer::restart`] right before the loop).
    pub fn new(period_s: f64, spin_us: u32, policy: OverrunPolicy, fault_after: u32) -> Self {
        Self::with_clock(MonotonicClock, period_s, spin_us, policy, fault_after)
    }
}

impl<C: PaceClock> WallPacer<C> {
    /// A pacer on `clock`; see [`WallPacer::new`].
    pub fn with_clock(
        mut clock: C,
        period_s: f64,
        spin_us: u32,
        policy: OverrunPolicy,
        fault_after: u32,
    ) -> Self {
        // Whole nanoseconds: the grid t0 + k T is then exact integer arithmetic.
        let period_ns = ((period_s * 1e9).round() as u64).max(1);
        let start_ns = clock.now_ns();
        WallPacer {
            clock,
            period_ns,
            spin_ns: u64::from(spin_us) * 1000,
            start_ns,
            next_deadline_ns: start_ns + period_ns,
            policy,
            fault_after,
            consecutive_overruns: 0,
            consecutive_lost: 0,
            jitter: JitterHistogram::new(),
            overruns: 0,
            skipped_deadlines: 0,
            missed_periods: 0,
            shared_overruns: None,
        }
    }

    /// Publish the overrun count to `counter` (updated at each overrun, read by another
    /// thread, e.g. a live status line).
    pub fn share_overruns(&mut self, counter: Arc<AtomicU64>) {
        counter.store(self.overruns, Ordering::Relaxed);
        self.shared_overruns = Some(counter);
    }

    /// Restart the deadline grid from now.
    pub fn restart(&mut self) {
        self.start_ns = self.clock.now_ns();
        self.next_deadline_ns = self.start_ns + self.period_ns;
        self.consecutive_overruns = 0;
        self.consecutive_lost = 0;
    }

    /// Wait for the next deadline: sleep to `spin` before it, then spin; record the
    /// lateness and apply the overrun policy.
    pub fn wait(&mut self) -> PaceEvent {
        let deadline = self.next_deadline_ns;
        let now = self.clock.now_ns();
        if now.saturating_add(self.spin_ns) < deadline {
            self.clock.sleep_until_ns(deadline - self.spin_ns);
        }
        let mut now = self.clock.now_ns();
        while now < deadline {
            std::hint::spin_loop();
            now = self.clock.now_ns();
        }
        let late = now - deadline;
        self.jitter.record_ns(late);
        let mut ev = PaceEvent {
            late_ns: late,
            ..PaceEvent::default()
        };
        if late > self.period_ns {
            // The next deadline has passed already: at least one period was lost.
            ev.overrun = true;
            self.overruns += 1;
            if let Some(c) = &self.shared_overruns {
                c.store(self.overruns, Ordering::Relaxed);
            }
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
            match self.policy {
                OverrunPolicy::CatchUp => {
                    // Keep the grid: the following ticks run back to back until the
                    // loop is on time again, so no period of control is dropped.
                    self.next_deadline_ns = deadline + self.period_ns;
                    self.missed_periods += 1;
                }
                OverrunPolicy::Skip | OverrunPolicy::Fault => {
                    // Drop the deadlines that passed and re-align to the first future
                    // grid point: `deadline + (missed + 1) T > now`.
                    let missed = late / self.period_ns;
                    self.skipped_deadlines += missed;
                    // the periods of the dropped deadlines had no tick start in them
                    // (the late tick runs in the last passed deadline's period)
                    self.missed_periods += missed;
                    self.consecutive_lost = self.consecutive_lost.saturating_add(missed);
                    ev.skipped = missed;
                    self.next_deadline_ns = deadline + self.period_ns * (missed + 1);
                    let limit = u64::from(self.fault_after);
                    if self.policy == OverrunPolicy::Fault
                        && (self.consecutive_overruns >= self.fault_after
                            || self.consecutive_lost >= limit)
                    {
                        ev.fault = true;
                    }
                }
            }
        } else {
            self.consecutive_overruns = 0;
            self.consecutive_lost = 0;
            self.next_deadline_ns = deadline + self.period_ns;
        }
        ev
    }

    /// Wall time since the grid started, s.
    pub fn elapsed_s(&mut self) -> f64 {
        (self.clock.now_ns() - self.start_ns) as f64 * 1e-9
    }

    /// The clock (tests drive a fake one through this).
    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake clock: time moves only when the pacer sleeps (to the requested instant
    /// plus an injected oversleep), spins (`spin_step_ns` per read), or the test says so
    /// (`stall`, the loop's work taking too long).
    #[derive(Debug)]
    struct FakeClock {
        t_ns: u64,
        spin_step_ns: u64,
        oversleep_ns: u64,
        sleeps: u64,
    }

    impl FakeClock {
        fn new() -> Self {
            FakeClock {
                t_ns: 1_000_000_000,
                spin_step_ns: 100,
                oversleep_ns: 30_000,
                sleeps: 0,
            }
        }
        fn stall(&mut self, ns: u64) {
            self.t_ns += ns;
        }
    }

    impl PaceClock for FakeClock {
        fn now_ns(&mut self) -> u64 {
            let t = self.t_ns;
            self.t_ns += self.spin_step_ns;
            t
        }
        fn sleep_until_ns(&mut self, t_ns: u64) {
            self.sleeps += 1;
            self.t_ns = self.t_ns.max(t_ns) + self.oversleep_ns;
        }
    }

    const T_NS: u64 = 1_000_000;

    fn pacer(policy: OverrunPolicy, fault_after: u32) -> WallPacer<FakeClock> {
        let mut p = WallPacer::with_clock(FakeClock::new(), 1e-3, 150, policy, fault_after);
        p.restart();
        p
    }

    /// Quantiles come out at the upper edge of the right 1-us bin.
    #[test]
    fn histogram_quantiles() {
        let mut h = JitterHistogram::new();
        for us in 0..100u64 {
            h.record_ns(us * 1000 + 500);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_us(0.5), 50.0);
        assert_eq!(h.quantile_us(0.99), 99.0);
        assert_eq!(h.quantile_us(1.0), 100.0);
        assert!((h.max_us() - 99.5).abs() < 1e-9);
        h.record_ns(10_000_000_000);
        assert_eq!(h.quantile_us(1.0), BINS as f64);
    }

    /// On time, the pacer sleeps then spins and wakes within one spin read of each
    /// absolute deadline `t0 + k T`: the oversleep of the sleep (30 us, inside the
    /// 150 us spin window) never shows, and errors do not accumulate.
    #[test]
    fn on_time_ticks_follow_the_absolute_grid() {
        let mut p = pacer(OverrunPolicy::Skip, 10);
        let t0 = p.start_ns;
        for k in 1..=50u64 {
            let ev = p.wait();
            assert!(!ev.overrun && !ev.fault && ev.skipped == 0);
            assert!(ev.late_ns < 200, "tick {k} late by {} ns", ev.late_ns);
            let now = p.clock.t_ns;
            assert!(now >= t0 + k * T_NS && now < t0 + k * T_NS + 1_000);
            // the loop's work: 300 us
            p.clock_mut().stall(300_000);
        }
        assert_eq!(p.clock.sleeps, 50);
        assert_eq!(p.overruns, 0);
        assert_eq!(p.jitter.count(), 50);
    }

    /// `skip`: a 3.5-period stall is one overrun; the three deadlines that passed are
    /// dropped and the next tick is back on the original grid (not shifted by the
    /// stall), on time.
    #[test]
    fn skip_drops_missed_deadlines_and_realigns_to_the_grid() {
        let mut p = pacer(OverrunPolicy::Skip, 10);
        let t0 = p.start_ns;
        p.wait();
        p.clock_mut().stall(3 * T_NS + T_NS / 2);
        let ev = p.wait();
        assert!(ev.overrun && !ev.fault);
        assert_eq!(
            ev.skipped, 2,
            "deadlines 3 and 4 passed while tick 2 was late"
        );
        let ev = p.wait();
        assert!(!ev.overrun && ev.skipped == 0 && ev.late_ns < 200);
        let now = p.clock.t_ns;
        assert!(now >= t0 + 5 * T_NS && now < t0 + 5 * T_NS + 1_000);
        assert_eq!(p.overruns, 1);
        assert_eq!(p.skipped_deadlines, 2);
    }

    /// `catch_up`: after the same stall no deadline is dropped; the late ticks run back
    /// to back without sleeping until the loop is on time again, then it sleeps.
    #[test]
    fn catch_up_keeps_every_deadline() {
        let mut p = pacer(OverrunPolicy::CatchUp, 10);
        p.wait();
        p.clock_mut().stall(3 * T_NS + T_NS / 2);
        let sleeps = p.clock.sleeps;
        let e2 = p.wait();
        let e3 = p.wait();
        let e4 = p.wait();
        assert!(e2.overrun && e3.overrun, "ticks 2 and 3 start > T late");
        assert!(!e4.overrun, "tick 4 is late by < T");
        assert!(e2.late_ns > e3.late_ns && e3.late_ns > e4.late_ns);
        assert_eq!(p.clock.sleeps, sleeps, "no sleep while catching up");
        assert_eq!(p.skipped_deadlines, 0);
        let e5 = p.wait();
        assert!(!e5.overrun && e5.late_ns < 200, "back on time at tick 5");
        assert_eq!(p.overruns, 2);
    }

    /// `fault`: isolated overruns are tolerated; it faults once `overrun_fault_after`
    /// periods were lost in a row (every overrun loses at least one, so this is never
    /// later than that many consecutive overruns), exactly at the tick that reaches the
    /// count, and an on-time tick resets it.
    #[test]
    fn fault_after_n_consecutive_lost_periods() {
        let mut p = pacer(OverrunPolicy::Fault, 3);
        p.wait();
        p.clock_mut().stall(2 * T_NS + T_NS / 2);
        let ev = p.wait();
        assert!(ev.overrun && !ev.fault && ev.skipped == 1);
        // on time: the count restarts
        assert!(!p.wait().overrun);
        let mut lost = 0;
        let mut overruns_in_a_row = 0;
        loop {
            p.clock_mut().stall(2 * T_NS + T_NS / 2);
            let ev = p.wait();
            assert!(ev.overrun);
            overruns_in_a_row += 1;
            lost += ev.skipped;
            assert_eq!(ev.fault, lost >= 3, "{lost} lost in a row");
            if ev.fault {
                break;
            }
            assert!(
                overruns_in_a_row < 3,
                "never later than 3 overruns in a row"
            );
        }
        assert!(overruns_in_a_row <= 3);
    }

    /// One long stall (a SIGSTOP, a swapped-out process) is one overrun but loses every
    /// period it covered: 1500 periods are counted as missed, and `fault` with a
    /// threshold of 3 trips on it although only one overrun happened; `skip` does not
    /// trip but counts the same periods.
    #[test]
    fn a_long_stall_counts_every_lost_period_and_trips_the_fault_policy() {
        for policy in [OverrunPolicy::Fault, OverrunPolicy::Skip] {
            let mut p = pacer(policy, 3);
            p.wait();
            p.clock_mut().stall(1501 * T_NS);
            let ev = p.wait();
            assert!(ev.overrun);
            assert_eq!(ev.fault, policy == OverrunPolicy::Fault, "{policy:?}");
            assert_eq!(p.overruns, 1);
            assert_eq!(p.missed_periods, 1500, "{policy:?}");
        }
        // catch_up: no deadline is dropped; each tick run more than a period late
        // counts once
        let mut p = pacer(OverrunPolicy::CatchUp, 3);
        p.wait();
        p.clock_mut().stall(3 * T_NS + T_NS / 2);
        for _ in 0..4 {
            p.wait();
        }
        assert_eq!(p.missed_periods, p.overruns);
        assert_eq!(p.missed_periods, 2);
    }

    /// Lateness up to one period is jitter, not an overrun, under every policy.
    #[test]
    fn lateness_below_a_period_is_not_an_overrun() {
        for policy in [
            OverrunPolicy::Skip,
            OverrunPolicy::CatchUp,
            OverrunPolicy::Fault,
        ] {
            let mut p = pacer(policy, 1);
            p.wait();
            p.clock_mut().stall(T_NS + T_NS / 2);
            let ev = p.wait();
            assert!(!ev.overrun && !ev.fault, "{policy:?}");
            assert!(ev.late_ns >= T_NS / 2);
        }
    }

    /// The real clock: the pacer never wakes before its deadline, and 20 ticks of 2 ms
    /// take at least 40 ms (no timing upper bound: this machine is shared).
    #[test]
    fn monotonic_pacer_waits_for_absolute_deadlines() {
        let mut p = WallPacer::new(0.002, 200, OverrunPolicy::Skip, 10);
        p.restart();
        for _ in 0..20 {
            p.wait();
        }
        assert!(p.elapsed_s() >= 0.040);
        assert_eq!(p.jitter.count(), 20);
    }
}
