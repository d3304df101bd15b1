//! From the config's `[card]` section to the simulated card's configuration and its
//! typed fault plan.

use servolab_hal::MAX_AXES;
use servolab_hal_sim::{
    AddedLatency, AmplifierFaultAt, EncoderGlitch, EncoderLoss, EncoderNoise, FaultPlan,
    GlitchMode, MissedTicks, SimCardConfig, StuckEncoder,
};

use crate::config::{CardSection, FaultsSection, GlitchModeSection};

/// Announce every injected fault in the log, so a degraded run can never be mistaken for
/// a clean one (a warning each: the run's results are not those of a healthy rig).
fn log_fault_plan(f: &FaultsSection) {
    if let Some(g) = &f.encoder_glitch {
        tracing::warn!(
            axis = g.axis,
            tick = g.tick,
            counts = g.counts,
            mode = ?g.mode,
            "fault injection: encoder glitch"
        );
    }
    if let Some(l) = &f.encoder_loss {
        tracing::warn!(
            axis = l.axis,
            tick = l.tick,
            "fault injection: encoder loss"
        );
    }
    if let Some(s) = &f.stuck_encoder {
        tracing::warn!(
            axis = s.axis,
            from_tick = s.from_tick,
            "fault injection: stuck encoder"
        );
    }
    if let Some(m) = &f.missed_ticks {
        tracing::warn!(
            at_tick = m.at_tick,
            count = m.count,
            "fault injection: missed ticks"
        );
    }
    if let Some(l) = &f.added_latency {
        tracing::warn!(
            from_tick = l.from_tick,
            extra_ticks = l.ticks,
            "fault injection: added command latency (the card cannot report it; expect a larger tracking error)"
        );
    }
    if let Some(a) = &f.amplifier_fault {
        tracing::warn!(
            axis = a.axis,
            tick = a.tick,
            "fault injection: amplifier fault"
        );
    }
    if let Some(n) = f.encoder_noise_counts {
        tracing::warn!(std_counts = n, "fault injection: encoder noise");
    }
    if let Some(t) = f.stop_writing_at_tick {
        tracing::warn!(
            tick = t,
            "fault injection: the controller stops writing commands (watchdog test)"
        );
    }
}

/// The simulated card for a `[card]` section; `torque_constant_nm_per_v` per axis.
/// Every injected fault is announced with a `warn` log line.
pub fn sim_card_config(c: &CardSection, kt: [f64; MAX_AXES], seed: u64) -> SimCardConfig {
    log_fault_plan(&c.faults);
    sim_card_config_quiet(c, kt, seed)
}

/// [`sim_card_config`] without the log lines (for validation, which builds it only to
/// check it).
pub fn sim_card_config_quiet(c: &CardSection, kt: [f64; MAX_AXES], seed: u64) -> SimCardConfig {
    let f = &c.faults;
    let axes = c.torque_constant_nm_per_v.len().clamp(1, MAX_AXES);
    SimCardConfig {
        counts_per_rev: c.counts_per_rev,
        encoder_counter_bits: c.encoder_counter_bits,
        dac_bits: c.dac_bits,
        dac_range_v: c.dac_range_v,
        torque_constant_nm_per_v: kt[..axes].to_vec(),
        transport_delay_ticks: c.transport_delay_ticks,
        faults: FaultPlan {
            encoder_glitch: f.encoder_glitch.map(|g| EncoderGlitch {
                axis: g.axis,
                tick: g.tick,
                counts: g.counts,
                mode: match g.mode {
                    GlitchModeSection::Spike => GlitchMode::Spike,
                    GlitchModeSection::Slip => GlitchMode::Slip,
                },
            }),
            stuck_encoder: f.stuck_encoder.map(|s| StuckEncoder {
                axis: s.axis,
                from_tick: s.from_tick,
            }),
            encoder_loss: f.encoder_loss.map(|l| EncoderLoss {
                axis: l.axis,
                tick: l.tick,
            }),
            missed_ticks: f.missed_ticks.map(|m| MissedTicks {
                at_tick: m.at_tick,
                count: m.count,
            }),
            added_latency: f.added_latency.map(|l| AddedLatency {
                from_tick: l.from_tick,
                ticks: l.ticks,
            }),
            amplifier_fault: f.amplifier_fault.map(|a| AmplifierFaultAt {
                axis: a.axis,
                tick: a.tick,
            }),
            encoder_noise: f
                .encoder_noise_counts
                .map(|std_counts| EncoderNoise { std_counts }),
        },
        // the card's noise stream is decorrelated from the plant's disturbance stream
        seed: seed ^ 0x5EED_CA2D,
    }
}
