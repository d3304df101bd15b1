//! The simulated card itself.

use core::f64::consts::TAU;

use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, DacQuantiser, DacSpec, Feedback, Lifecycle,
    MAX_AXES, MotionCard, Operation, TickInfo, wrap_count,
};
use servolab_plant::Plant;

use crate::SimError;
use crate::config::{FaultPlan, GlitchMode, SimCardConfig};
use crate::noise::NoiseSource;

/// Shortest servo period the simulated timer accepts, ns (1 MHz).
pub const MIN_PERIOD_NS: u64 = 1_000;
/// Longest servo period the simulated timer accepts, ns (1 Hz).
pub const MAX_PERIOD_NS: u64 = 1_000_000_000;
/// Longest watchdog the simulated card accepts, ticks.
pub const MAX_WATCHDOG_TICKS: u32 = 1_000_000;

/// A simulated EPCIO-style motion card hosting a plant `P`.
///
/// Implements [`MotionCard`]; controllers use nothing else. The inherent methods
/// ([`SimCard::plant`], [`SimCard::applied_motor_torque_nm`], ...) are the sim-only
/// evaluation path: a real card has no such thing, and a controller must never read
/// them.
///
/// `P` may be unsized: `Box<SimCard<Motor>>` coerces to `Box<SimCard<dyn Plant>>`,
/// which implements `MotionCard` too (through `servolab_hal`'s `Box` forwarding impl),
/// for a plant chosen at run time.
///
/// # Tick semantics
/// Each `wait_tick` simulates one period `T` (or `1 + missed` periods for a
/// [`crate::MissedTicks`] fault), in this order:
/// 1. watchdog: the period counts as silent unless a `write` was accepted since the
///    previous tick; at `watchdog_ticks` consecutive silent periods the card trips;
/// 2. injected faults due at this tick (amplifier fault, encoder loss) are latched;
/// 3. the command latched `transport_delay_ticks` (+ added latency) ticks ago is applied
///    with zero-order hold for the whole period (zero if a fault was just latched);
/// 4. the plant advances by `T`;
/// 5. the encoders are sampled: `floor(motor_angle_rad * counts_per_rev / (2 pi))`
///    (computed in that order, in `f64`), plus injected glitch/noise, wrapped modulo
///    `2^encoder_counter_bits`.
///
/// So a command written after tick `k` acts on the period from `k` to `k+1`, and `read`
/// after tick `k+1` sees the state at its end.
pub struct SimCard<P: ?Sized> {
    config: SimCardConfig,
    caps: Capabilities,
    /// Torque constant per axis, N m/V.
    kt: [f64; MAX_AXES],
    plant_axes: usize,
    /// `caps.dac.lsb_v()`, taken once (the DAC does not change).
    lsb_v: f64,
    /// `caps.dac.quantiser()`, taken once: the step and code limits `write` rounds with.
    dac_q: DacQuantiser,
    /// The encoder counter's mask (what `wrap_count` keeps), taken once.
    counter_mask: u64,
    /// Nothing is injected (an empty fault plan) and the command path has no transport
    /// delay: a tick then skips every fault-injection check and the delay line's
    /// indexing, with the same result (none of them can fire, the delay line of one
    /// slot hands back the command just latched).
    quiet: bool,
    card_cfg: Option<CardConfig>,
    period_s: f64,
    /// The lifecycle state; every transition goes through it.
    life: Lifecycle,
    latched: Option<SimError>,

    // command path
    /// DAC codes latched by the last accepted `write` (zero after enable or a fault).
    latched_code: [i32; MAX_AXES],
    written_since_tick: bool,
    silent_ticks: u64,
    /// Delay line: `delay_line[n % len]` holds the codes latched at lifetime tick `n`.
    delay_line: Vec<[i32; MAX_AXES]>,
    /// Lifetime tick of the command applied in the last period (never moves backwards).
    last_applied_index: u64,
    applied_code: [i32; MAX_AXES],
    applied_torque_nm: [f64; MAX_AXES],
    amps_on: bool,

    // time: `seq` restarts at every `start`, `lifetime_ticks` never does
    seq: u64,
    lifetime_ticks: u64,
    last_tick: TickInfo,

    // inputs
    raw_counts: [u32; MAX_AXES],
    slip_counts: [i64; MAX_AXES],
    amp_fault_input: [bool; MAX_AXES],
    encoder_lost: [Option<u64>; MAX_AXES],
    diverged: Option<SimError>,
    noise: NoiseSource,

