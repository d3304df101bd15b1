//! Live progress of a run, for a display on another thread (the CLI's progress bar).
//!
//! The loop thread only stores counters: the runner's per-tick interrupt check
//! advances [`RunProgress::ticks`] (one relaxed load and store of an atomic it alone
//! writes: no allocation, no I/O, no clock read), and the wall-clock pacer publishes its
//! overruns at each overrun ([`servolab_loop::pacer::WallPacer::share_overruns`]). A
//! display polls them at its own rate.
//!
//! A caller asks for progress by running [`run::run`](crate::run::run) inside
//! [`observe`]: the run started on that thread picks the counters up (so parallel runs
//! on other threads, each with its own, do not mix).

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Counters of one run, written by the run, read by anyone.
#[derive(Debug, Default)]
pub struct RunProgress {
    /// Ticks done so far.
    ticks: AtomicU64,
    /// Ticks the run plans (0 until the run has started).
    planned: AtomicU64,
    /// The servo period, ns (0 until the run has started).
    period_ns: AtomicU64,
    /// Wall-clock overruns so far (`--realtime`).
    overruns: Arc<AtomicU64>,
    /// The loop is paced by the wall clock.
    realtime: AtomicBool,
    /// The loop has ended.
    finished: AtomicBool,
}

/// What a display shows, read at once.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// Ticks done.
    pub ticks: u64,
    /// Ticks planned (0: not started).
    pub planned: u64,
    /// Simulated time done, s.
    pub sim_s: f64,
    /// Simulated time planned, s.
    pub planned_s: f64,
    /// Wall-clock overruns so far.
    pub overruns: u64,
    /// Paced by the wall clock.
    pub realtime: bool,
    /// The loop has ended.
    pub finished: bool,
}

impl RunProgress {
    /// Fresh counters.
    pub fn new() -> Arc<RunProgress> {
        Arc::new(RunProgress::default())
    }

    /// The counters now.
    pub fn snapshot(&self) -> Snapshot {
        let ticks = self.ticks.load(Ordering::Relaxed);
        let planned = self.planned.load(Ordering::Relaxed);
        let period_s = self.period_ns.load(Ordering::Relaxed) as f64 * 1e-9;
        Snapshot {
            ticks,
            planned,
            sim_s: ticks as f64 * period_s,
            planned_s: planned as f64 * period_s,
            overruns: self.overruns.load(Ordering::Relaxed),
            realtime: self.realtime.load(Ordering::Relaxed),
            finished: self.finished.load(Ordering::Relaxed),
        }
    }

    /// The run starts: `planned` ticks of `period_s`.
    pub(crate) fn start(&self, planned: u64, period_s: f64, realtime: bool) {
        self.ticks.store(0, Ordering::Relaxed);
        self.overruns.store(0, Ordering::Relaxed);
        self.period_ns
            .store((period_s * 1e9).round() as u64, Ordering::Relaxed);
        self.realtime.store(realtime, Ordering::Relaxed);
        self.finished.store(false, Ordering::Relaxed);
        self.planned.store(planned, Ordering::Relaxed);
    }

    /// One more tick (called by the loop thread only: a load and a store, no
    /// read-modify-write).
    #[inline]
    pub(crate) fn tick(&self) {
        let t = self.ticks.load(Ordering::Relaxed);
        self.ticks.store(t + 1, Ordering::Relaxed);
    }

    /// The loop ended.
    pub(crate) fn finish(&self) {
        self.finished.store(true, Ordering::Relaxed);
    }

    /// The overrun counter, for the pacer to publish into.
    pub(crate) fn overrun_counter(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.overruns)
    }
}

thread_local! {
    static CURRENT: RefCell<Option<Arc<RunProgress>>> = const { RefCell::new(None) };
}

/// Run `f` with `progress` as the counters of the runs it starts on this thread.
pub fn observe<T>(progress: &Arc<RunProgress>, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<Arc<RunProgress>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let prev = self.0.take();
            CURRENT.with(|c| *c.borrow_mut() = prev);
        }
    }
    let prev = CURRENT.with(|c| c.borrow_mut().replace(Arc::clone(progress)));
    let _restore = Restore(prev);
    f()
}

/// The counters a run on this thread reports to, if any.
pub(crate) fn current() -> Option<Arc<RunProgress>> {
    CURRENT.with(|c| c.borrow().clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `observe` scopes the counters to its closure (nested scopes restore the outer).
    #[test]
    fn observe_is_scoped() {
        let a = RunProgress::new();
        let b = RunProgress::new();
        assert!(current().is_none());
        observe(&a, || {
            assert!(Arc::ptr_eq(&current().unwrap(), &a));
            observe(&b, || assert!(Arc::ptr_eq(&current().unwrap(), &b)));
            assert!(Arc::ptr_eq(&current().unwrap(), &a));
        });
        assert!(current().is_none());
    }

    /// The snapshot converts ticks to simulated time with the run's period.
    #[test]
    fn snapshot_in_simulated_time() {
        let p = RunProgress::new();
        p.start(1000, 1e-3, false);
        for _ in 0..250 {
            p.tick();
        }
        let s = p.snapshot();
        assert_eq!((s.ticks, s.planned), (250, 1000));
        assert!((s.sim_s - 0.25).abs() < 1e-12 && (s.planned_s - 1.0).abs() < 1e-12);
        assert!(!s.finished);
        p.finish();
        assert!(p.snapshot().finished);
    }
}
