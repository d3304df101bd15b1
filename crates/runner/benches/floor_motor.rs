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
use servolab::run::run;
use std::hint::black_box;
use std::time::Duration;

const NAME: &str = "motor-pi-proposed-80hz";

fn bench(c: &mut Criterion) {
    let cfg = bundled::load(NAME).unwrap().unwrap();
    let file = bundled::label(NAME);
    let off = ratio::opts(false, "servolab-bench-unused");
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
    ratio::floor_vs_real(
        "motor, 1 s at 100 kHz (loop wall time only)",
        "floor (floor/motor.rs)",
        &|| {
            black_box(floor::run_motor());
        },
        &cfg,
        &file,
        "motor-",
        9,
        1.0,
        100_000,
    );
}
