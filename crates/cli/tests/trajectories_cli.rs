//! The trajectories beyond the paper from the `servolab` binary: a bundled one runs by
//! name from any folder (its data files are embedded), and a config whose data file is
//! bad (G-code outside the subset, waypoints out of order, a NaN, an empty file) exits 2
//! naming the config file, the field, the data file's line and the problem, before
//! anything runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_servolab"))
}

fn servolab(cwd: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .current_dir(cwd)
        .args(args)
        .env("NO_COLOR", "1")
        .env_remove("RUST_LOG")
        .output()
        .expect("spawn servolab")
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bundled_text(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(format!("{name}.toml"));
    std::fs::read_to_string(p).unwrap()
}

/// `servolab run waypoints` from an empty folder finds the bundled CSV in the binary,
/// completes (exit 0) and writes a summary with one metrics entry per waypoint segment.
#[test]
fn a_bundled_trajectory_runs_by_name_from_any_folder() {
    let cwd = scratch("traj-cli-by-name");
    let out = cwd.join("out");
    let o = servolab(
        &cwd,
        &["run", "waypoints", "--duration", "2", "--out", "out"],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["reference"], "waypoints");
    assert_eq!(s["experiment"], "arm");
    assert_eq!(s["metrics"]["segments"].as_array().unwrap().len(), 8);
    assert!(s["metrics"]["contour_error_um"]["rms"].is_number());
    assert!(s["metrics"]["lag_um"]["rms"].is_number());
    // with an override (`--set`), and as a file in another folder with an override:
    // the bundled files, and the file next to the config, are still found
    let o = servolab(
        &cwd,
        &["validate", "gcode", "--set", "scenario.duration_s=13.0"],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let sub = cwd.join("rig");
    std::fs::create_dir_all(&sub).unwrap();
    std::fs::write(
        sub.join("w.toml"),
        bundled_text("waypoints").replace("../crates/reference/data/figure_eight.csv", "w.csv"),
    )
    .unwrap();
    std::fs::write(
        sub.join("w.csv"),
        "t_s,x_m,y_m\n0,0.25,0.0\n1,0.26,0.01\n2,0.25,0.0\n",
    )
    .unwrap();
    let o = servolab(
        &cwd,
        &["validate", "rig/w.toml", "--set", "scenario.duration_s=3.0"],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&cwd);
}

/// Each bad data file is refused by `servolab validate` with exit 2, and the message
/// names the config file, the reference's field, the line and the problem.
#[test]
fn bad_data_files_exit_2_naming_field_line_and_problem() {
    let dir = scratch("traj-cli-bad-files");
    let gcode =
        bundled_text("gcode").replace("../crates/reference/data/rounded_square.ngc", "prog.ngc");
    let waypoints =
        bundled_text("waypoints").replace("../crates/reference/data/figure_eight.csv", "w.csv");
    let cases: [(&str, &str, &str, &[&str]); 4] = [
        (
            "prog.ngc",
            "G21 G90\nG0 X0 Y0\nG1 X10 F600\nM3 S1000\nG1 Y10\nM30\n",
            gcode.as_str(),
            &["reference.gcode.file", "line 4", "M3"],
        ),
        (
            "w.csv",
            "t_s,x_m,y_m\n0,0.25,0.0\n1,0.26,0.01\n1,0.27,0.0\n",
            waypoints.as_str(),
            &["reference.waypoints.file", "line 4", "must increase"],
        ),
        (
            "w.csv",
            "t_s,x_m,y_m\n0,0.25,0.0\n1,NaN,0.01\n",
            waypoints.as_str(),
            &["reference.waypoints.file", "line 3"],
        ),
        (
            "w.csv",
            "",
            waypoints.as_str(),
            &["reference.waypoints.file", "empty"],
        ),
    ];
    for (data, contents, cfg, want) in cases {
        std::fs::write(dir.join(data), contents).unwrap();
        std::fs::write(dir.join("bad.toml"), cfg).unwrap();
        let o = servolab(&dir, &["validate", "bad.toml"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{data} {contents:?}: {err}");
        assert!(err.contains("bad.toml"), "{err}");
        for w in want {
            assert!(
                err.to_lowercase().contains(&w.to_lowercase()),
                "{contents:?}: {w:?} not in {err}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
