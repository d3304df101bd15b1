//! The motor experiment's loop: 1 s simulated at 100 kHz = 100 000 ticks (PI + the
//! adaptive open-loop observer, motor with LuGre friction and the 80 Hz disturbance,
//! simulated card), through `run::run` with `write_files: false`.
//!
//! The per-tick cost is this time / 100 000.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab::bundled;
use servolab::run::{RunOptions, run};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let name = "motor-pi-proposed-80hz";
    let cfg = bundled::load(name).unwrap().unwrap();
    let file = bundled::label(name);
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-bench-unused"),
        realtime: false,
        duration_s: Some(1.0),
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let mut group = c.benchmark_group("motor_loop");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("motor_proposed_1s_100khz", |b| {
        b.iter(|| {
            let r = run(black_box(&cfg), &file, &opts, &|| false).unwrap();
            assert_eq!(r.summary.status, "completed");
            black_box(r.summary.loop_stats.ticks)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