    plant: P,
}

impl<P: Plant> SimCard<P> {
    /// Builds an unconfigured card around `plant` (its current state is the start
    /// state). Capabilities follow from `config` and `plant.axes()`. The only
    /// allocation of the card's lifetime (its delay line) happens here.
    pub fn new(plant: P, config: SimCardConfig) -> Result<Self, SimError> {
        let plant_axes = plant.axes();
        config.validate(plant_axes)?;
        let mut counts_per_rev = [0u32; MAX_AXES];
        let mut kt = [0.0; MAX_AXES];
        for axis in 0..plant_axes {
            counts_per_rev[axis] = config.counts_per_rev;
            kt[axis] = config.torque_constant_of(axis);
        }
        let caps = Capabilities {
            axes: plant_axes,
            counts_per_rev,
            encoder_counter_bits: config.encoder_counter_bits,
            dac: DacSpec {
                bits: config.dac_bits,
                range_v: config.dac_range_v,
            },
            min_period_ns: MIN_PERIOD_NS,
            max_period_ns: MAX_PERIOD_NS,
            max_watchdog_ticks: MAX_WATCHDOG_TICKS,
        };
        let delay_len = config.max_delay_ticks() as usize + 1;
        let noise = NoiseSource::new(config.seed);
        let quiet = config.faults == FaultPlan::default() && config.transport_delay_ticks == 0;
        let mut card = SimCard {
            lsb_v: caps.dac.lsb_v(),
            dac_q: caps.dac.quantiser(),
            counter_mask: u64::from(wrap_count(-1, config.encoder_counter_bits)),
            quiet,
            config,
            caps,
            kt,
            plant_axes,
            card_cfg: None,
            period_s: 0.0,
            life: Lifecycle::new(),
            latched: None,
            latched_code: [0; MAX_AXES],
            written_since_tick: false,
            silent_ticks: 0,
            delay_line: vec![[0; MAX_AXES]; delay_len],
            last_applied_index: 0,
            applied_code: [0; MAX_AXES],
            applied_torque_nm: [0.0; MAX_AXES],
            amps_on: false,
            seq: 0,
            lifetime_ticks: 0,
            last_tick: TickInfo::default(),
            raw_counts: [0; MAX_AXES],
            slip_counts: [0; MAX_AXES],
            amp_fault_input: [false; MAX_AXES],
            encoder_lost: [None; MAX_AXES],
            diverged: None,
            noise,
            plant,
        };
        // The counters hold the start position before any tick.
        if let Some(e) = card.sample_encoders() {
            return Err(e);
        }
        Ok(card)
    }

    /// Gives the plant back (evaluation only).
    pub fn into_plant(self) -> P {
        self.plant
    }
}

impl<P: Plant + ?Sized> SimCard<P> {
    /// SIM-ONLY, evaluation only: the hosted plant with its true state. Not part of
    /// [`MotionCard`]; a controller must never read it.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// SIM-ONLY: the motor-shaft torque the plant received during the last simulated
    /// period on `axis`, N m (after DAC quantisation and saturation, delay, and any
    /// fault zeroing). 0 before the first tick and for axes the plant does not have.
    pub fn applied_motor_torque_nm(&self, axis: usize) -> f64 {
        self.applied_torque_nm.get(axis).copied().unwrap_or(0.0)
    }

    /// SIM-ONLY: the DAC voltage that drove `axis` during the last simulated period, V.
    pub fn applied_dac_v(&self, axis: usize) -> f64 {
        self.applied_code
            .get(axis)
            .map_or(0.0, |code| self.caps.dac.volts_for(*code))
    }

    /// SIM-ONLY: whether the amplifier-enable outputs are on (from `enable` until
    /// `disable`, `safe_state` or a fault).
    pub fn amplifiers_enabled(&self) -> bool {
        self.amps_on
    }

    /// SIM-ONLY: the DAC voltage latched on `axis` now, V: what the DAC register holds
    /// for the next period (0 after `enable`, `disable`, `safe_state` or a fault, and
    /// for axes the plant does not have).
    pub fn latched_dac_v(&self, axis: usize) -> f64 {
        self.latched_code
            .get(axis)
            .map_or(0.0, |code| self.caps.dac.volts_for(*code))
    }

