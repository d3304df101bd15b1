//! Driver conformance kit: the contract of [`MotionCard`] as executable checks.
//!
//! Any backend runs the same checks: the simulated card in the workspace tests, a real
//! card on the bench. Each check takes a freshly opened, unconfigured card, exercises
//! one part of the contract through the trait only, leaves the card in its safe state
//! (`drop_safe_state` drops it instead), and returns an [`Outcome`]. [`run_all`] runs every check, each on a new card from
//! the `make` closure, and collects a [`ConformanceReport`], in which each result is
//! keyed by its [`CheckId`].
//!
//! What is checked (in run order; the names are [`CheckResult::name`]):
//! * `capabilities`: the capabilities are self-consistent and the given config fits them.
//! * `configure_rejects_mismatch`: a config that does not fit (axes, period, counts per
//!   rev, DAC, watchdog) is refused with [`ErrorKind::Config`] and changes nothing.
//! * `lifecycle_order`: every out-of-order transition is refused with
//!   [`ErrorKind::InvalidState`] and leaves the state unchanged.
//! * `write_refused_when_not_enabled`: `write` outside Enabled/Running is refused with
//!   [`ErrorKind::NotEnabled`], and a refused write does not feed the watchdog.
//! * `invalid_command_refused`: wrong axis count and non-finite values are refused with
//!   [`ErrorKind::InvalidCommand`].
//! * `safe_state_idempotent`: `safe_state` succeeds twice in a row from every state
//!   (including Faulted) and lands in the documented state.
//! * `watchdog`: a loop that writes every tick never trips; after the last write, ticks
//!   `1..=N` succeed and tick `N+1` returns [`ErrorKind::Watchdog`], which stays latched
//!   until `reset_fault`.
//! * `tick_sequence`: `seq` starts at 1 after `start`, advances by `1 + missed_ticks`,
//!   timestamps increase, the nominal period is the configured one, and `read` reports
//!   the tick just returned.
//! * `counter_wrap`: with a [`MotionProvider`] moving the axes, the raw counters stay in
//!   range and, unwrapped by [`EncoderUnwrapper`], are continuous across the wrap.
//!   Skipped without a provider.
//! * `timeout_retryable`: a provoked `Timeout` from `wait_tick` latches nothing, the card
//!   stays Running, and the next tick comes with `seq` advanced by `1 + missed_ticks`.
//! * `communication_error`: a provoked communication failure is returned with kind
//!   [`ErrorKind::Communication`] by the call that hit it, and `safe_state` still
//!   succeeds afterwards and leaves the outputs off.
//! * `drop_safe_state`: a card dropped while Running leaves the device's outputs at zero
//!   and its amplifiers off.
//!
//! The last three need a bench that can provoke and observe what the trait cannot:
//! [`FaultHooks`], passed through [`run_all_with`]. Without hooks (or when a hook
//! declines) they are reported as skipped, so a driver never has to implement them.
//!
//! # Inconclusive results
//! The watchdog checks count ticks exactly. If the card reports missed ticks where a
//! check counts them (`missed_ticks > 0`: the host came late, as a wall-clock card on a
//! non-real-time host sometimes does; missed periods are silent for the watchdog), the
//! attempt proves nothing either way. [`run_all`] then runs the check again on a fresh
//! card, up to [`INCONCLUSIVE_ATTEMPTS`] times in all, and reports it as
//! [`Outcome::Skipped`] with the reason if every attempt was inconclusive; it is never
//! failed for it. A `check_*` function called directly makes one attempt and reports
//! an inconclusive one as skipped.
//!
//! # Example (any backend)
//! ```
//! # use servolab_hal::*;
//! # use servolab_hal::conformance::*;
//! fn bench_check<C: MotionCard>(open: impl FnMut() -> C, cfg: &CardConfig) {
//!     let report = run_all(open, cfg);
//!     println!("{report}");
//!     assert!(report.all_passed(), "{report}");
//! }
//! ```
//!
//! # Running against hardware
//! `make` must hand out a card that is opened and unconfigured (close and reopen the
//! device, or call `safe_state` and drop the old handle first). The checks switch the
//! amplifiers on but write only zero volts, except `counter_wrap`, which writes what
//! the [`MotionProvider`] asks: on a rig use a provider that closes a slow velocity
//! loop on the feedback, with the axes free to turn, or pass no provider (the check is
//! then reported as skipped); and `drop_safe_state`, which latches 1 % of full scale
//! just before it drops the card (a card whose `Drop` is right zeroes it at once).
//! See `docs/drivers.md`.

use crate::{
    CardConfig, CardState, Command, EncoderUnwrapper, Error, ErrorKind, Feedback, MAX_AXES,
    MotionCard, TickInfo,
};
use core::fmt;

/// Identifies one check of the kit (see the [module docs](self) for what each checks).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CheckId {
    /// [`check_capabilities`].
    Capabilities,
    /// [`check_configure_rejects_mismatch`].
    ConfigureRejectsMismatch,
    /// [`check_lifecycle_order`].
    LifecycleOrder,
    /// [`check_write_refused_when_not_enabled`].
    WriteRefusedWhenNotEnabled,
    /// [`check_invalid_command_refused`].
    InvalidCommandRefused,
    /// [`check_safe_state_idempotent`].
    SafeStateIdempotent,
    /// [`check_watchdog`].
    Watchdog,
    /// [`check_tick_sequence`].
    TickSequence,
    /// [`check_counter_wrap`].
    CounterWrap,
    /// [`check_timeout_retryable`].
    TimeoutRetryable,
    /// [`check_communication_error`].
    CommunicationError,
    /// [`check_drop_safe_state`].
    DropSafeState,
}

/// How many checks [`run_all`] runs (the length of every [`ConformanceReport`]).
pub const CHECK_COUNT: usize = 12;

/// How many times [`run_all`] runs a check whose result was inconclusive (the card
/// missed ticks where the check counts them exactly), each time on a fresh card, before
/// it reports the check as skipped.
pub const INCONCLUSIVE_ATTEMPTS: u32 = 3;

