//! The small workflow commands of the `servolab` binary: `--set` overrides on `run` and
//! `validate` (same field paths and errors as the file), `show` and `init` for the
//! bundled scenarios, a "did you mean" for a mistyped scenario name, and `compare`.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::path::Path;
use std::process::{Command, Output};

use faults_support::*;

fn servolab(args: &[&str]) -> Output {
    Command::new(servolab_binary())
        .args(args)
        .env_remove("NO_COLOR")
        .env_remove("RUST_LOG")
        .output()
        .expect("spawn servolab")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A mistyped bundled name exits 2 and suggests the name it is closest to; an
/// unrelated one points at `servolab list`.
#[test]
fn a_mistyped_scenario_name_gets_a_suggestion() {
    let o = servolab(&["run", "circle-pi-frction"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("did you mean the bundled scenario `circle-pi-friction`?"),
        "{}",
        stderr(&o)
    );
    let o = servolab(&["validate", "no-such-thing-at-all.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("no-such-thing-at-all.toml") && e.contains("servolab list"),
        "{e}"
    );
    assert!(!e.contains("did you mean"), "{e}");
}

/// `run --set` changes what runs: the summary's planned ticks follow the duration
/// set, and the seed set is the seed recorded.
#[test]
fn set_overrides_what_runs() {
    let out = scratch("workflow-set-run");
    let o = servolab(&[
        "run",
        "motor-pi-10hz",
        "--set",
        "scenario.duration_s=0.75",
        "--set",
        "scenario.seed=17",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_summary(&out);
    let rate = s["loop"]["rate_hz"].as_f64().unwrap();
    assert_eq!(
        s["loop"]["ticks_planned"].as_u64().unwrap(),
        (0.75 * rate).round() as u64
    );
    assert_eq!(s["seed"], 17, "{s}");
}

/// Provenance: a run folder holds the effective config (`config.toml`, overrides
/// applied) and the summary names the version and the host; running that config.toml
/// again reproduces the time series byte for byte. Warnings written to a pipe carry no
/// terminal colour codes.
#[test]
fn a_run_folder_holds_what_reproduces_it() {
    let a = scratch("workflow-provenance-a");
    let b = scratch("workflow-provenance-b");
    let o = servolab(&[
        "run",
        "circle-pi",
        "--set",
        "scenario.duration_s=1.5",
        "--set",
        "card.sim.plant.arm.substeps=6",
        "--out",
        a.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // the run ends before the circle does: a warning, through a pipe
    assert!(stderr(&o).contains("WARN"), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains('\u{1b}'),
        "colour codes in a pipe: {:?}",
        stderr(&o)
    );
    let s = read_summary(&a);
    assert_eq!(s["version"], env!("CARGO_PKG_VERSION"));
    assert!(s["host"]["cpus"].as_u64().unwrap() >= 1, "{}", s["host"]);
    assert!(!s["host"]["os"].as_str().unwrap().is_empty());
    assert!(
        s["files"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "config.toml")
    );
    let copy = std::fs::read_to_string(a.join("config.toml")).unwrap();
    assert!(
        copy.contains("duration_s = 1.5") && copy.contains("substeps = 6"),
        "{copy}"
    );
    let cfg = a.join("config.toml");
    let o = servolab(&["run", cfg.to_str().unwrap(), "--out", b.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(a.join("timeseries.csv")).unwrap(),
        std::fs::read(b.join("timeseries.csv")).unwrap()
    );
}

/// `--set` errors are config errors (exit 2) naming the file and the key: an unknown
/// key, a path through a number, an index past an array's end, an invalid value, and a
/// malformed KEY=VALUE (refused by the argument parser, also exit 2).
#[test]
fn set_errors_name_the_key() {
    let cases: &[(&str, &str)] = &[
        ("scenario.nope=2", "scenario.nope: unknown field `nope`"),
        (
            "scenario.duration_s.x=2",
            "`scenario.duration_s` is a float, not a table",
        ),
        (
            "supervisor.torque_limit_nm[7]=2",
            "index 7 out of range (the array has 2 entries)",
        ),
        ("scenario.duration_s=-1", "scenario.duration_s"),
        ("scenario.duration_s", "KEY=VALUE"),
    ];
    for (set, want) in cases {
        let o = servolab(&["validate", "circle-pi", "--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(want), "{set}: {e}");
        if !want.contains("KEY=VALUE") {
            assert!(e.contains("configs/circle-pi.toml"), "{set}: {e}");
        }
    }
    // and a set that is fine validates
    let o = servolab(&[
        "validate",
        "circle-pi",
        "--set",
        "card.sim.plant.arm.substeps=8",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

/// `show` prints the bundled text, which parses to the same config; `init` writes it
/// to a new file that validates, and refuses to overwrite an existing one (exit 2,
/// file untouched). Unknown names exit 2 with a suggestion.
#[test]
fn show_and_init_give_the_bundled_config() {
    let o = servolab(&["show", "circle-pi-friction"]);
    assert_eq!(o.status.code(), Some(0));
    let shown = stdout(&o);
    let bundled = servolab::bundled::text("circle-pi-friction").unwrap();
    assert_eq!(shown.trim_end(), bundled.trim_end());

    let dir = scratch("workflow-init");
    let file = dir.join("mine.toml");
    let f = file.to_str().unwrap();
    let o = servolab(&["init", "circle-pi-friction", f]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), bundled);
    let o = servolab(&["validate", f]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    std::fs::write(&file, "# mine\n").unwrap();
    let o = servolab(&["init", "circle-pi", f]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "# mine\n");

    // a config naming a bundled data file gets the file beside it, and runs from there
    let g = dir.join("prog.toml");
    let o = servolab(&["init", "gcode", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let copy = std::fs::read_to_string(&g).unwrap();
    assert!(copy.contains("file = \"rounded_square.ngc\""), "{copy}");
    assert!(dir.join("rounded_square.ngc").is_file());
    let o = servolab(&["validate", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // a second init into the same folder keeps the identical data file
    let o = servolab(&["init", "gcode", dir.join("prog2.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    std::fs::write(dir.join("rounded_square.ngc"), "G0 X0\n").unwrap();
    let o = servolab(&["init", "gcode", dir.join("prog3.toml").to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a different data file is never overwritten"
    );
    assert!(!dir.join("prog3.toml").exists());

    let o = servolab(&["show", "circle-pi-frction"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("did you mean `circle-pi-friction`?"),
        "{}",
        stderr(&o)
    );
    assert!(!Path::new("circle-pi-frction").exists());
}

/// `compare` puts two runs' metrics side by side with the second's change against the
/// first (the observer lowers the circle's contour RMS, so the delta is negative), warns
/// that their configs differ in the compensator, and writes the overlay plot asked for.
/// Fewer than two folders, a folder without a summary, or an unknown column: exit 2.
#[test]
fn compare_puts_runs_side_by_side() {
    let a = scratch("workflow-compare-a");
    let b = scratch("workflow-compare-b");
    let plots = scratch("workflow-compare-plots");
    for (name, dir) in [
        ("circle-pi-friction", &a),
        ("circle-pi-friction-proposed", &b),
    ] {
        let o = servolab(&[
            "run",
            name,
            "--duration",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let o = servolab(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--signal",
        "contour_err_meas_um",
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = stdout(&o);
    let row = t
        .lines()
        .find(|l| l.starts_with("metrics.contour_error_um.rms "))
        .unwrap_or_else(|| panic!("no contour RMS row:\n{t}"));
    let cells: Vec<&str> = row.split_whitespace().collect();
    let (pi, obs): (f64, f64) = (cells[1].parse().unwrap(), cells[2].parse().unwrap());
    let sa = read_summary(&a);
    let sb = read_summary(&b);
    let close = |x: f64, v: &serde_json::Value| {
        let y = v.as_f64().unwrap();
        (x - y).abs() <= 1e-4 * y.abs()
    };
    assert!(
        close(pi, &sa["metrics"]["contour_error_um"]["rms"]),
        "{row}"
    );
    assert!(
        close(obs, &sb["metrics"]["contour_error_um"]["rms"]),
        "{row}"
    );
    let delta: f64 = cells[3].parse().unwrap();
    assert!(
        (delta - 100.0 * (obs - pi) / pi).abs() < 0.1 && delta < 0.0,
        "{row}"
    );
    assert!(
        t.contains("config differs from circle-pi-friction in controller.compensator"),
        "{t}"
    );
    let svg = std::fs::read_to_string(plots.join("compare_contour_err_meas_um.svg")).unwrap();
    assert!(
        svg.contains("circle-pi-friction-proposed"),
        "legend names the run"
    );

    for args in [
        vec!["compare", a.to_str().unwrap()],
        vec!["compare", a.to_str().unwrap(), "no-such-run-folder"],
        vec![
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--signal",
            "no_such_column",
            "--out",
            plots.to_str().unwrap(),
        ],
    ] {
        let o = servolab(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

/// `compare` reads each run's time series in whatever format it wrote: a Parquet run
/// against an MCAP run gives the overlay plot, and the format shows as a config
/// difference.
#[test]
fn compare_reads_every_format() {
    let a = scratch("workflow-compare-fmt-a");
    let b = scratch("workflow-compare-fmt-b");
    let plots = scratch("workflow-compare-fmt-plots");
    for (name, format, dir) in [
        ("circle-pi-friction", "parquet", &a),
        ("circle-pi-friction-proposed", "mcap", &b),
    ] {
        let o = servolab(&[
            "run",
            name,
            "--duration",
            "1",
            "--format",
            format,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    assert!(a.join("timeseries.parquet").is_file() && b.join("timeseries.mcap").is_file());
    let o = servolab(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--signal",
        "contour_err_meas_um",
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("output.format"), "{}", stdout(&o));
    let svg = std::fs::read_to_string(plots.join("compare_contour_err_meas_um.svg")).unwrap();
    assert!(
        svg.contains("<polyline") || svg.contains("<path"),
        "no curve drawn"
    );
}
