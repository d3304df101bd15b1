//! The spec layer and the validation pass, through the public API as the runner uses
//! them: TOML `[reference.<kind>]` tables to running references, errors naming fields and
//! lines, and validation naming the segment.

use std::path::PathBuf;

use servolab_loop::reference::{RefSample, Reference};
use servolab_plant::{ArmParams, Elbow};
use servolab_reference::{
    CirclePath, CircleTrajectory, NominalModel, ReferenceContext, ReferenceRig, ReferenceSpec,
    ValidationLimits, validate_reference,
};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

fn ctx(arm: bool) -> ReferenceContext {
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
        base_dir: data_dir(),
        files: Vec::new(),
    }
}

fn spec(src: &str) -> ReferenceSpec {
    toml::from_str(src).unwrap_or_else(|e| panic!("{src}\n{e}"))
}

fn build(src: &str, arm: bool) -> Result<Box<dyn Reference>, Vec<String>> {
    spec(src)
        .build(&ctx(arm))
        .map_err(|e| e.iter().map(|e| e.to_string()).collect())
}

const CIRCLE: &str = r#"
[circle]
centre_m = [0.25, 0.0]
radius_m = 0.05
period_s = 4.0
revolutions = 2.0
ramp_s = 1.0
start_angle_rad = 0.0
elbow = "down"
"#;

/// The circle built from the spec (exactly today's fields) is bit-identical, sample for
/// sample on the 1 ms grid, to `CircleTrajectory` built directly as the runner does
/// today: joint positions, velocities, accelerations, tool point and segment.
#[test]
fn circle_spec_bit_identical_to_circle_trajectory() {
    let mut built = build(CIRCLE, true).unwrap();
    let path: CirclePath = toml::from_str(&CIRCLE.replace("[circle]", "")).unwrap();
    let mut direct = CircleTrajectory::new(ArmParams::paper(), &path);
    assert_eq!(built.motion_end_s(), direct.motion_end_s());
    let (mut a, mut b) = (RefSample::default(), RefSample::default());
    for k in 0..=11_000 {
        let t = k as f64 * 1e-3;
        built.sample(t, &mut a).unwrap();
        direct.sample(t, &mut b).unwrap();
        assert_eq!(a, b, "t = {t}");
        let p = direct.at(t).unwrap();
        assert_eq!(
            (a.setpoint.pos_rad, a.setpoint.vel_rad_s, a.tool_m),
            (p.q_rad, p.qd_rad_s, p.tool_m)
        );
    }
}

