//! The simulated card's I/O, driven only through the `MotionCard` trait (the true state
//! is read through the sim-only evaluation accessors): encoder quantisation, counter
//! wrap, DAC quantisation and saturation, zero-order hold and transport delay.

mod hal_common;

use hal_common::{Inertia, Scripted, bring_up, command, expected_count};
use proptest::prelude::*;
use servolab_hal::{
    CardConfig, CardState, Command, EncoderUnwrapper, Error as _, ErrorKind, Feedback, MotionCard,
    wrap_count,
};
use servolab_hal_sim::{AddedLatency, FaultPlan, SimCard, SimCardConfig};
use servolab_plant::{Disturbance, Motor, MotorParams, Plant};

const PERIOD_NS: u64 = 1_000_000;
const DT_S: f64 = 1e-3;

fn sim(bits: u8) -> SimCardConfig {
    SimCardConfig {
        encoder_counter_bits: bits,
        ..SimCardConfig::default()
    }
}

/// On the paper's motor under a varying torque, the reading after every tick equals
/// `floor(true motor angle x counts_per_rev / 2 pi)`, and the true angle lies inside
/// the one-count interval the reading names.
#[test]
fn encoder_is_floor_of_true_angle_on_the_motor() {
    let motor = Motor::new(MotorParams::paper(), Disturbance::sine(0.05, 3.0), 1).unwrap();
    let mut card = SimCard::new(motor, SimCardConfig::default()).unwrap();
    let cfg = bring_up(&mut card, 100_000, 5);
    let mut fb = Feedback::default();
    let mut unwrap = EncoderUnwrapper::new(32);
    let mut seen_negative = false;
    for k in 0..3000 {
        // a torque that reverses, so the angle goes both ways and below zero
        let v = 0.02 * (k as f64 * 0.004).sin() - 0.004;
        card.write(&command(cfg.axes, &[v])).unwrap();
        card.wait_tick().unwrap();
        card.read(&mut fb).unwrap();
        let count = unwrap.update(fb.raw_counts[0]);
        let angle = card.plant().motor_angle_rad(0);
        assert_eq!(count, expected_count(angle, 10_000), "tick {k}");
        let in_counts = angle * 10_000.0 / std::f64::consts::TAU;
        assert!(count as f64 <= in_counts && in_counts < count as f64 + 1.0);
        seen_negative |= count < 0;
    }
    assert!(seen_negative, "the sweep should cover negative angles");
}

/// A slow ramp moves the reading in steps of exactly one count: consecutive readings
/// differ by 0 or 1, and every count between the first and the last is reported.
#[test]
fn quantisation_step_is_exactly_one_count() {
    // 0.3 counts per 1 ms tick at 10000 counts/rev, starting just below zero
    let rate_rad_s = 0.3 * std::f64::consts::TAU / 10_000.0 * 1e3;
    let plant = Scripted::ramp(1, -0.01, rate_rad_s);
    let mut card = SimCard::new(plant, SimCardConfig::default()).unwrap();
    let cfg = bring_up(&mut card, PERIOD_NS, 5);
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    let mut unwrap = EncoderUnwrapper::new(32);
    let first = unwrap.update(fb.raw_counts[0]);
    let mut prev = first;
    let mut distinct = 1;
    for _ in 0..2000 {
        card.write(&Command::zero(cfg.axes)).unwrap();
        card.wait_tick().unwrap();
        card.read(&mut fb).unwrap();
        let c = unwrap.update(fb.raw_counts[0]);
        assert!(c - prev == 0 || c - prev == 1, "{prev} -> {c}");
        distinct += i64::from(c != prev);
        prev = c;
    }
    assert_eq!(
        distinct,
        prev - first + 1,
        "every count in between must appear"
    );
    assert!(prev - first > 500);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// For any angle (negative, huge) and any counter width, the raw reading is the
    /// floor formula reduced modulo 2^bits.
    #[test]
    fn raw_reading_is_floor_modulo_counter_width(
        offset_rad in -1e6f64..1e6,
        rate_rad_s in -2e3f64..2e3,
        amplitude_rad in 0.0f64..1e4,
        bits in 1u8..=32,
        cpr in 1u32..100_000,
    ) {
        let config = SimCardConfig { encoder_counter_bits: bits, counts_per_rev: cpr, ..SimCardConfig::default() };
        let mut plant = Scripted::ramp(2, offset_rad, rate_rad_s);
        plant.offset_rad[1] = -offset_rad;
        plant.amplitude_rad[1] = amplitude_rad;
        plant.omega_rad_s = 3.0;
        let mut card = SimCard::new(plant, config).unwrap();
        let cfg = bring_up(&mut card, 10_000_000, 5);
        let mut fb = Feedback::default();
        for _ in 0..40 {
            card.write(&Command::zero(cfg.axes)).unwrap();
            card.wait_tick().unwrap();
            card.read(&mut fb).unwrap();
            for axis in 0..2 {
                let angle = card.plant().motor_angle_rad(axis);
                prop_assert_eq!(fb.raw_counts[axis], wrap_count(expected_count(angle, cpr), bits));
            }
        }
    }
}

