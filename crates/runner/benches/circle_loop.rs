//! The whole default experiment without file output: the circle (two-link arm with
//! LuGre friction, simulated card, cascade + friction feed-forward + the adaptive
//! observer), 10 s simulated at 1 kHz = 10 000 ticks, through `run::run` with
//! `write_files: false` (config validation and set-up included, no CSV/JSON/SVG).
//!
//! Target (issue 8): at least 1000x real time, i.e. at most ~10 ms per iteration.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab::bundled;
use servolab::run::{RunOptions, run};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let (cfg, file) = bundled::default_config();
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-bench-unused"),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let mut group = c.benchmark_group("circle_loop");
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(8));
    group.bench_function("default_circle_10s_1khz", |b| {
        b.iter(|| {
            let r = run(black_box(&cfg), &file, &opts, &|| false).unwrap();
            assert_eq!(r.summary.status, "completed");
            black_box(r.summary.metrics.samples)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
