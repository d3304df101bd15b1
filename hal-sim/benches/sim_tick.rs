//! Cost of one servo tick through the simulated card (`write` + `wait_tick` + `read`)
//! against the bare plant step it wraps, so the card's own overhead (DAC quantisation,
//! delay line, watchdog, encoder sampling, fault checks) is visible. The card should
//! add well under a microsecond to the plant step.

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_hal::{CardConfig, Command, Feedback, MotionCard};
use servolab_hal_sim::{EncoderNoise, FaultPlan, SimCard, SimCardConfig};
use servolab_plant::{ArmParams, Disturbance, Motor, MotorParams, Plant, TwoLinkArm};
use std::hint::black_box;

fn running<P: Plant>(plant: P, config: SimCardConfig, period_ns: u64) -> SimCard<P> {
    let mut card = SimCard::new(plant, config).unwrap();
    let cfg = CardConfig::matching(&card.capabilities(), period_ns, 1_000);
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.start().unwrap();
    card
}

fn tick<C: MotionCard>(card: &mut C, cmd: &Command, fb: &mut Feedback) {
    card.write(black_box(cmd)).ok();
    card.wait_tick().ok();
    card.read(fb).ok();
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_tick");
    let motor = || Motor::new(MotorParams::paper(), Disturbance::sine(1.0, 10.0), 1).unwrap();
    let arm = || TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
    let mut fb = Feedback::default();

    let mut bare = motor();
    group.bench_function("motor_bare_advance_10us", |b| {
        b.iter(|| bare.advance(black_box(1e-5), black_box(&[0.3])))
    });
    let mut card = running(motor(), SimCardConfig::default(), 10_000);
    let mut cmd = Command::zero(1);
    cmd.dac_v[0] = 0.3;
    group.bench_function("motor_card_tick_10us", |b| {
        b.iter(|| tick(&mut card, &cmd, &mut fb))
    });

    let mut bare = arm();
    group.bench_function("arm_bare_advance_1ms", |b| {
        b.iter(|| bare.advance(black_box(1e-3), black_box(&[0.3, -0.15])))
    });
    let arm_config = SimCardConfig {
        torque_constant_nm_per_v: vec![0.38, 0.19],
        ..SimCardConfig::default()
    };
    let mut card = running(arm(), arm_config.clone(), 1_000_000);
    let mut cmd = Command::zero(2);
    cmd.dac_v[..2].copy_from_slice(&[0.8, -0.8]);
    group.bench_function("arm_card_tick_1ms", |b| {
        b.iter(|| tick(&mut card, &cmd, &mut fb))
    });
    let noisy = SimCardConfig {
        transport_delay_ticks: 3,
        faults: FaultPlan {
            encoder_noise: Some(EncoderNoise { std_counts: 2.0 }),
            ..FaultPlan::default()
        },
        ..arm_config
    };
    let mut card = running(arm(), noisy, 1_000_000);
    group.bench_function("arm_card_tick_1ms_noise_delay3", |b| {
        b.iter(|| tick(&mut card, &cmd, &mut fb))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