/// With 16-bit counters a motor driven hard turns through several counter ranges in
/// each direction; each raw reading is the floor formula modulo 2^16, and the
/// unwrapped count equals the true (unwrapped) floor formula all the way.
#[test]
fn counter_wraps_at_16_bits_and_unwraps_continuously() {
    let motor = Motor::new(MotorParams::paper(), Disturbance::None, 1).unwrap();
    let mut card = SimCard::new(motor, sim(16)).unwrap();
    let cfg = bring_up(&mut card, PERIOD_NS, 5);
    let mut fb = Feedback::default();
    let mut unwrap = EncoderUnwrapper::new(16);
    card.read(&mut fb).unwrap();
    unwrap.update(fb.raw_counts[0]);
    let (mut min, mut max) = (0i64, 0i64);
    for k in 0..1200 {
        // forward for 0.3 s, then reverse hard: the motor stops and runs back past zero
        let v = if k < 300 { 0.5 } else { -0.5 };
        card.write(&command(cfg.axes, &[v])).unwrap();
        card.wait_tick().unwrap();
        card.read(&mut fb).unwrap();
        let truth = expected_count(card.plant().motor_angle_rad(0), 10_000);
        assert_eq!(fb.raw_counts[0], wrap_count(truth, 16), "tick {k}");
        assert!(fb.raw_counts[0] < 1 << 16);
        assert_eq!(unwrap.update(fb.raw_counts[0]), truth, "tick {k}");
        min = min.min(truth);
        max = max.max(truth);
    }
    assert!(max > 2 * 65_536, "forward travel {max}");
    assert!(min < -2 * 65_536, "backward travel {min}");
}

/// The DAC rounds to its step and saturates at its rails before the amplifier: the
/// torque the plant receives is `kt x code x lsb`, with codes in
/// `-2^(bits-1) ..= 2^(bits-1)-1`, for voltages inside, on and beyond the rails.
#[test]
fn dac_quantises_and_saturates_the_applied_torque() {
    for bits in [4u8, 8, 16] {
        let config = SimCardConfig {
            dac_bits: bits,
            torque_constant_nm_per_v: vec![0.5, 2.0],
            ..SimCardConfig::default()
        };
        let mut card = SimCard::new(Inertia::new(2, 1.0), config).unwrap();
        let cfg = bring_up(&mut card, PERIOD_NS, 5);
        let half = f64::from(1u32 << (bits - 1));
        let lsb = 10.0 / half;
        for v in [
            0.0, 0.3, -0.3, 0.6, 0.7, 1.0, -1.0, 3.2109, -7.77, 9.99, 10.0, 12.0, -10.0, -25.0,
        ] {
            card.write(&command(cfg.axes, &[v, -v])).unwrap();
            card.wait_tick().unwrap();
            for (axis, volts, kt) in [(0, v, 0.5), (1, -v, 2.0)] {
                let code = (volts / lsb).round().clamp(-half, half - 1.0);
                let expect_v = code * lsb;
                assert_eq!(card.applied_dac_v(axis), expect_v, "bits {bits} v {volts}");
                assert_eq!(
                    card.applied_motor_torque_nm(axis),
                    expect_v * kt,
                    "bits {bits} v {volts}"
                );
                assert!((-10.0..10.0).contains(&card.applied_dac_v(axis)));
            }
        }
    }
}

