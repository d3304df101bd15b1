//! What recording costs the loop's thread, per tick: the default circle (10 000 ticks at
//! 1 kHz) and the motor (20 000 ticks at 100 kHz) through `Experiment::run_loop`, with
//!
//! - `discard`: the evaluator in front of a sink that keeps nothing (no recorder);
//! - `off`: the run's recorder without a file or plot series (what a run with
//!   `write_files: false` does: the row from the column table and its finiteness check);
//! - `csv`: the run's recorder writing `timeseries.csv` and keeping the plot series,
//!   through a ring that holds the whole run, so the loop never waits for the writer
//!   thread: the time is the loop thread's own cost of recording;
//! - `csv_joined`: the same, with the time to close the file and join the writer thread
//!   included (the writer's throughput bounds a run in simulated time).
//!
//! Only the loop is timed (building the experiment and the recorder is not). The issue's
//! target: `csv` within 5 % of `discard` per tick.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use servolab::backend::SimTruth;
use servolab::bundled;
use servolab::experiment::{Experiment, SimBackendCard};
use servolab::record::{BLOCK_ROWS, RecorderOptions, RunRecorder};
use servolab::timeseries::CsvWriter;
use servolab_loop::eval::Evaluator;
use servolab_loop::sink::{Discard, Sink};

#[derive(Clone, Copy)]
enum Mode {
    Discard,
    Off,
    Csv,
    CsvJoined,
}

/// One loop of `ticks` ticks of `scenario` in `mode`; returns the timed part.
fn one(scenario: &str, ticks: u64, mode: Mode, dir: &std::path::Path) -> Duration {
    let cfg = bundled::load(scenario).unwrap().unwrap();
    let mut exp = Experiment::from_config(&cfg, &bundled::label(scenario)).unwrap();
    exp.plan.end_seq = ticks;
    let layout = exp.layout();
    let mut recorder = match mode {
        Mode::Discard => None,
        Mode::Off => Some(RunRecorder::new(layout, None, RecorderOptions::new(ticks)).unwrap()),
        Mode::Csv | Mode::CsvJoined => {
            let csv = CsvWriter::create(dir, layout).unwrap();
            let opts = RecorderOptions {
                keep_series: true,
                keep_gains: true,
                ring_rows: ticks + BLOCK_ROWS,
                ..RecorderOptions::new(ticks)
            };
            Some(RunRecorder::new(layout, Some(Box::new(csv)), opts).unwrap())
        }
    };
    fn go<C: servolab_hal::MotionCard, S: Sink>(
        exp: &mut Experiment,
        mut card: C,
        sink: S,
    ) -> (Duration, S)
    where
        SimTruth: servolab_loop::truth::TruthProbe<C>,
    {
        let mut eval = Evaluator::with_options(exp.eval_mode(), exp.eval_options(), sink);
        let t = Instant::now();
        let out = exp.run_loop(&mut card, Some(&SimTruth), &mut eval, None, &|| false);
        let dt = t.elapsed();
        black_box(out);
        (dt, eval.into_inner())
    }
    let card = exp.sim_card().unwrap();
    let (dt, rec) = match (card, recorder.take()) {
        (SimBackendCard::Arm(c), None) => (go(&mut exp, c, Discard).0, None),
        (SimBackendCard::Motor(c), None) => (go(&mut exp, c, Discard).0, None),
        (SimBackendCard::Arm(c), Some(r)) => {
            let (dt, r) = go(&mut exp, c, r);
            (dt, Some(r))
        }
        (SimBackendCard::Motor(c), Some(r)) => {
            let (dt, r) = go(&mut exp, c, r);
            (dt, Some(r))
        }
    };
    let mut dt = dt;
    if let Some(mut r) = rec {
        let t = Instant::now();
        r.finish().unwrap();
        if matches!(mode, Mode::CsvJoined) {
            dt += t.elapsed();
        }
        assert_eq!(r.ring_stats().stalls, 0, "the ring holds the whole run");
        assert_eq!(r.rows, ticks);
    }
    dt
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("servolab-bench-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (scenario, ticks, label) in [
        ("circle-pi-friction-proposed", 10_000u64, "circle_10k_ticks"),
        ("motor-pi-proposed-80hz", 20_000, "motor_20k_ticks"),
    ] {
        let mut group = c.benchmark_group(format!("recording/{label}"));
        group.sample_size(20);
        group.measurement_time(Duration::from_secs(6));
        for (name, mode) in [
            ("discard", Mode::Discard),
            ("off", Mode::Off),
            ("csv", Mode::Csv),
            ("csv_joined", Mode::CsvJoined),
        ] {
            group.bench_function(name, |b| {
                b.iter_custom(|iters| (0..iters).map(|_| one(scenario, ticks, mode, &dir)).sum())
            });
        }
        group.finish();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
