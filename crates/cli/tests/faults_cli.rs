//! Exit codes and log lines of the `servolab` binary itself (these tests live in the
//! CLI's package so that Cargo builds the binary they run):
//!
//! * every trip config under `configs/faults/` exits 3 with `summary.json` written;
//! * every `ok-*` degradation exits 0 and its log names the degradation;
//! * a bad config exits 2 naming the file and the field, and runs nothing;
//! * an output folder that cannot be created exits 2 before running anything.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::path::Path;
use std::process::{Command, Output};

use faults_support::*;

fn servolab(bin: &Path, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .env("NO_COLOR", "1")
        .env_remove("RUST_LOG")
        .output()
        .expect("spawn servolab")
}

fn fault_configs() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join("configs/faults"))
        .unwrap()
        .filter_map(|e| {
            let n = e.ok()?.file_name().into_string().ok()?;
            n.strip_suffix(".toml").map(str::to_string)
        })
        .collect();
    v.sort();
    v
}

/// Trip configs exit 3 with a faulted summary; `ok-*` configs exit 0, and their log
/// (stderr, default filter) has a warning naming the degradation.
#[test]
fn fault_configs_exit_3_and_degradations_exit_0_with_a_warning() {
    let bin = servolab_binary();
    let names = fault_configs();
    assert!(names.len() >= 10, "{names:?}");
    for name in names {
        let out = scratch(&format!("cli-{name}"));
        let cfg = fault_config_path(&name);
        let o = servolab(
            &bin,
            &["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        let s = read_summary(&out);
        assert_summary_complete(&s);
        if let Some(what) = name.strip_prefix("ok-") {
            assert_eq!(o.status.code(), Some(0), "{name}: {stderr}");
            assert_eq!(s["status"], "completed");
            let needle = match what {
                "added-latency" => "added command latency",
                "brief-dac-saturation" => "saturated",
                "missed-tick" => "missed servo ticks",
                other => panic!("no log check for ok-{other}"),
            };
            assert!(
                stderr
                    .lines()
                    .any(|l| l.contains("WARN") && l.contains(needle)),
                "{name}: no warning with {needle:?} in:\n{stderr}"
            );
        } else {
            assert_eq!(o.status.code(), Some(3), "{name}: {stderr}");
            assert_eq!(s["status"], "faulted");
            let kind = s["fault"]["kind"].as_str().unwrap();
            assert!(
                stderr.contains("safe stop") && stderr.contains(kind),
                "{name}: the log does not report the safe stop:\n{stderr}"
            );
            let stdout = String::from_utf8_lossy(&o.stdout);
            assert!(stdout.contains("fault:"), "{name}: {stdout}");
        }
    }
}

/// A bad config exits 2, names the file and the field, and writes nothing.
#[test]
fn bad_config_exits_2_naming_file_and_field() {
    let bin = servolab_binary();
    let dir = scratch("cli-bad-config");
    let text = std::fs::read_to_string(fault_config_path("encoder-glitch"))
        .unwrap()
        .replace("radius_m = 0.05", "radius_m = nan");
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.join("out");
    let o = servolab(
        &bin,
        &["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml"), "{stderr}");
    assert!(stderr.contains("reference.circle.radius_m"), "{stderr}");
    assert!(!out.exists(), "a bad config created the output folder");
    // `validate` agrees
    let o = servolab(&bin, &["validate", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    // and a typo'd key names its line and column
    let text = std::fs::read_to_string(fault_config_path("encoder-glitch"))
        .unwrap()
        .replace("radius_m = 0.05", "radius_mm = 0.05");
    std::fs::write(&cfg, text).unwrap();
    let o = servolab(&bin, &["validate", cfg.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("radius_mm") && stderr.contains("bad.toml:"),
        "{stderr}"
    );
}

/// An output folder under a regular file cannot be created (root included, unlike a
/// read-only mode): exit 2 before the run starts, no CSV anywhere.
#[test]
fn unwritable_output_exits_2_before_running() {
    let bin = servolab_binary();
    let dir = scratch("cli-unwritable");
    let file = dir.join("a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let out = file.join("sub");
    let cfg = fault_config_path("encoder-glitch");
    let o = servolab(
        &bin,
        &["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("output folder"), "{stderr}");
    assert!(
        !stderr.contains("safe stop"),
        "the loop ran before the output check: {stderr}"
    );
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}