/// One check run on a card the runner made for it, with what the caller supplied.
type RunCheck<C> = fn(C, &CardConfig, &mut RunOptions<'_, C>) -> Verdict;

/// A row of the kit's table.
struct Row<C> {
    id: CheckId,
    name: &'static str,
    run: RunCheck<C>,
}

/// The kit: every check with its id and stable name, in run order.
fn table<C: MotionCard>() -> [Row<C>; CHECK_COUNT] {
    [
        Row {
            id: CheckId::Capabilities,
            name: "capabilities",
            run: |mut card, cfg, _| capabilities(&mut card, cfg),
        },
        Row {
            id: CheckId::ConfigureRejectsMismatch,
            name: "configure_rejects_mismatch",
            run: |mut card, cfg, _| configure_rejects_mismatch(&mut card, cfg),
        },
        Row {
            id: CheckId::LifecycleOrder,
            name: "lifecycle_order",
            run: |mut card, cfg, _| lifecycle_order(&mut card, cfg),
        },
        Row {
            id: CheckId::WriteRefusedWhenNotEnabled,
            name: "write_refused_when_not_enabled",
            run: |mut card, cfg, _| write_refused_when_not_enabled(&mut card, cfg),
        },
        Row {
            id: CheckId::InvalidCommandRefused,
            name: "invalid_command_refused",
            run: |mut card, cfg, _| invalid_command_refused(&mut card, cfg),
        },
        Row {
            id: CheckId::SafeStateIdempotent,
            name: "safe_state_idempotent",
            run: |mut card, cfg, _| safe_state_idempotent(&mut card, cfg),
        },
        Row {
            id: CheckId::Watchdog,
            name: "watchdog",
            run: |mut card, cfg, _| watchdog(&mut card, cfg),
        },
        Row {
            id: CheckId::TickSequence,
            name: "tick_sequence",
            run: |mut card, cfg, _| tick_sequence(&mut card, cfg),
        },
        Row {
            id: CheckId::CounterWrap,
            name: "counter_wrap",
            run: |mut card, cfg, opts| counter_wrap(&mut card, cfg, opts.motion.as_deref_mut()),
        },
        Row {
            id: CheckId::TimeoutRetryable,
            name: "timeout_retryable",
            run: |mut card, cfg, opts| timeout_retryable(&mut card, cfg, opts.hooks.as_deref_mut()),
        },
        Row {
            id: CheckId::CommunicationError,
            name: "communication_error",
            run: |mut card, cfg, opts| {
                communication_error(&mut card, cfg, opts.hooks.as_deref_mut())
            },
        },
        Row {
            id: CheckId::DropSafeState,
            name: "drop_safe_state",
            run: |card, cfg, opts| drop_safe_state(card, cfg, opts.hooks.as_deref_mut()),
        },
    ]
}

/// Result of one check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The backend met this part of the contract.
    Passed,
    /// The check could not run (the reason says why, e.g. no motion provider).
    Skipped(String),
    /// The backend broke the contract; the message says where.
    Failed(String),
}

impl Outcome {
    /// True for [`Outcome::Failed`].
    pub fn is_failed(&self) -> bool {
        matches!(self, Outcome::Failed(_))
    }
}

/// One check and its outcome.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckResult {
    /// Which check.
    pub id: CheckId,
    /// The check's stable name, e.g. `"watchdog"` (what the report prints).
    pub name: &'static str,
    /// What happened.
    pub outcome: Outcome,
}

/// All outcomes of a conformance run.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ConformanceReport {
    /// One entry per check, in run order.
    pub results: Vec<CheckResult>,
}

impl ConformanceReport {
    /// True when no check failed (skipped checks are allowed).
    pub fn all_passed(&self) -> bool {
        !self.results.iter().any(|r| r.outcome.is_failed())
    }

    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &CheckResult> {
        self.results.iter().filter(|r| r.outcome.is_failed())
    }

    /// The outcome of check `id`, if it ran.
    pub fn outcome(&self, id: CheckId) -> Option<&Outcome> {
        self.results.iter().find(|r| r.id == id).map(|r| &r.outcome)
    }

    /// The outcome of the check whose [`CheckResult::name`] is `name`, if it ran.
    pub fn outcome_named(&self, name: &str) -> Option<&Outcome> {
        self.results
            .iter()
            .find(|r| r.name == name)
            .map(|r| &r.outcome)
    }
}

impl fmt::Display for ConformanceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in &self.results {
            match &r.outcome {
                Outcome::Passed => writeln!(f, "PASS {}", r.name)?,
                Outcome::Skipped(why) => writeln!(f, "SKIP {}: {why}", r.name)?,
                Outcome::Failed(why) => writeln!(f, "FAIL {}: {why}", r.name)?,
            }
        }
        Ok(())
    }
}

/// Moves the axes for the `counter_wrap` check.
///
/// Called once per tick, after `read`, to fill the command for the next tick. On a sim
/// a constant voltage ([`ConstantVoltage`]) is enough; on a rig implement a slow,
/// bounded motion (e.g. a velocity loop on the feedback).
pub trait MotionProvider {
    /// How many ticks to run.
    fn ticks(&self) -> u64;

    /// Whether `axis` is meant to travel more than one full counter range during the
    /// run (the check requires it of these axes, and continuity of all axes).
    fn moves_axis(&self, axis: usize) -> bool;

    /// The largest change of a counter in one tick the motion can cause, counts. Must be
    /// below half the counter range, or the wrap is ambiguous.
    fn max_counts_per_tick(&self) -> u64;

    /// Fill `command` (its `axes` already set to the configured axis count) for the next
    /// tick, given the tick just returned and the feedback read at it.
    fn command(&mut self, tick: &TickInfo, feedback: &Feedback, command: &mut Command);
}

/// A [`MotionProvider`] that holds a constant DAC voltage per axis. For simulated cards
/// only: on a free inertia a constant torque accelerates without bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantVoltage {
    /// DAC voltage per axis, volts; axes with non-zero voltage must wrap.
    pub dac_v: [f64; MAX_AXES],
    /// Ticks to run.
    pub ticks: u64,
    /// Upper bound on the counts an axis moves per tick during the run.
    pub max_counts_per_tick: u64,
}

impl MotionProvider for ConstantVoltage {
    fn ticks(&self) -> u64 {
        self.ticks
    }

    fn moves_axis(&self, axis: usize) -> bool {
        self.dac_v.get(axis).is_some_and(|v| *v != 0.0)
    }

    fn max_counts_per_tick(&self) -> u64 {
        self.max_counts_per_tick
    }

    fn command(&mut self, _tick: &TickInfo, _feedback: &Feedback, command: &mut Command) {
        let n = command.axes.min(MAX_AXES);
        command.dac_v[..n].copy_from_slice(&self.dac_v[..n]);
    }
}

/// Hooks a test bench may implement so the kit can provoke what it cannot provoke
/// through the trait (a timeout, a communication error) and observe what the trait
/// cannot show (the device's outputs once the driver handle is gone).
///
/// Every method has a default that declines, and a check whose hook declines is
/// reported as skipped: a driver needs none of this to pass the kit, and a bench
/// implements what it can. `C` is the card type the kit runs, so a hook may reach
/// into a test wrapper around the driver.
pub trait FaultHooks<C: ?Sized> {
    /// Arrange for the next `wait_tick` of `card` (Running) to time out: no tick within
    /// the card's bound, as when an interrupt or a cyclic frame is lost. The tick after
    /// it must come normally (time that passed meanwhile is reported as missed ticks).
    /// Return false if you cannot; `timeout_retryable` is then skipped.
    fn provoke_timeout(&mut self, _card: &mut C) -> bool {
        false
    }

    /// Arrange for the next `wait_tick` of `card` (Running) to hit one transient
    /// communication failure (a lost or corrupt frame, a bus error); the link works
    /// again afterwards. Return false if you cannot; `communication_error` is then
    /// skipped.
    fn provoke_communication_error(&mut self, _card: &mut C) -> bool {
        false
    }

    /// Get ready to observe the outputs of the device behind `card`, in a way that
    /// keeps working after the kit drops `card` (a handle on the amplifier-enable
    /// lines, on the simulated device behind a driver handle, ...). Return false if
    /// you cannot; `drop_safe_state` is then skipped.
    fn watch_outputs(&mut self, _card: &mut C) -> bool {
        false
    }

