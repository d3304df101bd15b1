//! The simulated card's watchdog and every injected fault, observed through the
//! `MotionCard` trait (kinds, tick records, counts) and checked against the true state
//! through the sim-only accessors.

mod hal_common;

use hal_common::{Inertia, bring_up, command, expected_count};
use servolab_hal::{
    CardState, Command, EncoderUnwrapper, Error as _, ErrorKind, Feedback, MotionCard,
};
use servolab_hal_sim::{
    AmplifierFaultAt, EncoderGlitch, EncoderLoss, EncoderNoise, FaultPlan, GlitchMode, MissedTicks,
    SimCard, SimCardConfig, SimError, StuckEncoder,
};
use servolab_plant::Plant;

const PERIOD_NS: u64 = 1_000_000;

fn card_with(faults: FaultPlan) -> SimCard<Inertia> {
    let config = SimCardConfig {
        faults,
        ..SimCardConfig::default()
    };
    SimCard::new(Inertia::new(2, 0.01), config).unwrap()
}

/// Runs `ticks` loop iterations writing `volts` on both axes; returns the first error.
fn run(card: &mut SimCard<Inertia>, ticks: u64, volts: f64) -> Result<(), SimError> {
    for _ in 0..ticks {
        card.write(&command(2, &[volts, volts]))?;
        card.wait_tick()?;
    }
    Ok(())
}

/// Watchdog of N = 5: after the last write (before tick 10), ticks 10..=14 run with
/// the held command; tick 15 trips: kind Watchdog, outputs zero during that period,
/// the fault stays latched (every later `wait_tick` returns it, writes are refused)
/// until `reset_fault`.
#[test]
fn watchdog_trips_after_n_silent_ticks_and_latches() {
    let mut card = card_with(FaultPlan::default());
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 9, 1.0).unwrap();
    card.write(&command(2, &[1.0, 1.0])).unwrap();
    for seq in 10..=14 {
        assert_eq!(card.wait_tick().unwrap().seq, seq);
        assert!(
            card.applied_motor_torque_nm(0) > 0.0,
            "held command at tick {seq}"
        );
    }
    let err = card.wait_tick().unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Watchdog);
    assert_eq!(
        err,
        SimError::Watchdog {
            tick: 15,
            silent_ticks: 5,
            watchdog_ticks: 5
        }
    );
    assert_eq!(err.tick(), Some(15));
    assert_eq!(card.applied_motor_torque_nm(0), 0.0);
    assert_eq!(card.applied_motor_torque_nm(1), 0.0);
    assert_eq!(card.state(), CardState::Faulted);
    assert_eq!(card.wait_tick().unwrap_err(), err);
    assert_eq!(
        card.write(&Command::zero(2)).unwrap_err().kind(),
        ErrorKind::NotEnabled
    );
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    assert_eq!(fb.tick.seq, 15);
    card.safe_state().unwrap();
    assert_eq!(card.state(), CardState::Faulted);
    card.reset_fault().unwrap();
    assert_eq!(card.state(), CardState::Configured);
}

/// A loop that writes every tick never trips, even with the tightest watchdog (1).
#[test]
fn watchdog_of_one_tick_never_trips_a_writing_loop() {
    let mut card = card_with(FaultPlan::default());
    bring_up(&mut card, PERIOD_NS, 1);
    run(&mut card, 1000, 0.1).unwrap();
    card.wait_tick().unwrap_err();
}

/// Amplifier fault on axis 1 at tick 10: ticks 1..=9 succeed; tick 10 returns kind
/// AmplifierFault naming axis 1 and tick 10, with both outputs zero for that period;
/// the fault input reads true on axis 1 only; `reset_fault` clears it.
#[test]
fn amplifier_fault_is_reported_with_axis_and_tick() {
    let mut card = card_with(FaultPlan {
        amplifier_fault: Some(AmplifierFaultAt { axis: 1, tick: 10 }),
        ..FaultPlan::default()
    });
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 9, 1.0).unwrap();
    let err = run(&mut card, 1, 1.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::AmplifierFault);
    assert_eq!(err, SimError::AmplifierFault { axis: 1, tick: 10 });
    assert_eq!((err.axis(), err.tick()), (Some(1), Some(10)));
    assert_eq!(card.applied_motor_torque_nm(0), 0.0);
    assert_eq!(card.applied_motor_torque_nm(1), 0.0);
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    assert_eq!(fb.amp_fault[..2], [false, true]);
    assert_eq!(card.state(), CardState::Faulted);
    assert_eq!(card.wait_tick().unwrap_err(), err);
    card.reset_fault().unwrap();
    card.read(&mut fb).unwrap();
    assert_eq!(fb.amp_fault[..2], [false, false]);
    card.enable().unwrap();
}

