//! servolab through the network in lock-step: the `hm2eth` backend against the simulated
//! Mesa 7I97 board (in this process), compared with the in-process simulated card.
//!
//! The card model is the same on both sides when the config has the board's 12-bit DAC:
//! the board hosts the config's own `[card.sim]` plant and card, advances it one period
//! per write transaction and passes the command through exactly (the 12-bit code, back
//! to `code x lsb` volts, re-quantised to the same code), and the runner extends the
//! board's 16-bit counters from the start pose into the absolute count the 32-bit
//! in-process card reports. So `timeseries.csv` is the same file, byte for byte, truth
//! columns included (the board's truth is read after each lock-step period).

mod faults_support;
mod hm2eth_support;

use faults_support::{Csv, read_summary, scratch};
use hm2eth_support::*;
use servolab::run::RunError;
use servolab_hm2_board::Clock;

fn read(dir: &std::path::Path) -> String {
    std::fs::read_to_string(dir.join("timeseries.csv")).unwrap()
}

/// Runs `cfg` both ways and asserts identical `timeseries.csv` files; returns the
/// hm2eth run's summary.
fn assert_identical_runs(cfg: &servolab::config::Config, file: &str, tag: &str) {
    let sim_dir = scratch(&format!("hm2eth-ls-{tag}-sim"));
    let net_dir = scratch(&format!("hm2eth-ls-{tag}-net"));
    let sim = run_sim(cfg, file, &sim_dir);
    let board = Board::host(cfg, file, Clock::LockStep);
    let net = run_hm2eth_with_truth(cfg, file, &board, &net_dir);
    let stats = *board.handle.stop().unwrap().stats();
    assert_eq!(
        sim.summary.status,
        "completed",
        "{tag}: {}",
        sim.summary.human()
    );
    assert_eq!(
        net.summary.status,
        "completed",
        "{tag}: {}",
        net.summary.human()
    );
    assert_eq!(stats.rejected_total(), 0, "{tag}: {stats}");
    assert_eq!(
        stats.write_transactions, net.summary.loop_stats.ticks,
        "{tag}"
    );
    let (a, b) = (read(&sim_dir), read(&net_dir));
    assert!(
        a == b,
        "{tag}: timeseries.csv differs: {}",
        first_difference(&a, &b)
    );
    // the truth columns are filled (not NaN) on the network side too
    let csv = Csv::read(&net_dir);
    let truth_col = csv
        .header
        .iter()
        .position(|h| h.contains("true"))
        .expect("a truth column");
    assert!(csv.rows.iter().all(|r| r[truth_col].is_finite()), "{tag}");
    assert_eq!(sim.summary.metrics, net.summary.metrics, "{tag}");
}

/// Every bundled circle scenario, with the board's 12-bit DAC, gives the same
/// `timeseries.csv` through hm2eth + the board in lock-step as on the in-process card,
/// byte for byte (10 s at 1 kHz each), and the same metrics.
#[test]
fn every_circle_scenario_is_identical_through_the_network() {
    for name in scenarios("circle-") {
        let (cfg, file) = twelve_bit(name);
        assert_identical_runs(&cfg, &file, name);
    }
}

/// The motor schemes at 2^20 counts/rev (the counter-width limit below): identical
/// CSVs at 100 kHz, every bundled motor scheme, over 0.6 s (60 000 ticks; the metrics
/// window starts at 0.5 s), with the encoder-jump limit at 2000 counts (the bundled
/// 500 000 is beyond what a 16-bit counter can show in one tick) in both runs.
#[test]
fn every_motor_scheme_is_identical_at_a_resolution_the_counter_carries() {
    for name in scenarios("motor-") {
        let (mut cfg, file) = twelve_bit(name);
        cfg.card.counts_per_rev = 1 << 20;
        cfg.supervisor.max_encoder_step_counts = 2_000;
        cfg.scenario.duration_s = 0.6;
        assert_identical_runs(&cfg, &file, name);
    }
}