    /// Through what [`FaultHooks::watch_outputs`] set up: `Some(true)` if every DAC
    /// output of the device is zero and every amplifier disabled, `Some(false)` if not,
    /// `None` if you cannot tell.
    fn outputs_safe(&mut self) -> Option<bool> {
        None
    }
}

/// What a bench may supply to [`run_all_with`] besides the cards; both are optional.
pub struct RunOptions<'a, C> {
    /// Moves the axes for `counter_wrap` (skipped without one).
    pub motion: Option<&'a mut dyn MotionProvider>,
    /// Provokes and observes for `timeout_retryable`, `communication_error` and
    /// `drop_safe_state` (each skipped without them).
    pub hooks: Option<&'a mut dyn FaultHooks<C>>,
}

impl<'a, C> RunOptions<'a, C> {
    /// Neither motion nor hooks: what [`run_all`] uses.
    pub fn new() -> Self {
        RunOptions {
            motion: None,
            hooks: None,
        }
    }

    /// With `motion` driving `counter_wrap`.
    pub fn motion(mut self, motion: &'a mut dyn MotionProvider) -> Self {
        self.motion = Some(motion);
        self
    }

    /// With `hooks` for the checks that need them.
    pub fn hooks(mut self, hooks: &'a mut dyn FaultHooks<C>) -> Self {
        self.hooks = Some(hooks);
        self
    }
}

impl<C> Default for RunOptions<'_, C> {
    fn default() -> Self {
        RunOptions::new()
    }
}

/// Runs every check, each on a fresh card from `make`, with `cfg` as the valid
/// configuration; `counter_wrap` and the checks that need [`FaultHooks`] are reported
/// as skipped.
pub fn run_all<C: MotionCard>(make: impl FnMut() -> C, cfg: &CardConfig) -> ConformanceReport {
    run_all_with(make, cfg, RunOptions::new())
}

/// Runs every check, `counter_wrap` driven by `motion` (the checks that need
/// [`FaultHooks`] are reported as skipped).
pub fn run_all_with_motion<C: MotionCard>(
    make: impl FnMut() -> C,
    cfg: &CardConfig,
    motion: &mut dyn MotionProvider,
) -> ConformanceReport {
    run_all_with(make, cfg, RunOptions::new().motion(motion))
}

/// Runs every check with what `options` supplies: each on a fresh card from `make`,
/// an inconclusive one again up to [`INCONCLUSIVE_ATTEMPTS`] times.
pub fn run_all_with<C: MotionCard>(
    mut make: impl FnMut() -> C,
    cfg: &CardConfig,
    mut options: RunOptions<'_, C>,
) -> ConformanceReport {
    let mut results = Vec::with_capacity(CHECK_COUNT);
    for row in table::<C>() {
        let mut attempt = 1;
        let outcome = loop {
            match (row.run)(make(), cfg, &mut options) {
                Verdict::Done(outcome) => break outcome,
                Verdict::Inconclusive(_) if attempt < INCONCLUSIVE_ATTEMPTS => attempt += 1,
                Verdict::Inconclusive(why) => {
                    break Outcome::Skipped(format!(
                        "inconclusive in {attempt} attempts, the card missing ticks each time (last: {why})"
                    ));
                }
            }
        };
        results.push(CheckResult {
            id: row.id,
            name: row.name,
            outcome,
        });
    }
    ConformanceReport { results }
}

// ---------------------------------------------------------------------------------
// helpers: each returns Err(Stop) when the check cannot go on

/// Why a check body stopped early.
enum Stop {
    /// A contract violation, with where.
    Fail(String),
    /// The result would not mean anything: the card reported missed ticks (the host was
    /// late) where the check counts ticks exactly. Retried, then reported as skipped.
    Inconclusive(String),
    /// The check cannot run on this card or bench (e.g. no motion provider), and why.
    Skip(String),
}

fn fail(message: String) -> Stop {
    Stop::Fail(message)
}

type Check = Result<(), Stop>;

/// What one attempt at a check concluded.
enum Verdict {
    Done(Outcome),
    Inconclusive(String),
}

impl From<Verdict> for Outcome {
    /// A single attempt (a `check_*` function called directly) cannot be retried: an
    /// inconclusive result is reported as skipped, with the reason.
    fn from(verdict: Verdict) -> Outcome {
        match verdict {
            Verdict::Done(outcome) => outcome,
            Verdict::Inconclusive(why) => Outcome::Skipped(format!("inconclusive: {why}")),
        }
    }
}

fn describe<E: Error>(e: &E) -> String {
    format!("{} ({e})", e.kind())
}

fn ok<T, E: Error>(res: Result<T, E>, what: &str) -> Result<T, Stop> {
    res.map_err(|e| fail(format!("{what}: expected Ok, got Err({})", describe(&e))))
}

/// `wait_tick()` where the check expects a tick. A `Watchdog` error right after the
/// card missed ticks is inconclusive, not a failure: missed periods count as silent, so
/// a host that was late long enough trips the watchdog of a loop that writes every tick.
fn tick<C: MotionCard>(card: &mut C, what: &str) -> Result<TickInfo, Stop> {
    match card.wait_tick() {
        Ok(t) => Ok(t),
        Err(e) => {
            if e.kind() == ErrorKind::Watchdog
                && let Some(t) = missed_at_last_tick(card)
            {
                return Err(Stop::Inconclusive(format!(
                    "{what}: the watchdog tripped at seq {} just after the card missed {} ticks",
                    t.seq, t.missed_ticks
                )));
            }
            Err(fail(format!(
                "{what}: expected Ok, got Err({})",
                describe(&e)
            )))
        }
    }
}

/// The last tick as `read` reports it, if the card missed ticks just before it.
fn missed_at_last_tick<C: MotionCard>(card: &mut C) -> Option<TickInfo> {
    let mut fb = Feedback::default();
    let read = card.read(&mut fb).is_ok();
    (read && fb.tick.missed_ticks > 0).then_some(fb.tick)
}

/// An attempt made inconclusive by missed ticks on tick `t`.
fn missed(t: &TickInfo, during: &str) -> Stop {
    Stop::Inconclusive(format!(
        "seq {} came {} ticks late {during}",
        t.seq, t.missed_ticks
    ))
}

fn refused<T: fmt::Debug, E: Error>(res: Result<T, E>, kind: ErrorKind, what: &str) -> Check {
    match res {
        Err(e) if e.kind() == kind => {
            if e.to_string().is_empty() {
                Err(fail(format!(
                    "{what}: error of kind {kind} has an empty message"
                )))
            } else {
                Ok(())
            }
        }
        Err(e) => Err(fail(format!(
            "{what}: expected Err({kind}), got Err({})",
            describe(&e)
        ))),
        Ok(v) => Err(fail(format!("{what}: expected Err({kind}), got Ok({v:?})"))),
    }
}

