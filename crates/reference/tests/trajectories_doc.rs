//! docs/trajectories.md stays true: every TOML example on the page is a
//! `[reference.<kind>]` table that parses into a [`ReferenceSpec`], builds for its rig
//! (the paper arm, or the motor) with files found as a config in `configs/` finds them,
//! and passes [`validate_reference`] against the bundled configs' supervisor limits;
//! every CSV example builds as the file of its kind of reference.

use std::path::{Path, PathBuf};

use servolab_loop::reference::{RefSample, Reference};
use servolab_plant::{ArmParams, Elbow};
use servolab_reference::{
    NominalModel, ReferenceContext, ReferenceRig, ReferenceSpec, ValidationLimits,
    validate_reference,
};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The fenced blocks of `lang` in `text`, with the line each starts on.
fn blocks(text: &str, lang: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut cur: Option<(usize, String)> = None;
    let open = format!("```{lang}");
    for (i, line) in text.lines().enumerate() {
        match &mut cur {
            None if line.trim_end() == open => cur = Some((i + 1, String::new())),
            Some(_) if line.trim_end() == "```" => out.extend(cur.take()),
            Some((_, b)) => {
                b.push_str(line);
                b.push('\n');
            }
            None => {}
        }
    }
    out
}

fn ctx(arm: bool, files: Vec<(String, String)>) -> ReferenceContext {
    ReferenceContext {
        rig: if arm {
            ReferenceRig::Arm {
                arm: ArmParams::paper(),
                elbow: Elbow::Down,
            }
        } else {
            ReferenceRig::Motor
        },
        period_s: 1e-3,
        // a config in configs/ (the examples name files as the bundled configs do)
        base_dir: repo().join("configs"),
        files,
    }
}

/// Build `spec` and validate it over its motion (plus a second) against the bundled
/// configs' supervisor limits: the arm's 6 rad/s and 190 / 95 N m, the motor's 400 rad/s
/// and 40 N m with the paper motor's nominal inertia.
fn build_and_validate(
    what: &str,
    spec: &ReferenceSpec,
    files: Vec<(String, String)>,
) -> Box<dyn Reference> {
    let arm = spec.is_arm();
    let mut r = spec
        .build(&ctx(arm, files))
        .unwrap_or_else(|e| panic!("{what}: {e:?}"));
    let end = r.motion_end_s();
    let mut s = RefSample::default();
    r.sample(0.0, &mut s).unwrap();
    let limits = ValidationLimits {
        period_s: 1e-3,
        duration_s: if end.is_finite() { end + 1.0 } else { 10.0 },
        metrics_end_s: None,
        velocity_limit_rad_s: if arm { [6.0, 6.0] } else { [400.0, 0.0] },
        torque_limit_nm: if arm { [190.0, 95.0] } else { [40.0, 0.0] },
        position_limit_rad: if arm {
            Some([[-3.1, 3.1], [-3.1, 3.1]])
        } else {
            None
        },
        nominal: if arm {
            NominalModel::Arm(ArmParams::paper())
        } else {
            NominalModel::Motor {
                inertia_kg_m2: 2.747e-4,
            }
        },
        singularity_margin_rad: ValidationLimits::SINGULARITY_MARGIN_RAD,
        start_pos_rad: s.setpoint.pos_rad,
    };
    let check = validate_reference(r.as_mut(), &limits);
    assert!(check.errors.is_empty(), "{what}: {:?}", check.errors);
    r
}

/// Every TOML example parses, builds and validates; the page has one for each kind of
/// reference it documents (and the segment forms).
#[test]
fn every_toml_example_builds_and_validates() {
    let text = std::fs::read_to_string(repo().join("docs/trajectories.md")).unwrap();
    let mut kinds = Vec::new();
    for (line, src) in blocks(&text, "toml") {
        let what = format!("docs/trajectories.md line {line}");
        let doc: toml::Table = toml::from_str(&src).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(doc.len(), 1, "{what}: one `[reference.<kind>]` table");
        let reference = doc
            .get("reference")
            .unwrap_or_else(|| panic!("{what}: no [reference.<kind>]"))
            .clone();
        let spec: ReferenceSpec = reference
            .try_into()
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        let mut r = build_and_validate(&what, &spec, Vec::new());
        let mut s = RefSample::default();
        let end = r.motion_end_s();
        let t = if end.is_finite() { end } else { 1.0 };
        r.sample(t, &mut s).unwrap();
        assert!(s.setpoint.pos_rad.iter().all(|x| x.is_finite()), "{what}");
        kinds.push(spec.kind());
    }
    for k in [
        "circle",
        "path",
        "joint_move",
        "waypoints",
        "gcode",
        "velocity_setpoint",
        "step",
        "chirp",
        "multi_sine",
        "position_move",
    ] {
        assert!(kinds.contains(&k), "no example of `{k}` in {kinds:?}");
    }
    assert!(kinds.iter().filter(|k| **k == "path").count() >= 3);
}

/// The CSV examples: the waypoint file builds as `[reference.waypoints]` and the motor
/// set-point file as `[reference.setpoint_file]`, and each is sampled at its last time
/// stamp to its last point.
#[test]
fn every_csv_example_builds_as_its_reference() {
    let text = std::fs::read_to_string(repo().join("docs/trajectories.md")).unwrap();
    let csv = blocks(&text, "csv");
    assert_eq!(csv.len(), 2, "the waypoint and the set-point examples");
    for (line, src) in csv {
        let what = format!("docs/trajectories.md line {line}");
        let header = src
            .lines()
            .find(|l| !l.trim().is_empty() && !l.starts_with('#'))
            .unwrap();
        let waypoints = header.contains("x_m") || header.contains("q1_");
        let spec_src = if waypoints {
            "[waypoints]\nfile = \"doc.csv\"\n"
        } else {
            "[setpoint_file]\nfile = \"doc.csv\"\ninterpolation = \"linear\"\n"
        };
        let spec: ReferenceSpec = toml::from_str(spec_src).unwrap();
        let files = vec![("doc.csv".to_string(), src.clone())];
        let mut r = build_and_validate(&what, &spec, files);
        let last: Vec<f64> = src
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty() && !l.starts_with('#'))
            .unwrap()
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect();
        let mut s = RefSample::default();
        r.sample(last[0] + 0.5, &mut s).unwrap();
        if waypoints {
            assert!(
                (s.tool_m[0] - last[1]).abs() < 1e-9,
                "{what}: {:?}",
                s.tool_m
            );
            assert!(
                (s.tool_m[1] - last[2]).abs() < 1e-9,
                "{what}: {:?}",
                s.tool_m
            );
        } else {
            assert!((s.setpoint.vel_rad_s[0] - last[1]).abs() < 1e-9, "{what}");
        }
    }
}