/// Encoder loss on axis 0 at tick 5: kind EncoderFault; the counter freezes at its last
/// value while the shaft keeps turning; the fault cannot be reset.
#[test]
fn encoder_loss_is_detected_and_not_resettable() {
    let mut card = card_with(FaultPlan {
        encoder_loss: Some(EncoderLoss { axis: 0, tick: 5 }),
        ..FaultPlan::default()
    });
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 4, 5.0).unwrap();
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    let before = fb.raw_counts[0];
    let err = run(&mut card, 1, 5.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::EncoderFault);
    assert_eq!(err, SimError::EncoderLost { axis: 0, tick: 5 });
    card.read(&mut fb).unwrap();
    assert_eq!(fb.raw_counts[0], before);
    // the shaft coasted on during tick 5
    assert!(expected_count(card.plant().motor_angle_rad(0), 10_000) > i64::from(before));
    card.safe_state().unwrap();
    assert_eq!(
        card.reset_fault().unwrap_err().kind(),
        ErrorKind::EncoderFault
    );
    assert_eq!(card.state(), CardState::Faulted);
}

/// A stuck counter is not noticed by the card (no error), but from `from_tick` on the
/// reading repeats the last good one while the true angle moves on.
#[test]
fn stuck_encoder_freezes_the_reading_silently() {
    let mut card = card_with(FaultPlan {
        stuck_encoder: Some(StuckEncoder {
            axis: 1,
            from_tick: 20,
        }),
        ..FaultPlan::default()
    });
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 19, 5.0).unwrap();
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    let frozen = fb.raw_counts[1];
    for _ in 20..60 {
        run(&mut card, 1, 5.0).unwrap();
        card.read(&mut fb).unwrap();
        assert_eq!(fb.raw_counts[1], frozen);
        let truth = expected_count(card.plant().motor_angle_rad(0), 10_000);
        assert_eq!(i64::from(fb.raw_counts[0]), truth, "axis 0 unaffected");
    }
    assert!(expected_count(card.plant().motor_angle_rad(1), 10_000) > i64::from(frozen) + 100);
}

/// A spike glitch corrupts exactly one sample by `counts`; a slip offsets every sample
/// from its tick on. The card reports neither.
#[test]
fn encoder_glitch_spike_and_slip() {
    for mode in [GlitchMode::Spike, GlitchMode::Slip] {
        let mut card = card_with(FaultPlan {
            encoder_glitch: Some(EncoderGlitch {
                axis: 0,
                tick: 15,
                counts: -500,
                mode,
            }),
            ..FaultPlan::default()
        });
        bring_up(&mut card, PERIOD_NS, 5);
        let mut fb = Feedback::default();
        let mut unwrap = EncoderUnwrapper::new(32);
        for seq in 1..=30 {
            run(&mut card, 1, 0.5).unwrap();
            card.read(&mut fb).unwrap();
            let error = unwrap.update(fb.raw_counts[0])
                - expected_count(card.plant().motor_angle_rad(0), 10_000);
            let expect = match mode {
                GlitchMode::Spike if seq == 15 => -500,
                GlitchMode::Slip if seq >= 15 => -500,
                _ => 0,
            };
            assert_eq!(error, expect, "{mode:?} at tick {seq}");
            assert_eq!(
                i64::from(fb.raw_counts[1]),
                expected_count(card.plant().motor_angle_rad(1), 10_000)
            );
        }
    }
}

