//! The servo loop allocates nothing per tick after start-up.
//!
//! A counting global allocator (per thread, so the test harness's other threads do not
//! count) wraps the system one. The loop runs through `servo_loop::run_loop` exactly as
//! `servolab run` builds it (simulated card, controller, supervisor, the real
//! `RunRecorder` writing `timeseries.csv` and keeping the plot series), with a recorder
//! wrapper that reads the counter at every tick: every allocation between the first
//! tick's record and the last one belongs to a tick.
//!
//! The workspace denies `unsafe_code`; a `GlobalAlloc` impl is `unsafe impl` by
//! definition (the allocator contract cannot be checked by the compiler), so this one
//! test binary allows it. The impl only counts and forwards to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fs::File;
use std::path::PathBuf;

use servolab::build;
use servolab::bundled;
use servolab::config::Config;
use servolab::controller::{AXES, ServoController};
use servolab::faults::sim_card_config;
use servolab::record::{Layout as CsvLayout, RunRecorder};
use servolab::reference::{CircleTrajectory, VelocitySetpoint};
use servolab::servo_loop::{
    LoopEnd, LoopPlan, Recorder, ReferenceSource, TickRecord, TruthProbe, run_loop,
};
use servolab::supervisor::Supervisor;
use servolab::validate::validate;
use servolab_hal::{CardConfig, DacSpec, MAX_AXES, MotionCard};
use servolab_hal_sim::SimCard;
use servolab_plant::{Motor, TwoLinkArm};

