//! The servo loop allocates nothing per tick after start-up.
//!
//! A counting global allocator (per thread, so the test harness's other threads do not
//! count) wraps the system one. The loop runs through `Experiment::run_loop` exactly as
//! `servolab run` builds it (simulated card, controller, supervisor, the real
//! `RunRecorder` handing its rows through the ring to its writer thread, which writes
//! `timeseries.csv` and keeps the plot series), with a recorder wrapper that reads the
//! counter at every tick: every allocation on the loop's thread between the first
//! tick's record and the last one belongs to a tick. The ring is made small (two
//! blocks) so that block hand-offs, and the loop waiting for the writer, happen many
//! times in the counted ticks; the writer thread's own allocations (it formats and
//! writes) are not the loop's and are not counted.
//!
//! The workspace denies `unsafe_code`; a `GlobalAlloc` impl is `unsafe impl` by
//! definition (the allocator contract cannot be checked by the compiler), so this one
//! test binary allows it. The impl only counts and forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

use servolab::backend::SimTruth;
use servolab::bundled;
use servolab::experiment::{Experiment, SimBackendCard};
use servolab::record::{BLOCK_ROWS, RecorderOptions, RunRecorder};
use servolab::timeseries::CsvWriter;
use servolab_hal::MotionCard;
use servolab_loop::LoopEnd;
use servolab_loop::eval::Evaluator;
use servolab_loop::sink::{Sink, TickRecord};
use servolab_loop::truth::TruthProbe;

