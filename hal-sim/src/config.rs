//! Configuration of the simulated card: its hardware (encoders, DAC, amplifiers,
//! command-path delay) and a typed fault-injection plan.
//!
//! Every struct denies unknown fields, so a misspelt key in a config file is an error
//! rather than a silently ignored fault. Omitted keys take the defaults documented on
//! each field. Ticks in a [`FaultPlan`] are `TickInfo::seq` values: tick 1 is the first
//! period after `start`, and each `start` replays the plan from tick 1.

use serde::{Deserialize, Serialize};
use servolab_hal::MAX_AXES;

use crate::SimError;

/// Longest total command-path delay (transport delay plus added latency), ticks. Bounds
/// the delay line, which is allocated once when the card is built.
pub const MAX_DELAY_TICKS: u32 = 10_000;

/// Most ticks a single [`MissedTicks`] fault may skip (each is simulated).
pub const MAX_MISSED_TICKS: u64 = 1_000_000;

/// The simulated card's hardware and fault plan.
///
/// Defaults model the paper's rig: 2500-line encoders decoded x4 (10000 counts per
/// motor revolution), 32-bit counters, a 16-bit DAC over +-10 V, amplifiers in torque
/// mode, no extra delay, no faults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(default, deny_unknown_fields)]
pub struct SimCardConfig {
    /// Encoder counts per MOTOR revolution after quadrature decoding, the same on every
    /// axis (a joint behind gear ratio `N` sees `N x counts_per_rev` per revolution).
    /// `>= 1`. Default 10000 (2500 lines x 4).
    pub counts_per_rev: u32,
    /// Width of the position counters, bits, `1..=32`; reported counts wrap modulo
    /// `2^bits`. Default 32.
    pub encoder_counter_bits: u8,
    /// DAC resolution, bits, `2..=24`. Default 16.
    pub dac_bits: u8,
    /// DAC full scale: outputs span `[-dac_range_v, +dac_range_v]`, volts, `> 0`.
    /// Default 10.0.
    pub dac_range_v: f64,
    /// Amplifier gain in torque mode, MOTOR-shaft torque per DAC volt, N m/V, `> 0`.
    /// Either one entry per plant axis, or a single entry used for every axis.
    /// Default `[1.0]` (+-10 N m at the rails); set it per drive (peak torque / 10 V,
    /// e.g. about 0.38 N m/V for a 3.8 N m peak).
    pub torque_constant_nm_per_v: Vec<f64>,
    /// Extra delay on the command path, ticks, `0..=MAX_DELAY_TICKS`: a command written
    /// before tick `n` acts during period `n + transport_delay_ticks` instead of `n`.
    /// Default 0 (the command acts during the very next period).
    pub transport_delay_ticks: u32,
    /// Fault injection. Default: none.
    pub faults: FaultPlan,
    /// Seed of the card's own random processes (encoder noise). Same seed, same run.
    /// Default 0.
    pub seed: u64,
}

impl Default for SimCardConfig {
    fn default() -> Self {
        SimCardConfig {
            counts_per_rev: 10_000,
            encoder_counter_bits: 32,
            dac_bits: 16,
            dac_range_v: 10.0,
            torque_constant_nm_per_v: vec![1.0],
            transport_delay_ticks: 0,
            faults: FaultPlan::default(),
            seed: 0,
        }
    }
}

/// Typed fault injection. Every entry is optional; `None` (the default) injects nothing.
///
/// What the card itself notices follows what a real card could: an amplifier fault
/// input and a broken encoder line (line-break detection) are reported as errors; a
/// glitching, noisy or stuck counter, a late tick or extra latency are not (a real card
/// cannot tell), and are only visible in the data, for the runner's supervisor to catch.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(default, deny_unknown_fields)]
pub struct FaultPlan {
    /// A wrong count on one axis at one tick (spike) or from one tick on (slip).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_glitch: Option<EncoderGlitch>,
    /// One axis' counter stops counting from a tick on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stuck_encoder: Option<StuckEncoder>,
    /// One axis' encoder line breaks at a tick: the card detects it and faults.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_loss: Option<EncoderLoss>,
    /// The loop misses ticks: one `wait_tick` returns late, after several periods.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub missed_ticks: Option<MissedTicks>,
    /// Extra command latency from a tick on (on top of `transport_delay_ticks`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub added_latency: Option<AddedLatency>,
    /// One drive raises its fault input at a tick.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub amplifier_fault: Option<AmplifierFaultAt>,
    /// Seeded random noise on every encoder sample.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_noise: Option<EncoderNoise>,
}

