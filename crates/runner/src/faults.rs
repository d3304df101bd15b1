//! From the config's `[card]` section to the simulated card's configuration and its
//! typed fault plan.

use servolab_hal::MAX_AXES;
use servolab_hal_sim::{
    AddedLatency, AmplifierFaultAt, EncoderGlitch, EncoderLoss, EncoderNoise, FaultPlan,
    GlitchMode, MissedTicks, SimCardConfig, StuckEncoder,
};

use crate::config::{CardSection, GlitchModeSection};

/// The simulated card for a `[card]` section; `torque_constant_nm_per_v` per axis.
pub fn sim_card_config(c: &CardSection, kt: [f64; MAX_AXES], seed: u64) -> SimCardConfig {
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