    /// The configuration the card was built with.
    pub fn config(&self) -> &SimCardConfig {
        &self.config
    }

    /// Ticks simulated since the card was built, across every start (missed ticks
    /// included).
    pub fn lifetime_ticks(&self) -> u64 {
        self.lifetime_ticks
    }

    /// Outputs to zero and amplifiers off, delay line flushed (the amplifier is off, so
    /// nothing in flight reaches the motor).
    fn outputs_off(&mut self) {
        self.amps_on = false;
        self.latched_code = [0; MAX_AXES];
        for slot in self.delay_line.iter_mut() {
            *slot = [0; MAX_AXES];
        }
    }

    /// Latches a fault detected during a tick (so in Running, or Faulted by an earlier
    /// fault of the same tick).
    fn latch_fault(&mut self, fault: SimError) {
        self.outputs_off();
        self.life.latch_fault();
        // keep the first fault: it is the cause
        if self.latched.is_none() {
            self.latched = Some(fault);
        }
    }

    /// Samples every encoder at the current plant state into `raw_counts`. Returns a
    /// divergence fault if the plant's motor angle is non-finite.
    fn sample_encoders(&mut self) -> Option<SimError> {
        if self.quiet {
            return self.sample_encoders_quiet();
        }
        let faults = &self.config.faults;
        let cpr = f64::from(self.config.counts_per_rev);
        let bits = self.config.encoder_counter_bits;
        let seq = self.seq;
        let mut diverged = None;
        for axis in 0..self.plant_axes {
            // One draw per axis per sample whatever else happens, so the noise stream
            // does not depend on which faults are active.
            let noise = match faults.encoder_noise {
                Some(n) => (self.noise.standard_normal() * n.std_counts).round() as i64,
                None => 0,
            };
            let angle = self.plant.motor_angle_rad(axis);
            if !angle.is_finite() {
                diverged.get_or_insert(SimError::PlantDiverged { axis, tick: seq });
                continue;
            }
            if self.encoder_lost[axis].is_some() {
                continue;
            }
            if faults
                .stuck_encoder
                .is_some_and(|s| s.axis == axis && seq >= s.from_tick)
            {
                continue;
            }
            // floor, not round: an incremental counter changes at each edge, so count c
            // means the angle lies in [c, c+1) counts. `as` saturates for huge angles.
            let mut count = (angle * cpr / TAU).floor() as i64;
            if let Some(g) = faults.encoder_glitch
                && g.axis == axis
                && g.tick == seq
            {
                match g.mode {
                    GlitchMode::Spike => count = count.wrapping_add(g.counts),
                    GlitchMode::Slip => {
                        self.slip_counts[axis] = self.slip_counts[axis].wrapping_add(g.counts)
                    }
                }
            }
            count = count
                .wrapping_add(self.slip_counts[axis])
                .wrapping_add(noise);
            self.raw_counts[axis] = wrap_count(count, bits);
        }
        diverged
    }

    /// [`SimCard::sample_encoders`] with nothing injected: no noise draw (there is no
    /// noise source), no lost, stuck or glitched counter, no slip (only a glitch slips).
    #[inline]
    fn sample_encoders_quiet(&mut self) -> Option<SimError> {
        let cpr = f64::from(self.config.counts_per_rev);
        let mut diverged = None;
        for axis in 0..self.plant_axes {
            let angle = self.plant.motor_angle_rad(axis);
            if !angle.is_finite() {
                diverged.get_or_insert(SimError::PlantDiverged {
                    axis,
                    tick: self.seq,
                });
                continue;
            }
            let count = (angle * cpr / TAU).floor() as i64;
            self.raw_counts[axis] = ((count as u64) & self.counter_mask) as u32;
        }
        diverged
    }

    /// Command-path delay at tick `seq`, ticks.
    fn delay_at(&self, seq: u64) -> u64 {
        let added = self
            .config
            .faults
            .added_latency
            .filter(|l| seq >= l.from_tick)
            .map_or(0, |l| l.ticks);
        u64::from(self.config.transport_delay_ticks) + u64::from(added)
    }

