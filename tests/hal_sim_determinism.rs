//! Determinism: the same plant, card config and seed give byte-identical outputs, with
//! every random element switched on (random disturbance, encoder noise, missed ticks).

mod hal_common;

use servolab_hal::{CardConfig, Command, EncoderUnwrapper, Feedback, MotionCard};
use servolab_hal_sim::{EncoderNoise, FaultPlan, MissedTicks, SimCard, SimCardConfig};
use servolab_plant::{ArmParams, Disturbance, Plant, TwoLinkArm};

/// A closed-loop run on the two-link arm, through the trait only (a joint-space PD on
/// the encoder counts), serialised to bytes: every tick record, raw count, applied
/// torque and true joint angle.
fn run(seed: u64) -> Vec<u8> {
    let disturbance = |k: u64| Disturbance::Random {
        std_nm: 0.5,
        bandwidth_hz: 20.0,
        seed: seed.wrapping_add(k),
    };
    let arm = TwoLinkArm::new(ArmParams::paper(), [disturbance(1), disturbance(2)], 4).unwrap();
    let config = SimCardConfig {
        encoder_counter_bits: 16,
        torque_constant_nm_per_v: vec![0.38, 0.19],
        transport_delay_ticks: 1,
        seed,
        faults: FaultPlan {
            encoder_noise: Some(EncoderNoise { std_counts: 1.5 }),
            missed_ticks: Some(MissedTicks {
                at_tick: 300,
                count: 2,
            }),
            ..FaultPlan::default()
        },
        ..SimCardConfig::default()
    };
    let mut card = SimCard::new(arm, config).unwrap();
    let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.write(&Command::zero(2)).unwrap();
    card.start().unwrap();
    let mut fb = Feedback::default();
    let mut unwrap = [EncoderUnwrapper::new(16); 2];
    let mut prev = [0i64; 2];
    let mut out = Vec::new();
    for k in 0..2000u64 {
        let t = card.wait_tick().unwrap();
        card.read(&mut fb).unwrap();
        let mut cmd = Command::zero(2);
        for axis in 0..2 {
            let c = unwrap[axis].update(fb.raw_counts[axis]);
            // target: 20000 counts on the motor for joint 0, -10000 for joint 1
            let target = if axis == 0 { 20_000 } else { -10_000 } * i64::from(k > 100);
            cmd.dac_v[axis] = 2e-3 * (target - c) as f64 - 2e-2 * (c - prev[axis]) as f64;
            prev[axis] = c;
            out.extend_from_slice(&fb.raw_counts[axis].to_le_bytes());
            out.extend_from_slice(&card.applied_motor_torque_nm(axis).to_le_bytes());
            out.extend_from_slice(&card.plant().joint_position_rad(axis).to_le_bytes());
        }
        for word in [t.seq, t.timestamp_ns, t.measured_period_ns, t.missed_ticks] {
            out.extend_from_slice(&word.to_le_bytes());
        }
        card.write(&cmd).unwrap();
    }
    card.safe_state().unwrap();
    out
}

/// Two runs with the same seed are byte-identical; the run really moves (so the
/// comparison is not of two idle runs), and another seed gives different bytes.
#[test]
fn same_seed_same_bytes() {
    let a = run(7);
    let b = run(7);
    assert_eq!(a.len(), b.len());
    assert!(a == b, "runs with the same seed differ");
    assert_ne!(a, run(8), "the seed must matter");
    // the last record's raw count on axis 0 is near the 20000-count target (mod 2^16)
    let stride = 2 * (4 + 8 + 8) + 4 * 8;
    let last = &a[a.len() - stride..];
    let raw0 = u32::from_le_bytes(last[0..4].try_into().unwrap());
    assert!((i64::from(raw0) - 20_000).abs() < 2_000, "raw {raw0}");
}