fn in_state<C: MotionCard>(card: &C, state: CardState, what: &str) -> Check {
    let got = card.state();
    if got == state {
        Ok(())
    } else {
        Err(fail(format!(
            "{what}: expected state {state:?}, got {got:?}"
        )))
    }
}

fn zero_command(cfg: &CardConfig) -> Command {
    Command::zero(cfg.axes)
}

/// A small non-zero command (1 % of full scale): what a refused write must not apply.
fn small_command(cfg: &CardConfig) -> Command {
    let mut c = Command::zero(cfg.axes);
    for v in c.dac_v.iter_mut().take(cfg.axes) {
        *v = 0.01 * cfg.dac.range_v;
    }
    c
}

/// Configure, enable, write zero, start.
fn bring_up<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Check {
    ok(card.configure(cfg), "configure(valid config)")?;
    ok(card.enable(), "enable() from Configured")?;
    ok(card.write(&zero_command(cfg)), "write(zero) in Enabled")?;
    ok(card.start(), "start() from Enabled")?;
    in_state(card, CardState::Running, "after start()")
}

/// Runs the check body, then always puts the card in its safe state (a failing final
/// `safe_state` fails the check, whatever the body concluded).
fn finish<C: MotionCard>(card: &mut C, body: Check) -> Verdict {
    let safe = card.safe_state();
    match (body, safe) {
        (Err(Stop::Fail(msg)), _) => Verdict::Done(Outcome::Failed(msg)),
        (_, Err(e)) => Verdict::Done(Outcome::Failed(format!(
            "final safe_state(): expected Ok, got Err({})",
            describe(&e)
        ))),
        (Err(Stop::Inconclusive(why)), Ok(())) => Verdict::Inconclusive(why),
        (Err(Stop::Skip(why)), Ok(())) => Verdict::Done(Outcome::Skipped(why)),
        (Ok(()), Ok(())) => Verdict::Done(Outcome::Passed),
    }
}

// ---------------------------------------------------------------------------------
// the checks

/// Capabilities are self-consistent, the card starts Unconfigured, `cfg` fits the
/// capabilities, and configuring does not change them.
pub fn check_capabilities<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    capabilities(card, cfg).into()
}

fn capabilities<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let caps = card.capabilities();
        in_state(card, CardState::Unconfigured, "freshly opened card")?;
        if caps.axes == 0 || caps.axes > MAX_AXES {
            return Err(fail(format!(
                "capabilities.axes = {} not in 1..={MAX_AXES}",
                caps.axes
            )));
        }
        if !(1..=32).contains(&caps.encoder_counter_bits) {
            return Err(fail(format!(
                "capabilities.encoder_counter_bits = {} not in 1..=32",
                caps.encoder_counter_bits
            )));
        }
        if !caps.dac.is_valid() {
            return Err(fail(format!(
                "capabilities.dac = {:?} is not valid",
                caps.dac
            )));
        }
        if caps.min_period_ns == 0 || caps.min_period_ns > caps.max_period_ns {
            return Err(fail(format!(
                "capabilities period range {}..={} ns is empty or starts at 0",
                caps.min_period_ns, caps.max_period_ns
            )));
        }
        if caps.max_watchdog_ticks == 0 {
            return Err(fail("capabilities.max_watchdog_ticks = 0".into()));
        }
        if let Some(axis) = caps.counts_per_rev[..caps.axes]
            .iter()
            .position(|c| *c == 0)
        {
            return Err(fail(format!("capabilities.counts_per_rev[{axis}] = 0")));
        }
        if let Some(field) = cfg.mismatch(&caps) {
            return Err(fail(format!(
                "the config given to the kit does not fit the card's capabilities (field `{field}`)"
            )));
        }
        ok(card.configure(cfg), "configure(valid config)")?;
        if card.capabilities() != caps {
            return Err(fail("capabilities changed after configure()".into()));
        }
        Ok(())
    })();
    finish(card, body)
}

/// Every configuration that does not fit is refused with `Config`, from Unconfigured
/// and from Configured, without changing the state or the applied configuration.
pub fn check_configure_rejects_mismatch<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    configure_rejects_mismatch(card, cfg).into()
}

fn configure_rejects_mismatch<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let caps = card.capabilities();
        let mut bad: Vec<(&str, CardConfig)> = Vec::new();
        bad.push(("axes = 0", CardConfig { axes: 0, ..*cfg }));
        if caps.axes < MAX_AXES {
            bad.push((
                "axes > capabilities.axes",
                CardConfig {
                    axes: caps.axes + 1,
                    ..*cfg
                },
            ));
        }
        bad.push((
            "axes > MAX_AXES",
            CardConfig {
                axes: MAX_AXES + 1,
                ..*cfg
            },
        ));
        bad.push((
            "period_ns = 0",
            CardConfig {
                period_ns: 0,
                ..*cfg
            },
        ));
        if caps.min_period_ns > 1 {
            bad.push((
                "period_ns below min_period_ns",
                CardConfig {
                    period_ns: caps.min_period_ns - 1,
                    ..*cfg
                },
            ));
        }
        if caps.max_period_ns < u64::MAX {
            bad.push((
                "period_ns above max_period_ns",
                CardConfig {
                    period_ns: caps.max_period_ns + 1,
                    ..*cfg
                },
            ));
        }
        let mut cpr = *cfg;
        cpr.counts_per_rev[0] = cpr.counts_per_rev[0].wrapping_add(1).max(1);
        if cpr.counts_per_rev[0] == cfg.counts_per_rev[0] {
            cpr.counts_per_rev[0] = 1;
        }
        bad.push(("counts_per_rev[0] differs", cpr));
        let mut bits = *cfg;
        bits.dac.bits = if cfg.dac.bits < 24 {
            cfg.dac.bits + 1
        } else {
            cfg.dac.bits - 1
        };
        bad.push(("dac.bits differs", bits));
        let mut range = *cfg;
        range.dac.range_v = cfg.dac.range_v * 2.0;
        bad.push(("dac.range_v differs", range));
        bad.push((
            "watchdog_ticks = 0",
            CardConfig {
                watchdog_ticks: 0,
                ..*cfg
            },
        ));
        if caps.max_watchdog_ticks < u32::MAX {
            bad.push((
                "watchdog_ticks above max_watchdog_ticks",
                CardConfig {
                    watchdog_ticks: caps.max_watchdog_ticks + 1,
                    ..*cfg
                },
            ));
        }

        for (what, c) in &bad {
            refused(
                card.configure(c),
                ErrorKind::Config,
                &format!("configure({what}) from Unconfigured"),
            )?;
            in_state(
                card,
                CardState::Unconfigured,
                &format!("after refused configure({what})"),
            )?;
        }
        ok(card.configure(cfg), "configure(valid config)")?;
        for (what, c) in &bad {
            refused(
                card.configure(c),
                ErrorKind::Config,
                &format!("configure({what}) from Configured"),
            )?;
            in_state(
                card,
                CardState::Configured,
                &format!("after refused configure({what})"),
            )?;
        }
        // The valid configuration is still in force: the card runs with it.
        ok(card.enable(), "enable() after refused reconfigurations")?;
        ok(
            card.write(&zero_command(cfg)),
            "write(zero) with the retained config",
        )?;
        ok(card.start(), "start() after refused reconfigurations")?;
        let t = tick(card, "wait_tick() after refused reconfigurations")?;
        if t.nominal_period_ns != cfg.period_ns {
            return Err(fail(format!(
                "after refused reconfigurations the nominal period is {} ns, expected the valid config's {} ns",
                t.nominal_period_ns, cfg.period_ns
            )));
        }
        Ok(())
    })();
    finish(card, body)
}

