//! The 100 kHz motor against its floor: a hand-written straight loop of the same
//! arithmetic (`floor/motor.rs`: motor + sine disturbance by one RK4 step, velocity
//! PI + adaptive observer, quantised encoder and DAC, velocity-error evaluation),
//! beside `servolab`'s loop of the same run (`motor-pi-proposed-80hz`, 1 s).
//!
//! `cargo bench -p servolab --bench floor_motor` prints criterion's medians for the
//! floor and for `run::run` without files, then (unless a name filter without `ratio` or `--profile-time` is given) a table of
//! interleaved rounds (each
//! loop's own wall time as a multiple of the floor). Targets (issue 17): <= 1.5x the
//! floor and >= 120x real time.
//!
//! That the floor computes the same thing is tested by
//! `cargo test --release -p servolab --test floor_accuracy`.

#[path = "floor/motor.rs"]
mod floor;
#[path = "floor/ratio.rs"]
mod ratio;

use criterion::{Criterion, criterion_group};
use servolab::bundled;
use servolab::config::Config;
use servolab::run::{RunOptions, run};
use std::hint::black_box;
use std::time::Duration;

const NAME: &str = "motor-pi-proposed-80hz";

fn opts(write_files: bool, dir: &str) -> RunOptions {
    RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join(dir),
        realtime: false,
        duration_s: Some(1.0),
        seed: None,
        write_files,
    }
}

fn real_loop_s(cfg: &Config, file: &str, o: &RunOptions) -> f64 {
    let r = run(cfg, file, o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.loop_stats.loop_wall_s
}

fn bench(c: &mut Criterion) {
    let cfg = bundled::load(NAME).unwrap().unwrap();
    let file = bundled::label(NAME);
    let off = opts(false, "servolab-bench-unused");
    let mut group = c.benchmark_group("floor_motor");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(6));
    group.bench_function("floor_1s_100khz", |b| {
        b.iter(|| black_box(floor::run_motor().vel_err[0]))
    });
    group.bench_function("servolab_outputs_off_1s_100khz", |b| {
        b.iter(|| {
            let r = run(black_box(&cfg), &file, &off, &|| false).unwrap();
            black_box(r.summary.loop_stats.ticks)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
    if !ratio::wanted() {
        return;
    }
    let cfg = bundled::load(NAME).unwrap().unwrap();
    let file = bundled::label(NAME);
    let off = opts(false, "servolab-bench-unused");
    let mut series_cfg = cfg.clone();
    series_cfg.output.csv = false;
    let series = opts(true, "servolab-floor-bench-motor-series");
    let cli = opts(true, "servolab-floor-bench-motor-cli");
    ratio::print_ratios(
        "motor, 1 s at 100 kHz (loop wall time only)",
        &[
            ratio::Contender {
                name: "floor (floor/motor.rs)",
                run: &|| {
                    ratio::timed(|| {
                        black_box(floor::run_motor());
                    })
                },
            },
            ratio::Contender {
                name: "servolab, outputs off",
                run: &|| real_loop_s(&cfg, &file, &off),
            },
            ratio::Contender {
                name: "servolab, plot series in memory (csv off)",
                run: &|| real_loop_s(&series_cfg, &file, &series),
            },
            ratio::Contender {
                name: "servolab as the CLI runs it (CSV + series)",
                run: &|| real_loop_s(&cfg, &file, &cli),
            },
        ],
        9,
        1.0,
        100_000,
    );
}
