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
    c("[circle.path]", "[circle.bogus]\nx = 1\n\n[circle.path]", "circle", "bogus"),
    c("[supervisor]", "[card.faults]\nencoder_glich = { axis = 0, tick = 1, counts = 1 }\n\n[supervisor]", "card.faults", "encoder_glich"),
    c("radius_m = 0.05", "radius_mm = 0.05", "circle.path", "radius_mm"),
    // --- missing keys
    c("rate_hz = 1000.0", "", "scenario", "rate_hz"),
    c("mass_kg = 2.35", "", "circle.arm.link1", "mass_kg"),
    c("max_missed_ticks = 0", "", "supervisor", "max_missed_ticks"),
    c("elbow = \"down\"", "", "circle.path", "elbow"),
    // --- wrong types
    c("rate_hz = 1000.0", "rate_hz = \"fast\"", "scenario.rate_hz", "invalid type"),
    c("counts_per_rev = 10000", "counts_per_rev = -5", "card.counts_per_rev", ""),
    c("counts_per_rev = 10000", "counts_per_rev = 1.5", "card.counts_per_rev", ""),
    c("dac_bits = 16", "dac_bits = 300", "card.dac_bits", ""),
    c("elbow = \"down\"", "elbow = \"sideways\"", "circle.path.elbow", "sideways"),
    c("adaptive = true", "adaptive = \"yes\"", "circle.observer.adaptive", "invalid type"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = 190.0", "supervisor.torque_limit_nm", "invalid type"),
    c("scheme = \"pi+friction+proposed\"", "scheme = \"pid\"", "circle.scheme", "pid"),
    c("seed = 1", "seed = -1", "scenario.seed", ""),
    // --- non-finite numbers (TOML has nan and inf literals)
    c("duration_s = 10.0", "duration_s = nan", "scenario.duration_s", "finite"),
    c("radius_m = 0.05", "radius_m = inf", "circle.path.radius_m", "finite"),
    c("mass_kg = 2.35", "mass_kg = nan", "circle.arm.link1.mass_kg", "finite"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [inf, 95.0]", "supervisor.torque_limit_nm[0]", "finite"),
    c("adaptation_rate = 100.0", "adaptation_rate = nan", "circle.observer.adaptation_rate", "finite"),
    c("centre_m = [0.25, 0.0]", "centre_m = [nan, 0.0]", "circle.path.centre_m[0]", "finite"),
    c("dac_range_v = 10.0", "dac_range_v = inf", "card.dac_range_v", "finite"),
    c("coulomb_nm = 0.0554975", "coulomb_nm = -inf", "circle.arm.friction[0].coulomb_nm", "finite"),
    c(FE, "following_error_min_rad = nan", "supervisor.following_error_min_rad", "finite"),
    c("[[-3.1, 3.1], [-3.1, 3.1]]", "[[-inf, 3.1], [-3.1, 3.1]]", "supervisor.position_limit_rad[0]", "finite"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [nan, -0.7]", "circle.observer.a_k_lower_row[0]", "finite"),
    c("gamma_init = [[20.0", "gamma_init = [[nan", "circle.observer.gamma_init[0][0]", "finite"),
    c("kind = \"none\"", "kind = \"sine\"\namplitude_nm = inf\nfrequency_hz = 1.0\nphase_rad = 0.0", "circle.disturbance[0].amplitude_nm", "finite"),
    c("ki_pos_per_s2 = [0.0, 0.0]", "ki_pos_per_s2 = [0.0, nan]", "circle.cascade.ki_pos_per_s2[1]", "finite"),
    c("ramp_s = 0.5", "ramp_s = inf", "circle.path.ramp_s", "finite"),
    m("velocity_setpoint_rad_s = 100.0", "velocity_setpoint_rad_s = nan", "motor.velocity_setpoint_rad_s", "finite"),
    m("amplitude_nm = 15.0", "amplitude_nm = -inf", "motor.disturbance.amplitude_nm", "finite"),
    // --- non-positive masses, inertias, lengths, rates, counts
    c("mass_kg = 2.35", "mass_kg = 0.0", "circle.arm.link1.mass_kg", "> 0"),
    c("length_m = 0.24", "length_m = -0.24", "circle.arm.link1.length_m", "> 0"),
    c("inertia_kg_m2 = 0.01238", "inertia_kg_m2 = -0.01", "circle.arm.link1.inertia_kg_m2", ">= 0"),
    c("rotor_inertia_kg_m2 = [0.67e-4, 0.42e-4]", "rotor_inertia_kg_m2 = [-0.67e-4, 0.42e-4]", "circle.arm.rotor_inertia_kg_m2[0]", ">= 0"),
    c("rate_hz = 1000.0", "rate_hz = 0.0", "scenario.rate_hz", ""),
    c("rate_hz = 1000.0", "rate_hz = -1000.0", "scenario.rate_hz", ""),
    c("counts_per_rev = 10000", "counts_per_rev = 0", "card.counts_per_rev", ""),
    c("substeps = 4", "substeps = 0", "circle.arm.substeps", ""),
    c("gear_ratio = [50.0, 50.0]", "gear_ratio = [0.0, 50.0]", "circle.arm.gear_ratio[0]", "> 0"),
    c("watchdog_ticks = 5", "watchdog_ticks = 0", "card.watchdog_ticks", ""),
    c("torque_constant_nm_per_v = [0.38, 0.19]", "torque_constant_nm_per_v = [0.0, 0.19]", "card.torque_constant_nm_per_v[0]", "> 0"),
    c("period_s = 4.0", "period_s = 0.0", "circle.path.period_s", "> 0"),
    c("radius_m = 0.05", "radius_m = 0.0", "circle.path.radius_m", "> 0"),
    c("velocity_filter_hz = 150.0", "velocity_filter_hz = 0.0", "circle.cascade.velocity_filter_hz", "> 0"),
    c("max_encoder_step_counts = 2000", "max_encoder_step_counts = 0", "supervisor.max_encoder_step_counts", ""),
    c("duration_s = 10.0", "duration_s = 0.0", "scenario.duration_s", "> 0"),
    c("velocity_limit_rad_s = [6.0, 6.0]", "velocity_limit_rad_s = [6.0, -6.0]", "supervisor.velocity_limit_rad_s[1]", "> 0"),
    c("dac_bits = 16", "dac_bits = 1", "card.dac_bits", ""),
    c("encoder_counter_bits = 32", "encoder_counter_bits = 0", "card.encoder_counter_bits", ""),
    m("inertia_kg_m2 = 3.2964e-4", "inertia_kg_m2 = 0.0", "motor.plant.inertia_kg_m2", "> 0"),
    m("substeps = 1", "substeps = 0", "motor.plant.substeps", ""),
    m("velocity_filter_hz = 20000.0", "velocity_filter_hz = 60000.0", "motor.pi.velocity_filter_hz", "nyquist"),
    // --- the observer: Gamma bounds, A_k Hurwitz, Q positive definite
    c("gamma_min = [[20.0", "gamma_min = [[70.0", "circle.observer.gamma_min[0][0]", "gamma_max"),
    c("gamma_init = [[20.0", "gamma_init = [[10.0", "circle.observer.gamma_init[0][0]", "gamma_min"),
    c("gamma_max = [[60.0, 30.0, 50.0]", "gamma_max = [[60.0, 30.0]", "circle.observer.gamma_max[0]", "3 entries"),
    c("gamma_min = [[20.0", "gamma_min = [[-20.0", "circle.observer.gamma_min[0][0]", ">= 0"),
    m("gamma_min = [10.0, 5.0]", "gamma_min = [10.0, 50.0]", "motor.observer.gamma_min[1]", "gamma_max"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [0.5, -0.7]", "circle.observer.a_k_lower_row", "hurwitz"),
    c("a_k_lower_row = [-0.5, -0.7]", "a_k_lower_row = [-0.5, 0.7]", "circle.observer.a_k_lower_row", "hurwitz"),
    m("a_k_lower_row = [-2.0, -10.0]", "a_k_lower_row = [0.0, -10.0]", "motor.observer.a_k_lower_row", "hurwitz"),
    c("q_lyapunov_diag = [50.0, 50.0]", "q_lyapunov_diag = [0.0, 50.0]", "circle.observer.q_lyapunov_diag", "positive definite"),
    c("q_lyapunov_diag = [50.0, 50.0]", "q_lyapunov_diag = [50.0, -1.0]", "circle.observer.q_lyapunov_diag", "positive definite"),
    // --- caught by building the objects of the run (validation builds them once)
    Bad { base: "motor-pi-eso-10hz", find: "observer_bandwidth_hz = 300.0", replace: "observer_bandwidth_hz = 3.0e5", field: "motor.eso.observer_bandwidth_hz", problem: "nyquist" },
    c("mass_kg = 0.751", "mass_kg = 7.51e17", "circle.arm", "positive definite"),
    c("velocity_bandwidth_hz = [30.0, 30.0]", "velocity_bandwidth_hz = [1.0e300, 30.0]", "circle.cascade.velocity_bandwidth_hz[0]", "nyquist"),
    c("position_bandwidth_hz = [6.0, 6.0]", "position_bandwidth_hz = [6.0, 600.0]", "circle.cascade.position_bandwidth_hz[1]", "nyquist"),
    // --- the circle must lie in the workspace
    c("radius_m = 0.05", "radius_m = 0.3", "circle.path", "workspace"),
    c("centre_m = [0.25, 0.0]", "centre_m = [1.0, 0.0]", "circle.path", "workspace"),
    c("centre_m = [0.25, 0.0]", "centre_m = [0.05, 0.0]", "circle.path", "workspace"),
    // --- absurd duration or rate (limits in servolab::config: MAX_TICKS, MIN/MAX_RATE_HZ)
    c("duration_s = 10.0", "duration_s = 1.0e9", "scenario.duration_s", "ticks"),
    c("duration_s = 10.0", "duration_s = 100001.0", "scenario.duration_s", "ticks"),
    c("rate_hz = 1000.0", "rate_hz = 1.0e7", "scenario.rate_hz", ""),
    c("rate_hz = 1000.0", "rate_hz = 1.0", "scenario.rate_hz", ""),
    // --- consistency
    c("metrics_start_s = 0.0", "metrics_start_s = 20.0", "scenario.metrics_start_s", ""),
    c("name = \"circle-pi-friction-proposed\"", "name = \"../escape\"", "scenario.name", ""),
    c("velocity_limit_rad_s = [6.0, 6.0]", "velocity_limit_rad_s = [0.05, 6.0]", "supervisor.velocity_limit_rad_s[0]", "circle needs"),
    c(FE, "following_error_min_rad = 0.02", "supervisor.following_error_min_rad", "following_error_max_rad"),
    c(FE, "following_error_min_rad = 1.0e-5", "supervisor.following_error_min_rad", "counts"),
    c("torque_limit_nm = [190.0, 95.0]", "torque_limit_nm = [400.0, 95.0]", "supervisor.torque_limit_nm[0]", "dac"),
    c("transport_delay_ticks = 0", "transport_delay_ticks = 1000", "card.transport_delay_ticks", ""),
    // --- fault injection entries
    c("[supervisor]", "[card.faults]\nencoder_glitch = { axis = 5, tick = 1, counts = 1 }\n\n[supervisor]", "card.faults.encoder_glitch.axis", "axis"),
    c("[supervisor]", "[card.faults]\nencoder_loss = { axis = 2, tick = 1 }\n\n[supervisor]", "card.faults.encoder_loss.axis", "axis"),
    c("[supervisor]", "[card.faults]\nmissed_ticks = { at_tick = 0, count = 1 }\n\n[supervisor]", "card.faults.missed_ticks.at_tick", ""),
    c("[supervisor]", "[card.faults]\nmissed_ticks = { at_tick = 5, count = 0 }\n\n[supervisor]", "card.faults.missed_ticks.count", ""),
    c("[supervisor]", "[card.faults]\nencoder_noise_counts = nan\n\n[supervisor]", "card.faults.encoder_noise_counts", "finite"),
    c("[supervisor]", "[card.faults]\nencoder_noise_counts = 1.0e12\n\n[supervisor]", "card.faults.encoder_noise_counts", ""),
    c("[supervisor]", "[card.faults]\nadded_latency = { from_tick = 1, ticks = 1000 }\n\n[supervisor]", "card.faults.added_latency.ticks", ""),
];

fn mutated(b: &Bad) -> String {
    let text = servolab::bundled::text(b.base).unwrap();
    assert!(text.contains(b.find), "{:?} not in {}", b.find, b.base);
    text.replacen(b.find, b.replace, 1)
}

/// Parse and validate: the errors, or `None` when the config is accepted.
fn errors(text: &str) -> Option<ConfigErrors> {
    match parse(text, FILE) {
        Err(e) => Some(e),
        Ok(cfg) => servolab::validate::validate(&cfg, FILE).err(),
    }
}

/// Both bundled bases are valid: every error below comes from its mutation.
#[test]
fn bases_are_valid() {
    for base in [CIRCLE, MOTOR, "motor-pi-eso-10hz"] {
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
        "circle.path.radius_m",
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
        .replacen("mass_kg = 2.35", "mass_kg = 0.0", 1)
        .replacen("radius_m = 0.05", "radius_m = nan", 1)
        .replacen("watchdog_ticks = 5", "watchdog_ticks = 0", 1);
    let errs = errors(&text).unwrap();
    for f in [
        "circle.arm.link1.mass_kg",
        "circle.path.radius_m",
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
    };
    match servolab::run::run(&cfg, FILE, &opts, &|| false) {
        Err(RunError::Config(e)) => assert!(e.0.iter().any(|e| e.field.starts_with("circle.path"))),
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
