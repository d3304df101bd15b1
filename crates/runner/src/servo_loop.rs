//! The servo loop: one tick is `wait_tick -> read -> controller -> supervisor -> write`,
//! through the [`MotionCard`] trait only.
//!
//! The loop is generic over the card, the controller and the recorder, allocates
//! nothing per tick, and reads the wall clock only through the optional [`WallPacer`].
//! The simulation's true state reaches the recorder through [`TruthProbe`], a separate,
//! clearly named path the controller never sees.

use servolab_hal::{CardConfig, Command, Feedback, MotionCard};

use crate::controller::{AXES, ControlOutput, Measurement, ServoController, Setpoint};
use crate::metrics::ErrorStats;
use crate::pacer::WallPacer;
use crate::reference::{CircleTrajectory, VelocitySetpoint};
use crate::supervisor::Supervisor;

/// The true plant state, for evaluation only.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrueState {
    /// Joint angles, rad.
    pub q_rad: [f64; AXES],
    /// Joint velocities, rad/s.
    pub qd_rad_s: [f64; AXES],
    /// Friction torque at the joints, N m.
    pub friction_nm: [f64; AXES],
    /// External disturbance at the joints, N m.
    pub disturbance_nm: [f64; AXES],
}

/// Sim-only access to the true plant state. A real card implements it by returning
/// `false` (nothing known beyond the encoders).
pub trait TruthProbe {
    /// Fill `out` with the true state; `false` when the backend cannot know it.
    fn true_state(&self, out: &mut TrueState) -> bool;
}

/// The reference generator of a run.
#[derive(Debug, Clone)]
pub enum ReferenceSource {
    /// Motor: a velocity set-point (position reference is its integral).
    Velocity(VelocitySetpoint),
    /// Arm: a circle through the inverse kinematics.
    Circle(Box<CircleTrajectory>),
}

/// Everything one tick produced, handed to the recorder.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickRecord {
    /// Tick sequence number from the card (1 = first period after start).
    pub seq: u64,
    /// Time of the tick, s (`seq * period`).
    pub time_s: f64,
    /// Reference.
    pub reference: Setpoint,
    /// Tool reference (circle), m.
    pub tool_ref_m: [f64; 2],
    /// Measured joint angles, rad.
    pub meas_pos_rad: [f64; AXES],
    /// Unwrapped encoder counts.
    pub counts: [i64; AXES],
    /// Controller output.
    pub out: ControlOutput,
    /// Torque command after the supervisor (joint side), N m.
    pub torque_cmd_nm: [f64; AXES],
    /// DAC voltage written.
    pub dac_v: [f64; AXES],
    /// True state (valid when `has_truth`).
    pub truth: TrueState,
    /// Whether `truth` is valid.
    pub has_truth: bool,
    /// Tool point from the encoder-measured joints, m (circle only).
    pub tool_meas_m: [f64; 2],
    /// Tool point from the true joints, m (circle only).
    pub tool_true_m: [f64; 2],
    /// Contour error from the encoder-measured joints, m (circle only).
    pub contour_meas_m: f64,
    /// Contour error from the true joints, m (circle only).
    pub contour_true_m: f64,
    /// The command was saturated this tick.
    pub saturated: bool,
    /// Ticks the card reported missed before this one.
    pub missed_ticks: u64,
    /// Wake-up lateness of this tick (realtime only), ns.
    pub late_ns: u64,
}

/// Receives every tick's record (the CSV writer, plot buffers).
pub trait Recorder {
    /// Record one tick. An error stops the loop safely (outputs are lost otherwise).
    fn record(&mut self, rec: &TickRecord) -> std::io::Result<()>;
}

/// A fault that stopped the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopFault {
    /// Stable kind: a card error kind (`watchdog`, `amplifier_fault`, ...) or a
    /// supervisor trip (`following_error`, `encoder_fault`, ...).
    pub kind: String,
    /// Tick sequence number at which it was detected (0 = during start-up).
    pub tick: u64,
    /// What happened.
    pub message: String,
}

/// How the loop ended.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopEnd {
    /// All ticks ran.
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
    /// Simulated/controlled time covered, s.
    pub sim_time_s: f64,
    /// Contour error from the encoders, m (circle).
    pub contour_meas: ErrorStats,
    /// Contour error from the true state, m (circle).
    pub contour_true: ErrorStats,
    /// Velocity error from the encoder estimate, rad/s (motor).
    pub vel_err_meas: ErrorStats,
    /// Velocity error from the true state, rad/s (motor).
    pub vel_err_true: ErrorStats,
    /// Final observer gains.
    pub gains_final: [[f64; 3]; AXES],
    /// Ticks with a saturated command.
    pub saturated_ticks: u64,
    /// Ticks the card reported missed.
    pub missed_ticks: u64,
    /// Largest following error per axis, rad.
    pub max_following_error_rad: [f64; AXES],
}