/// Out-of-order transitions are refused with `InvalidState` and change nothing; the
/// documented ones succeed, including a restart after `disable`.
pub fn check_lifecycle_order<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    lifecycle_order(card, cfg).into()
}

fn lifecycle_order<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let mut fb = Feedback::default();
        let s = CardState::Unconfigured;
        refused(
            card.enable(),
            ErrorKind::InvalidState,
            "enable() in Unconfigured",
        )?;
        in_state(card, s, "after refused enable()")?;
        refused(
            card.start(),
            ErrorKind::InvalidState,
            "start() in Unconfigured",
        )?;
        in_state(card, s, "after refused start()")?;
        refused(
            card.disable(),
            ErrorKind::InvalidState,
            "disable() in Unconfigured",
        )?;
        in_state(card, s, "after refused disable()")?;
        refused(
            card.reset_fault(),
            ErrorKind::InvalidState,
            "reset_fault() in Unconfigured",
        )?;
        in_state(card, s, "after refused reset_fault()")?;
        refused(
            card.wait_tick(),
            ErrorKind::InvalidState,
            "wait_tick() in Unconfigured",
        )?;
        in_state(card, s, "after refused wait_tick()")?;
        refused(
            card.read(&mut fb),
            ErrorKind::InvalidState,
            "read() in Unconfigured",
        )?;
        in_state(card, s, "after refused read()")?;

        ok(card.configure(cfg), "configure() from Unconfigured")?;
        let s = CardState::Configured;
        in_state(card, s, "after configure()")?;
        refused(
            card.start(),
            ErrorKind::InvalidState,
            "start() in Configured",
        )?;
        in_state(card, s, "after refused start()")?;
        refused(
            card.disable(),
            ErrorKind::InvalidState,
            "disable() in Configured",
        )?;
        in_state(card, s, "after refused disable()")?;
        refused(
            card.reset_fault(),
            ErrorKind::InvalidState,
            "reset_fault() in Configured",
        )?;
        in_state(card, s, "after refused reset_fault()")?;
        refused(
            card.wait_tick(),
            ErrorKind::InvalidState,
            "wait_tick() in Configured",
        )?;
        in_state(card, s, "after refused wait_tick()")?;
        ok(card.read(&mut fb), "read() in Configured")?;
        ok(card.configure(cfg), "configure() again from Configured")?;
        in_state(card, s, "after reconfigure")?;

        ok(card.enable(), "enable() from Configured")?;
        let s = CardState::Enabled;
        in_state(card, s, "after enable()")?;
        refused(
            card.configure(cfg),
            ErrorKind::InvalidState,
            "configure() in Enabled",
        )?;
        in_state(card, s, "after refused configure()")?;
        refused(
            card.enable(),
            ErrorKind::InvalidState,
            "enable() in Enabled",
        )?;
        in_state(card, s, "after refused enable()")?;
        refused(
            card.reset_fault(),
            ErrorKind::InvalidState,
            "reset_fault() in Enabled",
        )?;
        in_state(card, s, "after refused reset_fault()")?;
        refused(
            card.wait_tick(),
            ErrorKind::InvalidState,
            "wait_tick() in Enabled",
        )?;
        in_state(card, s, "after refused wait_tick()")?;
        ok(card.read(&mut fb), "read() in Enabled")?;
        ok(card.write(&zero_command(cfg)), "write(zero) in Enabled")?;

        ok(card.start(), "start() from Enabled")?;
        let s = CardState::Running;
        in_state(card, s, "after start()")?;
        refused(
            card.configure(cfg),
            ErrorKind::InvalidState,
            "configure() in Running",
        )?;
        in_state(card, s, "after refused configure()")?;
        refused(
            card.enable(),
            ErrorKind::InvalidState,
            "enable() in Running",
        )?;
        in_state(card, s, "after refused enable()")?;
        refused(card.start(), ErrorKind::InvalidState, "start() in Running")?;
        in_state(card, s, "after refused start()")?;
        refused(
            card.reset_fault(),
            ErrorKind::InvalidState,
            "reset_fault() in Running",
        )?;
        in_state(card, s, "after refused reset_fault()")?;
        tick(card, "wait_tick() in Running")?;
        ok(card.read(&mut fb), "read() in Running")?;
        ok(card.write(&zero_command(cfg)), "write(zero) in Running")?;

        ok(card.disable(), "disable() from Running")?;
        in_state(card, CardState::Configured, "after disable() from Running")?;
        ok(card.enable(), "enable() after disable()")?;
        ok(card.disable(), "disable() from Enabled")?;
        in_state(card, CardState::Configured, "after disable() from Enabled")?;
        // A stopped card can be run again.
        ok(card.enable(), "enable() for a restart")?;
        ok(card.write(&zero_command(cfg)), "write(zero) for a restart")?;
        ok(card.start(), "start() for a restart")?;
        tick(card, "wait_tick() after a restart")?;
        Ok(())
    })();
    finish(card, body)
}

/// `write` outside Enabled/Running is refused with `NotEnabled` and leaves the state
/// unchanged; a refused write is not latched, so it does not feed the watchdog: a card
/// started without any accepted write trips at tick `N` (the first tick is already
/// silent).
pub fn check_write_refused_when_not_enabled<C: MotionCard>(
    card: &mut C,
    cfg: &CardConfig,
) -> Outcome {
    write_refused_when_not_enabled(card, cfg).into()
}

fn write_refused_when_not_enabled<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let cmd = small_command(cfg);
        refused(
            card.write(&cmd),
            ErrorKind::NotEnabled,
            "write() in Unconfigured",
        )?;
        in_state(card, CardState::Unconfigured, "after refused write()")?;
        ok(card.configure(cfg), "configure()")?;
        refused(
            card.write(&cmd),
            ErrorKind::NotEnabled,
            "write() in Configured",
        )?;
        in_state(card, CardState::Configured, "after refused write()")?;
        ok(card.enable(), "enable()")?;
        ok(card.disable(), "disable()")?;
        refused(
            card.write(&cmd),
            ErrorKind::NotEnabled,
            "write() after disable()",
        )?;
        in_state(card, CardState::Configured, "after refused write()")?;

        // No accepted write since enable: ticks 1..N-1 pass, tick N trips.
        ok(card.enable(), "enable()")?;
        ok(card.start(), "start()")?;
        let n = u64::from(cfg.watchdog_ticks);
        for k in 1..n {
            let t = tick(
                card,
                &format!("wait_tick() #{k} with no accepted write (watchdog {n})"),
            )?;
            if t.missed_ticks > 0 {
                return Err(missed(&t, "while the kit counted silent ticks"));
            }
        }
        refused(
            card.wait_tick(),
            ErrorKind::Watchdog,
            &format!("wait_tick() #{n} with no accepted write since enable (watchdog {n})"),
        )?;
        in_state(card, CardState::Faulted, "after the watchdog tripped")?;
        refused(
            card.write(&cmd),
            ErrorKind::NotEnabled,
            "write() in Faulted",
        )?;
        in_state(card, CardState::Faulted, "after refused write()")?;
        Ok(())
    })();
    finish(card, body)
}

