//! The servo loop's behaviour around a fault and at start-up, seen from the card: a spy
//! wraps the simulated card and logs every call the loop makes.
//!
//! * Safe stop in the tick of detection: after the last `wait_tick`, the loop calls
//!   `safe_state` before anything else and never `write`s again, whether the fault was a
//!   supervisor trip or a card fault; the card ends neither enabled nor running.
//! * Bumpless start: feedback is read before the amplifiers are enabled, the first
//!   command is small, the controller's gains start at their configured initial values.

mod faults_support;

use faults_support::*;
use servolab::backend::SimTruth;
use servolab_control::scheme::CompensatorSpec;
use servolab_hal::{Capabilities, CardConfig, CardState, Command, Feedback, MotionCard, TickInfo};
use servolab_hal_sim::SimCard;
use servolab_loop::LoopEnd;
use servolab_loop::sink::{Sink, TickRecord};
use servolab_loop::truth::{TrueState, TruthProbe};
use servolab_plant::TwoLinkArm;

/// A card call, as logged by [`Spy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Call {
    Configure,
    Enable,
    Start,
    WaitTick { ok: bool },
    Read,
    Write,
    Disable,
    SafeState,
    ResetFault,
}

/// Logs every call, then forwards it to the card inside.
struct Spy<C> {
    inner: C,
    calls: Vec<Call>,
    /// Panic in the `read` of this many'th call (a driver bug), when set.
    panic_at_read: Option<usize>,
    reads: usize,
}

impl<C: MotionCard> MotionCard for Spy<C> {
    type Error = C::Error;
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }
    fn state(&self) -> CardState {
        self.inner.state()
    }
    fn configure(&mut self, config: &CardConfig) -> Result<(), Self::Error> {
        self.calls.push(Call::Configure);
        self.inner.configure(config)
    }
    fn enable(&mut self) -> Result<(), Self::Error> {
        self.calls.push(Call::Enable);
        self.inner.enable()
    }
    fn start(&mut self) -> Result<(), Self::Error> {
        self.calls.push(Call::Start);
        self.inner.start()
    }
    fn wait_tick(&mut self) -> Result<TickInfo, Self::Error> {
        let r = self.inner.wait_tick();
        self.calls.push(Call::WaitTick { ok: r.is_ok() });
        r
    }
    fn read(&mut self, feedback: &mut Feedback) -> Result<(), Self::Error> {
        self.calls.push(Call::Read);
        self.reads += 1;
        if self.panic_at_read == Some(self.reads) {
            panic!("injected driver panic in read #{}", self.reads);
        }
        self.inner.read(feedback)
    }
    fn write(&mut self, command: &Command) -> Result<(), Self::Error> {
        self.calls.push(Call::Write);
        self.inner.write(command)
    }
    fn disable(&mut self) -> Result<(), Self::Error> {
        self.calls.push(Call::Disable);
        self.inner.disable()
    }
    fn safe_state(&mut self) -> Result<(), Self::Error> {
        self.calls.push(Call::SafeState);
        self.inner.safe_state()
    }
    fn reset_fault(&mut self) -> Result<(), Self::Error> {
        self.calls.push(Call::ResetFault);
        self.inner.reset_fault()
    }
}

/// The spied card's truth is the simulated card's inside it.
struct SpyTruth;

impl TruthProbe<Spy<SimCard<TwoLinkArm>>> for SpyTruth {
    fn true_state(&self, card: &Spy<SimCard<TwoLinkArm>>, out: &mut TrueState) -> bool {
        SimTruth.true_state(&card.inner, out)
    }
}

/// Keeps every record.
#[derive(Default)]
struct Keep(Vec<TickRecord>);

impl Sink for Keep {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        self.0.push(*rec);
        Ok(())
    }
}

/// Run a fault config's circle through the spy; returns the loop's end, the call log,
/// the records and the card's final state.
fn spy_run(name: &str) -> (LoopEnd, Vec<Call>, Vec<TickRecord>, CardState) {
    let (cfg, file) = load_fault_config(name);
    let mut rig = CircleRig::new(&cfg, &file);
    let mut card = Spy {
        inner: rig.card,
        calls: Vec::new(),
        panic_at_read: None,
        reads: 0,
    };
    let mut keep = Keep::default();
    let outcome = rig
        .exp
        .run_loop(&mut card, Some(&SpyTruth), &mut keep, None, &|| false);
    assert_eq!(
        outcome.ticks as usize,
        keep.0.len(),
        "{name}: a record per tick"
    );
    let state = card.state();
    (outcome.end, card.calls, keep.0, state)
}