    /// Applies `code` (zero with the amplifiers off) as the period's DAC output, drives
    /// the plant through the period with its torque, and ends the period at tick `n`
    /// (`seq`): the part of a period the quiet and the general path share.
    #[inline(always)]
    fn apply_and_advance(&mut self, code: [i32; MAX_AXES], n: u64, seq: u64) {
        self.applied_code = if self.amps_on { code } else { [0; MAX_AXES] };
        // The axes past the plant's are never written (their codes stay 0, their
        // torque 0): convert the plant's only, with the DAC step taken once.
        let lsb_v = self.lsb_v;
        for axis in 0..self.plant_axes {
            self.applied_torque_nm[axis] =
                f64::from(self.applied_code[axis]) * lsb_v * self.kt[axis];
        }
        self.plant
            .advance(self.period_s, &self.applied_torque_nm[..self.plant_axes]);
        self.lifetime_ticks = n;
        self.seq = seq;
    }

    /// The rest of [`SimCard::step_period`] for a quiet card (no fault plan, no
    /// transport delay): the watchdog is the only fault a tick can raise; the command
    /// applied is the one latched now (the one-slot delay line holds it, and no index
    /// can lag behind `n`).
    #[inline]
    fn step_period_quiet(&mut self, n: u64, seq: u64, watchdog_ticks: u32) -> Option<SimError> {
        let mut fault = None;
        if self.silent_ticks >= u64::from(watchdog_ticks) {
            let f = SimError::Watchdog {
                tick: seq,
                silent_ticks: self.silent_ticks,
                watchdog_ticks,
            };
            self.latch_fault(f);
            fault = Some(f);
        }
        self.delay_line[0] = self.latched_code;
        self.last_applied_index = n;
        let code = self.latched_code;
        self.apply_and_advance(code, n, seq);
        if let Some(d) = self.sample_encoders_quiet() {
            self.diverged.get_or_insert(d);
            self.latch_fault(d);
            return Some(d);
        }
        fault
    }

    /// Simulates one period ending at tick `seq + 1`. `first` is true for the period
    /// the caller's last `write` belongs to (false for missed periods after it).
    fn step_period(&mut self, first: bool, watchdog_ticks: u32) -> Option<SimError> {
        let n = self.lifetime_ticks + 1;
        let seq = self.seq + 1;
        let amplifier_fault = self.config.faults.amplifier_fault;
        let encoder_loss = self.config.faults.encoder_loss;

        if first && self.written_since_tick {
            self.silent_ticks = 0;
        } else {
            self.silent_ticks += 1;
        }
        self.written_since_tick = false;

        if self.quiet {
            return self.step_period_quiet(n, seq, watchdog_ticks);
        }

        let len = self.delay_line.len() as u64;
        self.delay_line[(n % len) as usize] = self.latched_code;

        let mut fault = None;
        if let Some(a) = amplifier_fault.filter(|a| a.tick == seq) {
            self.amp_fault_input[a.axis] = true;
            fault = Some(SimError::AmplifierFault {
                axis: a.axis,
                tick: seq,
            });
        }
        if let Some(l) = encoder_loss.filter(|l| l.tick == seq) {
            self.encoder_lost[l.axis].get_or_insert(seq);
            fault.get_or_insert(SimError::EncoderLost {
                axis: l.axis,
                tick: seq,
            });
        }
        if self.silent_ticks >= u64::from(watchdog_ticks) {
            fault.get_or_insert(SimError::Watchdog {
                tick: seq,
                silent_ticks: self.silent_ticks,
                watchdog_ticks,
            });
        }
        if let Some(f) = fault {
            self.latch_fault(f);
        }

        // Transport delay: apply the command latched d ticks ago, never an older one
        // than last period's (when the delay grows, the last command is held).
        let index = n
            .saturating_sub(self.delay_at(seq))
            .max(self.last_applied_index);
        self.last_applied_index = index;
        let code = self.delay_line[(index % len) as usize];
        self.apply_and_advance(code, n, seq);

        if let Some(d) = self.sample_encoders() {
            self.diverged.get_or_insert(d);
            self.latch_fault(d);
            return Some(d);
        }
        fault
    }
}

impl<P: Plant + ?Sized> MotionCard for SimCard<P> {
    type Error = SimError;

    fn capabilities(&self) -> Capabilities {
        self.caps
    }

    fn state(&self) -> CardState {
        self.life.state()
    }

