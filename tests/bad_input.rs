//! Bad input never starts a run: every config error is reported with the file, the
//! dotted field path and the problem (and the TOML line:column where the parser knows
//! it), before anything runs. Table-driven over mutations of the bundled circle and
//! motor configs; `bad_input_fuzz.rs` mutates them at random.
//!
//! Each mutation is a text edit of a bundled config (so line numbers stay meaningful):
//! the first occurrence of `find` is replaced by `replace`.

mod faults_support;

use faults_support::*;
use servolab::config::{ConfigErrors, parse};
use servolab::run::{RunError, RunOptions};

const CIRCLE: &str = "circle-pi-friction-proposed";
const MOTOR: &str = "motor-pi-proposed-10hz";
const FILE: &str = "mutated.toml";

/// One mutation and the error it must produce.
struct Bad {
    /// Bundled config to start from.
    base: &'static str,
    /// Text to find (first occurrence) ...
    find: &'static str,
    /// ... and its replacement.
    replace: &'static str,
    /// The reported field path must contain this.
    field: &'static str,
    /// The problem must contain this (lower case compare).
    problem: &'static str,
}

const fn c(
    find: &'static str,
    replace: &'static str,
    field: &'static str,
    problem: &'static str,
) -> Bad {
    Bad {
        base: CIRCLE,
        find,
        replace,
        field,
        problem,
    }
}

/// A mutation of another bundled config (the trajectories beyond the paper).
const fn on(
    base: &'static str,
    find: &'static str,
    replace: &'static str,
    field: &'static str,
    problem: &'static str,
) -> Bad {
    Bad {
        base,
        find,
        replace,
        field,
        problem,
    }
}

const fn m(
    find: &'static str,
    replace: &'static str,
    field: &'static str,
    problem: &'static str,
) -> Bad {
    Bad {
        base: MOTOR,
        find,
        replace,
        field,
        problem,
    }
}

const FE: &str = "following_error_min_rad = 0.002";

