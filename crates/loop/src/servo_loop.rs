//! The servo loop: one tick is `wait_tick -> read -> reference -> controller ->
//! supervisor -> write -> sink`, through the [`MotionCard`] trait only.
//!
//! [`ServoLoop::run`] is the one entry point: it runs an experiment on any card with any
//! controller, reference and sink. It allocates nothing per tick and reads the wall
//! clock only through the optional [`WallPacer`]. The true state of a simulated card
//! reaches the sink through an optional [`TruthProbe`], never the controller.
//!
//! # Loop semantics for real cards
//! * The run ends by **card time**: at the first tick whose sequence number reaches
//!   [`LoopPlan::end_seq`] (missed ticks advance the sequence, so a late host does not
//!   make the run overrun its duration). A tick past `end_seq` (the host slept through
//!   the end) is not executed: the periods up to `end_seq` count as missed, so executed
//!   plus missed ticks are exactly `end_seq`.
//! * A [`ErrorKind::Timeout`] from `wait_tick` is retried: each is counted
//!   ([`LoopOutcome::timeouts`]); only more than [`LoopPlan::timeout_retries`] in a row
//!   fault the run (kind `timeout`). Nothing is written during a timeout: the card holds
//!   its last command and its watchdog covers a host that stays away.
//! * Missed ticks follow [`MissedTickPolicy`]: counted and reported, a fault only past
//!   the per-event or the per-second budget.
//! * Every exit path, a panic included, leaves the card in its safe state: the card is
//!   held by a guard whose `Drop` calls `safe_state`.

use servolab_control::{AXES, ControlOutput, Measurement, ServoController, Setpoint};
use servolab_hal::{
    CardConfig, Command, EncoderUnwrapper, Error as _, ErrorKind, Feedback, MotionCard, SafeStop,
};

use crate::pacer::WallPacer;
use crate::reference::{RefSample, Reference};
use crate::sink::{Sink, TickRecord};
use crate::supervisor::{LimitError, Supervisor, SupervisorLimits};
use crate::truth::TruthProbe;

/// Fewest DAC codes between zero and the supervisor's torque limit: below this the
/// command is too coarse to control with (16 codes: a 6 % torque step).
pub const MIN_DAC_CODES_TO_LIMIT: f64 = 16.0;

/// How many missed ticks the loop tolerates before it faults (kind `missed_ticks`).
///
/// A wall-clock card on a host without a real-time kernel misses a period now and then;
/// the simulated card never does unless a fault is injected, so it is run strict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissedTickPolicy {
    /// Most ticks the card may miss at once (0: any missed tick faults).
    pub max_per_event: u64,
    /// Most ticks the card may miss within one second of card time.
    pub max_per_second: u64,
}

impl MissedTickPolicy {
    /// No missed tick at all (the simulated card's default).
    pub const STRICT: MissedTickPolicy = MissedTickPolicy {
        max_per_event: 0,
        max_per_second: 0,
    };
    /// What a wall-clock card on a non-real-time host survives: isolated misses of up
    /// to 5 periods, at most 1 % of the periods of any second.
    pub fn tolerant(rate_hz: f64) -> MissedTickPolicy {
        MissedTickPolicy {
            max_per_event: 5,
            max_per_second: ((rate_hz / 100.0).ceil() as u64).max(5),
        }
    }
}

/// Fixed parameters of one loop run (plain data).
#[derive(Debug, Clone)]
pub struct LoopPlan {
    /// Card configuration to apply.
    pub card: CardConfig,
    /// Encoder counter width, bits.
    pub counter_bits: u8,
    /// The run ends after the tick whose sequence number reaches this (`duration x
    /// rate`): card time, not an iteration count.
    pub end_seq: u64,
    /// Period, s.
    pub period_s: f64,
    /// Axes.
    pub axes: usize,
    /// Joint rad per encoder count, per axis (`2 pi / (counts_per_rev N)`).
    pub rad_per_count: [f64; AXES],
    /// DAC volts per joint N m, per axis (`1 / (N k_t)`).
    pub volts_per_nm: [f64; AXES],
    /// Check the following error (position loops only).
    pub check_following: bool,
    /// Simulate a hung controller: stop writing from this tick on (watchdog tests).
    pub stop_writing_at_tick: Option<u64>,
    /// Missed-tick budget.
    pub missed: MissedTickPolicy,
    /// Consecutive `Timeout`s from `wait_tick` tolerated (retried) before the run faults.
    pub timeout_retries: u32,
}

