//! Progress on a terminal (`indicatif`): a run's simulated time and ETA, a
//! `--realtime` run's live status line with its overruns, and the runs done and
//! remaining of `sweep` and `reproduce`. Nothing is drawn when stderr is not a terminal
//! (a pipe, a file, CI): the output there is the same as without progress.
//!
//! The run's counters are read from [`servolab::progress::RunProgress`] by a thread of
//! this module every 100 ms (woken at once when the run ends); the loop thread only
//! stores them. Log lines are written
//! around the bar ([`suspend`]), so a warning never lands inside it.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use servolab::progress::RunProgress;

/// The bar on screen, if any: log lines are written with it hidden.
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// A run shorter than this shows no bar (no flicker for short runs).
const SHOW_AFTER: Duration = Duration::from_millis(500);

/// Whether progress is drawn: stderr is a terminal.
pub fn enabled() -> bool {
    std::io::stderr().is_terminal()
}

/// Run `f` with the bar on screen hidden (a log line).
pub fn suspend<T>(f: impl FnOnce() -> T) -> T {
    let bar = ACTIVE.lock().ok().and_then(|b| b.clone());
    match bar {
        Some(b) => b.suspend(f),
        None => f(),
    }
}

fn show(bar: &ProgressBar) {
    if let Ok(mut a) = ACTIVE.lock() {
        *a = Some(bar.clone());
    }
}

fn hide(bar: &ProgressBar) {
    if let Ok(mut a) = ACTIVE.lock() {
        *a = None;
    }
    bar.finish_and_clear();
}

/// The progress of one run, drawn while it lives (dropped: cleared).
pub struct RunDisplay {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for RunDisplay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // Wake it from its 100 ms wait: a short run then ends when it is done, not
            // at the display's next redraw.
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Counters for a run and the display that draws them, on a terminal only.
pub fn run_display() -> Option<(Arc<RunProgress>, RunDisplay)> {
    if !enabled() {
        return None;
    }
    let progress = RunProgress::new();
    let stop = Arc::new(AtomicBool::new(false));
    let (p, s) = (Arc::clone(&progress), Arc::clone(&stop));
    let thread = std::thread::Builder::new()
        .name("servolab-progress".into())
        .spawn(move || draw_run(&p, &s))
        .ok()?;
    Some((
        progress,
        RunDisplay {
            stop,
            thread: Some(thread),
        },
    ))
}

fn draw_run(p: &RunProgress, stop: &AtomicBool) {
    let started = std::time::Instant::now();
    let mut bar: Option<ProgressBar> = None;
    while !stop.load(Ordering::Relaxed) {
        // Parked, not asleep: dropping the display unparks it (a spurious wake-up only
        // redraws early).
        std::thread::park_timeout(Duration::from_millis(100));
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let s = p.snapshot();
        if s.finished || s.planned == 0 {
            if s.finished {
                break;
            }
            continue;
        }
        if bar.is_none() && started.elapsed() < SHOW_AFTER {
            continue;
        }
        let mut msg = format!("{:.1} / {:.1} s", s.sim_s, s.planned_s);
        if s.realtime {
            msg += &format!(", {} overruns so far", s.overruns);
        }
        let b = bar.get_or_insert_with(|| {
            let b = ProgressBar::with_draw_target(Some(s.planned), ProgressDrawTarget::stderr());
            let template = if s.realtime {
                "{spinner} realtime: {msg} [{elapsed_precise}]"
            } else {
                "[{bar:30}] simulated {msg}, ETA {eta}"
            };
            if let Ok(style) = ProgressStyle::with_template(template) {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_message(msg.clone());
            show(&b);
            b
        });
        b.set_message(msg);
        b.set_position(s.ticks.min(s.planned));
    }
    if let Some(b) = bar {
        hide(&b);
    }
}

/// A count of runs done out of a total (`sweep`, `reproduce`), on a terminal only.
pub struct RunsDisplay {
    bar: Option<ProgressBar>,
}

impl RunsDisplay {
    /// A display labelled `what` (`sweep`, `reproduce`).
    pub fn new(what: &str) -> RunsDisplay {
        if !enabled() {
            return RunsDisplay { bar: None };
        }
        let b = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        let template = format!("{what} [{{bar:30}}] {{pos}}/{{len}} runs done, ETA {{eta}}");
        if let Ok(style) = ProgressStyle::with_template(&template) {
            b.set_style(style.progress_chars("=> "));
        }
        b.enable_steady_tick(Duration::from_millis(250));
        show(&b);
        RunsDisplay { bar: Some(b) }
    }

    /// `done` of `total` runs are done.
    pub fn update(&self, done: usize, total: usize) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    }
}

impl Drop for RunsDisplay {
    fn drop(&mut self) {
        if let Some(b) = self.bar.take() {
            hide(&b);
        }
    }
}