/// A command with the wrong axis count or a non-finite value is refused with
/// `InvalidCommand`, in Enabled and in Running, and the state stays as it was.
pub fn check_invalid_command_refused<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    invalid_command_refused(card, cfg).into()
}

fn invalid_command_refused<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        ok(card.configure(cfg), "configure()")?;
        ok(card.enable(), "enable()")?;
        let mut bad: Vec<(&str, Command)> = Vec::new();
        bad.push(("axes = 0", Command::zero(0)));
        if cfg.axes < MAX_AXES {
            bad.push(("axes = configured + 1", Command::zero(cfg.axes + 1)));
        }
        if cfg.axes > 1 {
            bad.push(("axes = configured - 1", Command::zero(cfg.axes - 1)));
        }
        bad.push(("axes > MAX_AXES", Command::zero(MAX_AXES + 1)));
        for (what, value) in [
            ("NaN", f64::NAN),
            ("+inf", f64::INFINITY),
            ("-inf", f64::NEG_INFINITY),
        ] {
            let mut c = Command::zero(cfg.axes);
            c.dac_v[cfg.axes - 1] = value;
            bad.push((what, c));
        }
        for state in [CardState::Enabled, CardState::Running] {
            if state == CardState::Running {
                ok(card.write(&zero_command(cfg)), "write(zero)")?;
                ok(card.start(), "start()")?;
            }
            for (what, c) in &bad {
                refused(
                    card.write(c),
                    ErrorKind::InvalidCommand,
                    &format!("write({what}) in {state:?}"),
                )?;
                in_state(card, state, &format!("after refused write({what})"))?;
            }
        }
        Ok(())
    })();
    finish(card, body)
}

/// `safe_state` succeeds twice in a row from every state and lands where documented:
/// Unconfigured and Configured unchanged, Enabled/Running -> Configured, Faulted stays
/// Faulted (the fault stays latched until `reset_fault`). Afterwards writes are refused.
pub fn check_safe_state_idempotent<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    safe_state_idempotent(card, cfg).into()
}

fn safe_state_idempotent<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let cmd = zero_command(cfg);
        let twice = |card: &mut C, from: &str, expect: CardState| -> Check {
            ok(card.safe_state(), &format!("safe_state() from {from}"))?;
            in_state(card, expect, &format!("after safe_state() from {from}"))?;
            ok(
                card.safe_state(),
                &format!("second safe_state() from {from}"),
            )?;
            in_state(
                card,
                expect,
                &format!("after second safe_state() from {from}"),
            )?;
            refused(
                card.write(&cmd),
                ErrorKind::NotEnabled,
                &format!("write() after safe_state() from {from}"),
            )
        };
        twice(card, "Unconfigured", CardState::Unconfigured)?;
        ok(card.configure(cfg), "configure()")?;
        twice(card, "Configured", CardState::Configured)?;
        ok(card.enable(), "enable()")?;
        twice(card, "Enabled", CardState::Configured)?;
        bring_up_from_configured(card, cfg)?;
        tick(card, "wait_tick()")?;
        twice(card, "Running", CardState::Configured)?;
        refused(
            card.wait_tick(),
            ErrorKind::InvalidState,
            "wait_tick() after safe_state() from Running",
        )?;

        // Reach Faulted through the watchdog: start without writing.
        ok(card.enable(), "enable()")?;
        ok(card.start(), "start()")?;
        let limit = u64::from(cfg.watchdog_ticks) + 2;
        let mut tripped = false;
        for _ in 0..limit {
            match card.wait_tick() {
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::Watchdog => {
                    tripped = true;
                    break;
                }
                Err(e) => {
                    return Err(fail(format!(
                        "wait_tick() while waiting for the watchdog: {}",
                        describe(&e)
                    )));
                }
            }
        }
        if !tripped {
            return Err(fail(format!(
                "watchdog did not trip within {limit} silent ticks"
            )));
        }
        in_state(card, CardState::Faulted, "after the watchdog tripped")?;
        twice(card, "Faulted", CardState::Faulted)?;
        ok(
            card.reset_fault(),
            "reset_fault() after safe_state() in Faulted",
        )?;
        in_state(card, CardState::Configured, "after reset_fault()")?;
        ok(card.enable(), "enable() after reset_fault()")?;
        Ok(())
    })();
    finish(card, body)
}

fn bring_up_from_configured<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Check {
    ok(card.enable(), "enable()")?;
    ok(card.write(&zero_command(cfg)), "write(zero)")?;
    ok(card.start(), "start()")
}

/// A loop that writes after every tick never trips the watchdog. After the last write
/// (made after tick `s0`), ticks `s0+1 ..= s0+N` succeed and tick `s0+N+1` returns
/// `Watchdog`; the fault is latched (further `wait_tick` calls return it, writes are
/// refused) until `reset_fault`.
pub fn check_watchdog<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    watchdog(card, cfg).into()
}

fn watchdog<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        bring_up(card, cfg)?;
        let n = u64::from(cfg.watchdog_ticks);
        let cmd = zero_command(cfg);
        let mut last = TickInfo::default();
        for _ in 0..(3 * n).max(10) {
            last = tick(card, "wait_tick() in a loop that writes every tick")?;
            if last.missed_ticks > 0 {
                return Err(missed(&last, "in the loop that writes every tick"));
            }
            ok(card.write(&cmd), "write(zero) in Running")?;
        }
        let s0 = last.seq;
        loop {
            match card.wait_tick() {
                Ok(t) => {
                    if t.missed_ticks > 0 {
                        return Err(missed(&t, "while the kit counted silent ticks"));
                    }
                    if t.seq - s0 > n {
                        return Err(fail(format!(
                            "watchdog of {n} ticks did not trip: tick {} is {} ticks after the last write",
                            t.seq,
                            t.seq - s0
                        )));
                    }
                    last = t;
                }
                Err(e) if e.kind() == ErrorKind::Watchdog => {
                    if let Some(t) = missed_at_last_tick(card) {
                        return Err(missed(&t, "on the tick the watchdog tripped"));
                    }
                    if last.seq - s0 != n {
                        return Err(fail(format!(
                            "watchdog of {n} ticks tripped after {} silent ticks (expected at tick {} after the last write)",
                            last.seq - s0,
                            n + 1
                        )));
                    }
                    break;
                }
                Err(e) => {
                    return Err(fail(format!(
                        "wait_tick() while waiting for the watchdog: {}",
                        describe(&e)
                    )));
                }
            }
        }
        in_state(card, CardState::Faulted, "after the watchdog tripped")?;
        refused(
            card.wait_tick(),
            ErrorKind::Watchdog,
            "wait_tick() with the watchdog fault latched",
        )?;
        refused(
            card.write(&cmd),
            ErrorKind::NotEnabled,
            "write() with the watchdog fault latched",
        )?;
        let mut fb = Feedback::default();
        ok(card.read(&mut fb), "read() in Faulted")?;
        refused(
            card.enable(),
            ErrorKind::InvalidState,
            "enable() with the fault latched",
        )?;
        ok(card.reset_fault(), "reset_fault()")?;
        in_state(card, CardState::Configured, "after reset_fault()")?;
        bring_up_from_configured(card, cfg)?;
        tick(card, "wait_tick() after reset_fault() and restart")?;
        Ok(())
    })();
    finish(card, body)
}