    fn configure(&mut self, config: &CardConfig) -> Result<(), SimError> {
        self.life.check(Operation::Configure)?;
        if let Some(field) = config.mismatch(&self.caps) {
            return Err(SimError::CapabilityMismatch { field });
        }
        self.card_cfg = Some(*config);
        // Exact for every period the timer accepts: period_ns < 2^53.
        self.period_s = config.period_ns as f64 * 1e-9;
        self.life.commit(Operation::Configure)?;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), SimError> {
        self.life.check(Operation::Enable)?;
        if let Some(axis) = self.amp_fault_input[..self.plant_axes]
            .iter()
            .position(|f| *f)
        {
            return Err(SimError::AmplifierFault {
                axis,
                tick: self.seq,
            });
        }
        self.outputs_off();
        self.amps_on = true;
        self.written_since_tick = false;
        self.life.commit(Operation::Enable)?;
        Ok(())
    }

    fn start(&mut self) -> Result<(), SimError> {
        self.life.check(Operation::Start)?;
        self.seq = 0;
        self.silent_ticks = 0;
        self.last_tick = TickInfo::default();
        self.life.commit(Operation::Start)?;
        Ok(())
    }

    fn wait_tick(&mut self) -> Result<TickInfo, SimError> {
        if let Err(refusal) = self.life.check(Operation::WaitTick) {
            // Faulted: the latched fault again, as the contract asks.
            if refusal.fault_latched()
                && let Some(fault) = self.latched
            {
                return Err(fault);
            }
            return Err(refusal.into());
        }
        // Running implies configured.
        let Some(cfg) = self.card_cfg else {
            return Err(SimError::InvalidState {
                operation: Operation::WaitTick.as_str(),
                state: self.state(),
            });
        };
        if self.quiet {
            // No missed-tick injection: exactly one period, which the quiet step always
            // completes (`seq` advances by one), so the tick's figures are the general
            // path's with `elapsed = 1`.
            let fault = self.step_period(true, cfg.watchdog_ticks);
            self.last_tick = TickInfo {
                seq: self.seq,
                timestamp_ns: self.seq.saturating_mul(cfg.period_ns),
                nominal_period_ns: cfg.period_ns,
                measured_period_ns: cfg.period_ns,
                missed_ticks: 0,
            };
            return match fault {
                Some(f) => Err(f),
                None => Ok(self.last_tick),
            };
        }
        let missed = self
            .config
            .faults
            .missed_ticks
            .filter(|m| m.at_tick == self.seq + 1)
            .map_or(0, |m| m.count);
        let start_seq = self.seq;
        let mut fault = None;
        for period in 0..=missed {
            fault = self.step_period(period == 0, cfg.watchdog_ticks);
            if fault.is_some() {
                break;
            }
        }
        let elapsed = self.seq - start_seq;
        self.last_tick = TickInfo {
            seq: self.seq,
            timestamp_ns: self.seq.saturating_mul(cfg.period_ns),
            nominal_period_ns: cfg.period_ns,
            measured_period_ns: elapsed.saturating_mul(cfg.period_ns),
            missed_ticks: elapsed - 1,
        };
        match fault {
            Some(f) => Err(f),
            None => Ok(self.last_tick),
        }
    }

    fn read(&mut self, feedback: &mut Feedback) -> Result<(), SimError> {
        self.life.check(Operation::Read)?;
        // Every state read allows has been configured.
        let Some(cfg) = self.card_cfg else {
            return Err(SimError::InvalidState {
                operation: Operation::Read.as_str(),
                state: self.state(),
            });
        };
        feedback.axes = cfg.axes;
        feedback.raw_counts = [0; MAX_AXES];
        feedback.amp_fault = [false; MAX_AXES];
        feedback.raw_counts[..cfg.axes].copy_from_slice(&self.raw_counts[..cfg.axes]);
        feedback.amp_fault[..cfg.axes].copy_from_slice(&self.amp_fault_input[..cfg.axes]);
        feedback.tick = self.last_tick;
        Ok(())
    }

    fn write(&mut self, command: &Command) -> Result<(), SimError> {
        self.life.check(Operation::Write)?;
        // Enabled and Running imply configured.
        let Some(cfg) = self.card_cfg else {
            return Err(SimError::NotEnabled {
                state: self.state(),
            });
        };
        if command.axes != cfg.axes {
            return Err(SimError::AxisCount {
                expected: cfg.axes,
                got: command.axes,
            });
        }
        if let Some(axis) = command.dac_v[..cfg.axes]
            .iter()
            .position(|v| !v.is_finite())
        {
            return Err(SimError::NonFiniteCommand { axis });
        }
        let mut codes = [0; MAX_AXES];
        for (code, volts) in codes.iter_mut().zip(&command.dac_v[..cfg.axes]) {
            *code = self.dac_q.code_for(*volts);
        }
        self.latched_code = codes;
        self.written_since_tick = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), SimError> {
        self.life.check(Operation::Disable)?;
        self.outputs_off();
        self.life.commit(Operation::Disable)?;
        Ok(())
    }