/// Smallest standstill following-error allowance, in encoder counts at the joint. The
/// measured position is quantised to one count while the reference is continuous, and an
/// axis creeping slower than a count per tick legitimately shows no count change for up
/// to one count of travel: both the following-error and the stuck-encoder checks need a
/// few counts of margin over that, or quantisation alone trips them.
pub const MIN_FOLLOWING_ERROR_COUNTS: f64 = 4.0;

impl LoopPlan {
    /// Check the plan and its fit with the supervisor's `limits`; every problem found.
    /// Fields are the plan's (`rad_per_count[k]`, `volts_per_nm[k]`, `end_seq`) or the
    /// supervisor's (`torque_limit_nm[k]`, `following_error_min_rad`).
    pub fn check(&self, limits: &SupervisorLimits) -> Vec<LimitError> {
        let mut errs = Vec::new();
        let err = |errs: &mut Vec<LimitError>, field: String, problem: String| {
            errs.push(LimitError { field, problem });
        };
        if !(1..=32).contains(&self.counter_bits) {
            err(
                &mut errs,
                "counter_bits".into(),
                format!("must be in 1..=32, got {}", self.counter_bits),
            );
        }
        if self.end_seq == 0 {
            err(
                &mut errs,
                "end_seq".into(),
                "a run needs at least one tick".into(),
            );
        }
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            err(
                &mut errs,
                "period_s".into(),
                format!("must be finite and > 0, got {}", self.period_s),
            );
        }
        let dac = self.card.dac;
        for k in 0..self.axes.min(AXES) {
            let (rpc, vpn) = (self.rad_per_count[k], self.volts_per_nm[k]);
            if !(rpc.is_finite() && rpc > 0.0) {
                err(
                    &mut errs,
                    format!("rad_per_count[{k}]"),
                    format!("must be finite and > 0, got {rpc}"),
                );
            }
            if !(vpn.is_finite() && vpn > 0.0) {
                err(
                    &mut errs,
                    format!("volts_per_nm[{k}]"),
                    format!("must be finite and > 0, got {vpn}"),
                );
                continue;
            }
            // The DAC must be able to command the supervisor's torque limit; otherwise it
            // clips silently below the limit and saturation goes uncounted.
            let span_nm = dac.range_v / vpn;
            let limit = limits.torque_limit_nm[k];
            if span_nm.is_finite() && limit.is_finite() && limit > span_nm * (1.0 + 1e-9) {
                err(
                    &mut errs,
                    format!("torque_limit_nm[{k}]"),
                    format!(
                        "{limit} N m is more than the DAC can command on axis {number} (dac_range_v x torque_constant_nm_per_v x gear = {span_nm:.6} N m): the DAC would clip silently below the limit",
                        number = k + 1
                    ),
                );
            }
            // ... and resolve it: a DAC whose code step is a large part of the limit
            // (a huge dac_range_v) rounds every command to zero or a few steps, and the
            // motor is driven by the disturbance alone.
            let codes = limit * vpn / dac.lsb_v();
            let too_coarse = codes.is_nan() || codes < MIN_DAC_CODES_TO_LIMIT;
            if limit.is_finite() && limit > 0.0 && too_coarse {
                err(
                    &mut errs,
                    format!("torque_limit_nm[{k}]"),
                    format!(
                        "the DAC resolves the torque limit of {limit} N m on axis {number} in {codes:.3e} codes; at least {MIN_DAC_CODES_TO_LIMIT} are needed (one code is {:.5e} N m: check dac_range_v, dac_bits and torque_constant_nm_per_v)",
                        dac.lsb_v() / vpn,
                        number = k + 1
                    ),
                );
            }
            let fe_min = limits.following_error_min_rad;
            let min_fe = MIN_FOLLOWING_ERROR_COUNTS * rpc;
            if rpc.is_finite() && fe_min.is_finite() && fe_min < min_fe {
                err(
                    &mut errs,
                    "following_error_min_rad".into(),
                    format!(
                        "{fe_min} rad is less than {MIN_FOLLOWING_ERROR_COUNTS} encoder counts on axis {number} ({min_fe:.3e} rad): quantisation alone would trip the following-error and stuck-encoder checks",
                        number = k + 1
                    ),
                );
            }
        }
        errs
    }
}