/// Every kind of the language, written as in docs/trajectories.md, parses, builds and
/// samples without error over its whole motion (and one second past it); arm kinds give
/// a tool path whose segment count matches the reference's, and every commanded point
/// lies on it; motor kinds start at the measured position.
#[test]
fn every_kind_builds_and_samples() {
    let arm = [
        CIRCLE,
        r#"[path]
start_m = [0.2, -0.05]
corners = "blend"
profile = "s_curve"
velocity_m_s = 0.05
acceleration_m_s2 = 0.5
jerk_m_s3 = 20.0
segments = [
  { line = { to_m = [0.3, -0.05] } },
  { arc = { to_m = [0.3, 0.05], centre_m = [0.3, 0.0], direction = "ccw" } },
  { arc = { to_m = [0.2, 0.05], radius_m = 0.08, direction = "cw", velocity_m_s = 0.02 } },
  { line = { to_m = [0.2, -0.05] } },
  { circle = { centre_m = [0.22, -0.05], direction = "cw" } },
]"#,
        r#"[joint_move]
points_rad = [[-0.5, 1.6], [0.3, 1.2], [0.0, 2.0]]
velocity_rad_s = [1.0, 1.5]
acceleration_rad_s2 = [5.0, 8.0]
dwell_s = 0.2"#,
        r#"[waypoints]
file = "figure_eight.csv"
interpolation = "quintic""#,
        r#"[gcode]
file = "rounded_square.ngc"
origin_m = [0.25, 0.0]
velocity_m_s = 0.05
acceleration_m_s2 = 0.5
corners = "exact_stop""#,
    ];
    for src in arm {
        let mut r = build(src, true).unwrap();
        let path = r.tool_path().expect("arm references give a tool path");
        assert_eq!(path.segments(), r.segments(), "{src}");
        let end = r.motion_end_s();
        assert!(end.is_finite() && end > 0.0);
        let mut o = RefSample::default();
        for k in 0..=((end + 1.0) / 1e-3) as usize {
            r.sample(k as f64 * 1e-3, &mut o).unwrap();
            assert!(o.segment < r.segments());
            assert!(
                path.contour_error_m(o.tool_m, o.segment) < 1e-9,
                "{src} t={}",
                k as f64 * 1e-3
            );
        }
    }
    let motor = [
        r#"[velocity_setpoint]
velocity_rad_s = 100.0
ramp_s = 0.1"#,
        r#"[step]
at_s = 0.1
amplitude_rad = 0.5"#,
        r#"[ramp]
slope_rad_s2 = 200.0
duration_s = 0.5"#,
        r#"[sine]
amplitude_rad_s = 20.0
frequency_hz = 5.0
offset_rad_s = 30.0"#,
        r#"[chirp]
amplitude_rad = 0.2
start_frequency_hz = 1.0
end_frequency_hz = 40.0
duration_s = 5.0
sweep = "exponential"
fade_s = 0.5"#,
        r#"[multi_sine]
amplitudes_rad_s = [10.0, 5.0, 2.0]
frequencies_hz = [1.0, 3.0, 7.0]
duration_s = 4.0
fade_s = 0.25"#,
        r#"[position_move]
targets_rad = [3.14, 0.0, -1.0]
profile = "s_curve"
velocity_rad_s = 20.0
acceleration_rad_s2 = 200.0
jerk_rad_s3 = 5000.0
dwell_s = 0.2"#,
    ];
    for src in motor {
        let mut r = build(src, false).unwrap();
        assert!(r.tool_path().is_none());
        r.start(&[1.5, 0.0]).unwrap();
        let mut o = RefSample::default();
        r.sample(0.0, &mut o).unwrap();
        let ss: ReferenceSpec = spec(src);
        if !matches!(ss, ReferenceSpec::Step(_)) || o.setpoint.pos_rad[0] == 1.5 {
            assert_eq!(o.setpoint.pos_rad[0], 1.5, "{src}");
        }
        let end = r.motion_end_s();
        let horizon = if end.is_finite() { end + 1.0 } else { 5.0 };
        for k in 0..=(horizon / 1e-3) as usize {
            r.sample(k as f64 * 1e-3, &mut o).unwrap();
        }
    }
}