/// Fixed parameters of one loop run.
#[derive(Debug, Clone)]
pub struct LoopPlan {
    /// Card configuration to apply.
    pub card: CardConfig,
    /// Encoder counter width, bits.
    pub counter_bits: u8,
    /// Number of ticks to run.
    pub ticks: u64,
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
    /// Start of the metrics window, s.
    pub metrics_start_s: f64,
    /// Simulate a hung controller: stop writing from this tick on.
    pub stop_writing_at_tick: Option<u64>,
    /// Largest number of ticks the card may miss at once before the run faults.
    pub max_missed_ticks: u64,
}

fn card_fault<E: servolab_hal::Error>(e: &E, tick: u64) -> LoopFault {
    LoopFault {
        kind: e.kind().as_str().to_string(),
        tick,
        message: e.to_string(),
    }
}

/// Run the loop to completion or to the first fault. On every exit path the card is put
/// into its safe state before this returns.
#[allow(clippy::too_many_arguments)]
pub fn run_loop<C, K, R>(
    card: &mut C,
    controller: &mut K,
    reference: &ReferenceSource,
    supervisor: &mut Supervisor,
    plan: &LoopPlan,
    recorder: &mut R,
    mut pacer: Option<&mut WallPacer>,
    interrupted: &dyn Fn() -> bool,
) -> LoopOutcome
where
    C: MotionCard + TruthProbe,
    K: ServoController,
    R: Recorder,
{
    let mut outcome = LoopOutcome {
        end: LoopEnd::Completed,
        ticks: 0,
        sim_time_s: 0.0,
        contour_meas: ErrorStats::default(),
        contour_true: ErrorStats::default(),
        vel_err_meas: ErrorStats::default(),
        vel_err_true: ErrorStats::default(),
        gains_final: [[0.0; 3]; AXES],
        saturated_ticks: 0,
        missed_ticks: 0,
        max_following_error_rad: [0.0; AXES],
    };
    let end = run_ticks(
        card,
        controller,
        reference,
        supervisor,
        plan,
        recorder,
        &mut pacer,
        interrupted,
        &mut outcome,
    );
    // Every exit path: outputs to zero, amplifiers off. A failure here is reported but
    // cannot be acted on further.
    let safe = card.safe_state();
    outcome.end = match (end, safe) {
        (LoopEnd::Completed, Err(e)) => LoopEnd::Faulted(card_fault(&e, outcome.ticks)),
        (end, _) => end,
    };
    outcome.saturated_ticks = supervisor.saturated_ticks;
    outcome.max_following_error_rad = supervisor.max_following_error_rad;
    if outcome.saturated_ticks > 0 {
        tracing::warn!(
            saturated_ticks = outcome.saturated_ticks,
            ticks = outcome.ticks,
            "the torque command was saturated during part of the run"
        );
    }
    if outcome.missed_ticks > 0 {
        tracing::warn!(
            missed_ticks = outcome.missed_ticks,
            "the card missed servo ticks during the run"
        );
    }
    if let LoopEnd::Faulted(f) = &outcome.end {
        tracing::error!(kind = %f.kind, tick = f.tick, "safe stop: {}", f.message);
    }
    outcome
}