/// A fault that stopped the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopFault {
    /// Stable kind: a card error kind (`watchdog`, `amplifier_fault`, ...), a supervisor
    /// trip (`following_error`, `encoder_jump`, ...) or a loop fault (`missed_ticks`,
    /// `timeout`, `overrun`, `trajectory`, `controller`, `output`, `internal`).
    pub kind: String,
    /// Tick sequence number at which it was detected (0 = during start-up).
    pub tick: u64,
    /// What happened.
    pub message: String,
}

/// How the loop ended.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopEnd {
    /// The run reached its end by card time.
    Completed,
    /// A fault stopped the loop; outputs were zeroed the same tick.
    Faulted(LoopFault),
    /// An interrupt (Ctrl-C) asked for an orderly stop.
    Interrupted,
}

/// What the loop measured.
#[derive(Debug, Clone)]
pub struct LoopOutcome {
    /// How it ended.
    pub end: LoopEnd,
    /// Ticks executed (= rows recorded).
    pub ticks: u64,
    /// Card time covered, s (sequence number of the last tick x period).
    pub sim_time_s: f64,
    /// Final adaptive gains.
    pub gains_final: [[f64; 3]; AXES],
    /// Ticks with a saturated command.
    pub saturated_ticks: u64,
    /// Ticks the card reported missed.
    pub missed_ticks: u64,
    /// `Timeout`s from `wait_tick`, retried.
    pub timeouts: u64,
    /// Largest following error per axis, rad.
    pub max_following_error_rad: [f64; AXES],
}

/// One experiment on one card: the parts the loop closes, borrowed for the run.
pub struct ServoLoop<'a, C: MotionCard, K: ?Sized, R: ?Sized, S: ?Sized> {
    /// The card.
    pub card: &'a mut C,
    /// The controller.
    pub controller: &'a mut K,
    /// The reference.
    pub reference: &'a mut R,
    /// Where each tick's record goes.
    pub sink: &'a mut S,
    /// The true plant state, for simulated cards (`None` on a real card).
    pub truth: Option<&'a dyn TruthProbe<C>>,
    /// The supervisor.
    pub supervisor: &'a mut Supervisor,
    /// Wall-clock pacing (`None`: as fast as the card ticks).
    pub pacer: Option<&'a mut WallPacer>,
    /// Polled once per tick: `true` asks for an orderly stop.
    pub interrupted: &'a dyn Fn() -> bool,
}

fn card_fault<E: servolab_hal::Error>(e: &E, tick: u64) -> LoopFault {
    LoopFault {
        kind: e.kind().as_str().to_string(),
        tick,
        message: e.to_string(),
    }
}