thread_local! {
    /// Allocation calls (alloc, alloc_zeroed, realloc) made by this thread.
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

struct CountingAlloc;

fn count_one() {
    // `try_with`: never panic inside the allocator (e.g. during thread teardown).
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged, so
// the `GlobalAlloc` contract holds exactly as it does for `System`; counting touches a
// const-initialised thread-local `Cell` (no allocation, no destructor).
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged (see the impl's note).
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn allocs() -> u64 {
    ALLOCS.with(Cell::get)
}

/// Wraps the run's recorder and counts the allocations made between consecutive ticks.
struct CountingRecorder {
    inner: RunRecorder,
    last: Option<u64>,
    ticks: u64,
    /// Allocations in ticks after the first.
    total: u64,
    /// The worst single tick and its sequence number.
    worst: (u64, u64),
}

impl Recorder for CountingRecorder {
    fn record(&mut self, rec: &TickRecord) -> std::io::Result<()> {
        let r = self.inner.record(rec);
        let now = allocs();
        if let Some(last) = self.last {
            let n = now - last;
            self.total += n;
            if n > self.worst.0 {
                self.worst = (n, rec.seq);
            }
        }
        self.ticks += 1;
        self.last = Some(now);
        r
    }
}

fn tmp_csv(name: &str) -> (PathBuf, File) {
    let dir = std::env::temp_dir().join(format!("servolab-alloc-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("timeseries.csv");
    let f = File::create(&path).unwrap();
    (dir, f)
}

fn card_config(cfg: &Config, axes: usize) -> CardConfig {
    let c = &cfg.card;
    let mut cpr = [0u32; MAX_AXES];
    for v in cpr.iter_mut().take(axes) {
        *v = c.counts_per_rev;
    }
    CardConfig {
        axes,
        period_ns: (1e9 / cfg.scenario.rate_hz).round() as u64,
        counts_per_rev: cpr,
        dac: DacSpec {
            bits: c.dac_bits,
            range_v: c.dac_range_v,
        },
        watchdog_ticks: c.watchdog_ticks,
    }
}

fn kt(cfg: &Config) -> [f64; MAX_AXES] {
    let mut kt = [1.0; MAX_AXES];
    for (k, v) in cfg
        .card
        .torque_constant_nm_per_v
        .iter()
        .enumerate()
        .take(MAX_AXES)
    {
        kt[k] = *v;
    }
    kt
}

fn plan(cfg: &Config, ticks: u64, period_s: f64, axes: usize, gear: [f64; 2]) -> LoopPlan {
    let cpr = f64::from(cfg.card.counts_per_rev);
    let mut rad_per_count = [0.0; AXES];
    let mut volts_per_nm = [0.0; AXES];
    for a in 0..axes {
        rad_per_count[a] = std::f64::consts::TAU / (cpr * gear[a]);
        volts_per_nm[a] = 1.0 / (gear[a] * cfg.card.torque_constant_nm_per_v[a]);
    }
    LoopPlan {
        card: card_config(cfg, axes),
        counter_bits: cfg.card.encoder_counter_bits,
        ticks,
        period_s,
        axes,
        rad_per_count,
        volts_per_nm,
        check_following: axes == 2,
        metrics_start_s: cfg.scenario.metrics_start_s,
        stop_writing_at_tick: None,
        max_missed_ticks: cfg.supervisor.max_missed_ticks,
    }
}

/// Run the loop with a counting recorder (CSV + plot series + gains) and return it.
#[allow(clippy::too_many_arguments)]
fn counted_run<C, K>(
    name: &str,
    cfg: &Config,
    mut card: C,
    mut ctrl: K,
    reference: ReferenceSource,
    plan: LoopPlan,
    layout: CsvLayout,
) -> CountingRecorder
where
    C: MotionCard + TruthProbe,
    K: ServoController,
{
    let (dir, csv) = tmp_csv(name);
    let inner = RunRecorder::new(layout, Some(csv), plan.ticks, true, true).unwrap();
    let mut rec = CountingRecorder {
        inner,
        last: None,
        ticks: 0,
        total: 0,
        worst: (0, 0),
    };
    let mut sup = Supervisor::new(&cfg.supervisor, plan.axes);
    let out = run_loop(
        &mut card,
        &mut ctrl,
        &reference,
        &mut sup,
        &plan,
        &mut rec,
        None,
        &|| false,
    );
    rec.inner.finish().unwrap();
    let _ = std::fs::remove_dir_all(dir);
    assert_eq!(out.end, LoopEnd::Completed, "{name}");
    assert_eq!(rec.ticks, plan.ticks);
    rec
}

/// The default experiment (circle, cascade + LuGre feed-forward + the adaptive
/// observer, arm with LuGre friction on the simulated card), 10 000 ticks recorded to
/// CSV and the plot series: no tick after the first allocates.
#[test]
fn circle_loop_allocates_nothing_per_tick() {
    let (cfg, file) = bundled::default_config();
    let d = validate(&cfg, &file).unwrap();
    assert_eq!(d.ticks, 10_000, "the default run is 10 000 ticks");
    let ci = cfg.circle.as_ref().unwrap();
    let seed = cfg.scenario.seed;
    let arm = build::true_arm(&ci.arm);
    let traj = CircleTrajectory::new(arm, &ci.path);
    let start = traj.at(0.0).unwrap();
    let mut plant = TwoLinkArm::new(
        arm,
        [
            build::disturbance(&ci.disturbance[0], seed),
            build::disturbance(&ci.disturbance[1], seed.wrapping_add(1)),
        ],
        ci.arm.substeps,
    )
    .unwrap();
    plant.set_state(start.q_rad, [0.0; 2]);
    let limit = [
        cfg.supervisor.torque_limit_nm[0],
        cfg.supervisor.torque_limit_nm[1],
    ];
    let ctrl = build::arm_controller(ci, start.q_rad, limit, d.period_s).unwrap();
    assert_eq!(
        ctrl.label(),
        "pi+friction+proposed",
        "the default circle runs the proposed observer"
    );
    let card = SimCard::new(plant, sim_card_config(&cfg.card, kt(&cfg), seed)).unwrap();
    let plan = plan(&cfg, d.ticks, d.period_s, 2, ci.arm.gear_ratio);
    let rec = counted_run(
        "circle",
        &cfg,
        card,
        ctrl,
        ReferenceSource::Circle(Box::new(traj)),
        plan,
        CsvLayout::Circle,
    );
    assert!(rec.inner.rows == 10_000);
    assert_eq!(
        rec.total, 0,
        "{} allocations over 9 999 ticks; worst tick {} with {}",
        rec.total, rec.worst.1, rec.worst.0
    );
}

/// The motor experiment (PI + the adaptive observer, 100 kHz): 10 000 ticks recorded,
/// no tick after the first allocates.
#[test]
fn motor_loop_allocates_nothing_per_tick() {
    let name = "motor-pi-proposed-80hz";
    let cfg = bundled::load(name).unwrap().unwrap();
    let d = validate(&cfg, &bundled::label(name)).unwrap();
    let m = cfg.motor.as_ref().unwrap();
    let seed = cfg.scenario.seed;
    let plant = Motor::new(
        build::motor_params(&m.plant),
        build::disturbance(&m.disturbance, seed),
        m.plant.substeps,
    )
    .unwrap();
    let ctrl = build::motor_controller(m, cfg.supervisor.torque_limit_nm[0], d.period_s).unwrap();
    assert_eq!(ctrl.label(), "pi+proposed");
    let card = SimCard::new(plant, sim_card_config(&cfg.card, kt(&cfg), seed)).unwrap();
    let reference = ReferenceSource::Velocity(VelocitySetpoint {
        velocity_rad_s: m.velocity_setpoint_rad_s,
        ramp_s: m.setpoint_ramp_s,
    });
    let ticks = 10_000;
    let plan = plan(&cfg, ticks, d.period_s, 1, [1.0; 2]);
    let rec = counted_run("motor", &cfg, card, ctrl, reference, plan, CsvLayout::Motor);
    assert_eq!(
        rec.total, 0,
        "{} allocations over 9 999 ticks; worst tick {} with {}",
        rec.total, rec.worst.1, rec.worst.0
    );
}

/// The counter works: the test would see an allocating tick (guards against a counter
/// that silently reads 0).
#[test]
fn the_counter_sees_allocations() {
    let before = allocs();
    let v: Vec<u64> = std::hint::black_box((0..100).collect());
    assert!(allocs() > before);
    drop(v);
}
