//! Set-up cost of `gamma_max = "auto"`: building the default circle's scheme (cascade +
//! observer, the paper's law, the predictor over the delay) resolves its gain box by the
//! sampled-loop analysis. The shapes `scale` (one scale on `gamma_min`), `clip` and
//! `inside` (the paper's box narrowed to the margin target from above, and from both
//! ends), at 0 and 2 ticks of delay. Most of the time is the eigenvalue decompositions of
//! the loop's tick matrix (docs/performance.md, "The gain-box searches").
//!
//! Run: `cargo bench -p servolab-control --bench gain_box`.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_control::scheme::{BuildContext, RigModel, SchemeSpec};
use servolab_plant::ArmParams;
use std::hint::black_box;

fn spec(d: u32, shape: &str) -> SchemeSpec {
    let reference = if shape == "scale" {
        String::new()
    } else {
        "auto_reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]".to_string()
    };
    let text = format!(
        r#"
[feedback.cascade]
position_bandwidth_hz = [6.0, 6.0]
ki_pos_per_s2 = [0.0, 0.0]
velocity_bandwidth_hz = [30.0, 30.0]
velocity_filter_hz = 150.0
velocity_limit_rad_s = [5.0, 5.0]

[compensator.observer]
gamma_min = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]
gamma_max = "auto"
gamma_init = [[20.0, 6.0, 10.0], [10.0, 5.0, 4.0]]
predictor_ticks = {d}
auto_box = "{shape}"
{reference}

[compensator.observer.law]
gamma_type = "pid"
adaptive = true
adaptation_rate = 100.0
adaptation_sign = "corrected"
robust_term = true
a_k_lower_row = [-0.5, -0.7]
q_lyapunov = [[50.0, 0.0], [0.0, 50.0]]
backstepping_c1_per_s = 0.3
"#
    );
    toml::from_str(&text).expect("bench spec")
}

fn bench(c: &mut Criterion) {
    let ctx = BuildContext {
        axes: 2,
        period_s: 1e-3,
        torque_limit_nm: [190.0, 95.0],
        rig: RigModel::Arm {
            nominal: ArmParams::paper().without_friction(),
            tuning_pose_rad: [0.3, 1.48],
        },
    };
    let mut group = c.benchmark_group("gain_box");
    group.sample_size(10);
    for d in [0_u32, 2] {
        for shape in ["scale", "clip", "inside"] {
            let s = spec(d, shape);
            group.bench_function(format!("{shape}_d{d}"), |b| {
                b.iter(|| black_box(s.build(&ctx).expect("a box exists")))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