/// After the last `wait_tick` the loop makes the card safe first and never writes.
fn assert_safe_stop(name: &str, kind: &str) {
    let (end, calls, recs, state) = spy_run(name);
    let LoopEnd::Faulted(f) = end else {
        panic!("{name}: did not fault: {end:?}")
    };
    assert_eq!(f.kind, kind, "{name}");
    let last_tick = calls
        .iter()
        .rposition(|c| matches!(c, Call::WaitTick { .. }))
        .unwrap();
    let after = &calls[last_tick + 1..];
    assert!(
        !after.contains(&Call::Write),
        "{name}: write after the fault: {after:?}"
    );
    let first_safe = after
        .iter()
        .position(|c| *c == Call::SafeState)
        .unwrap_or_else(|| panic!("{name}: no safe_state after the fault: {after:?}"));
    assert!(
        after[..first_safe].iter().all(|c| *c == Call::Read),
        "{name}: calls before safe_state: {after:?}"
    );
    assert!(
        !matches!(state, CardState::Enabled | CardState::Running),
        "{name}: card left {state:?}"
    );
    // and every tick before the faulting one was written (the loop was live)
    let ticks_ok = calls
        .iter()
        .filter(|c| **c == Call::WaitTick { ok: true })
        .count();
    let writes = calls.iter().filter(|c| **c == Call::Write).count();
    // one write before the first tick (the zero command), one per tick after
    let faulting_tick_was_ok = calls[last_tick] == (Call::WaitTick { ok: true });
    let expected_writes = 1 + ticks_ok - usize::from(faulting_tick_was_ok);
    if name != "watchdog" {
        assert_eq!(writes, expected_writes, "{name}: writes");
    }
    let last = recs.last().unwrap();
    assert_eq!(
        last.seq, f.tick,
        "{name}: the last record is the faulting tick"
    );
    assert_eq!(last.dac_v, [0.0; 2], "{name}: DAC on the faulting row");
}

/// A supervisor trip (bad encoder sample): safe state in the same tick, no write.
#[test]
fn supervisor_trip_makes_the_card_safe_before_anything_else() {
    assert_safe_stop("encoder-glitch", "encoder_jump");
}

/// A card fault reported by `wait_tick` (drive alarm): safe state at once, no write.
#[test]
fn card_fault_makes_the_card_safe_before_anything_else() {
    assert_safe_stop("amplifier-fault", "amplifier_fault");
}

/// The hung-controller case: the card's watchdog trips, the loop then stops safely.
#[test]
fn watchdog_trip_makes_the_card_safe_before_anything_else() {
    assert_safe_stop("watchdog", "watchdog");
}

/// Bring-up order: the encoders are read (and the controller primed from them) while
/// the amplifiers are still off, a zero command is latched as soon as they are on, and
/// only then does the timer start.
#[test]
fn feedback_is_read_before_the_amplifiers_are_enabled() {
    let (_, calls, _, _) = spy_run("encoder-glitch");
    assert_eq!(
        calls[..6],
        [
            Call::Configure,
            Call::Read,
            Call::Enable,
            Call::Write,
            Call::Start,
            Call::WaitTick { ok: true }
        ]
    );
}

/// Bumpless start on the circle (whose start pose is far from zero, so a controller
/// not primed with the measured position would see a velocity of q0 / T and kick): the
/// command at tick 1 is under 1 % of the torque limit and under 10 % of the largest
/// command of the first second, and the observer's gains at tick 1 are `gamma_init`.
#[test]
fn start_is_bumpless() {
    let (cfg, file) = load_fault_config("encoder-glitch");
    let mut cfg = cfg;
    cfg.card.sim.as_mut().unwrap().faults = Default::default();
    cfg.scenario.duration_s = 1.0;
    let mut rig = CircleRig::new(&cfg, &file);
    let mut keep = Keep::default();
    let out = rig
        .exp
        .run_loop(&mut rig.card, Some(&SimTruth), &mut keep, None, &|| false);
    assert_eq!(out.end, LoopEnd::Completed);
    let first = &keep.0[0];
    assert_eq!(first.seq, 1);
    let Some(CompensatorSpec::Observer(obs)) = &cfg.controller.compensator else {
        panic!("the observer circle")
    };
    for j in 0..2 {
        let limit = cfg.supervisor.torque_limit_nm[j];
        let peak = keep
            .0
            .iter()
            .map(|r| r.torque_cmd_nm[j].abs())
            .fold(0.0, f64::max);
        let t1 = first.torque_cmd_nm[j].abs();
        assert!(
            t1 < 0.01 * limit,
            "joint {j}: {t1} N m at tick 1 (limit {limit})"
        );
        assert!(
            t1 < 0.1 * peak,
            "joint {j}: {t1} N m at tick 1, peak {peak}"
        );
        assert!(
            first.out.vel_est_rad_s[j].abs() < 0.1,
            "joint {j}: velocity kick"
        );
        // the adaptive law has run once, from gamma_init: within one step of it
        for k in 0..3 {
            let g = first.out.gains[j][k];
            let g0 = obs.gamma_init[j][k];
            assert!(
                (g - g0).abs() <= 1e-3 * g0.max(1.0),
                "gain [{j}][{k}] = {g}, init {g0}"
            );
        }
    }
}

