//! The default circle against its floor: a hand-written straight loop of the same
//! arithmetic (`floor/circle.rs`: arm + LuGre at 4 RK4 sub-steps with the implicit
//! bristle solve, cascade + friction feed-forward + adaptive observer, quantised
//! encoders and DAC, contour evaluation), beside `servolab`'s loop of the same run.
//!
//! `cargo bench -p servolab --bench floor_circle` prints criterion's medians for the
//! floor and for `run::run` without files, then (unless a name filter without `ratio` or `--profile-time` is given) a table of
//! interleaved rounds: the
//! floor, the real loop with outputs off, with the plot series kept in memory, and
//! as the CLI runs it (CSV + plot series), each loop's own wall time (`loop_wall_s`)
//! as a multiple of the floor. Targets (issue 17): the CLI's loop <= 1.5x the floor
//! and >= 1000x real time.
//!
//! That the floor computes the same thing is tested by
//! `cargo test --release -p servolab --test floor_accuracy`.

#[path = "floor/circle.rs"]
mod floor;
#[path = "floor/ratio.rs"]
mod ratio;

use criterion::{Criterion, criterion_group};
use servolab::bundled;
use servolab::run::run;
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let (cfg, file) = bundled::default_config();
    let off = ratio::opts(false, "servolab-bench-unused");
    let mut group = c.benchmark_group("floor_circle");
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(6));
    group.bench_function("floor_10s_1khz", |b| {
        b.iter(|| black_box(floor::run_circle().contour[0]))
    });
    group.bench_function("servolab_outputs_off_10s_1khz", |b| {
        b.iter(|| {
            let r = run(black_box(&cfg), &file, &off, &|| false).unwrap();
            black_box(r.summary.metrics.samples)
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
    let (cfg, file) = bundled::default_config();
    ratio::floor_vs_real(
        "default circle, 10 s at 1 kHz (loop wall time only)",
        "floor (floor/circle.rs)",
        &|| {
            black_box(floor::run_circle());
        },
        &cfg,
        &file,
        "",
        15,
        10.0,
        10_000,
    );
}