thread_local! {
    /// Allocation calls (alloc, alloc_zeroed, realloc) made by this thread.
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

struct CountingAlloc;

fn count_one() {
    // `try_with`: never panic inside the allocator (e.g. during thread teardown).
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged, so
// the `GlobalAlloc` contract holds exactly as it does for `System`; counting touches a
// const-initialised thread-local `Cell` (no allocation, no destructor).
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged (see the impl's note).
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn allocs() -> u64 {
    ALLOCS.with(Cell::get)
}

/// Wraps the run's recorder and counts the allocations made between consecutive ticks.
struct CountingRecorder {
    inner: RunRecorder,
    last: Option<u64>,
    ticks: u64,
    /// Allocations in ticks after the first.
    total: u64,
    /// The worst single tick and its sequence number.
    worst: (u64, u64),
}

impl Sink for CountingRecorder {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        let r = self.inner.record(rec);
        let now = allocs();
        if let Some(last) = self.last {
            let n = now - last;
            self.total += n;
            if n > self.worst.0 {
                self.worst = (n, rec.seq);
            }
        }
        self.ticks += 1;
        self.last = Some(now);
        r
    }
}

fn tmp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("servolab-alloc-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The run's recorder writing `dir/timeseries.csv` with plot series and gains, through
/// a ring of two blocks.
fn recorder(exp: &Experiment, dir: &std::path::Path, ticks: u64) -> RunRecorder {
    let csv = CsvWriter::create(dir, exp.layout()).unwrap();
    let opts = RecorderOptions {
        keep_series: true,
        keep_gains: true,
        ring_rows: 2 * BLOCK_ROWS,
        ..RecorderOptions::new(ticks)
    };
    RunRecorder::new(exp.layout(), Some(Box::new(csv)), opts).unwrap()
}

/// Run the experiment with a counting recorder (the run's evaluator in front of the
/// real `RunRecorder`: CSV + plot series + gains) for `ticks` ticks and return it.
fn counted_run<C: MotionCard>(name: &str, mut exp: Experiment, mut card: C, ticks: u64) -> u64
where
    SimTruth: TruthProbe<C>,
{
    exp.plan.end_seq = ticks;
    let dir = tmp_dir(name);
    let inner = recorder(&exp, &dir, ticks);
    let counting = CountingRecorder {
        inner,
        last: None,
        ticks: 0,
        total: 0,
        worst: (0, 0),
    };
    let start = exp.cfg.scenario.metrics_start_s;
    let mut sink = Evaluator::new(exp.eval_mode(), start, counting);
    let out = exp.run_loop(&mut card, Some(&SimTruth), &mut sink, None, &|| false);
    let mut rec = sink.into_inner();
    rec.inner.finish().unwrap();
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64,
        ticks + 1,
        "{name}: every row written"
    );
    assert_eq!(rec.inner.series.get("time_s").len() as u64, ticks, "{name}");
    let _ = std::fs::remove_dir_all(dir);
    assert_eq!(out.end, LoopEnd::Completed, "{name}");
    assert_eq!(rec.ticks, ticks);
    assert_eq!(rec.inner.rows, ticks);
    assert_eq!(
        rec.total,
        0,
        "{name}: {} allocations over {} ticks; worst tick {} with {}",
        rec.total,
        ticks - 1,
        rec.worst.1,
        rec.worst.0
    );
    rec.ticks
}

/// The default experiment (circle, cascade + LuGre feed-forward + the adaptive
/// observer, arm with LuGre friction on the simulated card), 10 000 ticks recorded to
/// CSV and the plot series: no tick after the first allocates.
#[test]
fn circle_loop_allocates_nothing_per_tick() {
    let (cfg, file) = bundled::default_config();
    let exp = Experiment::from_config(&cfg, &file).unwrap();
    assert_eq!(exp.derived.ticks, 10_000, "the default run is 10 000 ticks");
    assert_eq!(
        exp.scheme(),
        "pi+friction+proposed",
        "the default circle runs the proposed observer"
    );
    let SimBackendCard::Arm(card) = exp.sim_card().unwrap() else {
        panic!("the default is a circle")
    };
    assert_eq!(counted_run("circle", exp, card, 10_000), 10_000);
}

/// The motor experiment (PI + the adaptive observer, 100 kHz): 10 000 ticks recorded,
/// no tick after the first allocates.
#[test]
fn motor_loop_allocates_nothing_per_tick() {
    let name = "motor-pi-proposed-80hz";
    let cfg = bundled::load(name).unwrap().unwrap();
    let exp = Experiment::from_config(&cfg, &bundled::label(name)).unwrap();
    assert_eq!(exp.scheme(), "pi+proposed");
    let SimBackendCard::Motor(card) = exp.sim_card().unwrap() else {
        panic!("a motor config")
    };
    assert_eq!(counted_run("motor", exp, card, 10_000), 10_000);
}

/// Every bundled trajectory beyond the paper (path with exact stops, joint moves,
/// quintic waypoints, G-code, motor chirp and step), evaluated per segment as a run
/// does: no tick after the first allocates (up to 40 000 ticks each, which covers the
/// chirp's start at 0.3 s at 100 kHz).
#[test]
fn other_trajectories_allocate_nothing_per_tick() {
    for name in [
        "square",
        "point-to-point",
        "waypoints",
        "gcode",
        "chirp",
        "step",
    ] {
        let cfg = bundled::load(name).unwrap().unwrap();
        let exp = Experiment::from_config(&cfg, &bundled::label(name)).unwrap();
        let ticks = exp.derived.ticks.min(40_000);
        let n = match exp.sim_card().unwrap() {
            SimBackendCard::Arm(card) => counted_run_with_segments(name, exp, card, ticks),
            SimBackendCard::Motor(card) => counted_run_with_segments(name, exp, card, ticks),
        };
        assert_eq!(n, ticks, "{name}");
    }
}

/// [`counted_run`] with the run's own evaluator options (window end, per-segment
/// statistics).
fn counted_run_with_segments<C: MotionCard>(
    name: &str,
    mut exp: Experiment,
    mut card: C,
    ticks: u64,
) -> u64
where
    SimTruth: TruthProbe<C>,
{
    exp.plan.end_seq = ticks;
    let dir = tmp_dir(name);
    let inner = recorder(&exp, &dir, ticks);
    let counting = CountingRecorder {
        inner,
        last: None,
        ticks: 0,
        total: 0,
        worst: (0, 0),
    };
    let mut sink = Evaluator::with_options(exp.eval_mode(), exp.eval_options(), counting);
    let out = exp.run_loop(&mut card, Some(&SimTruth), &mut sink, None, &|| false);
    let mut rec = sink.into_inner();
    rec.inner.finish().unwrap();
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64,
        ticks + 1,
        "{name}: every row written"
    );
    assert_eq!(rec.inner.series.get("time_s").len() as u64, ticks, "{name}");
    let _ = std::fs::remove_dir_all(dir);
    assert_eq!(out.end, LoopEnd::Completed, "{name}");
    assert_eq!(rec.inner.rows, ticks);
    assert_eq!(
        rec.total,
        0,
        "{name}: {} allocations over {} ticks; worst tick {} with {}",
        rec.total,
        ticks - 1,
        rec.worst.1,
        rec.worst.0
    );
    rec.ticks
}

/// The counter works: the test would see an allocating tick (guards against a counter
/// that silently reads 0).
#[test]
fn the_counter_sees_allocations() {
    let before = allocs();
    let v: Vec<u64> = std::hint::black_box((0..100).collect());
    assert!(allocs() > before);
    drop(v);
}