#[rustfmt::skip]
const TABLE: &[Bad] = &[
    // --- unknown keys (deny_unknown_fields): the parser names the key and its line
    c("rate_hz = 1000.0", "rate_hz = 1000.0\nrate_hzz = 1.0", "scenario", "rate_hzz"),
    c("[reference.circle]", "[bogus]\nx = 1\n\n[reference.circle]", "", "bogus"),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nencoder_glich = { axis = 0, tick = 1, counts = 1 }\n\n[card.sim.plant.arm]", "card.sim.faults", "encoder_glich"),
    c("radius_m = 0.05", "radius_mm = 0.05", "reference.circle", "radius_mm"),
    c("[controller.compensator.observer]", "[controller.compensator.observer]\nbogus_gain = 1.0", "controller.compensator.observer", "bogus_gain"),
    // --- missing keys
    c("rate_hz = 1000.0", "", "scenario", "rate_hz"),
    c("mass_kg = 2.35", "", "rig.arm.link1", "mass_kg"),
    c("elbow = \"down\"", "", "reference.circle", "elbow"),
    // --- wrong types
    c("rate_hz = 1000.0", "rate_hz = \"fast\"", "scenario.rate_hz", "invalid type"),
    c("counts_per_rev = 10000", "counts_per_rev = -5", "card.counts_per_rev", ""),
    c("counts_per_rev = 10000", "counts_per_rev = 1.5", "card.counts_per_rev", ""),
    c("dac_bits = 16", "dac_bits = 300", "card.dac_bits", ""),
    c("elbow = \"down\"", "elbow = \"sideways\"", "reference.circle.elbow", "sideways"),
    c("adaptive = true", "adaptive = \"yes\"", "controller.compensator.observer.law.adaptive", "invalid type"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = 190.0", "supervisor.torque_limit_nm", "invalid type"),
    Bad { base: "motor-pi-eso-10hz", find: "[controller.compensator.eso]", replace: "[controller.compensator.kalman]", field: "controller.compensator", problem: "kalman" },
    c("[controller.compensator.observer]\n", "[controller.compensator.pid]\n", "controller.compensator", "exactly one"),
    c("[controller.feedback.cascade]", "[controller.feedback.lqr]", "controller.feedback", "lqr"),
    c("backend = \"sim\"", "backend = \"epcio\"", "card.backend", "epcio"),
    c("seed = 1", "seed = -1", "scenario.seed", ""),
    // --- non-finite numbers (TOML has nan and inf literals)
    c("duration_s = 10.0", "duration_s = nan", "scenario.duration_s", "finite"),
    c("radius_m = 0.05", "radius_m = inf", "reference.circle.radius_m", "finite"),
    c("mass_kg = 2.35", "mass_kg = nan", "rig.arm.link1.mass_kg", "finite"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [inf, 95.0]", "supervisor.torque_limit_nm[0]", "finite"),
    c("adaptation_rate = 100.0", "adaptation_rate = nan", "controller.compensator.observer.law.adaptation_rate", "finite"),
    c("centre_m = [0.25, 0.0]", "centre_m = [nan, 0.0]", "reference.circle.centre_m[0]", "finite"),
    c("dac_range_v = 10.0", "dac_range_v = inf", "card.dac_range_v", "finite"),
    c("coulomb_nm = 0.0554975", "coulomb_nm = -inf", "card.sim.plant.arm.friction[0].coulomb_nm", "finite"),
    c(FE, "following_error_min_rad = nan", "supervisor.following_error_min_rad", "finite"),
    c("[[-3.1, 3.1], [-3.1, 3.1]]", "[[-inf, 3.1], [-3.1, 3.1]]", "supervisor.position_limit_rad[0]", "finite"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [nan, -0.7]", "controller.compensator.observer.law.a_k_lower_row", "finite"),
    c("gamma_init = [[20.0", "gamma_init = [[nan", "controller.compensator.observer.gamma_init[0][0]", "finite"),
    c("kind = \"none\"", "kind = \"sine\"\namplitude_nm = inf\nfrequency_hz = 1.0\nphase_rad = 0.0", "card.sim.plant.arm.disturbance[0].amplitude_nm", "finite"),
    c("ki_pos_per_s2 = [0.0, 0.0]", "ki_pos_per_s2 = [0.0, nan]", "controller.feedback.cascade.ki_pos_per_s2[1]", ""),
    c("ramp_s = 0.5", "ramp_s = inf", "reference.circle.ramp_s", "finite"),
    m("velocity_rad_s = 100.0", "velocity_rad_s = nan", "reference.velocity_setpoint.velocity_rad_s", "finite"),
    m("amplitude_nm = 15.0", "amplitude_nm = -inf", "card.sim.plant.motor.disturbance.amplitude_nm", "finite"),
    // --- non-positive masses, inertias, lengths, rates, counts
    c("mass_kg = 2.35", "mass_kg = -1.0", "rig.arm.link1.mass_kg", ">= 0"),
    c("length_m = 0.24", "length_m = -0.24", "rig.arm.link1.length_m", "> 0"),
    c("inertia_kg_m2 = 0.01238", "inertia_kg_m2 = -0.01", "rig.arm.link1.inertia_kg_m2", ">= 0"),
    c("rotor_inertia_kg_m2 = [0.67e-4, 0.42e-4]", "rotor_inertia_kg_m2 = [-0.67e-4, 0.42e-4]", "rig.arm.rotor_inertia_kg_m2[0]", ">= 0"),
    c("rate_hz = 1000.0", "rate_hz = 0.0", "scenario.rate_hz", ""),
    c("rate_hz = 1000.0", "rate_hz = -1000.0", "scenario.rate_hz", ""),
    c("counts_per_rev = 10000", "counts_per_rev = 0", "card.counts_per_rev", ""),
    c("substeps = 4", "substeps = 0", "card.sim.plant.arm.substeps", ""),
    c("gear_ratio = [50.0, 50.0]", "gear_ratio = [0.0, 50.0]", "rig.arm.gear_ratio[0]", "> 0"),
    c("watchdog_ticks = 5", "watchdog_ticks = 0", "card.watchdog_ticks", ""),
    c("torque_constant_nm_per_v = [0.38, 0.19]", "torque_constant_nm_per_v = [0.0, 0.19]", "card.torque_constant_nm_per_v[0]", "> 0"),
    c("period_s = 4.0", "period_s = 0.0", "reference.circle.period_s", "> 0"),
    c("radius_m = 0.05", "radius_m = 0.0", "reference.circle.radius_m", "> 0"),
    c("velocity_filter_hz = 150.0", "velocity_filter_hz = 0.0", "controller.feedback.cascade.velocity_filter_hz", "> 0"),
    c("max_encoder_step_counts = 2000", "max_encoder_step_counts = 0", "supervisor.max_encoder_step_counts", ""),
    c("duration_s = 10.0", "duration_s = 0.0", "scenario.duration_s", "> 0"),
    c("velocity_limit_rad_s = [6.0, 6.0]", "velocity_limit_rad_s = [6.0, -6.0]", "supervisor.velocity_limit_rad_s[1]", "> 0"),
    c("dac_bits = 16", "dac_bits = 1", "card.dac_bits", ""),
    c("encoder_counter_bits = 32", "encoder_counter_bits = 0", "card.encoder_counter_bits", ""),
    m("inertia_kg_m2 = 3.2964e-4", "inertia_kg_m2 = 0.0", "card.sim.plant.motor.inertia_kg_m2", "> 0"),
    m("substeps = 1", "substeps = 0", "card.sim.plant.motor.substeps", ""),
    // --- work bounded: a mistyped sub-step count would hang the run for hours
    m("substeps = 1", "substeps = 1000000", "card.sim.plant.motor.substeps", "1..=1000"),
    c("substeps = 4", "substeps = 1001", "card.sim.plant.arm.substeps", "1..=1000"),
    // --- what the simulated card would refuse at configure, validate refuses
    c("watchdog_ticks = 5", "watchdog_ticks = 500000000", "card.watchdog_ticks", "at most 1000000"),
    m("velocity_filter_hz = 20000.0", "velocity_filter_hz = 60000.0", "controller.feedback.velocity_pi.velocity_filter_hz", "nyquist"),
    // --- per-axis lists must have one entry per axis, no more, no fewer
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [190.0, 95.0, 10.0]", "supervisor.torque_limit_nm", "2 entries"),
    c("gear_ratio = [50.0, 50.0]", "gear_ratio = [50.0, 50.0, 7.0]", "rig.arm.gear_ratio", "2 entries"),
    c("velocity_bandwidth_hz = [30.0, 30.0]", "velocity_bandwidth_hz = [30.0]", "controller.feedback.cascade.velocity_bandwidth_hz", "2 entries"),
    m("torque_constant_nm_per_v = [4.0]", "torque_constant_nm_per_v = [4.0, 4.0]", "card.torque_constant_nm_per_v", "1 entries"),
    // --- the observer: Gamma bounds, A_k Hurwitz, Q positive definite
    c("gamma_min = [[20.0", "gamma_min = [[70.0", "controller.compensator.observer.gamma_min[0][0]", "upper bound"),
    c("gamma_init = [[20.0", "gamma_init = [[10.0", "controller.compensator.observer.gamma_init[0][0]", "outside"),
    c("gamma_max = [[60.0, 30.0, 50.0]", "gamma_max = [[60.0, 30.0]", "controller.compensator.observer.gamma_max[0]", "3 entries"),
    c("gamma_min = [[20.0", "gamma_min = [[-20.0", "controller.compensator.observer.gamma_min[0][0]", ">= 0"),
    // --- gamma_max = "auto" narrowing a hand-picked box (auto_box = "clip" / "inside")
    c("gamma_max = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]", "gamma_max = \"auto\"\nauto_box = \"inside\"", "controller.compensator.observer.auto_reference", "needed with auto_box = \"inside\""),
    c("gamma_max = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]", "gamma_max = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]\nauto_box = \"inside\"", "controller.compensator.observer.auto_box", "is a shape of gamma_max = \"auto\""),
    c("gamma_max = [[60.0, 30.0, 50.0], [50.0, 20.0, 40.0]]", "gamma_max = \"auto\"\nauto_box = \"inside\"\nauto_reference = [[60.0, 30.0, 50.0], [50.0, 20.0, 3.0]]", "controller.compensator.observer.auto_reference[1][2]", ">= gamma_min[1][2]"),
    m("gamma_min = [[10.0, 5.0]]", "gamma_min = [[10.0, 50.0]]", "controller.compensator.observer.gamma_min[0][1]", "upper bound"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [0.5, -0.7]", "controller.compensator.observer.law.a_k_lower_row", "hurwitz"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [-0.5, 0.7]", "controller.compensator.observer.law.a_k_lower_row", "hurwitz"),
    m("a_k_lower_row = [-2.0, -10.0]", "a_k_lower_row = [0.0, -10.0]", "controller.compensator.observer.law.a_k_lower_row", "hurwitz"),
    c("q_lyapunov = [[50.0, 0.0], [0.0, 50.0]]", "q_lyapunov = [[0.0, 0.0], [0.0, 50.0]]", "controller.compensator.observer.law.q_lyapunov", "positive definite"),
    c("q_lyapunov = [[50.0, 0.0], [0.0, 50.0]]", "q_lyapunov = [[50.0, 0.0], [0.0, -1.0]]", "controller.compensator.observer.law.q_lyapunov", "positive definite"),
    // --- caught by building the objects of the run (validation builds them once)
    Bad { base: "motor-pi-eso-10hz", find: "observer_bandwidth_hz = 300.0", replace: "observer_bandwidth_hz = 3.0e5", field: "controller.compensator.eso.observer_bandwidth_hz", problem: "nyquist" },
    c("velocity_bandwidth_hz = [30.0, 30.0]", "velocity_bandwidth_hz = [1.0e8, 30.0]", "controller.feedback.cascade.velocity_bandwidth_hz[0]", "nyquist"),
    // --- magnitudes beyond any physical meaning, named at their own field (not at a
    //     derived gain or another part's check), printed in 6 digits
    c("mass_kg = 0.751", "mass_kg = 7.51e17", "rig.arm.link2.mass_kg", "physically meaningful"),
    c("inertia_kg_m2 = 0.01238", "inertia_kg_m2 = 1.0e30", "rig.arm.link1.inertia_kg_m2", "1.00000e30"),
    c("q_lyapunov = [[50.0, 0.0], [0.0, 50.0]]", "q_lyapunov = [[1.0e300, 0.0], [0.0, 50.0]]", "controller.compensator.observer.law.q_lyapunov[0][0]", "1.00000e300"),
    c("sigma0_nm_per_rad = 0.18535", "sigma0_nm_per_rad = 1.0e308", "card.sim.plant.arm.friction[0].sigma0_nm_per_rad", "physically meaningful"),
    c("velocity_bandwidth_hz = [30.0, 30.0]", "velocity_bandwidth_hz = [1.0e300, 30.0]", "controller.feedback.cascade.velocity_bandwidth_hz[0]", "physically meaningful"),
    c("position_bandwidth_hz = [6.0, 6.0]", "position_bandwidth_hz = [6.0, 600.0]", "controller.feedback.cascade.position_bandwidth_hz[1]", "nyquist"),
    // --- the circle must lie in the workspace
    c("radius_m = 0.05", "radius_m = 0.3", "reference.circle", "workspace"),
    c("centre_m = [0.25, 0.0]", "centre_m = [1.0, 0.0]", "reference.circle", "workspace"),
    c("centre_m = [0.25, 0.0]", "centre_m = [0.05, 0.0]", "reference.circle", "workspace"),
    // --- the parts must fit the rig
    c("[reference.circle]", "[reference.velocity_setpoint]\nvelocity_rad_s = 1.0\nramp_s = 0.0\n\n[reference.circle]", "reference", ""),
    m("[rig.motor]", "[rig.arm]", "rig", ""),
    c("[card.sim.plant.arm]", "[card.sim.plant.motor]", "card.sim.plant", ""),
    // --- absurd duration or rate (limits in servolab::config: MAX_TICKS, MIN/MAX_RATE_HZ)
    c("duration_s = 10.0", "duration_s = 1.0e9", "scenario.duration_s", "ticks"),
    c("duration_s = 10.0", "duration_s = 100001.0", "scenario.duration_s", "ticks"),
    c("rate_hz = 1000.0", "rate_hz = 1.0e7", "scenario.rate_hz", ""),
    c("rate_hz = 1000.0", "rate_hz = 1.0", "scenario.rate_hz", ""),
    // --- consistency
    c("metrics_start_s = 0.0", "metrics_start_s = 20.0", "scenario.metrics_start_s", ""),
    c("name = \"circle-pi-friction-proposed\"", "name = \"../escape\"", "scenario.name", ""),
    c("velocity_limit_rad_s = [6.0, 6.0]", "velocity_limit_rad_s = [0.05, 6.0]", "reference.circle", "above the velocity limit 0.05 rad/s"),
    c(FE, "following_error_min_rad = 0.02", "supervisor.following_error_min_rad", "following_error_max_rad"),
    c(FE, "following_error_min_rad = 1.0e-5", "supervisor.following_error_min_rad", "counts"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [400.0, 95.0]", "supervisor.torque_limit_nm[0]", "dac"),
    c("transport_delay_ticks = 0", "transport_delay_ticks = 100000", "card.sim.transport_delay_ticks", ""),
    c("backend = \"sim\"", "backend = \"sim\"\n[card.x]", "", "x"),
    // --- fault injection entries
    c("[card.sim.plant.arm]", "[card.sim.faults]\nencoder_glitch = { axis = 5, tick = 1, counts = 1 }\n\n[card.sim.plant.arm]", "card.sim.faults.encoder_glitch.axis", "axis"),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nencoder_loss = { axis = 2, tick = 1 }\n\n[card.sim.plant.arm]", "card.sim.faults.encoder_loss.axis", "axis"),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nmissed_ticks = { at_tick = 0, count = 1 }\n\n[card.sim.plant.arm]", "card.sim.faults.missed_ticks.at_tick", ""),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nmissed_ticks = { at_tick = 5, count = 0 }\n\n[card.sim.plant.arm]", "card.sim.faults.missed_ticks.count", ""),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nencoder_noise = { std_counts = nan }\n\n[card.sim.plant.arm]", "card.sim.faults.encoder_noise.std_counts", "finite"),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nencoder_noise = { std_counts = 1.0e12 }\n\n[card.sim.plant.arm]", "card.sim.faults.encoder_noise.std_counts", ""),
    c("[card.sim.plant.arm]", "[card.sim.faults]\nadded_latency = { from_tick = 1, ticks = 100000 }\n\n[card.sim.plant.arm]", "card.sim.faults.added_latency.ticks", ""),
    // --- nothing silently ignored: extra elements of fixed-length arrays, extra list
    //     entries, keys of a variant that takes no settings (issue 15, class 3)
    c("centre_m = [0.25, 0.0]", "centre_m = [0.25, 0.0, 1.0]", "reference.circle.centre_m", "exactly 2"),
    c("gear_ratio = [50.0, 50.0]", "gear_ratio = [50, 50, 7]", "rig.arm.gear_ratio", "2 entries"),
    c("[[card.sim.plant.arm.disturbance]]", "[[card.sim.plant.arm.friction]]\nsigma0_nm_per_rad = 0.1\nsigma1_nm_s_per_rad = 0.01\nsigma2_nm_s_per_rad = 0.001\ncoulomb_nm = 0.02\nstiction_nm = 0.05\nstribeck = { kind = \"exponential\", alpha_s_per_rad = 0.05 }\n\n[[card.sim.plant.arm.disturbance]]", "card.sim.plant.arm.friction", "got 3"),
    c("kind = \"none\"", "kind = \"none\"\namplitude_nm = 50.0", "card.sim.plant.arm.disturbance[0].amplitude_nm", "not a setting"),
    // --- names that reach the file system (class 4)
    c("name = \"circle-pi-friction-proposed\"", "name = \"..\"", "scenario.name", "letter or digit"),
    c("name = \"circle-pi-friction-proposed\"", "name = \".hidden\"", "scenario.name", "letter or digit"),
    c("name = \"circle-pi-friction-proposed\"", "name = \"a/b\"", "scenario.name", "only letters"),
    // --- empty results (class 2): no tick, or no tick in the metrics window
    c("duration_s = 10.0", "duration_s = 0.0001", "scenario.duration_s", "less than one tick"),
    c("duration_s = 10.0\nrate_hz = 1000.0           # the paper's rig: an EPCIO-6000 card at 1 kHz\nmetrics_start_s = 0.0", "duration_s = 10.0004\nrate_hz = 1000.0\nmetrics_start_s = 10.0002", "scenario.metrics_start_s", "no sample"),
    // --- physical sanity (class 6): the DAC must resolve the torque limit
    c("dac_range_v = 10.0", "dac_range_v = 1.0e308", "card.dac_range_v", "physically meaningful"),
    c("dac_range_v = 10.0", "dac_range_v = 1.0e6", "supervisor.torque_limit_nm[0]", "codes"),
    m("dac_range_v = 10.0", "dac_range_v = 1.0e6", "supervisor.torque_limit_nm[0]", "codes"),
    m("torque_constant_nm_per_v = [4.0]", "torque_constant_nm_per_v = [1.0e-300]", "supervisor.torque_limit_nm[0]", ""),
    // --- output budget and work multipliers (class 7): refused before running
    m("duration_s = 1.5", "duration_s = 900.0", "output.max_output_bytes", "cap"),
    c("[reference.circle]", "[output]\nmax_output_bytes = 1000\n\n[reference.circle]", "output.max_output_bytes", "cap"),
    c("[reference.circle]", "[output]\nrecord_every = 0\n\n[reference.circle]", "output.record_every", "at least 1"),
    c("[reference.circle]", "[output]\nformat = \"xml\"\n\n[reference.circle]", "output.format", "xml"),
    // --- the reference language (servolab-reference: fields, then the planned motion
    //     checked on the loop's tick grid against the supervisor's limits)
    c("metrics_start_s = 0.0", "metrics_start_s = 0.0\nmetrics_end_s = -1.0", "scenario.metrics_end_s", "after"),
    on("square", "{ line = { to_m = [0.3, -0.05] } }", "{ line = { to_m = [0.5, -0.05] } }", "reference.path.segments[0]", "workspace"),
    on("square", "{ line = { to_m = [0.3, -0.05] } }", "{ line = { to_m = [0.2, -0.05] } }", "reference.path.segments[0].line.to_m", "zero length"),
    on("square", "{ line = { to_m = [0.3, -0.05] } }", "{ lin = { to_m = [0.3, -0.05] } }", "reference.path", "lin"),
    on("square", "jerk_m_s3 = 20.0", "", "reference.path.jerk_m_s3", "s_curve"),
    on("square", "velocity_m_s = 0.05", "velocity_m_s = nan", "reference.path.velocity_m_s", "finite"),
    on("square", "velocity_limit_rad_s = [6.0, 6.0]", "velocity_limit_rad_s = [0.1, 6.0]", "reference.path.segments[", "above the velocity limit 0.1 rad/s"),
    on("point-to-point", "[0.0, 2.0]", "[0.0, 0.01]", "reference.joint_move.points_rad[2]", "singularity"),
    on("point-to-point", "torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [1.0, 95.0]", "reference.joint_move.points_rad[", "torque"),
    on("point-to-point", "velocity_rad_s = [1.0, 1.5]", "velocity_rad_s = [1.0, 0.0]", "reference.joint_move.velocity_rad_s[1]", "> 0"),
    on("waypoints", "figure_eight.csv", "no_such_file.csv", "reference.waypoints.file", "cannot read"),
    on("gcode", "rounded_square.ngc", "no_such_program.ngc", "reference.gcode.file", "cannot read"),
    on("gcode", "origin_m = [0.25, 0.0]", "origin_m = [0.45, 0.0]", "reference.gcode.file", "workspace"),
    on("chirp", "end_frequency_hz = 20.0", "end_frequency_hz = -1.0", "reference.chirp.end_frequency_hz", "> 0"),
    on("chirp", "amplitude_rad_s = 20.0", "amplitude_rad_s = 20.0\namplitude_rad = 1.0", "reference.chirp", "amplitude_rad"),
    on("step", "amplitude_rad_s = 100.0", "amplitude_rad_s = 1000.0", "reference.step", "above the velocity limit 400 rad/s"),
    on("step", "[reference.step]\nat_s = 0.1\namplitude_rad_s = 100.0", "[reference.joint_move]\npoints_rad = [[0.0, 1.0], [0.5, 1.0]]\nvelocity_rad_s = [1.0, 1.0]\nacceleration_rad_s2 = [1.0, 1.0]", "reference.joint_move", "reference for the arm; this experiment drives the motor"),
];

fn mutated(b: &Bad) -> String {
    let text = servolab::bundled::text(b.base).unwrap();
    assert!(text.contains(b.find), "{:?} not in {}", b.find, b.base);
    text.replacen(b.find, b.replace, 1)
}

/// Parse and validate: the errors, or `None` when the config is accepted. The bundled
/// data files are attached (as for a bundled config run by name), so a mutation of a
/// config that names one is checked against the same file.
fn errors(text: &str) -> Option<ConfigErrors> {
    match parse(text, FILE) {
        Err(e) => Some(e),
        Ok(mut cfg) => {
            cfg.origin.files = servolab::bundled::BUNDLED_FILES
                .iter()
                .map(|(p, t)| (p.to_string(), t.to_string()))
                .collect();
            servolab::validate::validate(&cfg, FILE).err()
        }
    }
}

/// Both bundled bases are valid: every error below comes from its mutation.
#[test]
fn bases_are_valid() {
    for base in [
        CIRCLE,
        MOTOR,
        "motor-pi-eso-10hz",
        "square",
        "point-to-point",
        "waypoints",
        "gcode",
        "chirp",
        "step",
    ] {
        assert!(
            errors(servolab::bundled::text(base).unwrap()).is_none(),
            "{base}"
        );
    }
}

/// Every mutation of the table is rejected with the file, the right field and the
/// problem; errors from the parser also carry a line and column.
#[test]
fn every_config_error_names_file_field_and_problem() {
    let mut failures = Vec::new();
    for b in TABLE {
        let what = format!("{} / {:?} -> {:?}", b.base, b.find, b.replace);
        let Some(errs) = errors(&mutated(b)) else {
            failures.push(format!("{what}: accepted"));
            continue;
        };
        let hit = errs.0.iter().find(|e| {
            e.field.contains(b.field)
                && e.problem.to_lowercase().contains(&b.problem.to_lowercase())
        });
        match hit {
            Some(e) => {
                assert_eq!(e.file, FILE);
                assert!(!e.problem.is_empty());
                // the rendered message carries all three
                let msg = e.to_string();
                assert!(msg.contains(FILE) && msg.contains(&e.field), "{msg}");
            }
            None => failures.push(format!(
                "{what}: expected field ~{:?} problem ~{:?}, got:\n    {errs}",
                b.field, b.problem
            )),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} mutations:\n{}",
        failures.len(),
        TABLE.len(),
        failures.join("\n")
    );
}

/// Syntax and type errors carry the line of the offending text.
#[test]
fn parse_errors_carry_the_line() {
    let b = &c(
        "radius_m = 0.05",
        "radius_m = \"big\"",
        "reference.circle.radius_m",
        "",
    );
    let text = mutated(b);
    let line = text
        .lines()
        .position(|l| l.contains("radius_m = \"big\""))
        .unwrap()
        + 1;
    let e = &errors(&text).unwrap().0[0];
    assert_eq!(e.line_col.map(|(l, _)| l), Some(line), "{e}");
    assert!(e.to_string().starts_with(&format!("{FILE}:{line}:")), "{e}");
    // a truncated file: a syntax error, still located
    let text = &servolab::bundled::text(CIRCLE).unwrap()[..500];
    let e = &errors(text).unwrap().0[0];
    assert!(e.line_col.is_some(), "{e}");
}

/// Validation collects every problem, not just the first.
#[test]
fn all_problems_are_reported_at_once() {
    let text = servolab::bundled::text(CIRCLE)
        .unwrap()
        .replacen("mass_kg = 2.35", "mass_kg = -1.0", 1)
        .replacen("radius_m = 0.05", "radius_m = nan", 1)
        .replacen("watchdog_ticks = 5", "watchdog_ticks = 0", 1);
    let errs = errors(&text).unwrap();
    for f in [
        "rig.arm.link1.mass_kg",
        "reference.circle.radius_m",
        "card.watchdog_ticks",
    ] {
        assert!(
            errs.0.iter().any(|e| e.field == f),
            "{f} missing from {errs}"
        );
    }
}

/// A config error stops `run::run` before it touches the output folder.
#[test]
fn run_rejects_a_bad_config_before_creating_outputs() {
    let cfg_text = mutated(&c("radius_m = 0.05", "radius_m = 0.3", "", ""));
    let cfg = parse(&cfg_text, FILE).unwrap();
    let out = scratch_path("bad-input-not-created");
    let _ = std::fs::remove_dir_all(&out);
    let opts = RunOptions {
        backend: None,
        out_dir: out.clone(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: true,
        keep_series: false,
    };
    match servolab::run::run(&cfg, FILE, &opts, &|| false) {
        Err(RunError::Config(e)) => assert!(e.0.iter().any(|e| e.field.starts_with("reference"))),
        other => panic!("expected a config error, got {other:?}"),
    }
    assert!(!out.exists());
}

/// An output folder that cannot be created (its parent is a regular file, which stops
/// root too) is an error before the run; so is `--duration` making the run absurd.
#[test]
fn unwritable_output_folder_is_an_error_before_running() {
    let (cfg, file) = load_fault_config("encoder-glitch");
    let dir = scratch("bad-input-unwritable");
    let parent = dir.join("a-file");
    std::fs::write(&parent, b"x").unwrap();
    let opts = RunOptions {
        backend: None,
        out_dir: parent.join("sub"),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: true,
        keep_series: false,
    };
    let calls = std::cell::Cell::new(0u32);
    let flag = || {
        calls.set(calls.get() + 1);
        false
    };
    match servolab::run::run(&cfg, &file, &opts, &flag) {
        Err(RunError::Output { path, problem }) => {
            assert!(path.contains("a-file"), "{path}");
            assert!(!problem.is_empty());
        }
        other => panic!("expected an output error, got {other:?}"),
    }
    assert_eq!(calls.get(), 0, "the loop ran");
    let opts = RunOptions {
        backend: None,
        out_dir: dir.join("out"),
        duration_s: Some(1.0e12),
        ..opts
    };
    assert!(matches!(
        servolab::run::run(&cfg, &file, &opts, &flag),
        Err(RunError::Config(_))
    ));
}

/// Work multipliers bounded together: each of duration x rate (ticks) and sub-steps is
/// within its own limit, but a long run with many sub-steps would run for hours; it is
/// refused naming the sub-steps and the product, while the same sub-steps on a short
/// run are accepted.
#[test]
fn ticks_times_substeps_is_bounded() {
    let base = servolab::bundled::text(CIRCLE).unwrap();
    let long = base
        .replacen("duration_s = 10.0", "duration_s = 90000.0", 1)
        .replacen("substeps = 4", "substeps = 500", 1)
        .replace(
            "[reference.circle]",
            "[output]\ncsv = false\n\n[reference.circle]",
        );
    let errs = errors(&long).expect("refused");
    assert!(
        errs.0
            .iter()
            .any(|e| e.field == "card.sim.plant.arm.substeps" && e.problem.contains("plant steps")),
        "{errs}"
    );
    let short = base.replacen("substeps = 4", "substeps = 500", 1);
    assert!(errors(&short).is_none());
}
