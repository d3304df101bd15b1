//! Cost of one servo tick (`write` + `wait_tick` + `read`) through `Hm2EthCard` and
//! the simulated board on loopback, in lock-step, beside the same tick on the
//! in-process `SimCard` the board hosts. The network tick is two UDP round trips'
//! worth of work (one write datagram, one read datagram and its reply) plus the
//! board's register handling, on top of the same plant step.
//!
//! Besides criterion's estimates, prints the p50 and p99 of 20000 timed ticks of each,
//! and their ratio.

use std::hint::black_box;
use std::net::{Ipv4Addr, SocketAddrV4};
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use servolab_hal::{CardConfig, Command, Feedback, MotionCard};
use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
use servolab_hm2_board::{BoardConfig, Clock, PlantKind, ServerConfig, SimSetup, spawn};

const PERIOD_NS: u64 = 1_000_000;

fn running<C: MotionCard>(card: &mut C) {
    let cfg = CardConfig::matching(&card.capabilities(), PERIOD_NS, 1_000);
    card.configure(&cfg).ok();
    card.enable().ok();
    card.start().ok();
}

fn tick<C: MotionCard>(card: &mut C, cmd: &Command, fb: &mut Feedback) {
    card.write(black_box(cmd)).ok();
    card.wait_tick().ok();
    card.read(fb).ok();
}

fn percentiles_ns<C: MotionCard>(card: &mut C, cmd: &Command) -> (u64, u64) {
    let mut fb = Feedback::default();
    for _ in 0..2_000 {
        tick(card, cmd, &mut fb);
    }
    let mut t: Vec<u64> = (0..20_000)
        .map(|_| {
            let start = Instant::now();
            tick(card, cmd, &mut fb);
            start.elapsed().as_nanos() as u64
        })
        .collect();
    t.sort_unstable();
    (t[t.len() / 2], t[t.len() * 99 / 100])
}

fn bench(c: &mut Criterion) {
    let setup = SimSetup::new(PlantKind::Arm);
    let cmd = Command::zero(2);

    let mut sim = setup.build().unwrap();
    running(&mut sim);

    let server = ServerConfig::new(BoardConfig::new(Clock::LockStep, PERIOD_NS))
        .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
    let board = spawn(server, setup.build().unwrap()).unwrap();
    let mut opts = Hm2EthOptions::new(board.addr());
    opts.pacing = Pacing::LockStep;
    opts.max_axes = Some(2);
    let mut hm2 = Hm2EthCard::open(opts).unwrap();
    running(&mut hm2);

    let (sim_p50, sim_p99) = percentiles_ns(&mut sim, &cmd);
    let (net_p50, net_p99) = percentiles_ns(&mut hm2, &cmd);
    println!(
        "per-tick round trip, two-link arm at 1 kHz (20000 ticks):\n  in-process SimCard: p50 {:.2} us, p99 {:.2} us\n  hm2eth + board sim on loopback (lock-step): p50 {:.2} us, p99 {:.2} us\n  ratio: p50 {:.1}x, p99 {:.1}x; budget used at 1 kHz: p99 {:.1} % of the period",
        sim_p50 as f64 / 1e3,
        sim_p99 as f64 / 1e3,
        net_p50 as f64 / 1e3,
        net_p99 as f64 / 1e3,
        net_p50 as f64 / sim_p50.max(1) as f64,
        net_p99 as f64 / sim_p99.max(1) as f64,
        net_p99 as f64 / PERIOD_NS as f64 * 100.0,
    );

    let mut group = c.benchmark_group("roundtrip");
    let mut fb = Feedback::default();
    group.bench_function("sim_card_tick_arm_1ms", |b| {
        b.iter(|| tick(&mut sim, &cmd, &mut fb))
    });
    group.bench_function("hm2eth_loopback_tick_arm_1ms", |b| {
        b.iter(|| tick(&mut hm2, &cmd, &mut fb))
    });
    group.finish();
    drop(hm2);
    drop(board);
}

criterion_group!(benches, bench);
criterion_main!(benches);