#[allow(clippy::too_many_arguments)]
fn run_ticks<C, K, R>(
    card: &mut C,
    controller: &mut K,
    reference: &ReferenceSource,
    supervisor: &mut Supervisor,
    plan: &LoopPlan,
    recorder: &mut R,
    pacer: &mut Option<&mut WallPacer>,
    interrupted: &dyn Fn() -> bool,
    outcome: &mut LoopOutcome,
) -> LoopEnd
where
    C: MotionCard + TruthProbe,
    K: ServoController,
    R: Recorder,
{
    let axes = plan.axes.min(AXES);
    // Bumpless start, in the order a drive is brought up: configure, then read the
    // encoders and prime the unwrappers and the controller (filters at the measured
    // position, integrators and adaptive gains at their initial values) while the
    // amplifiers are still off, then enable with a zero command latched, then start the
    // timer. The command therefore tracks the feedback before power is applied.
    if let Err(e) = card.configure(&plan.card) {
        return LoopEnd::Faulted(card_fault(&e, 0));
    }
    let mut fb = Feedback::default();
    if let Err(e) = card.read(&mut fb) {
        return LoopEnd::Faulted(card_fault(&e, 0));
    }
    let mut unwrap = [servolab_hal::EncoderUnwrapper::new(plan.counter_bits); AXES];
    let mut counts = [0i64; AXES];
    let mut meas = Measurement::default();
    for a in 0..axes {
        counts[a] = unwrap[a].update(fb.raw_counts[a]);
        meas.pos_rad[a] = counts[a] as f64 * plan.rad_per_count[a];
    }
    controller.reset(&meas);
    let mut cmd = Command::zero(axes);
    let start = (|| {
        card.enable()?;
        card.write(&cmd)?;
        card.start()
    })();
    if let Err(e) = start {
        return LoopEnd::Faulted(card_fault(&e, 0));
    }
    if let Some(p) = pacer.as_deref_mut() {
        p.restart();
    }

    let mut rec = TickRecord::default();
    let mut applied = [0.0; AXES];
    let mut motor_pos_ref = meas.pos_rad[0];
    let mut last_seq = 0u64;
    let mut last_out = ControlOutput::default();
    let mut warned_saturation = false;
    let mut warned_missed = false;
    let dac = plan.card.dac;

    for _ in 0..plan.ticks {
        if interrupted() {
            return LoopEnd::Interrupted;
        }
        rec.late_ns = 0;
        if let Some(p) = pacer.as_deref_mut() {
            let ev = p.wait();
            rec.late_ns = ev.late_ns;
            if ev.fault {
                return LoopEnd::Faulted(LoopFault {
                    kind: "overrun".into(),
                    tick: last_seq + 1,
                    message: "too many consecutive overruns of the servo period".into(),
                });
            }
        }
        // A card error in this period: a fault latched during `wait_tick` (watchdog,
        // drive alarm, broken encoder line) or a failed `read`.
        let card_step = match card.wait_tick() {
            Ok(t) => card.read(&mut fb).map(|()| t).map_err(|e| (e, Some(t))),
            Err(e) => Err((e, None)),
        };
        let tick = match card_step {
            Ok(t) => t,
            Err((e, read_failed_after)) => {
                // Safe state first, then log the faulting tick's row like every other trip.
                let _ = card.safe_state();
                let (seq, missed_ticks, fb_ok) = match read_failed_after {
                    // the read itself failed: no feedback to log, and it is not retried
                    Some(t) => (t.seq, t.missed_ticks, false),
                    // wait_tick failed: log what the card still shows
                    None => {
                        let read_ok = card.read(&mut fb).is_ok();
                        let seq = if read_ok && fb.tick.seq > last_seq {
                            fb.tick.seq
                        } else {
                            last_seq + 1
                        };
                        let missed = if read_ok { fb.tick.missed_ticks } else { 0 };
                        (seq, missed, read_ok)
                    }
                };
                let f = card_fault(&e, seq);
                let ctx = FaultRow {
                    seq,
                    missed_ticks,
                    last_out: &last_out,
                };
                record_fault_row(
                    card,
                    recorder,
                    reference,
                    plan,
                    &mut rec,
                    &mut unwrap,
                    &mut counts,
                    &mut meas,
                    motor_pos_ref,
                    fb_ok.then_some(&fb),
                    &ctx,
                    outcome,
                );
                return LoopEnd::Faulted(f);
            }
        };
        last_seq = tick.seq;
        outcome.ticks += 1;
        outcome.missed_ticks += tick.missed_ticks;
        let t = tick.seq as f64 * plan.period_s;
        outcome.sim_time_s = t;

        let mut step_counts = [0i64; AXES];
        for a in 0..axes {
            let c = unwrap[a].update(fb.raw_counts[a]);
            step_counts[a] = c - counts[a];
            counts[a] = c;
            meas.pos_rad[a] = c as f64 * plan.rad_per_count[a];
        }

        // Reference at this tick.
        let mut r = Setpoint::default();
        let mut tool_ref = [0.0; 2];
        match reference {
            ReferenceSource::Velocity(v) => {
                let w = v.velocity_rad_s(t);
                motor_pos_ref += w * plan.period_s;
                r.vel_rad_s[0] = w;
                r.pos_rad[0] = motor_pos_ref;
            }
            ReferenceSource::Circle(c) => match c.at(t) {
                Ok(p) => {
                    r.pos_rad = p.q_rad;
                    r.vel_rad_s = p.qd_rad_s;
                    tool_ref = p.tool_m;
                }
                Err(e) => {
                    return fault_tick(
                        card,
                        recorder,
                        &mut rec,
                        tick.seq,
                        "trajectory",
                        format!("reference left the workspace: {e}"),
                    );
                }
            },
        }

        let mut out = ControlOutput::default();
        let ctrl_result = controller.step(&meas, &r, &applied, &mut out);
        last_out = out;

        // Fill the record before any trip so a faulting tick is logged too.
        rec.seq = tick.seq;
        rec.time_s = t;
        rec.reference = r;
        rec.tool_ref_m = tool_ref;
        rec.meas_pos_rad = meas.pos_rad;
        rec.counts = counts;
        rec.out = out;
        rec.missed_ticks = tick.missed_ticks;
        rec.has_truth = card.true_state(&mut rec.truth);
        if let ReferenceSource::Circle(c) = reference {
            rec.tool_meas_m = c.forward_kinematics(meas.pos_rad);
            rec.contour_meas_m = c.contour_error_m(rec.tool_meas_m);
            if rec.has_truth {
                rec.tool_true_m = c.forward_kinematics(rec.truth.q_rad);
                rec.contour_true_m = c.contour_error_m(rec.tool_true_m);
            } else {
                rec.tool_true_m = [f64::NAN; 2];
                rec.contour_true_m = f64::NAN;
            }
        }

        if let Err(e) = ctrl_result {
            return fault_tick(
                card,
                recorder,
                &mut rec,
                tick.seq,
                "controller",
                e.to_string(),
            );
        }
        if tick.missed_ticks > plan.max_missed_ticks {
            let msg = format!(
                "the card missed {} servo ticks (limit {})",
                tick.missed_ticks, plan.max_missed_ticks
            );
            return fault_tick(card, recorder, &mut rec, tick.seq, "missed_ticks", msg);
        }
        if tick.missed_ticks > 0 && !warned_missed {
            warned_missed = true;
            tracing::warn!(
                tick = tick.seq,
                missed = tick.missed_ticks,
                limit = plan.max_missed_ticks,
                "the card missed servo ticks (tolerated; the total is in summary loop.missed_ticks)"
            );
        }
        if let Err(trip) = supervisor.check_feedback(
            &step_counts,
            &meas.pos_rad,
            &out.vel_est_rad_s,
            &r.pos_rad,
            &r.vel_rad_s,
            plan.check_following,
        ) {
            return fault_tick(
                card,
                recorder,
                &mut rec,
                tick.seq,
                trip.kind(),
                trip.message(),
            );
        }
        let mut torque = out.torque_nm;
        rec.saturated = match supervisor.limit_command(&mut torque) {
            Ok(s) => s,
            Err(trip) => {
                return fault_tick(
                    card,
                    recorder,
                    &mut rec,
                    tick.seq,
                    trip.kind(),
                    trip.message(),
                );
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
                torque_nm = ?&out.torque_nm[..axes],
                "torque command saturated at the supervisor's limit (a degradation, not a trip; the count is in summary loop.saturated_ticks)"
            );
        }
        rec.torque_cmd_nm = torque;
        rec.dac_v = [cmd.dac_v[0], cmd.dac_v[1]];
        let hung = plan.stop_writing_at_tick.is_some_and(|k| tick.seq >= k);
        if !hung && let Err(e) = card.write(&cmd) {
            let f = card_fault(&e, tick.seq);
            return fault_tick(card, recorder, &mut rec, tick.seq, &f.kind, f.message);
        }

        // Metrics over the window.
        if t >= plan.metrics_start_s {
            match reference {
                ReferenceSource::Circle(_) => {
                    outcome.contour_meas.push(rec.contour_meas_m);
                    if rec.has_truth {
                        outcome.contour_true.push(rec.contour_true_m);
                    }
                }
                ReferenceSource::Velocity(_) => {
                    outcome
                        .vel_err_meas
                        .push(r.vel_rad_s[0] - out.vel_est_rad_s[0]);
                    if rec.has_truth {
                        outcome
                            .vel_err_true
                            .push(r.vel_rad_s[0] - rec.truth.qd_rad_s[0]);
                    }
                }
            }
        }
        outcome.gains_final = out.gains;
        if let Err(e) = recorder.record(&rec) {
            return LoopEnd::Faulted(LoopFault {
                kind: "output".into(),
                tick: tick.seq,
                message: format!("cannot write outputs: {e}"),
            });
        }
    }
    LoopEnd::Completed
}