/// Missed ticks: the 10th `wait_tick` returns seq 13 with `missed_ticks = 3` and a
/// measured period of 4 T; the plant moved through all four periods with the held
/// command; the next call returns seq 14. No error: a real card reports late ticks, it
/// does not fault on them.
#[test]
fn missed_ticks_jump_seq_and_keep_the_plant_moving() {
    let mut card = card_with(FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 10,
            count: 3,
        }),
        ..FaultPlan::default()
    });
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 9, 1.0).unwrap();
    card.write(&command(2, &[1.0, 1.0])).unwrap();
    let t = card.wait_tick().unwrap();
    assert_eq!((t.seq, t.missed_ticks), (13, 3));
    assert_eq!(t.measured_period_ns, 4 * PERIOD_NS);
    assert_eq!(t.timestamp_ns, 13 * PERIOD_NS);
    assert!((card.plant().time_s() - 13e-3).abs() < 1e-12);
    // constant torque from rest for 13 periods: theta = a (13 T)^2 / 2, a = kt V / J
    let expect = 0.5 * (1.0 / 0.01) * (13e-3f64).powi(2);
    let kt_v = 10.0 / 32768.0 * (1.0f64 / (10.0 / 32768.0)).round();
    assert!((card.plant().motor_angle_rad(0) - expect * kt_v).abs() < 1e-12);
    let mut fb = Feedback::default();
    card.read(&mut fb).unwrap();
    assert_eq!(fb.tick, t);
    card.write(&command(2, &[1.0, 1.0])).unwrap();
    let t = card.wait_tick().unwrap();
    assert_eq!((t.seq, t.missed_ticks), (14, 0));
}

/// Missed periods are silent periods: missing as many ticks as the watchdog allows
/// trips it inside the late call.
#[test]
fn missing_watchdog_many_ticks_trips_the_watchdog() {
    let mut card = card_with(FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 10,
            count: 5,
        }),
        ..FaultPlan::default()
    });
    bring_up(&mut card, PERIOD_NS, 5);
    run(&mut card, 9, 1.0).unwrap();
    let err = run(&mut card, 1, 1.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Watchdog);
    assert_eq!(err.tick(), Some(15));
}

/// Encoder noise is zero-mean with the configured spread (in whole counts), different
/// for different seeds, and identical for the same seed.
#[test]
fn encoder_noise_has_the_configured_spread_and_is_seeded() {
    let sample = |seed: u64| {
        let config = SimCardConfig {
            seed,
            faults: FaultPlan {
                encoder_noise: Some(EncoderNoise { std_counts: 3.0 }),
                ..FaultPlan::default()
            },
            ..SimCardConfig::default()
        };
        let mut card = SimCard::new(Inertia::new(1, 0.01), config).unwrap();
        bring_up(&mut card, PERIOD_NS, 5);
        let mut fb = Feedback::default();
        let mut errors = Vec::new();
        for _ in 0..20_000 {
            card.write(&Command::zero(1)).unwrap();
            card.wait_tick().unwrap();
            card.read(&mut fb).unwrap();
            errors.push(i64::from(fb.raw_counts[0] as i32));
        }
        errors
    };
    let a = sample(1);
    let n = a.len() as f64;
    let mean = a.iter().sum::<i64>() as f64 / n;
    let var = a.iter().map(|e| (*e as f64 - mean).powi(2)).sum::<f64>() / n;
    assert!(mean.abs() < 0.1, "mean {mean}");
    // rounding to whole counts adds 1/12 count^2 of variance
    assert!(
        (var.sqrt() - (9.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.1,
        "std {}",
        var.sqrt()
    );
    assert!(a.iter().all(|e| e.abs() <= 18));
    assert_eq!(a, sample(1));
    assert_ne!(a, sample(2));
}

/// A plant that produces a non-finite angle is caught at the tick it happens: kind
/// Other, a latched fault that cannot be reset.
#[test]
fn diverged_plant_is_a_latched_fault() {
    let mut card = SimCard::new(Inertia::new(1, 0.0), SimCardConfig::default()).unwrap();
    bring_up(&mut card, PERIOD_NS, 5);
    card.write(&command(1, &[0.0])).unwrap();
    // 0 torque / 0 inertia = NaN
    let err = card.wait_tick().unwrap_err();
    assert_eq!(err, SimError::PlantDiverged { axis: 0, tick: 1 });
    assert_eq!(err.kind(), ErrorKind::Other);
    assert_eq!(card.state(), CardState::Faulted);
    assert!(card.reset_fault().is_err());
}