/// `seq` starts at `1 + missed` after `start` and advances by `1 + missed_ticks`;
/// timestamps strictly increase; the nominal period is the configured one; `read`
/// reports the tick just returned, the configured axis count, and raw counts inside the
/// counter range. A restart begins again at 1.
pub fn check_tick_sequence<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Outcome {
    tick_sequence(card, cfg).into()
}

fn tick_sequence<C: MotionCard>(card: &mut C, cfg: &CardConfig) -> Verdict {
    let body = (|| {
        let bits = card.capabilities().encoder_counter_bits;
        let cmd = zero_command(cfg);
        let mut fb = Feedback::default();
        for run in 1..=2 {
            if run == 1 {
                bring_up(card, cfg)?;
            } else {
                ok(card.disable(), "disable()")?;
                bring_up_from_configured(card, cfg)?;
            }
            let mut prev = TickInfo::default();
            for k in 0..(2 * u64::from(cfg.watchdog_ticks)).max(50) {
                let t = tick(card, "wait_tick()")?;
                let expect_seq = prev.seq + 1 + t.missed_ticks;
                if t.seq != expect_seq {
                    return Err(fail(format!(
                        "run {run}, call {k}: seq {} after {} with missed_ticks {} (expected {expect_seq})",
                        t.seq, prev.seq, t.missed_ticks
                    )));
                }
                if k > 0 && t.timestamp_ns <= prev.timestamp_ns {
                    return Err(fail(format!(
                        "run {run}: timestamp {} ns at seq {} not after {} ns",
                        t.timestamp_ns, t.seq, prev.timestamp_ns
                    )));
                }
                if t.nominal_period_ns != cfg.period_ns {
                    return Err(fail(format!(
                        "nominal_period_ns = {} (configured {})",
                        t.nominal_period_ns, cfg.period_ns
                    )));
                }
                if t.measured_period_ns == 0 {
                    return Err(fail(format!("measured_period_ns = 0 at seq {}", t.seq)));
                }
                ok(card.read(&mut fb), "read() in Running")?;
                if fb.tick != t {
                    return Err(fail(format!(
                        "read() reports tick {:?}, wait_tick() returned {t:?}",
                        fb.tick
                    )));
                }
                if fb.axes != cfg.axes {
                    return Err(fail(format!(
                        "feedback.axes = {} (configured {})",
                        fb.axes, cfg.axes
                    )));
                }
                if let Some(axis) = fb.raw_counts[..cfg.axes]
                    .iter()
                    .position(|c| u64::from(*c) >> bits != 0)
                {
                    return Err(fail(format!(
                        "raw_counts[{axis}] = {} exceeds the {bits}-bit counter",
                        fb.raw_counts[axis]
                    )));
                }
                ok(card.write(&cmd), "write(zero)")?;
                prev = t;
            }
        }
        Ok(())
    })();
    finish(card, body)
}

/// With `motion` moving the axes, raw counters stay inside `2^bits`, the counts
/// unwrapped by [`EncoderUnwrapper`] change by at most `max_counts_per_tick` per tick
/// on every axis, and every axis the provider moves travels more than one full counter
/// range (so the wrap was really exercised). Skipped without a provider.
pub fn check_counter_wrap<C: MotionCard, M: MotionProvider + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    motion: Option<&mut M>,
) -> Outcome {
    counter_wrap(card, cfg, motion).into()
}

fn counter_wrap<C: MotionCard, M: MotionProvider + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    motion: Option<&mut M>,
) -> Verdict {
    let Some(motion) = motion else {
        return finish(
            card,
            Err(Stop::Skip(
                "no MotionProvider given: the card cannot be moved".into(),
            )),
        );
    };
    let body = (|| {
        let bits = card.capabilities().encoder_counter_bits;
        let range: u64 = 1u64 << bits;
        let step = motion.max_counts_per_tick();
        if step >= range / 2 {
            return Err(fail(format!(
                "MotionProvider allows {step} counts per tick, not below half the {bits}-bit counter range: wraps would be ambiguous"
            )));
        }
        bring_up(card, cfg)?;
        let mut fb = Feedback::default();
        ok(card.read(&mut fb), "read() after start")?;
        let mut unwrap = [EncoderUnwrapper::new(bits); MAX_AXES];
        let mut first = [0i64; MAX_AXES];
        let mut prev = [0i64; MAX_AXES];
        for axis in 0..cfg.axes {
            first[axis] = unwrap[axis].update(fb.raw_counts[axis]);
            prev[axis] = first[axis];
        }
        let mut cmd = Command::zero(cfg.axes);
        for _ in 0..motion.ticks() {
            let t = tick(card, "wait_tick() under motion")?;
            ok(card.read(&mut fb), "read() under motion")?;
            for axis in 0..cfg.axes {
                let raw = fb.raw_counts[axis];
                if bits < 32 && u64::from(raw) >= range {
                    return Err(fail(format!(
                        "raw_counts[{axis}] = {raw} exceeds the {bits}-bit counter at seq {}",
                        t.seq
                    )));
                }
                let now = unwrap[axis].update(raw);
                let allowed = step.saturating_mul(1 + t.missed_ticks);
                if now.abs_diff(prev[axis]) > allowed {
                    return Err(fail(format!(
                        "axis {number}: unwrapped count jumped {} -> {now} at seq {} (more than {allowed} counts): the counter does not wrap modulo 2^{bits}",
                        prev[axis],
                        t.seq,
                        number = axis + 1
                    )));
                }
                prev[axis] = now;
            }
            motion.command(&t, &fb, &mut cmd);
            cmd.axes = cfg.axes;
            ok(card.write(&cmd), "write(motion command)")?;
        }
        for axis in 0..cfg.axes {
            let travel = prev[axis].abs_diff(first[axis]);
            if motion.moves_axis(axis) && travel <= range {
                return Err(fail(format!(
                    "axis {number} travelled {travel} counts, not more than the counter range {range}: the wrap was not exercised",
                    number = axis + 1
                )));
            }
        }
        Ok(())
    })();
    finish(card, body)
}

/// Ticks `count` times in Running, writing zero after each tick; returns the last tick.
fn ticks_writing_zero<C: MotionCard>(
    card: &mut C,
    cfg: &CardConfig,
    count: u32,
    what: &str,
) -> Result<TickInfo, Stop> {
    let mut last = TickInfo::default();
    for _ in 0..count {
        last = tick(card, what)?;
        ok(card.write(&zero_command(cfg)), "write(zero) in Running")?;
    }
    Ok(last)
}