    fn safe_state(&mut self) -> Result<(), SimError> {
        self.outputs_off();
        self.life.safe_state();
        Ok(())
    }

    fn reset_fault(&mut self) -> Result<(), SimError> {
        self.life.check(Operation::ResetFault)?;
        if let Some(d) = self.diverged {
            return Err(d);
        }
        if let Some((axis, tick)) = self.encoder_lost[..self.plant_axes]
            .iter()
            .enumerate()
            .find_map(|(axis, lost)| lost.map(|tick| (axis, tick)))
        {
            return Err(SimError::EncoderLost { axis, tick });
        }
        // The reset also clears the drives' alarms (their fault inputs drop).
        self.amp_fault_input = [false; MAX_AXES];
        self.latched = None;
        self.silent_ticks = 0;
        self.life.commit(Operation::ResetFault)?;
        Ok(())
    }
}

impl<P: ?Sized> core::fmt::Debug for SimCard<P> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SimCard")
            .field("state", &self.life.state())
            .field("seq", &self.seq)
            .field("lifetime_ticks", &self.lifetime_ticks)
            .field("latched", &self.latched)
            .field("capabilities", &self.caps)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::AmplifierFaultAt;
    use servolab_plant::{Disturbance, Motor, MotorParams};

    fn card(faults: FaultPlan) -> SimCard<Motor> {
        let motor = Motor::new(MotorParams::paper(), Disturbance::sine(15.0, 80.0), 1).unwrap();
        let config = SimCardConfig {
            faults,
            ..SimCardConfig::default()
        };
        let mut card = SimCard::new(motor, config).unwrap();
        let cfg = CardConfig::matching(&card.capabilities(), 10_000, 3);
        card.configure(&cfg).unwrap();
        card.enable().unwrap();
        card.start().unwrap();
        card
    }

    /// A card with nothing injected takes the quiet path (no fault checks, no delay-line
    /// indexing) and gives the same bits as the general path, here forced by a fault
    /// that never fires: the same counts, applied torque and plant state every tick,
    /// and the same watchdog trip at the same tick once the writes stop.
    #[test]
    fn quiet_path_matches_the_general_path() {
        let never = FaultPlan {
            amplifier_fault: Some(AmplifierFaultAt {
                axis: 0,
                tick: u64::MAX,
            }),
            ..FaultPlan::default()
        };
        let mut quiet = card(FaultPlan::default());
        let mut general = card(never);
        assert!(quiet.quiet && !general.quiet);
        let (mut fq, mut fg) = (Feedback::default(), Feedback::default());
        let mut cmd = Command::zero(1);
        for k in 0..3_000u32 {
            let writes = k < 2_500;
            if writes {
                cmd.dac_v[0] = 2.0 * (f64::from(k) * 0.01).sin();
                quiet.write(&cmd).unwrap();
                general.write(&cmd).unwrap();
            }
            let (tq, tg) = (quiet.wait_tick(), general.wait_tick());
            assert_eq!(tq, tg, "tick {k}");
            if tq.is_err() {
                assert!(!writes, "a trip while writing at tick {k}");
                assert!(matches!(tq, Err(SimError::Watchdog { .. })), "{tq:?}");
                return;
            }
            quiet.read(&mut fq).unwrap();
            general.read(&mut fg).unwrap();
            assert_eq!(fq, fg, "tick {k}");
            assert_eq!(
                quiet.applied_motor_torque_nm(0).to_bits(),
                general.applied_motor_torque_nm(0).to_bits()
            );
            let (pq, pg) = (quiet.plant(), general.plant());
            assert_eq!(pq.position_rad().to_bits(), pg.position_rad().to_bits());
            assert_eq!(pq.velocity_rad_s().to_bits(), pg.velocity_rad_s().to_bits());
        }
        panic!("the watchdog never tripped after the writes stopped");
    }
}