/// The quantised, not the requested, torque moves the plant: on a 4-bit DAC (1.25 V
/// steps) 0.6 V rounds to zero and the shaft stays put, while 0.7 V acts as 1.25 V.
/// The applied torque is held for the whole period (zero-order hold): one tick of
/// torque `tau` from rest moves the inertia by exactly `tau/J T^2/2`.
#[test]
fn quantised_torque_moves_the_plant_with_zero_order_hold() {
    let config = SimCardConfig {
        dac_bits: 4,
        ..SimCardConfig::default()
    };
    let mut card = SimCard::new(Inertia::new(1, 0.01), config).unwrap();
    let cfg = bring_up(&mut card, PERIOD_NS, 5);
    card.write(&command(cfg.axes, &[0.6])).unwrap();
    card.wait_tick().unwrap();
    assert_eq!(card.plant().motor_angle_rad(0), 0.0);
    card.write(&command(cfg.axes, &[0.7])).unwrap();
    card.wait_tick().unwrap();
    let expect = 0.5 * (1.25 * 1.0 / 0.01) * DT_S * DT_S;
    assert!((card.plant().motor_angle_rad(0) - expect).abs() < 1e-15);
}

/// A command refused because the card is not enabled is not applied later either:
/// after enabling and a silent first tick the plant has received no torque.
#[test]
fn refused_write_is_never_applied() {
    let mut card = SimCard::new(Inertia::new(1, 0.01), SimCardConfig::default()).unwrap();
    let cfg = CardConfig::matching(&card.capabilities(), PERIOD_NS, 5);
    let err = card.write(&command(1, &[5.0])).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::NotEnabled);
    card.configure(&cfg).unwrap();
    let err = card.write(&command(1, &[5.0])).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::NotEnabled);
    card.enable().unwrap();
    card.start().unwrap();
    card.wait_tick().unwrap();
    assert_eq!(card.applied_motor_torque_nm(0), 0.0);
    assert_eq!(card.plant().motor_angle_rad(0), 0.0);
    // A non-finite write is refused and the previous (zero) command stays latched.
    assert_eq!(
        card.write(&command(1, &[f64::NAN])).unwrap_err().kind(),
        ErrorKind::InvalidCommand
    );
    card.wait_tick().unwrap();
    assert_eq!(card.applied_motor_torque_nm(0), 0.0);
    assert_eq!(card.state(), CardState::Running);
}

/// With a transport delay of k ticks, the command written before tick n acts during
/// tick n + k; with no delay it acts during tick n.
#[test]
fn transport_delay_shifts_commands_by_k_ticks() {
    for k in [0u32, 1, 3, 7] {
        let config = SimCardConfig {
            transport_delay_ticks: k,
            ..SimCardConfig::default()
        };
        let mut card = SimCard::new(Inertia::new(1, 1.0), config).unwrap();
        let cfg = bring_up(&mut card, PERIOD_NS, 50);
        let lsb = 10.0 / 32768.0;
        for n in 1..=40u64 {
            // command "n" for tick n: n LSB
            card.write(&command(cfg.axes, &[n as f64 * lsb])).unwrap();
            card.wait_tick().unwrap();
            let expect = n.saturating_sub(u64::from(k)) as f64 * lsb;
            assert_eq!(card.applied_dac_v(0), expect, "delay {k}, tick {n}");
        }
    }
}