/// How an [`EncoderGlitch`] corrupts the counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum GlitchMode {
    /// Only the sample at `tick` is off by `counts` (a bad read). Default.
    #[default]
    Spike,
    /// From `tick` on, every sample is off by `counts` (the counter miscounted, as when
    /// noise on the A/B lines adds edges).
    Slip,
}

/// See [`FaultPlan::encoder_glitch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct EncoderGlitch {
    /// Axis, 0-based.
    pub axis: usize,
    /// Tick of the glitch.
    pub tick: u64,
    /// Error added to the count, counts.
    pub counts: i64,
    /// Spike (one sample) or slip (permanent offset). Default spike.
    #[serde(default)]
    pub mode: GlitchMode,
}

/// See [`FaultPlan::stuck_encoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct StuckEncoder {
    /// Axis, 0-based.
    pub axis: usize,
    /// First tick whose sample repeats the previous one; the counter stays frozen for
    /// the rest of the run.
    pub from_tick: u64,
}

/// See [`FaultPlan::encoder_loss`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct EncoderLoss {
    /// Axis, 0-based.
    pub axis: usize,
    /// Tick at which the line breaks. The card latches an encoder fault (kind
    /// `EncoderFault`), the counter freezes, and the fault cannot be reset: the line
    /// stays broken for the card's lifetime.
    pub tick: u64,
}

/// See [`FaultPlan::missed_ticks`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct MissedTicks {
    /// The `wait_tick` call that would have returned tick `at_tick` (`>= 1`) returns
    /// tick `at_tick + count` instead, with `missed_ticks = count`.
    pub at_tick: u64,
    /// Periods missed, `1..=MAX_MISSED_TICKS`. The plant keeps moving through them
    /// with the held command, and they count as silent ticks for the watchdog.
    pub count: u64,
}

/// See [`FaultPlan::added_latency`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct AddedLatency {
    /// First tick with the extra latency.
    pub from_tick: u64,
    /// Extra delay, ticks. While the delayed stream catches up, the last applied
    /// command is held (the delay line never replays an older command).
    pub ticks: u32,
}

/// See [`FaultPlan::amplifier_fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct AmplifierFaultAt {
    /// Axis whose drive faults, 0-based.
    pub axis: usize,
    /// Tick at which the fault input rises. The card zeroes all outputs for that period
    /// and latches an amplifier fault; `reset_fault` clears it (the drive's alarm is
    /// reset with it).
    pub tick: u64,
}

/// See [`FaultPlan::encoder_noise`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct EncoderNoise {
    /// Standard deviation of the integer noise added to every sample, counts, `>= 0`
    /// and finite. The noise is approximately Gaussian (a sum of twelve uniforms, so
    /// bounded at 6 sigma), rounded to whole counts, independent per sample and axis,
    /// and seeded by [`SimCardConfig::seed`].
    pub std_counts: f64,
}

fn invalid(field: &'static str, reason: &'static str) -> SimError {
    SimError::InvalidConfig { field, reason }
}

