//! Lock-step equivalence: the same commands through the network driver and the board
//! sim, and straight into an identical simulated card, give the same encoder counts
//! every tick.
//!
//! What makes them identical: the board hosts the very `SimCard` model the in-process
//! runs use, advances it exactly one period per write transaction, and passes the
//! command through losslessly. The driver quantises volts with `DacSpec::code_for` to
//! the 12-bit PWM code (the widest the HostMot2 PWM generator has), the board turns
//! the duty cycle back into exactly `code * lsb` volts, and the hosted card, with the
//! same 12-bit DAC, re-quantises that to the same code. The 16-bit counters of the
//! board are unwrapped by `EncoderUnwrapper` into the same continuous count as the
//! direct card's 32-bit counters (the axes move far less than 32768 counts per tick).
//!
//! What cannot be identical: a direct card with the bundled configs' 16-bit DAC. The
//! PWM generator's value register holds at most 12 bits of duty, so the board cannot
//! express the 16 steps between two 12-bit codes; the last test shows the difference.

use std::net::{Ipv4Addr, SocketAddrV4};

use servolab_hal::{
    CardConfig, Command, EncoderUnwrapper, Error as _, ErrorKind, Feedback, MAX_AXES, MotionCard,
    TickInfo,
};
use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
use servolab_hal_sim::SimCard;
use servolab_hm2_board::{BoardConfig, Clock, PlantKind, ServerConfig, SimSetup, spawn};

const PERIOD_NS: u64 = 1_000_000;
const WATCHDOG: u32 = 5;

/// One tick as a run records it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    tick: Result<TickInfo, ErrorKind>,
    counts: [i64; MAX_AXES],
}

/// A deterministic schedule: piecewise-constant voltages changing every 20..=200
/// ticks, short silent stretches (1..=4 ticks without a write, under the watchdog),
/// then silence from tick `stop_at` on (the watchdog trips).
fn schedule(
    axes: usize,
    amplitude_v: f64,
    ticks: usize,
    stop_at: usize,
    seed: u64,
) -> Vec<Option<[f64; MAX_AXES]>> {
    let mut state = seed;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::with_capacity(ticks);
    let mut volts = [0.0; MAX_AXES];
    let mut hold = 0;
    while out.len() < ticks {
        if hold == 0 {
            for v in volts.iter_mut().take(axes) {
                *v = amplitude_v * (2.0 * rnd() - 1.0);
            }
            hold = 20 + (rnd() * 180.0) as usize;
        }
        hold -= 1;
        if out.len() >= stop_at {
            out.push(None);
        } else if rnd() < 0.02 {
            for _ in 0..1 + (rnd() * 4.0) as usize {
                out.push(None);
            }
        } else {
            out.push(Some(volts));
        }
    }
    out.truncate(ticks);
    out
}

fn run<C: MotionCard>(card: &mut C, axes: usize, plan: &[Option<[f64; MAX_AXES]>]) -> Vec<Sample> {
    let caps = card.capabilities();
    let mut cfg = CardConfig::matching(&caps, PERIOD_NS, WATCHDOG);
    cfg.axes = axes;
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.write(&Command::zero(axes)).unwrap();
    card.start().unwrap();
    let mut unwrap = [EncoderUnwrapper::new(caps.encoder_counter_bits); MAX_AXES];
    let mut fb = Feedback::default();
    let mut out = Vec::with_capacity(plan.len());
    for step in plan {
        let tick = card.wait_tick().map_err(|e| e.kind());
        card.read(&mut fb).unwrap();
        let mut counts = [0i64; MAX_AXES];
        for axis in 0..axes {
            counts[axis] = unwrap[axis].update(fb.raw_counts[axis]);
        }
        out.push(Sample { tick, counts });
        if let (Some(v), Ok(_)) = (step, tick) {
            let mut cmd = Command::zero(axes);
            cmd.dac_v[..axes].copy_from_slice(&v[..axes]);
            card.write(&cmd).unwrap();
        }
    }
    card.safe_state().unwrap();
    out
}

fn compare(plant: PlantKind, amplitude_v: f64) -> (Vec<Sample>, Vec<Sample>) {
    let setup = SimSetup::new(plant);
    let axes = match plant {
        PlantKind::Motor => 1,
        PlantKind::Arm => 2,
    };
    let plan = schedule(axes, amplitude_v, 3_000, 2_800, 7);

    let mut direct = setup.build().unwrap();
    let direct_run = run(&mut direct, axes, &plan);

    let server = ServerConfig::new(BoardConfig::new(Clock::LockStep, PERIOD_NS))
        .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
    let board = spawn(server, setup.build().unwrap()).unwrap();
    let mut opts = Hm2EthOptions::new(board.addr());
    opts.pacing = Pacing::LockStep;
    opts.max_axes = Some(axes);
    let mut hm2 = Hm2EthCard::open(opts).unwrap();
    let net_run = run(&mut hm2, axes, &plan);
    drop(hm2);
    let board = board.stop().unwrap();
    assert_eq!(board.stats().rejected_total(), 0, "{}", board.stats());
    (direct_run, net_run)
}

