//! `servolab identify` as a user runs it, on the simulated card of a bundled arm config:
//!
//! * it exits 0 and writes the map, the plot, `identified.toml` and `summary.json`;
//! * `identified.toml` pasted into the experiment config in place of its
//!   `[controller.friction]` section gives a valid config;
//! * a bad `[identify]` value exits 2 naming the field, and runs nothing;
//! * a map drowned in a torque disturbance exits 3 with the failed test named.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::path::Path;

use faults_support::servolab_plain as servolab;
use faults_support::*;

fn circle_config() -> String {
    std::fs::read_to_string(root().join("configs/circle-pi-friction.toml")).unwrap()
}

/// The config text without its `[controller.friction]` section (up to the end: it is
/// the last section of the bundled circle config).
fn without_friction(text: &str) -> String {
    let i = text
        .find("[controller.friction]")
        .expect("a friction section");
    text[..i].to_string()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// Exit 0 with every output; the identified block pastes into a valid config whose
/// parameters are within 5 % of the card's true Fc, Fs and sigma2.
#[test]
fn identify_writes_outputs_that_paste_into_a_config() {
    let dir = scratch("identify-cli-ok");
    let out = dir.join("out");
    let o = servolab(&[
        "identify",
        &root()
            .join("configs/circle-pi-friction.toml")
            .display()
            .to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in [
        "friction_map.csv",
        "friction_map.svg",
        "identified.toml",
        "summary.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "identified");
    for j in s["joints"].as_array().unwrap() {
        let e = &j["static"]["relative_error_vs_truth"];
        for k in ["coulomb_nm", "stiction_nm", "sigma2_nm_s_per_rad"] {
            assert!(e[k].as_f64().unwrap().abs() < 0.05, "{k}: {e}");
        }
    }
    let csv = std::fs::read_to_string(out.join("friction_map.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 12, "{csv}");
    let identified = std::fs::read_to_string(out.join("identified.toml")).unwrap();
    let pasted = format!("{}{identified}", without_friction(&circle_config()));
    let path = write(&dir, "pasted.toml", &pasted);
    let v = servolab(&["validate", &path]);
    assert_eq!(
        v.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&v.stdout)
    );
}

/// A bad `[identify]` value exits 2, naming the file and `identify.<field>`; no output
/// folder is created.
#[test]
fn bad_identify_setting_exits_2() {
    let dir = scratch("identify-cli-bad");
    let text = format!("{}\n[identify]\nvelocity_points = 1\n", circle_config());
    let path = write(&dir, "bad.toml", &text);
    let out = dir.join("out");
    let o = servolab(&["identify", &path, "--out", &out.display().to_string()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("identify.velocity_points"), "{stderr}");
    assert!(stderr.contains("bad.toml"), "{stderr}");
    assert!(!out.exists());
}

/// A random torque disturbance at joint 1 as large as its friction: the fit fails its
/// quality test, the command exits 3 saying which test, and the map is still written.
#[test]
fn drowned_map_exits_3_with_the_reason() {
    let dir = scratch("identify-cli-noisy");
    let text = circle_config().replacen(
        "[[card.sim.plant.arm.disturbance]]\nkind = \"none\"",
        "[[card.sim.plant.arm.disturbance]]\nkind = \"random\"\nstd_nm = 3.0\nbandwidth_hz = 5.0",
        1,
    );
    assert!(text.contains("std_nm = 3.0"));
    let path = write(&dir, "noisy.toml", &text);
    let out = dir.join("out");
    let o = servolab(&["identify", &path, "--out", &out.display().to_string()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("quality test failed: axis 1"), "{stdout}");
    assert!(out.join("friction_map.csv").is_file());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "failed_quality_test");
}

/// `identify.friction = false` runs the latency experiment alone: exit 0, only
/// summary.json, and the delay it reports is the simulated card's transport delay
/// (1 tick here), which the terminal turns into the observer setting to use.
#[test]
fn latency_alone_measures_the_card_delay() {
    let dir = scratch("identify-cli-latency");
    let out = dir.join("out");
    let o = servolab(&[
        "identify",
        "circle-pi-friction",
        "--set",
        "identify.friction=false",
        "--set",
        "card.sim.transport_delay_ticks=1",
        "--out",
        &out.display().to_string(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("nominal_input_delay_ticks = 1"), "{stdout}");
    assert!(
        stdout.contains("predictor_ticks = 1, gamma_max = \"auto\", auto_box = \"inside\""),
        "{stdout}"
    );
    assert!(!out.join("friction_map.csv").exists());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "identified");
    assert_eq!(s["latency"]["delay_ticks"], 1, "{}", s["latency"]);
    assert_eq!(s["latency"]["true_delay_ticks"], 1);
    assert_eq!(s["latency"]["joints"].as_array().unwrap().len(), 2);
}
