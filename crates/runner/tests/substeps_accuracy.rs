//! The arm's default RK4 sub-step count is chosen by accuracy: doubling it changes the
//! paper's contour metrics (RMS, AIAE, MAX of Table 3) by less than 1 %.
//!
//! Every bundled circle scenario runs its full 10 s at its configured sub-steps and at
//! twice as many, through `run::run` (no files). RMS and AIAE, from the encoders and
//! from the true state, must move by less than 1 %. MAX is one sample of a loop closed
//! through a quantising encoder: the two runs' joint angles differ by about one count
//! wherever a count flips at another tick, so MAX may also move by the measurement's
//! own resolution (one shoulder count seen at the tool), whichever is larger. The
//! table behind the choice (1 to 64 sub-steps) is in docs/performance.md.

use servolab::bundled;
use servolab::config::{Config, RigSection, SimPlantSection};
use servolab::metrics::ContourMetrics;
use servolab::run::{RunOptions, run};
use servolab_reference::ReferenceSpec;

struct Metrics {
    meas: ContourMetrics,
    truth: ContourMetrics,
}

fn run_with_substeps(cfg: &Config, name: &str, substeps: u32) -> Metrics {
    let mut cfg = cfg.clone();
    match &mut cfg.card.sim.as_mut().unwrap().plant {
        SimPlantSection::Arm { substeps: s, .. } => *s = substeps,
        SimPlantSection::Motor { .. } => panic!("a circle config"),
    }
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-substeps-unused"),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let r = run(&cfg, &bundled::label(name), &opts, &|| false).unwrap();
    assert_eq!(
        r.summary.status, "completed",
        "{name} at {substeps} sub-steps"
    );
    Metrics {
        meas: r.summary.metrics.contour_error_um.unwrap(),
        truth: r.summary.metrics.contour_error_true_um.unwrap(),
    }
}

/// One encoder count of the shoulder joint seen at the tool at the circle's far edge,
/// um: the step by which a single count flip moves the measured contour error (the
/// elbow's count, on the shorter link, moves it less).
fn tool_resolution_um(cfg: &Config) -> f64 {
    let (RigSection::Arm { gear_ratio, .. }, ReferenceSpec::Circle(path)) =
        (&cfg.rig, &cfg.reference)
    else {
        panic!("a circle config")
    };
    let cpr = f64::from(cfg.card.counts_per_rev);
    let count_rad = std::f64::consts::TAU / (cpr * gear_ratio[0]);
    let c = path.centre_m;
    let reach_m = (c[0] * c[0] + c[1] * c[1]).sqrt() + path.radius_m;
    count_rad * reach_m * 1e6
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

/// Every bundled circle scenario: doubling the configured sub-steps moves RMS and AIAE
/// (encoders and truth) by < 1 %, MAX by < 1 % or less than one count at the tool.
#[test]
fn doubling_the_substeps_changes_the_contour_metrics_by_under_one_percent() {
    let circles: Vec<&str> = bundled::BUNDLED
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| n.starts_with("circle"))
        .collect();
    assert!(circles.len() >= 4, "the paper's four circle schemes");
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for name in circles {
        let cfg = bundled::load(name).unwrap().unwrap();
        let SimPlantSection::Arm { substeps: s, .. } = cfg.card.sim.as_ref().unwrap().plant else {
            panic!("a circle config")
        };
        let base = run_with_substeps(&cfg, name, s);
        let fine = run_with_substeps(&cfg, name, 2 * s);
        let res_um = tool_resolution_um(&cfg);
        for (what, a, b) in [
            ("encoders", &base.meas, &fine.meas),
            ("true", &base.truth, &fine.truth),
        ] {
            let checks = [
                ("rms", a.rms, b.rms, rel(a.rms, b.rms) < 0.01),
                ("aiae", a.aiae, b.aiae, rel(a.aiae, b.aiae) < 0.01),
                (
                    "max",
                    a.max,
                    b.max,
                    rel(a.max, b.max) < 0.01 || (a.max - b.max).abs() < res_um,
                ),
            ];
            for (metric, x, y, ok) in checks {
                let line = format!(
                    "{name} {what} {metric}: {x:.4} um at {s}, {y:.4} um at {} ({:+.3} %)",
                    2 * s,
                    100.0 * (y - x) / x
                );
                if !ok {
                    failures.push(line.clone());
                }
                report.push(line);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "sub-step doubling moved the metrics too much:\n{}\n\nall:\n{}",
        failures.join("\n"),
        report.join("\n")
    );
}
