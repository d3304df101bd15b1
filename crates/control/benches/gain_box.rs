//! Set-up cost of `gamma_max = "auto"`: building the bundled default circle's
//! `[controller]` (cascade + LuGre compensation + observer with the paper's law, the
//! predictor over the delay) resolves its gain box by the sampled-loop analysis. The shapes `scale` (one scale on `gamma_min`), `clip` and
//! `inside` (the paper's box narrowed to the margin target from above, and from both
//! ends), at 0 and 2 ticks of delay. Most of the time is the eigenvalue decompositions of
//! the loop's tick matrix (docs/performance.md, "The gain-box searches").
//!
//! Run: `cargo bench -p servolab-control --bench gain_box`.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_control::scheme::{
    AutoBoxShape, AutoKeyword, BuildContext, CompensatorSpec, GammaMax, RigModel, SchemeSpec,
};
use servolab_plant::ArmParams;
use std::hint::black_box;

/// The bundled default circle's `[controller]` (`configs/circle-pi-friction-proposed.toml`).
fn bundled() -> SchemeSpec {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/circle-pi-friction-proposed.toml"
    );
    let text = std::fs::read_to_string(path).expect("the bundled config");
    let doc: toml::Table = toml::from_str(&text).expect("TOML");
    doc["controller"]
        .clone()
        .try_into()
        .expect("its [controller]")
}

/// That scheme with `gamma_max = "auto"` of shape `shape` (its own box as the reference
/// for `clip` and `inside`) and the predictor over `d` ticks.
fn spec(d: u32, shape: AutoBoxShape) -> SchemeSpec {
    let mut s = bundled();
    let Some(CompensatorSpec::Observer(o)) = s.compensator.as_mut() else {
        panic!("the default circle runs the observer")
    };
    if let GammaMax::Values(v) = &o.gamma_max
        && shape.uses_reference()
    {
        o.auto_reference = Some(v.clone());
    }
    o.gamma_max = GammaMax::Auto(AutoKeyword::Auto);
    o.auto_box = Some(shape);
    o.predictor_ticks = d;
    s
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
        for shape in [
            AutoBoxShape::Scale,
            AutoBoxShape::Clip,
            AutoBoxShape::Inside,
        ] {
            let s = spec(d, shape);
            group.bench_function(format!("{}_d{d}", shape.name()), |b| {
                b.iter(|| black_box(s.build(&ctx).expect("a box exists")))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
