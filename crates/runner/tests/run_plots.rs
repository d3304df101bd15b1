//! The per-run figures of `servolab run`, checked on the SVG text: titles name the
//! scenario, gain plots name their units and draw the projection bounds of the
//! config as dashed lines, and the path plot states its magnification on the axes.

use std::path::{Path, PathBuf};

use servolab::bundled;
use servolab::run::{RunOptions, run};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servolab-plots-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run_bundled(name: &str, duration_s: f64) -> PathBuf {
    let cfg = bundled::load(name).unwrap().unwrap();
    let out = tmp_dir(name);
    let o = RunOptions {
        backend: None,
        out_dir: out.clone(),
        realtime: false,
        duration_s: Some(duration_s),
        seed: None,
        write_files: true,
        keep_series: false,
    };
    let r = run(&cfg, name, &o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    out
}

fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .map(|c| {
            c[c.find('>').unwrap() + 1..c.find("</text>").unwrap()]
                .trim()
                .to_owned()
        })
        .collect()
}

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

/// Dashed `<line>`s at least `min_len` canvas units long (reference lines, not
/// legend swatches), as (stroke colour, y).
fn dashed_lines(svg: &str, min_len: f64) -> Vec<(String, f64)> {
    let attr = |t: &str, a: &str| -> String {
        let v = t.split(&format!(" {a}=\"")).nth(1).unwrap();
        v[..v.find('"').unwrap()].to_owned()
    };
    svg.split("<line")
        .skip(1)
        .map(|c| c[..c.find("/>").unwrap()].to_owned())
        .filter(|t| t.contains("stroke-dasharray="))
        .filter(|t| {
            let x1: f64 = attr(t, "x1").parse().unwrap();
            let x2: f64 = attr(t, "x2").parse().unwrap();
            x2 - x1 >= min_len
        })
        .map(|t| (attr(&t, "stroke"), attr(&t, "y1").parse().unwrap()))
        .collect()
}

/// Motor run with the proposed observer: every figure's title names the scenario;
/// the gain plot's y axis gives the unit of each gain (velocity output: Γp in
/// N m s/rad, Γi in N m/rad), the config's projection box [10, 60] x [5, 40] is drawn
/// as four dashed lines in the colours of their gains, and listed in the legend.
#[test]
fn motor_gain_plot_has_units_bounds_and_scenario_title() {
    let out = run_bundled("motor-pi-proposed-80hz", 0.6);
    for f in [
        "velocity.svg",
        "velocity_error.svg",
        "compensation.svg",
        "gains.svg",
    ] {
        let t = texts(&read(&out, f));
        assert!(
            t[0].ends_with("\u{2014} motor-pi-proposed-80hz"),
            "{f}: title {:?}",
            t[0]
        );
    }
    let svg = read(&out, "gains.svg");
    let t = texts(&svg);
    assert!(
        t.iter()
            .any(|s| s == "gain: \u{393}p (N m s/rad), \u{393}i (N m/rad)"),
        "{t:?}"
    );
    assert!(t.iter().any(|s| s == "\u{393}p \u{2208} [10, 60]"), "{t:?}");
    assert!(t.iter().any(|s| s == "\u{393}i \u{2208} [5, 40]"), "{t:?}");
    let lines = dashed_lines(&svg, 1000.0);
    assert_eq!(lines.len(), 4, "{lines:?}");
    // Γp (first colour) bounds 10 and 60, Γi (second colour) 5 and 40: in canvas y
    // (downwards) 60 is highest, then 40, 10, 5.
    let y_of = |c: &str| -> Vec<f64> {
        lines
            .iter()
            .filter(|(s, _)| s == c)
            .map(|(_, y)| *y)
            .collect()
    };
    let (p, i) = (y_of("#1F77B4"), y_of("#FF7F0E"));
    assert_eq!((p.len(), i.len()), (2, 2), "{lines:?}");
    assert!(p[1] < i[1] && i[1] < p[0] && p[0] < i[0], "p {p:?} i {i:?}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Circle run: the gain plot names the arm's gain units and draws both joints' six
/// bound pairs; the path plot's axes state the magnification the legend uses.
#[test]
fn circle_plots_state_units_bounds_and_magnification() {
    let out = run_bundled("circle-pi-friction-proposed", 2.0);
    let svg = read(&out, "gains.svg");
    let t = texts(&svg);
    assert!(t[0].ends_with("\u{2014} circle-pi-friction-proposed"));
    assert!(
        t.iter()
            .any(|s| s == "gain: \u{393}p (N m/rad), \u{393}i (N m/(rad s)), \u{393}d (N m s/rad)"),
        "{t:?}"
    );
    assert_eq!(dashed_lines(&svg, 1000.0).len(), 12);

    let path = texts(&read(&out, "path.svg"));
    assert!(path[0].ends_with("\u{2014} circle-pi-friction-proposed"));
    let axis = path
        .iter()
        .find(|s| s.starts_with("x (m), radial error \u{d7}"))
        .unwrap_or_else(|| panic!("{path:?}"));
    let k = axis.rsplit('\u{d7}').next().unwrap();
    assert!(
        path.iter()
            .any(|s| s == &format!("y (m), radial error \u{d7}{k}")),
        "{path:?}"
    );
    assert!(
        path.iter()
            .any(|s| s.contains(&format!("(radial error \u{d7}{k}, max"))),
        "{path:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A tool path other than the circle (the bundled square): the path plot's title
/// names the scenario and both axes state the contour-error magnification that the
/// legend uses.
#[test]
fn square_path_plot_states_magnification_on_both_axes() {
    let out = run_bundled("square", 1.0);
    let path = texts(&read(&out, "path.svg"));
    assert!(path[0].ends_with("\u{2014} square"), "{path:?}");
    let axis = path
        .iter()
        .find(|s| s.starts_with("x (m), contour error \u{d7}"))
        .unwrap_or_else(|| panic!("{path:?}"));
    let k = axis.rsplit('\u{d7}').next().unwrap();
    assert!(
        path.iter()
            .any(|s| s == &format!("y (m), contour error \u{d7}{k}"))
    );
    assert!(
        path.iter()
            .any(|s| s.contains(&format!("(contour error \u{d7}{k}, max"))),
        "{path:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