const NO_HOOKS: &str = "no FaultHooks given";

/// A `Timeout` from `wait_tick` is retryable: it is returned with kind `Timeout` by
/// the call that timed out, latches no fault (the card stays Running and accepts
/// writes), and the next `wait_tick` succeeds with `seq` advanced by `1 + missed_ticks`
/// from the last tick returned, which `read` then reports. The timeout is provoked
/// through [`FaultHooks::provoke_timeout`]; skipped without hooks or if they decline.
pub fn check_timeout_retryable<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Outcome {
    timeout_retryable(card, cfg, hooks).into()
}

fn timeout_retryable<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Verdict {
    let Some(hooks) = hooks else {
        return finish(
            card,
            Err(Stop::Skip(format!(
                "{NO_HOOKS}: the kit cannot provoke a Timeout"
            ))),
        );
    };
    let body = (|| {
        bring_up(card, cfg)?;
        let last = ticks_writing_zero(card, cfg, 3, "wait_tick() before the timeout")?;
        if !hooks.provoke_timeout(card) {
            return Err(Stop::Skip(
                "the FaultHooks cannot provoke a Timeout on this card".into(),
            ));
        }
        refused(
            card.wait_tick(),
            ErrorKind::Timeout,
            "wait_tick() with a timeout provoked",
        )?;
        in_state(
            card,
            CardState::Running,
            "after a Timeout (a timeout must not latch a fault)",
        )?;
        ok(
            card.write(&zero_command(cfg)),
            "write(zero) after a Timeout",
        )?;
        let t = tick(card, "wait_tick() retried after a Timeout")?;
        let expect = last.seq + 1 + t.missed_ticks;
        if t.seq != expect {
            return Err(fail(format!(
                "the tick after a Timeout has seq {} after {} with missed_ticks {} (expected {expect})",
                t.seq, last.seq, t.missed_ticks
            )));
        }
        let mut fb = Feedback::default();
        ok(card.read(&mut fb), "read() after the retried tick")?;
        if fb.tick != t {
            return Err(fail(format!(
                "after a Timeout, read() reports tick {:?}, wait_tick() returned {t:?}",
                fb.tick
            )));
        }
        ok(card.write(&zero_command(cfg)), "write(zero)")?;
        let next = tick(card, "the second wait_tick() after a Timeout")?;
        if next.seq != t.seq + 1 + next.missed_ticks {
            return Err(fail(format!(
                "seq {} after {} with missed_ticks {} (after a Timeout)",
                next.seq, t.seq, next.missed_ticks
            )));
        }
        Ok(())
    })();
    finish(card, body)
}

/// A communication error is returned with kind `Communication` by the call that hit
/// it (not before, not later, not as another kind); the card is then Running (not
/// latched) or Faulted (latched: the driver's choice), and `safe_state` still succeeds,
/// lands in the documented state, and (observed through the hooks, when they can)
/// leaves the outputs zero and the amplifiers off: it tries every step. The error is
/// provoked through [`FaultHooks::provoke_communication_error`]; skipped without hooks
/// or if they decline.
pub fn check_communication_error<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Outcome {
    communication_error(card, cfg, hooks).into()
}

fn communication_error<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    card: &mut C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Verdict {
    let Some(hooks) = hooks else {
        return finish(
            card,
            Err(Stop::Skip(format!(
                "{NO_HOOKS}: the kit cannot provoke a communication error"
            ))),
        );
    };
    let body = (|| {
        bring_up(card, cfg)?;
        let watching = hooks.watch_outputs(card);
        ticks_writing_zero(card, cfg, 3, "wait_tick() before the communication error")?;
        if !hooks.provoke_communication_error(card) {
            return Err(Stop::Skip(
                "the FaultHooks cannot provoke a communication error on this card".into(),
            ));
        }
        refused(
            card.wait_tick(),
            ErrorKind::Communication,
            "wait_tick() with a communication error provoked",
        )?;
        let after = card.state();
        let expect = match after {
            CardState::Running => CardState::Configured,
            CardState::Faulted => CardState::Faulted,
            other => {
                return Err(fail(format!(
                    "after a Communication error the state is {other:?}: expected Running (not latched) or Faulted (latched)"
                )));
            }
        };
        ok(
            card.safe_state(),
            &format!("safe_state() after a Communication error (in {after:?})"),
        )?;
        in_state(
            card,
            expect,
            "after safe_state() following a Communication error",
        )?;
        if watching && hooks.outputs_safe() == Some(false) {
            return Err(fail(
                "safe_state() after a Communication error returned Ok but left outputs on or amplifiers enabled: it must try every step".into(),
            ));
        }
        refused(
            card.write(&small_command(cfg)),
            ErrorKind::NotEnabled,
            "write() after safe_state() following a Communication error",
        )?;
        ok(
            card.safe_state(),
            "second safe_state() after a Communication error",
        )
    })();
    finish(card, body)
}

/// A card dropped while Running (with amplifiers on and 1 % of full scale latched)
/// leaves the device with every DAC output at zero and every amplifier off: its `Drop`
/// puts it in the safe state. Observed through [`FaultHooks::watch_outputs`] and
/// [`FaultHooks::outputs_safe`], which must first see the outputs on; skipped without
/// hooks or if they cannot observe the outputs. Takes the card by value: it is dropped.
pub fn check_drop_safe_state<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    card: C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Outcome {
    drop_safe_state(card, cfg, hooks).into()
}

fn drop_safe_state<C: MotionCard, H: FaultHooks<C> + ?Sized>(
    mut card: C,
    cfg: &CardConfig,
    hooks: Option<&mut H>,
) -> Verdict {
    let Some(hooks) = hooks else {
        return finish(
            &mut card,
            Err(Stop::Skip(format!(
                "{NO_HOOKS}: the kit cannot see the outputs once the card is dropped"
            ))),
        );
    };
    let body = (|| {
        bring_up(&mut card, cfg)?;
        ticks_writing_zero(&mut card, cfg, 2, "wait_tick() before the drop")?;
        ok(
            card.write(&small_command(cfg)),
            "write(1 % of full scale) in Running",
        )?;
        if !hooks.watch_outputs(&mut card) {
            return Err(Stop::Skip(
                "the FaultHooks cannot observe this card's outputs".into(),
            ));
        }
        match hooks.outputs_safe() {
            Some(false) => Ok(()),
            Some(true) => Err(fail(
                "while Running with 1 % of full scale latched, the FaultHooks report the outputs safe: they do not observe the device".into(),
            )),
            None => Err(Stop::Skip(
                "the FaultHooks cannot tell the state of the outputs".into(),
            )),
        }
    })();
    if let Err(stop) = body {
        return finish(&mut card, Err(stop));
    }
    drop(card);
    Verdict::Done(match hooks.outputs_safe() {
        Some(true) => Outcome::Passed,
        Some(false) => Outcome::Failed(
            "a card dropped while Running left outputs on or amplifiers enabled: its Drop must call safe_state()".into(),
        ),
        None => Outcome::Skipped(
            "the FaultHooks cannot tell the state of the outputs after the drop".into(),
        ),
    })
}