fn assert_identical(direct: &[Sample], net: &[Sample]) {
    assert_eq!(direct.len(), net.len());
    for (k, (d, n)) in direct.iter().zip(net).enumerate() {
        assert_eq!(d, n, "tick {k}: direct {d:?} vs hm2eth {n:?}");
    }
}

/// The two-link arm (LuGre friction, 50:1 drives): identical unwrapped counts, tick
/// info and errors on every one of 3000 ticks, including silent ticks and the
/// watchdog trip at the same tick; and the arm really moved.
#[test]
fn arm_counts_are_identical_every_tick() {
    let (direct, net) = compare(PlantKind::Arm, 3.0);
    assert_identical(&direct, &net);
    let travel: i64 = (0..2)
        .map(|a| {
            direct.iter().map(|s| s.counts[a]).max().unwrap()
                - direct.iter().map(|s| s.counts[a]).min().unwrap()
        })
        .sum();
    assert!(travel > 10_000, "the arm moved {travel} counts");
    let trips = direct
        .iter()
        .filter(|s| s.tick == Err(ErrorKind::Watchdog))
        .count();
    assert!(trips > 0, "the watchdog tripped in both runs");
}

/// The motor: identical on every tick, through many wraps of the board's 16-bit
/// counter (the motor turns more than 2^16 counts).
#[test]
fn motor_counts_are_identical_every_tick_through_counter_wraps() {
    let (direct, net) = compare(PlantKind::Motor, 1.0);
    assert_identical(&direct, &net);
    let max = direct.iter().map(|s| s.counts[0].abs()).max().unwrap();
    assert!(max > 3 * 65_536, "the motor travelled {max} counts");
}

/// The one difference that cannot be removed: a direct card with a 16-bit DAC (as
/// the bundled configs have) receives commands the board's 12-bit PWM cannot
/// express, and its counts differ from the board's.
#[test]
fn a_16_bit_direct_dac_is_not_identical() {
    let setup = SimSetup::new(PlantKind::Motor);
    let plan = schedule(1, 0.5, 1_000, 1_000, 3);
    let mut config = setup.card_config();
    config.dac_bits = 16;
    let motor = servolab_plant::Motor::new(
        servolab_plant::MotorParams::paper(),
        servolab_plant::Disturbance::None,
        1,
    )
    .unwrap();
    let mut direct16 = SimCard::new(motor, config).unwrap();
    let server = ServerConfig::new(BoardConfig::new(Clock::LockStep, PERIOD_NS))
        .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
    let board = spawn(server, setup.build().unwrap()).unwrap();
    let mut opts = Hm2EthOptions::new(board.addr());
    opts.pacing = Pacing::LockStep;
    opts.max_axes = Some(1);
    let mut hm2 = Hm2EthCard::open(opts).unwrap();
    let a = run(&mut direct16, 1, &plan);
    let b = run(&mut hm2, 1, &plan);
    assert!(a.iter().zip(&b).any(|(x, y)| x.counts != y.counts));
}

/// The step hook sees the true plant after every period, in step with the ticks:
/// one call per write transaction, at board time `seq * period`, and the encoder
/// count the driver reads at that tick is the floor of the true motor angle in counts.
#[test]
fn step_hook_gives_the_true_state_of_each_tick() {
    use std::sync::{Arc, Mutex};
    let truth: Arc<Mutex<Vec<(u64, f64)>>> = Arc::new(Mutex::new(Vec::new()));
    let sink = Arc::clone(&truth);
    let hook: servolab_hm2_board::StepHook<servolab_hm2_board::HostedSimCard> =
        Box::new(move |card, t_ns| {
            if let Ok(mut v) = sink.lock() {
                v.push((t_ns, card.plant().motor_angle_rad(0)));
            }
        });
    let server = ServerConfig::new(BoardConfig::new(Clock::LockStep, PERIOD_NS))
        .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
    let setup = SimSetup::new(PlantKind::Motor);
    let board =
        servolab_hm2_board::spawn_with_hook(server, setup.build().unwrap(), Some(hook)).unwrap();
    let mut opts = Hm2EthOptions::new(board.addr());
    opts.pacing = Pacing::LockStep;
    opts.max_axes = Some(1);
    let mut hm2 = Hm2EthCard::open(opts).unwrap();
    let plan = schedule(1, 1.0, 500, 500, 11);
    let samples = run(&mut hm2, 1, &plan);
    drop(hm2);
    drop(board.stop());
    let truth = truth.lock().unwrap();
    assert_eq!(truth.len(), samples.len());
    for (k, (s, (t_ns, angle))) in samples.iter().zip(truth.iter()).enumerate() {
        let seq = s.tick.unwrap().seq;
        assert_eq!(*t_ns, seq * PERIOD_NS, "tick {k}");
        let expect = (angle * 10_000.0 / std::f64::consts::TAU).floor() as i64;
        assert_eq!(s.counts[0], expect, "tick {k}");
    }
}