impl<C, K, R, S> ServoLoop<'_, C, K, R, S>
where
    C: MotionCard,
    K: ServoController + ?Sized,
    R: Reference + ?Sized,
    S: Sink + ?Sized,
{
    /// Run the loop to its end by card time, to the first fault, or to an interrupt. On
    /// every exit path the card is put into its safe state before this returns (and if
    /// it unwinds).
    pub fn run(self, plan: &LoopPlan) -> LoopOutcome {
        let mut outcome = LoopOutcome {
            end: LoopEnd::Completed,
            ticks: 0,
            sim_time_s: 0.0,
            gains_final: [[0.0; 3]; AXES],
            saturated_ticks: 0,
            missed_ticks: 0,
            timeouts: 0,
            max_following_error_rad: [0.0; AXES],
        };
        let ServoLoop {
            card,
            controller,
            reference,
            sink,
            truth,
            supervisor,
            pacer,
            interrupted,
        } = self;
        // The card is held by the HAL's RAII guard for the run: its Drop puts the card in
        // its safe state on every exit path, a panic included.
        let mut guard = SafeStop::new(card);
        let mut ticker = Ticker {
            plan,
            controller,
            reference,
            sink,
            truth,
            supervisor,
            pacer,
            interrupted,
            outcome: &mut outcome,
            rows: 0,
        };
        // A panic anywhere in a tick (a controller, a reference, a sink, a card driver)
        // is caught here, at the loop boundary: the guard below still puts the card in
        // its safe state, and the run ends as a fault of kind `internal`, so the caller
        // still writes its outputs and says why. (With `panic = "abort"` nothing runs:
        // that is what the card's watchdog is for.)
        let caught =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ticker.run(&mut guard)));
        let rows = ticker.rows;
        // `ticker` borrows `outcome` mutably; its last use is above.
        let end = match caught {
            Ok(end) => end,
            Err(payload) => {
                // The tick that panicked was counted but its row never reached the sink.
                outcome.ticks = rows;
                let tick = if plan.period_s > 0.0 {
                    (outcome.sim_time_s / plan.period_s).round() as u64
                } else {
                    outcome.ticks
                };
                let f = LoopFault {
                    kind: "internal".into(),
                    tick,
                    message: format!(
                        "a panic in the servo loop (a bug): {}; the card was put in its safe state",
                        panic_message(payload.as_ref())
                    ),
                };
                tracing::error!(kind = %f.kind, tick = f.tick, "safe stop: {}", f.message);
                LoopEnd::Faulted(f)
            }
        };
        // Every exit path: outputs to zero, amplifiers off. A failure here is reported
        // but cannot be acted on further.
        let safe = guard.finish();
        outcome.end = match (end, safe) {
            (LoopEnd::Completed, Err(e)) => LoopEnd::Faulted(card_fault(&e, outcome.ticks)),
            (end, _) => end,
        };
        outcome
    }
}

/// The text of a panic's payload (`panic!("...")` gives a `&str` or a `String`).
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// The loop's working state for one run.
struct Ticker<'a, 'o, C: MotionCard, K: ?Sized, R: ?Sized, S: ?Sized> {
    plan: &'a LoopPlan,
    controller: &'a mut K,
    reference: &'a mut R,
    sink: &'a mut S,
    truth: Option<&'a dyn TruthProbe<C>>,
    supervisor: &'a mut Supervisor,
    pacer: Option<&'a mut WallPacer>,
    interrupted: &'a dyn Fn() -> bool,
    outcome: &'o mut LoopOutcome,
    /// Rows the sink accepted.
    rows: u64,
}

/// Feedback state carried from tick to tick.
struct Track {
    fb: Feedback,
    unwrap: [EncoderUnwrapper; AXES],
    counts: [i64; AXES],
    meas: Measurement,
    last_seq: u64,
}