/// A panic inside the card driver in the middle of a run, through the runner's seam
/// (`Experiment::run_on`): the run does not unwind past the loop (whose guard makes
/// the card safe, checked in crates/loop's loop_semantics), the run ends `faulted` with kind
/// `internal` and the panic's message, and its folder is written and consistent (a CSV
/// row per tick before the panic, `summary.json` matching the files).
#[test]
fn a_panic_in_the_driver_is_an_internal_fault_with_outputs_written() {
    let (cfg, file) = load_fault_config("ok-added-latency");
    let rig = CircleRig::new(&cfg, &file);
    let card = Spy {
        inner: rig.card,
        calls: Vec::new(),
        panic_at_read: Some(800),
        reads: 0,
    };
    let out = scratch("panic-driver").join("r");
    let opts = servolab::run::RunOptions::new(&out);
    let r = rig
        .exp
        .run_on(card, None, &opts, &|| false)
        .expect("a panicking run still returns its result");
    let s = &r.summary;
    assert_eq!(s.status, "faulted");
    let f = s.fault.as_ref().unwrap();
    assert_eq!(f.kind, "internal");
    assert!(f.message.contains("injected driver panic"), "{}", f.message);
    let on_disk = servolab::run_dir::verify(&out)
        .unwrap()
        .expect("summary.json written");
    assert_eq!(on_disk.status, "faulted");
    let csv = Csv::read(&out);
    assert_eq!(csv.rows.len() as u64, s.loop_stats.ticks);
    assert!(s.loop_stats.ticks > 700 && s.loop_stats.ticks < 800);
}

/// The log records what the card applies: from tick 1500 the hung controller writes
/// nothing, so every row until the watchdog trips shows the command the card holds
/// (tick 1499's), not the one computed and never sent; the tick that trips shows the
/// zeroed outputs. The call log agrees: no `write` after tick 1499.
#[test]
fn a_hung_controller_logs_the_held_command_not_the_unsent_one() {
    let (end, calls, recs, _) = spy_run("watchdog");
    assert!(
        matches!(&end, LoopEnd::Faulted(f) if f.kind == "watchdog"),
        "{end:?}"
    );
    let held = recs.iter().find(|r| r.seq == 1499).unwrap().dac_v;
    assert!(held.iter().any(|v| *v != 0.0), "a non-zero command is held");
    let after: Vec<&TickRecord> = recs.iter().filter(|r| r.seq >= 1500).collect();
    assert!(after.len() >= 5, "{} rows after the hang", after.len());
    let (last, before_trip) = after.split_last().unwrap();
    for r in before_trip {
        assert_eq!(r.dac_v, held, "tick {}", r.seq);
        assert_ne!(r.torque_cmd_nm, [0.0; 2], "the controller still computes");
    }
    assert!(last.fault);
    assert_eq!(last.dac_v, [0.0; 2]);
    let writes = calls.iter().filter(|c| **c == Call::Write).count();
    let ticks_before = recs.iter().filter(|r| r.seq < 1500).count();
    // one zero command at start-up, then one per tick before the hang
    assert_eq!(writes, ticks_before + 1);
}

/// Truth that turns infinite from a given call on (an overflowing model).
struct Overflows {
    from_call: u64,
    calls: std::sync::atomic::AtomicU64,
}

impl TruthProbe<SimCard<TwoLinkArm>> for Overflows {
    fn true_state(&self, card: &SimCard<TwoLinkArm>, out: &mut TrueState) -> bool {
        let ok = SimTruth.true_state(card, out);
        let n = self
            .calls
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            + 1;
        if n >= self.from_call {
            out.friction_nm[0] = f64::NEG_INFINITY;
        }
        ok
    }
}

/// A run whose log holds a non-finite value (here the true friction of an overflowing
/// model) is not "completed": it ends `faulted`, kind `non_finite`, at the first such
/// tick, naming the column and the run's time-series file (whatever its format), with
/// its folder written and consistent.
#[test]
fn a_run_whose_log_holds_non_finite_values_is_a_fault() {
    for format in [
        servolab::config::OutputFormat::Csv,
        servolab::config::OutputFormat::Parquet,
    ] {
        let (mut cfg, file) = load_fault_config("ok-added-latency");
        cfg.card.sim.as_mut().unwrap().faults = Default::default();
        cfg.output.format = format;
        let rig = CircleRig::new(&cfg, &file);
        let truth = Overflows {
            from_call: 500,
            calls: std::sync::atomic::AtomicU64::new(0),
        };
        let out = scratch(&format!("non-finite-{}", format.name())).join("r");
        let r = rig
            .exp
            .run_on(
                rig.card,
                Some(&truth),
                &servolab::run::RunOptions::new(&out),
                &|| false,
            )
            .unwrap();
        let s = &r.summary;
        assert_eq!(s.status, "faulted");
        let f = s.fault.as_ref().unwrap();
        assert_eq!(f.kind, "non_finite");
        assert!(f.message.contains("friction1_true_nm"), "{}", f.message);
        assert!(
            f.message.starts_with(format.file_name()),
            "{format:?}: {}",
            f.message
        );
        assert!(out.join(format.file_name()).is_file(), "{format:?}");
        assert!(f.tick > 0 && f.tick <= 500, "{}", f.tick);
        assert!(servolab::run_dir::verify(&out).unwrap().is_some());
    }
}