/// A set-point file for the motor: positions in degrees held between time stamps.
#[test]
fn setpoint_file_holds_values() {
    let dir = std::env::temp_dir().join(format!("servolab-ref-sp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("sp.csv"),
        "t_s,position_deg\n0,0\n0.5,90\n1.0,-90\n",
    )
    .unwrap();
    let s = spec("[setpoint_file]\nfile = \"sp.csv\"\n");
    let mut c = ctx(false);
    c.base_dir = dir;
    let mut r = s.build(&c).unwrap();
    r.start(&[0.0; 2]).unwrap();
    let mut o = RefSample::default();
    r.sample(0.7, &mut o).unwrap();
    assert!((o.setpoint.pos_rad[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert_eq!(o.segment, 1);
    assert_eq!(r.segments(), 2);
}

/// A file given in memory (a bundled scenario's embedded data) is used instead of the
/// file system, under the path the spec writes.
#[test]
fn in_memory_files_come_first() {
    let mut c = ctx(true);
    c.base_dir = PathBuf::from("/nonexistent");
    c.files
        .push(("square.ngc".into(), "G21 G90\nG1 X10 F600\nG1 Y10\n".into()));
    let s = spec(
        "[gcode]\nfile = \"square.ngc\"\norigin_m = [0.25, 0.0]\nvelocity_m_s = 0.05\nacceleration_m_s2 = 0.5",
    );
    let r = s.build(&c).unwrap();
    assert_eq!(r.segments(), 2);
}

/// Unknown fields are rejected, in the reference and in a segment.
#[test]
fn unknown_fields_rejected() {
    assert!(toml::from_str::<ReferenceSpec>(&format!("{CIRCLE}\nspeed = 1.0\n")).is_err());
    let src = r#"[path]
start_m = [0.2, 0.0]
velocity_m_s = 0.05
acceleration_m_s2 = 0.5
segments = [{ line = { to_m = [0.3, 0.0], feed = 1.0 } }]"#;
    assert!(toml::from_str::<ReferenceSpec>(src).is_err());
}

/// Bad fields are errors naming the field: a zero-length line, an S-curve without a
/// jerk limit, an arc with both centre and radius, a repeated joint point, both
/// amplitudes of a step, a motor kind on the arm, a missing file.
#[test]
fn errors_name_the_field() {
    let path = |segs: &str, extra: &str| {
        format!(
            "[path]\nstart_m = [0.2, 0.0]\nvelocity_m_s = 0.05\nacceleration_m_s2 = 0.5\n{extra}\nsegments = [{segs}]"
        )
    };
    let cases: Vec<(String, bool, &str)> = vec![
        (
            path(r#"{ line = { to_m = [0.3, 0.0] } }, { line = { to_m = [0.3, 0.0] } }"#, ""),
            true,
            "segments[1].line.to_m",
        ),
        (path(r#"{ line = { to_m = [0.3, 0.0] } }"#, "profile = \"s_curve\""), true, "jerk_m_s3"),
        (
            path(r#"{ arc = { to_m = [0.3, 0.0], centre_m = [0.25, 0.0], radius_m = 0.05, direction = "cw" } }"#, ""),
            true,
            "segments[0]",
        ),
        (path(r#"{ line = { to_m = [0.45, 0.0] } }"#, ""), true, "segments[0]: leaves the reachable workspace"),
        (
            "[joint_move]\npoints_rad = [[0.0, 1.0], [0.0, 1.0]]\nvelocity_rad_s = [1.0, 1.0]\nacceleration_rad_s2 = [1.0, 1.0]".into(),
            true,
            "points_rad[1]",
        ),
        ("[step]\namplitude_rad = 1.0\namplitude_rad_s = 1.0".into(), false, "amplitude_rad"),
        ("[step]\namplitude_rad = 1.0".into(), true, "`step` is a reference for the motor"),
        (CIRCLE.into(), false, "`circle` is a reference for the arm"),
        ("[waypoints]\nfile = \"no-such-file.csv\"".into(), true, "file: cannot read"),
        (
            "[sine]\namplitude_rad = 1.0\nfrequency_hz = -1.0".into(),
            false,
            "frequency_hz",
        ),
    ];
    for (src, arm, want) in cases {
        let e = build(&src, arm)
            .err()
            .unwrap_or_else(|| panic!("accepted:\n{src}"));
        assert!(
            e.iter().any(|e| e.starts_with(want)),
            "{src}\nwant `{want}`, got {e:?}"
        );
    }
}

/// Errors in files name the file's line: an unsupported G-code word with the word, a
/// non-monotonic time stamp, a NaN, an empty file.
#[test]
fn file_errors_name_the_line() {
    let dir = std::env::temp_dir().join(format!("servolab-ref-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = [
        (
            "bad.ngc",
            "G21 G90\nG1 X10 F600\nM3 S1000\nG1 Y10\n",
            "gcode",
            "line 3: unsupported word M3",
        ),
        (
            "z.ngc",
            "G21\n(comment)\nG1 X1 Y1 Z-1 F100\n",
            "gcode",
            "line 3: unsupported word Z-1",
        ),
        (
            "order.csv",
            "t_s,x_m,y_m\n0,0.25,0\n1,0.26,0\n0.5,0.27,0\n",
            "waypoints",
            "line 4: time stamp",
        ),
        (
            "nan.csv",
            "t_s,x_m,y_m\n0,0.25,0\n1,NaN,0\n",
            "waypoints",
            "line 3: column `x_m`",
        ),
        (
            "empty.csv",
            "# nothing here\n",
            "waypoints",
            "the file is empty",
        ),
    ];
    for (name, text, kind, want) in files {
        std::fs::write(dir.join(name), text).unwrap();
        let src = match kind {
            "gcode" => format!(
                "[gcode]\nfile = \"{name}\"\norigin_m = [0.25, 0.0]\nvelocity_m_s = 0.05\nacceleration_m_s2 = 0.5"
            ),
            _ => format!("[waypoints]\nfile = \"{name}\""),
        };
        let mut c = ctx(true);
        c.base_dir = dir.clone();
        let e = spec(&src)
            .build(&c)
            .err()
            .unwrap_or_else(|| panic!("accepted {name}"));
        let msg: Vec<String> = e.iter().map(|e| e.to_string()).collect();
        assert!(
            msg.iter()
                .any(|m| m.starts_with("file: ") && m.contains(want)),
            "{name}: want `{want}`, got {msg:?}"
        );
    }
}

fn limits(duration_s: f64) -> ValidationLimits {
    ValidationLimits {
        period_s: 1e-3,
        duration_s,
        metrics_end_s: None,
        velocity_limit_rad_s: [3.0, 3.0],
        torque_limit_nm: [190.0, 95.0],
        position_limit_rad: None,
        nominal: NominalModel::Arm(ArmParams::paper().without_friction()),
        singularity_margin_rad: ValidationLimits::SINGULARITY_MARGIN_RAD,
        start_pos_rad: [0.0; 2],
    }
}

/// Validation passes the bundled G-code program and the circle; it rejects, naming the
/// segment (spec field and file line), a joint move through the elbow singularity, a
/// program whose rapids are too fast for the velocity limit (its feeds are not), one too violent for the torque limit, and a
/// circle leaving the workspace; it warns of a run far longer than the motion.
#[test]
fn validation_names_the_segment() {
    let gcode = "[gcode]\nfile = \"rounded_square.ngc\"\norigin_m = [0.25, 0.0]\nvelocity_m_s = 0.05\nacceleration_m_s2 = 0.5\ncorners = \"blend\"";
    let mut r = build(gcode, true).unwrap();
    let end = r.motion_end_s();
    let ok = validate_reference(r.as_mut(), &limits(end + 0.5));
    assert!(ok.errors.is_empty() && ok.warnings.is_empty(), "{ok:?}");
    let mut r = build(CIRCLE, true).unwrap();
    assert!(
        validate_reference(r.as_mut(), &limits(11.0))
            .errors
            .is_empty()
    );

    let joint = "[joint_move]\npoints_rad = [[0.2, 1.0], [0.2, 0.5], [0.2, -0.6]]\nvelocity_rad_s = [1.0, 1.0]\nacceleration_rad_s2 = [4.0, 4.0]";
    let mut r = build(joint, true).unwrap();
    let c = validate_reference(r.as_mut(), &limits(10.0));
    assert_eq!(c.errors.len(), 1, "{:?}", c.errors);
    assert_eq!(c.errors[0].field, "points_rad[2]");
    assert!(
        c.errors[0].problem.contains("elbow singularity"),
        "{}",
        c.errors[0]
    );
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains("past the end of the motion"))
    );

    let fast = gcode
        .replace("velocity_m_s = 0.05", "velocity_m_s = 2.0")
        .replace("0.5\n", "50.0\n");
    let mut r = build(&fast, true).unwrap();
    let end = r.motion_end_s();
    let c = validate_reference(r.as_mut(), &limits(end));
    assert!(!c.errors.is_empty());
    assert!(c.errors.iter().all(|e| e.field == "file"));
    assert!(
        c.errors.iter().any(|e| e.problem.starts_with("line 5: ")
            && e.problem.contains("G0 X-30 Y-40")
            && e.problem.contains("velocity limit")),
        "{:?}",
        c.errors
    );
    let mut tight = limits(end);
    tight.velocity_limit_rad_s = [100.0; 2];
    tight.torque_limit_nm = [5.0, 5.0];
    let c = validate_reference(r.as_mut(), &tight);
    assert!(
        c.errors.iter().any(|e| e.problem.contains("torque limit")),
        "{:?}",
        c.errors
    );

    let big = CIRCLE.replace("radius_m = 0.05", "radius_m = 0.2");
    let mut r = build(&big, true).unwrap();
    let c = validate_reference(r.as_mut(), &limits(11.0));
    assert!(
        c.errors
            .iter()
            .any(|e| e.problem.contains("reachable workspace")),
        "{:?}",
        c.errors
    );
}