/// The bundled motor scenarios cannot run through the board's 16-bit counter: 100 rad/s
/// at 2^28 counts/rev and 100 kHz is 42 722 counts per tick, over half the counter's
/// range. The run is refused before anything moves, naming the setpoint and the
/// velocity limit with their counts per tick, and the board saw no write transaction.
#[test]
fn the_bundled_motor_scenario_is_refused_by_the_16_bit_counter() {
    let (cfg, file) = twelve_bit("motor-pi-proposed-80hz");
    let board = Board::host(&cfg, &file, Clock::LockStep);
    let cfg = on_hm2eth(&cfg, &board.address("lockstep"));
    let out = scratch("hm2eth-ls-motor-refused");
    let err = servolab::run::run(&cfg, &file, &options(&out, None), &|| false).unwrap_err();
    let RunError::Config(errs) = err else {
        panic!("expected a config error, got {err}");
    };
    let text = errs.to_string();
    let setpoint = errs
        .0
        .iter()
        .find(|e| e.field == "reference.velocity_setpoint.velocity_rad_s")
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        setpoint.problem.contains("42723 encoder counts per tick"),
        "{text}"
    );
    assert!(setpoint.problem.contains("16-bit counter"), "{text}");
    assert!(
        errs.0
            .iter()
            .any(|e| e.field == "supervisor.velocity_limit_rad_s[0]"),
        "{text}"
    );
    assert!(
        errs.0
            .iter()
            .any(|e| e.field == "supervisor.max_encoder_step_counts"),
        "{text}"
    );
    assert!(!out.join("timeseries.csv").exists());
    let stats = *board.handle.stop().unwrap().stats();
    assert_eq!(stats.write_transactions, 0, "{stats}");
}

/// A bundled config with its 16-bit DAC is refused against the board's 12-bit analog
/// outputs before the run, as an error of `card.dac_bits` that says the card has 12.
#[test]
fn a_16_bit_dac_config_is_refused_naming_card_dac_bits() {
    let (cfg12, file) = twelve_bit("circle-pi");
    let board = Board::host(&cfg12, &file, Clock::LockStep);
    let (cfg16, file) = bundled("circle-pi");
    assert_eq!(cfg16.card.dac_bits, 16);
    let cfg = on_hm2eth(&cfg16, &board.address("lockstep"));
    let out = scratch("hm2eth-ls-dac16");
    let err = servolab::run::run(&cfg, &file, &options(&out, None), &|| false).unwrap_err();
    let RunError::Config(errs) = err else {
        panic!("expected a config error, got {err}");
    };
    assert_eq!(errs.0.len(), 1, "{errs}");
    assert_eq!(errs.0[0].field, "card.dac_bits", "{errs}");
    assert!(errs.0[0].problem.contains("has 12 bits"), "{errs}");
    assert!(!out.join("timeseries.csv").exists());
}

/// Through the backend factory itself (`[card] backend = "hm2eth://..."`, no truth): the
/// run completes, `summary.json` says `"truth": null` and names the backend, only the
/// encoder metrics exist (equal to the in-process run's), every truth column is NaN,
/// and every other column is identical to the in-process run's.
#[test]
fn the_backend_factory_runs_hm2eth_without_truth() {
    let (cfg, file) = twelve_bit("circle-pi-friction-proposed");
    let sim_dir = scratch("hm2eth-ls-factory-sim");
    let sim = run_sim(&cfg, &file, &sim_dir);
    let board = Board::host(&cfg, &file, Clock::LockStep);
    let address = board.address("lockstep");
    let net_dir = scratch("hm2eth-ls-factory-net");
    let net = servolab::run::run(
        &cfg,
        &file,
        &options(&net_dir, Some(address.parse().unwrap())),
        &|| false,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(net.summary.status, "completed");
    let s = read_summary(&net_dir);
    assert!(s["truth"].is_null(), "{s}");
    assert_eq!(s["backend"], address.as_str());
    assert!(s["metrics"].get("contour_error_true_um").is_none(), "{s}");
    assert_eq!(
        net.summary.metrics.contour_error_um,
        sim.summary.metrics.contour_error_um
    );
    let (a, b) = (Csv::read(&sim_dir), Csv::read(&net_dir));
    assert_eq!(a.header, b.header);
    assert_eq!(a.rows.len(), b.rows.len());
    for (k, name) in a.header.iter().enumerate() {
        for (i, (x, y)) in a.rows.iter().zip(&b.rows).enumerate() {
            if name.contains("true") {
                assert!(y[k].is_nan(), "{name} row {i}: {}", y[k]);
            } else {
                assert!(
                    x[k].to_bits() == y[k].to_bits(),
                    "{name} row {i}: {} vs {}",
                    x[k],
                    y[k]
                );
            }
        }
    }
}
