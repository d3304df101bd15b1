//! Loop pacing: simulated time (no waiting) or the wall clock (`--realtime`).
//!
//! The wall-clock pacer keeps absolute deadlines `t0 + k T` (no drift from accumulated
//! sleep errors), sleeps until `spin` before a deadline and then spins on the monotonic
//! clock, which on a shared Linux machine reaches a wake-up jitter of a few microseconds
//! where a plain `sleep` gives 50-100 us. The wake-up lateness of every tick goes into a
//! fixed-size histogram (1 us bins up to 100 ms, allocated once), so percentiles are
//! exact to 1 us and recording costs no allocation.
//!
//! This is the only module of the loop that reads a clock.

use std::time::{Duration, Instant};

use crate::config::OverrunPolicy;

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

/// What the pacer saw at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PaceEvent {
    /// This tick started more than one period late.
    pub overrun: bool,
    /// Deadlines dropped to re-align (policy `skip`/`fault`).
    pub skipped: u64,
    /// Consecutive overruns reached the policy's fault threshold.
    pub fault: bool,
    /// How late the wake-up was, ns.
    pub late_ns: u64,
}

/// Paces the loop against the wall clock.
#[derive(Debug)]
pub struct WallPacer {
    period: Duration,
    spin: Duration,
    start: Instant,
    next_deadline: Duration,
    policy: OverrunPolicy,
    fault_after: u32,
    consecutive_overruns: u32,
    /// Wake-up lateness of every tick.
    pub jitter: JitterHistogram,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Deadlines dropped by the `skip` policy.
    pub skipped_deadlines: u64,
}

impl WallPacer {
    /// A pacer with period `period_s`; the first deadline is one period from now.
    pub fn new(period_s: f64, spin_us: u32, policy: OverrunPolicy, fault_after: u32) -> Self {
        let period = Duration::from_secs_f64(period_s);
        WallPacer {
            period,
            spin: Duration::from_micros(u64::from(spin_us)),
            start: Instant::now(),
            next_deadline: period,
            policy,
            fault_after,
            consecutive_overruns: 0,
            jitter: JitterHistogram::new(),
            overruns: 0,
            skipped_deadlines: 0,
        }
    }

    /// Restart the deadline grid from now.
    pub fn restart(&mut self) {
        self.start = Instant::now();
        self.next_deadline = self.period;
    }

    /// Wait for the next deadline: sleep, then spin; record the lateness.
    pub fn wait(&mut self) -> PaceEvent {
        let deadline = self.next_deadline;
        let now = self.start.elapsed();
        if now + self.spin < deadline {
            std::thread::sleep(deadline - now - self.spin);
        }
        let mut now = self.start.elapsed();
        while now < deadline {
            std::hint::spin_loop();
            now = self.start.elapsed();
        }
        let late = now - deadline;
        self.jitter.record_ns(late.as_nanos() as u64);
        let mut ev = PaceEvent {
            late_ns: late.as_nanos() as u64,
            ..PaceEvent::default()
        };
        if late > self.period {
            ev.overrun = true;
            self.overruns += 1;
            self.consecutive_overruns += 1;
            match self.policy {
                OverrunPolicy::CatchUp => {
                    self.next_deadline = deadline + self.period;
                }
                OverrunPolicy::Skip | OverrunPolicy::Fault => {
                    let missed = (late.as_nanos() / self.period.as_nanos().max(1)) as u64;
                    self.skipped_deadlines += missed;
                    ev.skipped = missed;
                    self.next_deadline = deadline + self.period * (missed as u32 + 1);
                    if self.policy == OverrunPolicy::Fault
                        && self.consecutive_overruns >= self.fault_after
                    {
                        ev.fault = true;
                    }
                }
            }
        } else {
            self.consecutive_overruns = 0;
            self.next_deadline = deadline + self.period;
        }
        ev
    }

    /// Wall time since the grid started, s.
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// The pacer never wakes before its deadline, and its deadline grid is absolute:
    /// 20 ticks of 2 ms take at least 40 ms.
    #[test]
    fn pacer_waits_for_absolute_deadlines() {
        let mut p = WallPacer::new(0.002, 200, OverrunPolicy::Skip, 10);
        for _ in 0..20 {
            p.wait();
        }
        assert!(p.elapsed_s() >= 0.040);
        assert_eq!(p.jitter.count(), 20);
    }
}
