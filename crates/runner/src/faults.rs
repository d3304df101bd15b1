//! The simulated card's configuration from a config's `[card]` and `[card.sim]`
//! sections, and the log lines that announce its injected faults.

use servolab_hal_sim::{FaultPlan, SimCardConfig};

use crate::config::{CardSection, SimSection};

/// Announce every injected fault in the log, so a degraded run can never be mistaken for
/// a clean one (a warning each: the run's results are not those of a healthy rig).
pub fn log_fault_plan(f: &FaultPlan, stop_writing_at_tick: Option<u64>) {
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
    if let Some(n) = f.encoder_noise {
        tracing::warn!(std_counts = n.std_counts, "fault injection: encoder noise");
    }
    if let Some(t) = stop_writing_at_tick {
        tracing::warn!(
            tick = t,
            "fault injection: the controller stops writing commands (watchdog test)"
        );
    }
}

/// The simulated card for a `[card]` section and its `[card.sim]` section; `seed` is
/// the scenario's (the card's noise stream is decorrelated from the plant's).
pub fn sim_card_config(c: &CardSection, sim: &SimSection, seed: u64) -> SimCardConfig {
    SimCardConfig {
        counts_per_rev: c.counts_per_rev,
        encoder_counter_bits: c.encoder_counter_bits,
        dac_bits: c.dac_bits,
        dac_range_v: c.dac_range_v,
        torque_constant_nm_per_v: c.torque_constant_nm_per_v.clone(),
        transport_delay_ticks: sim.transport_delay_ticks,
        faults: sim.faults,
        seed: seed ^ 0x5EED_CA2D,
    }
}