/// What the row of a tick the card faulted in needs beyond the loop state.
struct FaultRow<'a> {
    seq: u64,
    missed_ticks: u64,
    /// The controller's last output: its estimates and gains are the state at the fault.
    last_out: &'a ControlOutput,
}

/// Log the row of a tick in which the card reported a fault: the feedback it still shows
/// (`None`: the card gave none, the measurement columns are NaN), the reference, the
/// controller's last estimates and gains, and a zero command (the outputs are off).
#[allow(clippy::too_many_arguments)]
fn record_fault_row<C: MotionCard + TruthProbe, R: Recorder>(
    card: &mut C,
    recorder: &mut R,
    reference: &ReferenceSource,
    plan: &LoopPlan,
    rec: &mut TickRecord,
    unwrap: &mut [servolab_hal::EncoderUnwrapper; AXES],
    counts: &mut [i64; AXES],
    meas: &mut Measurement,
    motor_pos_ref: f64,
    fb: Option<&Feedback>,
    ctx: &FaultRow<'_>,
    outcome: &mut LoopOutcome,
) {
    let axes = plan.axes.min(AXES);
    let t = ctx.seq as f64 * plan.period_s;
    for a in 0..axes {
        match fb {
            Some(fb) => {
                counts[a] = unwrap[a].update(fb.raw_counts[a]);
                meas.pos_rad[a] = counts[a] as f64 * plan.rad_per_count[a];
            }
            None => meas.pos_rad[a] = f64::NAN,
        }
    }
    let mut r = Setpoint::default();
    let mut tool_ref = [f64::NAN; 2];
    match reference {
        ReferenceSource::Velocity(v) => {
            let w = v.velocity_rad_s(t);
            r.vel_rad_s[0] = w;
            r.pos_rad[0] = motor_pos_ref + w * plan.period_s;
        }
        ReferenceSource::Circle(c) => {
            if let Ok(p) = c.at(t) {
                r.pos_rad = p.q_rad;
                r.vel_rad_s = p.qd_rad_s;
                tool_ref = p.tool_m;
            }
        }
    }
    rec.seq = ctx.seq;
    rec.time_s = t;
    rec.reference = r;
    rec.tool_ref_m = tool_ref;
    rec.meas_pos_rad = meas.pos_rad;
    rec.counts = *counts;
    rec.out = ControlOutput {
        vel_est_rad_s: ctx.last_out.vel_est_rad_s,
        gains: ctx.last_out.gains,
        ..ControlOutput::default()
    };
    rec.missed_ticks = ctx.missed_ticks;
    rec.saturated = false;
    rec.late_ns = 0;
    rec.has_truth = card.true_state(&mut rec.truth);
    if let ReferenceSource::Circle(c) = reference {
        rec.tool_meas_m = c.forward_kinematics(meas.pos_rad);
        rec.contour_meas_m = c.contour_error_m(rec.tool_meas_m);
        if rec.has_truth {
            rec.tool_true_m = c.forward_kinematics(rec.truth.q_rad);
            rec.contour_true_m = c.contour_error_m(rec.tool_true_m);
        } else {
            rec.tool_true_m = [f64::NAN; 2];
            rec.contour_true_m = f64::NAN;
        }
    }
    outcome.ticks += 1;
    outcome.missed_ticks += ctx.missed_ticks;
    outcome.sim_time_s = t;
    outcome.gains_final = ctx.last_out.gains;
    rec.torque_cmd_nm = [0.0; AXES];
    rec.dac_v = [0.0; AXES];
    let _ = recorder.record(rec);
}

/// Stop on a fault detected at `tick`: outputs to zero in this tick, log the row with a
/// zero command, report.
fn fault_tick<C: MotionCard, R: Recorder>(
    card: &mut C,
    recorder: &mut R,
    rec: &mut TickRecord,
    tick: u64,
    kind: &str,
    message: String,
) -> LoopEnd {
    let _ = card.safe_state();
    rec.torque_cmd_nm = [0.0; AXES];
    rec.dac_v = [0.0; AXES];
    let _ = recorder.record(rec);
    LoopEnd::Faulted(LoopFault {
        kind: kind.to_string(),
        tick,
        message,
    })
}
