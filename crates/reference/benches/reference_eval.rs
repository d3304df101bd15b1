//! Per-tick cost of evaluating each kind of reference (`Reference::sample` at a 1 ms
//! tick, time advancing as in a run and wrapping at the end of the motion), and of the
//! contour evaluation on its tool path (`ToolPath::locate`, what the evaluator does per
//! tick). To be compared with the controller step
//! (`cargo bench -p servolab-control --bench controller_step`).
//!
//! Run: `cargo bench -p servolab-reference --bench reference_eval`.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_loop::reference::{RefSample, Reference};
use servolab_plant::{ArmParams, Elbow};
use servolab_reference::{ReferenceContext, ReferenceRig, ReferenceSpec};

const T: f64 = 1e-3;

fn build(toml_src: &str, arm: bool) -> Box<dyn Reference> {
    let spec: ReferenceSpec = toml::from_str(toml_src).unwrap();
    let ctx = ReferenceContext {
        rig: if arm {
            ReferenceRig::Arm {
                arm: ArmParams::paper(),
                elbow: Elbow::Down,
            }
        } else {
            ReferenceRig::Motor
        },
        period_s: T,
        base_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data"),
        files: Vec::new(),
    };
    let mut r = spec.build(&ctx).unwrap();
    r.start(&[0.0; 2]).unwrap();
    r
}

const CASES: &[(&str, bool, &str)] = &[
    (
        "circle",
        true,
        r#"[circle]
centre_m = [0.25, 0.0]
radius_m = 0.05
period_s = 4.0
revolutions = 2.0
ramp_s = 1.0
start_angle_rad = 0.0
elbow = "down""#,
    ),
    (
        "path_square_blend_s_curve",
        true,
        r#"[path]
start_m = [0.2, -0.05]
corners = "blend"
profile = "s_curve"
velocity_m_s = 0.05
acceleration_m_s2 = 0.5
jerk_m_s3 = 20.0
segments = [
  { line = { to_m = [0.3, -0.05] } },
  { line = { to_m = [0.3, 0.05] } },
  { line = { to_m = [0.2, 0.05] } },
  { line = { to_m = [0.2, -0.05] } },
]"#,
    ),
    (
        "gcode_rounded_square",
        true,
        r#"[gcode]
file = "rounded_square.ngc"
origin_m = [0.25, 0.0]
profile = "s_curve"
velocity_m_s = 0.05
acceleration_m_s2 = 0.5
jerk_m_s3 = 20.0
corners = "blend""#,
    ),
    (
        "joint_move_s_curve",
        true,
        r#"[joint_move]
points_rad = [[-0.5, 1.6], [0.3, 1.2], [0.0, 2.0]]
profile = "s_curve"
velocity_rad_s = [1.0, 1.5]
acceleration_rad_s2 = [5.0, 8.0]
jerk_rad_s3 = [50.0, 80.0]"#,
    ),
    (
        "waypoints_quintic",
        true,
        r#"[waypoints]
file = "figure_eight.csv"
interpolation = "quintic""#,
    ),
    (
        "motor_chirp_velocity",
        false,
        r#"[chirp]
amplitude_rad_s = 20.0
start_frequency_hz = 1.0
end_frequency_hz = 50.0
duration_s = 10.0
fade_s = 0.5"#,
    ),
];

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("reference_eval");
    for (name, arm, src) in CASES {
        let mut r = build(src, *arm);
        let end = r.motion_end_s();
        let ticks = if end.is_finite() {
            (end / T) as u64 + 1
        } else {
            10_000
        };
        let mut k = 0u64;
        let mut out = RefSample::default();
        group.bench_function(*name, |b| {
            b.iter(|| {
                k = (k + 1) % ticks;
                r.sample(black_box(k as f64 * T), &mut out).unwrap();
                black_box(&out);
            })
        });
    }
    // contour and arc length of a tool point 5 um off the commanded point, as the
    // evaluator does per tick (locate with the active segment as the hint)
    for (name, arm, src) in &CASES[..5] {
        let mut r = build(src, *arm);
        let path = r.tool_path().unwrap();
        let end = r.motion_end_s();
        let ticks = (end / T) as u64 + 1;
        let pts: Vec<([f64; 2], u32)> = (0..ticks)
            .map(|k| {
                let mut o = RefSample::default();
                r.sample(k as f64 * T, &mut o).unwrap();
                ([o.tool_m[0] + 3e-6, o.tool_m[1] - 4e-6], o.segment)
            })
            .collect();
        let mut k = 0usize;
        group.bench_function(format!("locate_{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % pts.len();
                let (p, s) = pts[k];
                black_box(path.locate(black_box(p), s))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
