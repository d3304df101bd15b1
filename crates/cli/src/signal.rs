//! The process's interrupt signals (SIGINT/SIGTERM) as a flag the loop polls.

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
