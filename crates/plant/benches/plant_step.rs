//! One control tick of each plant: the paper arm with LuGre friction at 1 ms and the
//! default sub-steps (target <= 2 us), and the motor at 10 us.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_plant::{ArmParams, Disturbance, Motor, MotorParams, Plant, TwoLinkArm};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("plant_step");
    let mut arm = TwoLinkArm::new(
        ArmParams::paper(),
        [Disturbance::None; 2],
        TwoLinkArm::DEFAULT_SUBSTEPS,
    )
    .unwrap();
    arm.set_state([0.3, 0.8], [0.5, -0.7]);
    let mut k = 0u64;
    group.bench_function("arm_1ms_lugre_default_substeps", |b| {
        b.iter(|| {
            // A torque that changes sign keeps the friction moving through all regimes.
            k = k.wrapping_add(1);
            let s = if (k / 500) & 1 == 0 { 1.0 } else { -1.0 };
            arm.advance(black_box(1e-3), black_box(&[0.3 * s, -0.15 * s]));
            black_box(arm.joint_position_rad(0))
        })
    });
    let mut arm_sine = TwoLinkArm::new(
        ArmParams::paper(),
        [Disturbance::sine(0.5, 10.0), Disturbance::sine(0.2, 7.0)],
        TwoLinkArm::DEFAULT_SUBSTEPS,
    )
    .unwrap();
    group.bench_function("arm_1ms_lugre_sine_disturbance", |b| {
        b.iter(|| {
            arm_sine.advance(black_box(1e-3), black_box(&[0.1, -0.05]));
            black_box(arm_sine.joint_position_rad(0))
        })
    });
    let mut motor = Motor::new(
        MotorParams::paper(),
        Disturbance::sine(15.0, 80.0),
        Motor::DEFAULT_SUBSTEPS,
    )
    .unwrap();
    group.bench_function("motor_10us", |b| {
        b.iter(|| {
            motor.advance(black_box(1e-5), black_box(&[0.2]));
            black_box(motor.joint_velocity_rad_s(0))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