impl<C, K, R, S> Ticker<'_, '_, C, K, R, S>
where
    C: MotionCard,
    K: ServoController + ?Sized,
    R: Reference + ?Sized,
    S: Sink + ?Sized,
{
    fn run(&mut self, guard: &mut SafeStop<&mut C>) -> LoopEnd {
        let end = self.ticks(guard);
        let sup = &*self.supervisor;
        self.outcome.saturated_ticks = sup.saturated_ticks;
        self.outcome.max_following_error_rad = sup.max_following_error_rad;
        if self.outcome.saturated_ticks > 0 {
            tracing::warn!(
                saturated_ticks = self.outcome.saturated_ticks,
                ticks = self.outcome.ticks,
                "the torque command was saturated during part of the run"
            );
        }
        if self.outcome.missed_ticks > 0 {
            tracing::warn!(
                missed_ticks = self.outcome.missed_ticks,
                "the card missed servo ticks during the run"
            );
        }
        if self.outcome.timeouts > 0 {
            tracing::warn!(
                timeouts = self.outcome.timeouts,
                "the card timed out waiting for a tick during the run (retried)"
            );
        }
        if let LoopEnd::Faulted(f) = &end {
            tracing::error!(kind = %f.kind, tick = f.tick, "safe stop: {}", f.message);
        }
        end
    }

    fn ticks(&mut self, guard: &mut SafeStop<&mut C>) -> LoopEnd {
        let plan = self.plan;
        let axes = plan.axes.min(AXES);
        let card: &mut C = guard;
        // Bumpless start, in the order a drive is brought up: configure, then read the
        // encoders and prime the unwrappers, the reference and the controller (filters
        // at the measured position, integrators and adaptive gains at their initial
        // values) while the amplifiers are still off, then enable with a zero command
        // latched, then start the timer. The command therefore tracks the feedback
        // before power is applied.
        if let Err(e) = card.configure(&plan.card) {
            return LoopEnd::Faulted(card_fault(&e, 0));
        }
        let mut tr = Track {
            fb: Feedback::default(),
            unwrap: [EncoderUnwrapper::new(plan.counter_bits); AXES],
            counts: [0; AXES],
            meas: Measurement::default(),
            last_seq: 0,
        };
        if let Err(e) = card.read(&mut tr.fb) {
            return LoopEnd::Faulted(card_fault(&e, 0));
        }
        for a in 0..axes {
            tr.counts[a] = tr.unwrap[a].update(tr.fb.raw_counts[a]);
            tr.meas.pos_rad[a] = tr.counts[a] as f64 * plan.rad_per_count[a];
        }
        if let Err(e) = self.reference.start(&tr.meas.pos_rad) {
            return LoopEnd::Faulted(LoopFault {
                kind: "trajectory".into(),
                tick: 0,
                message: format!("the reference cannot start: {e}"),
            });
        }
        self.controller.reset(&tr.meas);
        let mut cmd = Command::zero(axes);
        let start = (|| {
            card.enable()?;
            card.write(&cmd)?;
            card.start()
        })();
        if let Err(e) = start {
            return LoopEnd::Faulted(card_fault(&e, 0));
        }
        if let Some(p) = self.pacer.as_deref_mut() {
            p.restart();
        }

        let mut rec = TickRecord::default();
        let mut applied = [0.0; AXES];
        // The command the card holds: the last one written (zero at the start).
        let mut latched_dac_v = [0.0; AXES];
        let mut warned_saturation = false;
        let mut warned_missed = false;
        let mut consecutive_timeouts = 0u32;
        let ticks_per_second = ((1.0 / plan.period_s).round() as u64).max(1);
        let mut missed_window = (0u64, 0u64); // (second of card time, ticks missed in it)
        // The DAC's step and code limits, taken once for the run.
        let dac = plan.card.dac.quantiser();

        while tr.last_seq < plan.end_seq {
            if (self.interrupted)() {
                return LoopEnd::Interrupted;
            }
            rec.late_ns = 0;
            if let Some(p) = self.pacer.as_deref_mut() {
                let ev = p.wait();
                rec.late_ns = ev.late_ns;
                if ev.fault {
                    return LoopEnd::Faulted(LoopFault {
                        kind: "overrun".into(),
                        tick: tr.last_seq + 1,
                        message: format!(
                            "the loop fell behind the wall clock: {} overruns, {} servo periods lost (overrun_policy = \"fault\")",
                            p.overruns, p.missed_periods
                        ),
                    });
                }
            }
            // A card error in this period: a fault latched during `wait_tick` (watchdog,
            // drive alarm, broken encoder line), a timeout, or a failed `read`.
            let tick = match card.wait_tick() {
                Ok(t) => match card.read(&mut tr.fb) {
                    Ok(()) => t,
                    Err(e) => {
                        // the read itself failed: no feedback to log, and it is not retried
                        let f = card_fault(&e, t.seq);
                        self.fault_row(card, &mut rec, &mut tr, t.seq, t.missed_ticks, false);
                        return LoopEnd::Faulted(f);
                    }
                },
                Err(e) if e.kind() == ErrorKind::Timeout => {
                    self.outcome.timeouts += 1;
                    consecutive_timeouts += 1;
                    if consecutive_timeouts > plan.timeout_retries {
                        let seq = tr.last_seq + 1;
                        let _ = card.safe_state();
                        return LoopEnd::Faulted(LoopFault {
                            kind: "timeout".into(),
                            tick: seq,
                            message: format!(
                                "{consecutive_timeouts} consecutive timeouts waiting for a tick (retry limit {}): {e}",
                                plan.timeout_retries
                            ),
                        });
                    }
                    if consecutive_timeouts == 1 {
                        tracing::warn!(
                            after_tick = tr.last_seq,
                            limit = plan.timeout_retries,
                            "the card timed out waiting for a tick; retrying: {e}"
                        );
                    }
                    continue;
                }
                Err(e) => {
                    // Safe state first, then log the faulting tick's row like every other
                    // trip, with what the card still shows.
                    let _ = card.safe_state();
                    let read_ok = card.read(&mut tr.fb).is_ok();
                    let seq = if read_ok && tr.fb.tick.seq > tr.last_seq {
                        tr.fb.tick.seq
                    } else {
                        tr.last_seq + 1
                    };
                    let missed = if read_ok { tr.fb.tick.missed_ticks } else { 0 };
                    let f = card_fault(&e, seq);
                    self.fault_row(card, &mut rec, &mut tr, seq, missed, read_ok);
                    return LoopEnd::Faulted(f);
                }
            };
            consecutive_timeouts = 0;
            if tick.seq > plan.end_seq {
                // The host woke up after the run's end: every period up to the end was
                // missed, and the tick it got lies outside the run, so it is not executed
                // (the run covers its duration in card time, not more).
                let missed = plan.end_seq - tr.last_seq;
                self.outcome.missed_ticks += missed;
                self.outcome.sim_time_s = plan.end_seq as f64 * plan.period_s;
                if missed > plan.missed.max_per_event {
                    let _ = card.safe_state();
                    return LoopEnd::Faulted(LoopFault {
                        kind: "missed_ticks".into(),
                        tick: plan.end_seq,
                        message: format!(
                            "the card missed the last {missed} servo ticks of the run (limit {})",
                            plan.missed.max_per_event
                        ),
                    });
                }
                break;
            }
            tr.last_seq = tick.seq;
            self.outcome.ticks += 1;
            self.outcome.missed_ticks += tick.missed_ticks;
            let t = tick.seq as f64 * plan.period_s;
            self.outcome.sim_time_s = t;

            let mut step_counts = [0i64; AXES];
            for (a, step) in step_counts.iter_mut().enumerate().take(axes) {
                let c = tr.unwrap[a].update(tr.fb.raw_counts[a]);
                *step = c - tr.counts[a];
                tr.counts[a] = c;
                tr.meas.pos_rad[a] = c as f64 * plan.rad_per_count[a];
            }

            // Reference at this tick.
            let mut sample = RefSample::default();
            let ref_result = self.reference.sample(t, &mut sample);

            if tick.missed_ticks > 0 {
                self.controller.missed_periods(tick.missed_ticks);
            }
            // The controller writes its output straight into the record (cleared first,
            // as a fresh output would be): no per-tick copies of the 128-byte output.
            // Until the next tick's step, `rec.out` is also the last output a fault row
            // shows (sinks only annotate `rec.eval`).
            rec.out = ControlOutput::default();
            let ctrl_result = if ref_result.is_ok() {
                self.controller
                    .step(&tr.meas, &sample.setpoint, &applied, &mut rec.out)
            } else {
                Ok(())
            };

            // Fill the record before any trip so a faulting tick is logged too.
            rec.seq = tick.seq;
            rec.time_s = t;
            rec.setpoint = sample.setpoint;
            rec.tool_ref_m = sample.tool_m;
            rec.segment = sample.segment;
            rec.meas_pos_rad = tr.meas.pos_rad;
            rec.counts = tr.counts;
            rec.missed_ticks = tick.missed_ticks;
            rec.has_truth = self.read_truth(&*card, &mut rec);
            rec.fault = false;

            if let Err(e) = ref_result {
                return self.fault_tick(
                    card,
                    &mut rec,
                    "trajectory",
                    format!("reference left the workspace: {e}"),
                );
            }
            if let Err(e) = ctrl_result {
                return self.fault_tick(card, &mut rec, "controller", e.to_string());
            }
            if tick.missed_ticks > 0 {
                let second = tick.seq / ticks_per_second;
                if second != missed_window.0 {
                    missed_window = (second, 0);
                }
                missed_window.1 += tick.missed_ticks;
                if tick.missed_ticks > plan.missed.max_per_event {
                    let msg = format!(
                        "the card missed {} servo ticks at once (limit {})",
                        tick.missed_ticks, plan.missed.max_per_event
                    );
                    return self.fault_tick(card, &mut rec, "missed_ticks", msg);
                }
                if missed_window.1 > plan.missed.max_per_second {
                    let msg = format!(
                        "the card missed {} servo ticks within one second (limit {})",
                        missed_window.1, plan.missed.max_per_second
                    );
                    return self.fault_tick(card, &mut rec, "missed_ticks", msg);
                }
                if !warned_missed {
                    warned_missed = true;
                    tracing::warn!(
                        tick = tick.seq,
                        missed = tick.missed_ticks,
                        limit = plan.missed.max_per_event,
                        "the card missed servo ticks (tolerated; the total is in summary loop.missed_ticks)"
                    );
                }
            }
            if let Err(trip) = self.supervisor.check_feedback(
                &step_counts,
                &tr.meas.pos_rad,
                &rec.out.vel_est_rad_s,
                &rec.setpoint.pos_rad,
                &rec.setpoint.vel_rad_s,
                plan.check_following,
            ) {
                return self.fault_tick(card, &mut rec, trip.kind(), trip.message());
            }
            let mut torque = rec.out.torque_nm;
            rec.saturated = match self.supervisor.limit_command(&mut torque) {
                Ok(s) => s,
                Err(trip) => {
                    return self.fault_tick(card, &mut rec, trip.kind(), trip.message());
                }
            };
            for a in 0..axes {
                let v = torque[a] * plan.volts_per_nm[a];
                cmd.dac_v[a] = v;
                // What the drive will really apply: the DAC's quantised, saturated output.
                applied[a] = dac.quantise_v(v) / plan.volts_per_nm[a];
            }
            if rec.saturated && !warned_saturation {
                warned_saturation = true;
                tracing::warn!(
                    tick = tick.seq,
                    torque_nm = ?&rec.out.torque_nm[..axes],
                    "torque command saturated at the supervisor's limit (a degradation, not a trip; the count is in summary loop.saturated_ticks)"
                );
            }
            rec.torque_cmd_nm = torque;
            let hung = plan.stop_writing_at_tick.is_some_and(|k| tick.seq >= k);
            if hung {
                // Nothing is written: the card goes on applying the last command it
                // got, and the log says so (not the command that never left the host).
                rec.dac_v = latched_dac_v;
            } else {
                if let Err(e) = card.write(&cmd) {
                    let f = card_fault(&e, tick.seq);
                    return self.fault_tick(card, &mut rec, &f.kind, f.message);
                }
                rec.dac_v = [cmd.dac_v[0], cmd.dac_v[1]];
                latched_dac_v = rec.dac_v;
            }
            self.outcome.gains_final = rec.out.gains;
            if let Err(e) = self.sink.record(&mut rec) {
                return LoopEnd::Faulted(LoopFault {
                    kind: "output".into(),
                    tick: tick.seq,
                    message: format!("cannot write outputs: {e}"),
                });
            }
            self.rows += 1;
        }
        LoopEnd::Completed
    }

    fn read_truth(&self, card: &C, rec: &mut TickRecord) -> bool {
        match self.truth {
            Some(p) => p.true_state(card, &mut rec.truth),
            None => false,
        }
    }

    /// Log the row of a tick in which the card reported a fault: the feedback it still
    /// shows (`fb_ok = false`: none, the measurement columns are NaN), the reference, the
    /// controller's last estimates and gains, and a zero command (the outputs are off).
    fn fault_row(
        &mut self,
        card: &mut C,
        rec: &mut TickRecord,
        tr: &mut Track,
        seq: u64,
        missed_ticks: u64,
        fb_ok: bool,
    ) {
        let plan = self.plan;
        let axes = plan.axes.min(AXES);
        let t = seq as f64 * plan.period_s;
        for a in 0..axes {
            if fb_ok {
                tr.counts[a] = tr.unwrap[a].update(tr.fb.raw_counts[a]);
                tr.meas.pos_rad[a] = tr.counts[a] as f64 * plan.rad_per_count[a];
            } else {
                tr.meas.pos_rad[a] = f64::NAN;
            }
        }
        let mut sample = RefSample::default();
        if self.reference.sample(t, &mut sample).is_err() {
            sample.setpoint = Setpoint {
                pos_rad: [f64::NAN; AXES],
                vel_rad_s: [f64::NAN; AXES],
                acc_rad_s2: [f64::NAN; AXES],
            };
        }
        rec.seq = seq;
        rec.time_s = t;
        rec.setpoint = sample.setpoint;
        rec.tool_ref_m = sample.tool_m;
        rec.segment = sample.segment;
        rec.meas_pos_rad = tr.meas.pos_rad;
        rec.counts = tr.counts;
        // `rec.out` still holds the last tick's output (the controller writes it in
        // place; no tick has stepped since): keep its estimates and gains.
        let last_out = rec.out;
        rec.out = ControlOutput {
            vel_est_rad_s: last_out.vel_est_rad_s,
            gains: last_out.gains,
            ..ControlOutput::default()
        };
        rec.missed_ticks = missed_ticks;
        rec.saturated = false;
        rec.late_ns = 0;
        rec.has_truth = self.read_truth(&*card, rec);
        rec.fault = true;
        self.outcome.ticks += 1;
        self.outcome.missed_ticks += missed_ticks;
        self.outcome.sim_time_s = t;
        self.outcome.gains_final = last_out.gains;
        rec.torque_cmd_nm = [0.0; AXES];
        rec.dac_v = [0.0; AXES];
        let _ = self.sink.record(rec);
        self.rows += 1;
    }

    /// Stop on a fault detected in the current tick: outputs to zero in this tick, log
    /// the row with a zero command, report.
    fn fault_tick(
        &mut self,
        card: &mut C,
        rec: &mut TickRecord,
        kind: &str,
        message: String,
    ) -> LoopEnd {
        let _ = card.safe_state();
        rec.torque_cmd_nm = [0.0; AXES];
        rec.dac_v = [0.0; AXES];
        rec.fault = true;
        let _ = self.sink.record(rec);
        self.rows += 1;
        LoopEnd::Faulted(LoopFault {
            kind: kind.to_string(),
            tick: rec.seq,
            message,
        })
    }
}
