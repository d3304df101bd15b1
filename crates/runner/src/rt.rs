//! Real-time preparation for `--realtime`: report what the kernel offers.
//!
//! The pacer works without privileges (sleep then spin on the monotonic clock). Where
//! the kernel allows it, locking memory and a real-time scheduling class remove page
//! faults and most preemption; this module says clearly, at start-up, what is and is
//! not in force, rather than silently doing without.

/// Log the kernel's real-time status at start-up.
pub fn prepare_realtime() {
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .unwrap_or_default()
        .trim()
        .to_string();
    let preempt_rt = std::fs::read_to_string("/sys/kernel/realtime")
        .map(|s| s.trim() == "1")
        .unwrap_or(false);
    let rt_runtime = std::fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us")
        .unwrap_or_default()
        .trim()
        .to_string();
    tracing::info!(
        kernel = %kernel,
        preempt_rt,
        sched_rt_runtime_us = %rt_runtime,
        "realtime pacing: sleep-then-spin on CLOCK_MONOTONIC with absolute deadlines"
    );
    if !preempt_rt {
        tracing::warn!(
            "kernel is not PREEMPT_RT: expect occasional millisecond stalls from the host; they are counted as overruns, not hidden"
        );
    }
    tracing::warn!(
        "SCHED_FIFO and mlockall are not requested by this build (the workspace forbids unsafe code); the loop runs at normal priority"
    );
}

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Install a Ctrl-C (SIGINT/SIGTERM) handler and return a check the loop polls once per
/// tick: the first signal asks for an orderly stop (safe state, files complete, status
/// "interrupted", exit 130). If the handler cannot be installed the run goes on and a
/// warning says so.
pub fn interrupt_flag() -> impl Fn() -> bool {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
        tracing::warn!("cannot install the Ctrl-C handler ({e}); an interrupt will kill the run");
    }
    move || flag.load(Ordering::Relaxed)
}
