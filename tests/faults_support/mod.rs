//! Shared helpers for the reliability tests (`faults_*.rs`, `bad_input*.rs`, `soak.rs`,
//! and the CLI's `crates/cli/tests/{faults_cli,interrupt,hm2eth_*}.rs`): loading the configs under `configs/faults/`, scratch folders, reading
//! a run's `timeseries.csv` and `summary.json`, the built `servolab` binary, and the
//! circle experiment built through the runner's public API for tests that need their
//! own recorder or a spy card.
//!
//! Every test binary includes this module and uses a different subset of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use servolab::config::{Config, parse};
use servolab::experiment::{Experiment, SimBackendCard};
use servolab::run::{RunOptions, RunResult};
use servolab_hal_sim::SimCard;
use servolab_plant::TwoLinkArm;

/// The workspace root: the manifest folder of the package being tested, or of the
/// nearest ancestor holding `Cargo.lock` (the CLI's tests include this module too).
pub fn root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .find(|d| d.join("Cargo.lock").is_file())
        .unwrap_or(here)
        .to_path_buf()
}

/// Path of `configs/faults/<name>.toml`.
pub fn fault_config_path(name: &str) -> PathBuf {
    root().join("configs/faults").join(format!("{name}.toml"))
}

/// Parse `configs/faults/<name>.toml`; returns the config and its file label.
pub fn load_fault_config(name: &str) -> (Config, String) {
    let path = fault_config_path(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let label = path.display().to_string();
    let cfg = parse(&text, &label).unwrap_or_else(|e| panic!("{e}"));
    (cfg, label)
}

/// Where [`scratch`] puts the folder `name` (without creating it).
pub fn scratch_path(name: &str) -> PathBuf {
    std::env::temp_dir()
        .join("servolab-tests")
        .join(format!("{name}-{}", std::process::id()))
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = scratch_path(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Run a config in-process, writing files to `out`.
pub fn run_to(cfg: &Config, file: &str, out: &Path) -> RunResult {
    let opts = RunOptions {
        backend: None,
        out_dir: out.to_path_buf(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: true,
        keep_series: false,
    };
    servolab::run::run(cfg, file, &opts, &|| false).unwrap_or_else(|e| panic!("{e}"))
}

/// `timeseries.csv`: the header and every row parsed as numbers (`NaN` allowed).
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    /// Read and parse `dir/timeseries.csv`; panics on a malformed row (a truncated or
    /// unflushed file shows up here).
    pub fn read(dir: &Path) -> Csv {
        let text = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
        assert!(
            text.ends_with('\n'),
            "timeseries.csv does not end with a newline"
        );
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .expect("header")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .enumerate()
            .map(|(i, l)| {
                let r: Vec<f64> = l
                    .split(',')
                    .map(|v| {
                        v.parse()
                            .unwrap_or_else(|_| panic!("row {i}: bad number {v:?}"))
                    })
                    .collect();
                assert_eq!(r.len(), header.len(), "row {i} has a wrong column count");
                r
            })
            .collect();
        Csv { header, rows }
    }

    /// Index of a column.
    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
}

/// `dir/summary.json` as JSON.
pub fn read_summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Assert `summary.json` carries every key of the output contract
/// (docs/architecture.md), with the types a consumer relies on.
pub fn assert_summary_complete(s: &serde_json::Value) {
    for k in [
        "scenario",
        "experiment",
        "controller",
        "status",
        "fault",
        "metrics",
        "gains_final",
        "loop",
        "wall_s",
        "realtime_factor",
        "seed",
        "config",
        "max_following_error_rad",
        "files",
    ] {
        assert!(s.get(k).is_some(), "summary.json lacks `{k}`: {s}");
    }
    for k in [
        "rate_hz",
        "ticks",
        "ticks_planned",
        "overruns",
        "missed_ticks",
        "saturated_ticks",
        "jitter_us",
    ] {
        assert!(s["loop"].get(k).is_some(), "summary.json lacks `loop.{k}`");
    }
    assert!(s["loop"]["ticks"].is_u64());
    let status = s["status"].as_str().unwrap();
    assert!(["completed", "faulted", "interrupted"].contains(&status));
    if status == "faulted" {
        let f = &s["fault"];
        assert!(f["kind"].is_string() && f["tick"].is_u64() && f["message"].is_string());
        assert!(!f["message"].as_str().unwrap().is_empty());
    } else {
        assert!(s["fault"].is_null());
    }
    let files = s["files"].as_array().unwrap();
    assert!(files.iter().any(|f| f == "summary.json"));
    assert!(files.iter().any(|f| f == "timeseries.csv"));
    let m = &s["metrics"];
    assert!(
        m.get("contour_error_um").is_some() || m.get("velocity_error_rad_s").is_some(),
        "no metrics in {m}"
    );
}

/// The `servolab` binary Cargo built for this test. Only the CLI package's tests
/// (`crates/cli/tests/`, which include this module by path) can run it: Cargo builds a
/// package's binaries for its own integration tests and sets `CARGO_BIN_EXE_servolab`
/// for them, so a binary-level test never runs a stale binary or skips silently.
pub fn servolab_binary() -> PathBuf {
    match option_env!("CARGO_BIN_EXE_servolab") {
        Some(p) => PathBuf::from(p),
        None => panic!("servolab_binary() is only for the servolab-cli package's tests"),
    }
}

/// Run the built `servolab` binary with `args`, without colour (`NO_COLOR=1`) and with
/// `RUST_LOG` unset, so its output is the plain text a test compares.
pub fn servolab_plain(args: &[&str]) -> std::process::Output {
    std::process::Command::new(servolab_binary())
        .args(args)
        .env("NO_COLOR", "1")
        .env_remove("RUST_LOG")
        .output()
        .expect("spawn servolab")
}

/// The circle experiment of a config, built by the runner's public API
/// ([`Experiment::from_config`]) with its simulated card, for tests that need their own
/// sink or a spy around the card. `soak.rs` checks that running it through
/// [`Experiment::run_loop`] reproduces `run::run` bit for bit.
pub struct CircleRig {
    /// The experiment (controller, reference, limits, plan).
    pub exp: Experiment,
    /// The simulated card with the arm inside.
    pub card: SimCard<TwoLinkArm>,
}

impl CircleRig {
    /// Build the rig of a (valid) circle config.
    pub fn new(cfg: &Config, file: &str) -> CircleRig {
        let exp = Experiment::from_config(cfg, file).unwrap_or_else(|e| panic!("{e}"));
        let card = match exp.sim_card().unwrap_or_else(|e| panic!("{e}")) {
            SimBackendCard::Arm(card) => card,
            SimBackendCard::Motor(_) => panic!("{file}: not a circle config"),
        };
        CircleRig { exp, card }
    }
}
