//! The runner's output contract (docs/architecture.md), end to end on the simulated
//! card: real bundled configs, driven through the HAL exactly as a real card would be.

use std::path::{Path, PathBuf};

use servolab::bundled;
use servolab::run::{RunOptions, run};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servolab-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(out: &Path) -> RunOptions {
    RunOptions {
        backend: None,
        out_dir: out.to_path_buf(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: true,
        keep_series: false,
    }
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The embedded default (circle, PI + friction + proposed) completes; the CSV has one
/// row per executed tick under a header with units; summary.json has every contract key
/// and finite metrics; the plots exist.
#[test]
fn default_run_completes_with_complete_outputs() {
    let (cfg, file) = bundled::default_config();
    let out = tmp_dir("default");
    let r = run(&cfg, &file, &opts(&out), &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");

    let s = json(&out.join("summary.json"));
    for key in [
        "scenario",
        "controller",
        "status",
        "fault",
        "metrics",
        "gains_final",
        "loop",
        "wall_s",
        "realtime_factor",
    ] {
        assert!(s.get(key).is_some(), "summary.json lacks `{key}`");
    }
    assert_eq!(s["status"], "completed");
    assert!(s["fault"].is_null());
    assert_eq!(s["scenario"], "circle-pi-friction-proposed");
    assert_eq!(s["controller"], "pi+friction+proposed");
    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    assert_eq!(ticks, 10_000, "10 s at 1 kHz");
    assert_eq!(s["loop"]["rate_hz"], 1000.0);
    for k in ["overruns", "missed_ticks", "saturated_ticks", "timeouts"] {
        assert!(s["loop"][k].is_u64(), "loop.{k}");
    }
    assert_eq!(s["loop"]["timeouts"], 0, "simulated time cannot time out");
    for k in ["rms", "aiae", "max"] {
        let v = s["metrics"]["contour_error_um"][k].as_f64().unwrap();
        assert!(v.is_finite() && v >= 0.0, "contour_error_um.{k} = {v}");
        let v = s["metrics"]["contour_error_true_um"][k].as_f64().unwrap();
        assert!(v.is_finite() && v >= 0.0);
    }
    let g = s["gains_final"].as_array().unwrap();
    assert_eq!(g.len(), 2, "one [p, i, d] per joint");
    assert!(s["wall_s"].as_f64().unwrap() > 0.0);
    assert!(s["realtime_factor"].as_f64().unwrap() > 0.0);

    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("time_s,"));
    assert!(header.contains("contour_err_meas_um") && header.contains("torque1_cmd_nm"));
    let cols = header.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, ticks, "one CSV row per tick");
    for r in rows.iter().take(50) {
        assert_eq!(r.split(',').count(), cols);
    }
    for f in ["path.svg", "contour_error.svg", "gains.svg"] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(svg.contains("<svg"), "{f} is an SVG");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// A motor run fills the velocity metrics (not the contour ones) and its CSV rows equal
/// its ticks.
#[test]
fn motor_run_reports_velocity_metrics() {
    let cfg = bundled::load("motor-pi-dob-80hz").unwrap().unwrap();
    let out = tmp_dir("motor");
    let mut o = opts(&out);
    o.duration_s = Some(0.6);
    let r = run(&cfg, "motor-pi-dob-80hz", &o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    let s = json(&out.join("summary.json"));
    assert!(
        s["metrics"]["velocity_error_rad_s"]["rms"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert!(s["metrics"].get("contour_error_um").is_none());
    assert_eq!(s["loop"]["ticks"], 60_000);
    let rows = std::fs::read_to_string(out.join("timeseries.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(rows, 60_000);
    let _ = std::fs::remove_dir_all(&out);
}

/// Every bundled config parses and validates (what `servolab validate` checks), and
/// every file in configs/ is bundled.
#[test]
fn every_bundled_config_validates() {
    for (name, _) in bundled::BUNDLED {
        // as `servolab validate NAME` loads it: with the bundled data files attached
        let cfg = bundled::load(name)
            .unwrap()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        servolab::validate::validate(&cfg, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            &cfg.scenario.name, name,
            "scenario.name matches the file name"
        );
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let stem = p.file_stem().unwrap().to_str().unwrap();
            assert!(bundled::text(stem).is_some(), "{stem} is not bundled");
        }
    }
}

/// A bad config is refused before anything runs, naming file, field and problem.
#[test]
fn bad_config_is_refused_with_file_and_field() {
    let text = bundled::text("circle-pi")
        .unwrap()
        .replace("radius_m = 0.05", "radius_m = -0.05");
    let cfg = servolab::config::parse(&text, "bad.toml").unwrap();
    let out = tmp_dir("bad");
    let err = run(&cfg, "bad.toml", &opts(&out), &|| false).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("bad.toml") && msg.contains("reference.circle.radius_m"),
        "{msg}"
    );
    assert!(!out.exists(), "nothing was created for a refused config");

    let text = bundled::text("circle-pi")
        .unwrap()
        .replace("radius_m", "radius_mm");
    let e = servolab::config::parse(&text, "typo.toml").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("typo.toml") && msg.contains("radius_mm"),
        "{msg}"
    );
    assert!(msg.contains(':'), "line and column: {msg}");
}

/// Same config, same seed: byte-identical CSV and identical summary metrics; a
/// different seed of a random disturbance changes the output.
#[test]
fn runs_are_deterministic() {
    let mut text = bundled::text("circle-pi-friction-proposed")
        .unwrap()
        .to_string();
    text = text.replacen(
        "[[card.sim.plant.arm.disturbance]]\nkind = \"none\"",
        "[[card.sim.plant.arm.disturbance]]\nkind = \"random\"\nstd_nm = 0.5\nbandwidth_hz = 20.0",
        1,
    );
    let cfg = servolab::config::parse(&text, "det.toml").unwrap();
    let mut csvs = Vec::new();
    for (i, seed) in [(0, 7u64), (1, 7), (2, 8)] {
        let out = tmp_dir(&format!("det{i}"));
        let mut o = opts(&out);
        o.duration_s = Some(2.0);
        o.seed = Some(seed);
        let r = run(&cfg, "det.toml", &o, &|| false).unwrap();
        assert_eq!(r.summary.status, "completed");
        csvs.push(std::fs::read(out.join("timeseries.csv")).unwrap());
        let _ = std::fs::remove_dir_all(&out);
    }
    assert!(csvs[0] == csvs[1], "same seed, same bytes");
    assert!(csvs[0] != csvs[2], "another seed, another disturbance");
}

/// The committed JSON Schema (docs/config.schema.json) is what `servolab schema` prints.
#[test]
fn json_schema_is_in_sync() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/config.schema.json");
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    let now = servolab::config::json_schema();
    if committed != now && std::env::var_os("SERVOLAB_BLESS").is_some() {
        std::fs::write(&path, &now).unwrap();
        return;
    }
    assert!(
        committed == now,
        "docs/config.schema.json is stale: run `SERVOLAB_BLESS=1 cargo test --release --test runner_contract json_schema`"
    );
}

/// The committed column reference (docs/outputs.md) is what the CSV column tables say.
#[test]
fn outputs_reference_is_in_sync() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/outputs.md");
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    let now = servolab::record::outputs_markdown();
    if committed != now && std::env::var_os("SERVOLAB_BLESS").is_some() {
        std::fs::write(&path, &now).unwrap();
        return;
    }
    assert!(
        committed == now,
        "docs/outputs.md is stale: run `SERVOLAB_BLESS=1 cargo test --release -p servolab-suite --test runner_contract outputs`"
    );
}

/// The `metrics` keys docs/outputs.md lists are exactly those of real runs: an arm run
/// on a multi-segment path and a motor run, at the top level and in each segment.
#[test]
fn summary_metrics_keys_are_documented() {
    use std::collections::BTreeSet;
    let documented: BTreeSet<&str> = servolab::record::METRICS_KEYS.iter().map(|k| k.0).collect();
    let mut seen = BTreeSet::new();
    for name in ["square", "step"] {
        let cfg = bundled::load(name).unwrap().unwrap();
        let out = tmp_dir(&format!("metrics-keys-{name}"));
        let mut o = opts(&out);
        o.duration_s = Some(0.3);
        let r = run(&cfg, name, &o, &|| false).unwrap();
        let m = serde_json::to_value(&r.summary.metrics).unwrap();
        let m = m.as_object().unwrap();
        seen.extend(m.keys().cloned());
        let segs = m["segments"].as_array().unwrap();
        assert!(!segs.is_empty(), "{name}");
        for seg in segs {
            for k in seg.as_object().unwrap().keys() {
                let top =
                    ["segment", "origin"].contains(&k.as_str()) || documented.contains(k.as_str());
                assert!(top, "{name}: segment key {k} is not documented");
            }
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    let seen: BTreeSet<&str> = seen.iter().map(String::as_str).collect();
    assert_eq!(
        seen, documented,
        "summary.json metrics keys vs docs/outputs.md"
    );
}

/// `scenario.metrics_end_s` ends the window, and a figure without samples is `null`,
/// never 0: the square run for 1 s with the window ending at 0.5 s counts only the
/// first side; the other three sides have no samples, no window and `null` figures.
#[test]
fn metrics_end_s_ends_the_window_and_empty_figures_are_null() {
    let mut cfg = bundled::load("square").unwrap().unwrap();
    cfg.scenario.metrics_end_s = Some(0.5);
    let out = tmp_dir("metrics-end");
    let mut o = opts(&out);
    o.duration_s = Some(1.0);
    let r = run(&cfg, "square", &o, &|| false).unwrap();
    let m = serde_json::to_value(&r.summary.metrics).unwrap();
    assert_eq!(m["window_s"], serde_json::json!([0.0, 0.5]));
    let n = m["samples"].as_u64().unwrap();
    assert!(
        (500..=501).contains(&n),
        "{n} samples in [0, 0.5] s at 1 kHz"
    );
    let segs = m["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 4);
    assert_eq!(segs[0]["samples"].as_u64(), Some(n));
    assert!(segs[0]["contour_error_um"]["rms"].as_f64().unwrap() > 0.0);
    for seg in &segs[1..] {
        assert_eq!(seg["samples"], 0, "{seg}");
        for k in [
            "window_s",
            "contour_error_um",
            "contour_error_true_um",
            "lag_um",
            "lag_true_um",
        ] {
            assert!(seg[k].is_null(), "{k}: {seg}");
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The header of a written `timeseries.csv` is the column table of its layout.
#[test]
fn csv_header_is_the_column_table() {
    use servolab::record::Layout;
    for (name, layout) in [("circle-pi", Layout::Arm), ("motor-pi-10hz", Layout::Motor)] {
        let cfg = bundled::load(name).unwrap().unwrap();
        let out = tmp_dir(&format!("header-{name}"));
        let mut o = opts(&out);
        o.duration_s = Some(0.6);
        run(&cfg, name, &o, &|| false).unwrap();
        let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
        let header = text.lines().next().unwrap();
        let names: Vec<&str> = layout.columns().iter().map(|c| c.name).collect();
        assert_eq!(header, names.join(","));
        let first = text.lines().nth(1).unwrap();
        assert_eq!(first.split(',').count(), names.len(), "{name}: row width");
        let _ = std::fs::remove_dir_all(&out);
    }
}