impl SimCardConfig {
    /// Checks every field for a card hosting a plant with `plant_axes` axes; the error
    /// names the first bad field.
    pub fn validate(&self, plant_axes: usize) -> Result<(), SimError> {
        if plant_axes == 0 || plant_axes > MAX_AXES {
            return Err(invalid(
                "plant",
                "the plant must have between 1 and servolab_hal::MAX_AXES axes",
            ));
        }
        if self.counts_per_rev == 0 {
            return Err(invalid("counts_per_rev", "must be >= 1"));
        }
        if !(1..=32).contains(&self.encoder_counter_bits) {
            return Err(invalid("encoder_counter_bits", "must be in 1..=32"));
        }
        if !(2..=24).contains(&self.dac_bits) {
            return Err(invalid("dac_bits", "must be in 2..=24"));
        }
        if !(self.dac_range_v.is_finite() && self.dac_range_v > 0.0) {
            return Err(invalid("dac_range_v", "must be finite and > 0"));
        }
        let kt = &self.torque_constant_nm_per_v;
        if kt.len() != 1 && kt.len() != plant_axes {
            return Err(invalid(
                "torque_constant_nm_per_v",
                "must have one entry, or one entry per plant axis",
            ));
        }
        if kt.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
            return Err(invalid(
                "torque_constant_nm_per_v",
                "every entry must be finite and > 0",
            ));
        }
        if self.transport_delay_ticks > MAX_DELAY_TICKS {
            return Err(invalid(
                "transport_delay_ticks",
                "must be <= MAX_DELAY_TICKS (10000)",
            ));
        }
        self.faults.validate(plant_axes, self.transport_delay_ticks)
    }

    /// Torque constant of `axis`, N m/V (after the single-entry broadcast).
    pub fn torque_constant_of(&self, axis: usize) -> f64 {
        match self.torque_constant_nm_per_v.as_slice() {
            [one] => *one,
            all => all.get(axis).copied().unwrap_or(0.0),
        }
    }

    /// Longest command-path delay the card will ever apply, ticks.
    pub fn max_delay_ticks(&self) -> u32 {
        self.transport_delay_ticks + self.faults.added_latency.map_or(0, |l| l.ticks)
    }
}

impl FaultPlan {
    /// Checks the plan for `plant_axes` axes and the configured transport delay.
    pub fn validate(&self, plant_axes: usize, transport_delay_ticks: u32) -> Result<(), SimError> {
        let axis_ok = |axis: usize| axis < plant_axes;
        if let Some(g) = self.encoder_glitch
            && !axis_ok(g.axis)
        {
            return Err(invalid(
                "faults.encoder_glitch.axis",
                "must be a plant axis",
            ));
        }
        if let Some(s) = self.stuck_encoder
            && !axis_ok(s.axis)
        {
            return Err(invalid("faults.stuck_encoder.axis", "must be a plant axis"));
        }
        if let Some(l) = self.encoder_loss
            && !axis_ok(l.axis)
        {
            return Err(invalid("faults.encoder_loss.axis", "must be a plant axis"));
        }
        if let Some(a) = self.amplifier_fault
            && !axis_ok(a.axis)
        {
            return Err(invalid(
                "faults.amplifier_fault.axis",
                "must be a plant axis",
            ));
        }
        if let Some(m) = self.missed_ticks {
            if m.at_tick == 0 {
                return Err(invalid("faults.missed_ticks.at_tick", "must be >= 1"));
            }
            if m.count == 0 || m.count > MAX_MISSED_TICKS {
                return Err(invalid(
                    "faults.missed_ticks.count",
                    "must be in 1..=MAX_MISSED_TICKS (1000000)",
                ));
            }
        }
        if let Some(l) = self.added_latency
            && u64::from(l.ticks) + u64::from(transport_delay_ticks) > u64::from(MAX_DELAY_TICKS)
        {
            return Err(invalid(
                "faults.added_latency.ticks",
                "transport_delay_ticks + added latency must be <= MAX_DELAY_TICKS (10000)",
            ));
        }
        if let Some(n) = self.encoder_noise
            && !(n.std_counts.is_finite() && n.std_counts >= 0.0 && n.std_counts <= 1e9)
        {
            return Err(invalid(
                "faults.encoder_noise.std_counts",
                "must be finite and in 0..=1e9",
            ));
        }
        Ok(())
    }
}