/// Added latency from tick 10 (2 extra ticks on a 1-tick transport delay): before,
/// tick n applies command n-1; from tick 10 on, command n-3, and while the delayed
/// stream catches up the last applied command is held (never an older one).
#[test]
fn added_latency_holds_then_shifts() {
    let config = SimCardConfig {
        transport_delay_ticks: 1,
        faults: FaultPlan {
            added_latency: Some(AddedLatency {
                from_tick: 10,
                ticks: 2,
            }),
            ..FaultPlan::default()
        },
        ..SimCardConfig::default()
    };
    let mut card = SimCard::new(Inertia::new(1, 1.0), config).unwrap();
    let cfg = bring_up(&mut card, PERIOD_NS, 50);
    let lsb = 10.0 / 32768.0;
    let mut applied = Vec::new();
    for n in 1..=20u64 {
        card.write(&command(cfg.axes, &[n as f64 * lsb])).unwrap();
        card.wait_tick().unwrap();
        applied.push((card.applied_dac_v(0) / lsb).round() as u64);
    }
    let expect: Vec<u64> = (1..=20u64)
        .map(|n| if n < 10 { n - 1 } else { (n - 3).max(8) })
        .collect();
    assert_eq!(applied, expect);
}

/// Per-axis torque constants: a single entry applies to every axis, and a list gives
/// one per axis.
#[test]
fn torque_constant_broadcast_and_per_axis() {
    let mut card = SimCard::new(
        Inertia::new(2, 1.0),
        SimCardConfig {
            torque_constant_nm_per_v: vec![0.25],
            ..SimCardConfig::default()
        },
    )
    .unwrap();
    let cfg = bring_up(&mut card, PERIOD_NS, 5);
    // 2.5 V is an exact DAC code (8192 steps of 10/32768 V)
    card.write(&command(cfg.axes, &[2.5, -2.5])).unwrap();
    card.wait_tick().unwrap();
    assert_eq!(card.applied_motor_torque_nm(0), 0.625);
    assert_eq!(card.applied_motor_torque_nm(1), -0.625);
    // An axis the card was configured without gets no torque.
    let mut card = SimCard::new(
        Inertia::new(2, 1.0),
        SimCardConfig {
            torque_constant_nm_per_v: vec![0.25, 0.5],
            ..SimCardConfig::default()
        },
    )
    .unwrap();
    let mut cfg = CardConfig::matching(&card.capabilities(), PERIOD_NS, 5);
    cfg.axes = 1;
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.start().unwrap();
    card.write(&command(1, &[2.5])).unwrap();
    card.wait_tick().unwrap();
    assert_eq!(card.applied_motor_torque_nm(0), 0.625);
    assert_eq!(card.applied_motor_torque_nm(1), 0.0);
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    assert_eq!(fb.axes, 1);
}

/// Tick records: seq counts from 1, timestamps are seq x period, the measured period is
/// the nominal one, and the plant's clock advances by exactly one period per tick.
#[test]
fn tick_record_matches_simulated_time() {
    let mut card = SimCard::new(Inertia::new(1, 1.0), SimCardConfig::default()).unwrap();
    let cfg = bring_up(&mut card, 250_000, 5);
    let mut fb = Feedback::default();
    for n in 1..=100u64 {
        let t = card.wait_tick().unwrap();
        card.write(&Command::zero(cfg.axes)).unwrap();
        assert_eq!(t.seq, n);
        assert_eq!(t.timestamp_ns, n * 250_000);
        assert_eq!(t.nominal_period_ns, 250_000);
        assert_eq!(t.measured_period_ns, 250_000);
        assert_eq!(t.missed_ticks, 0);
        card.read(&mut fb).unwrap();
        assert_eq!(fb.tick, t);
    }
    assert!((card.plant().time_s() - 100.0 * 250e-6).abs() < 1e-12);
}
