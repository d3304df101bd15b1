//! The paper's claims, asserted on the bundled configs (the same ones `servolab
//! reproduce` runs), and the contract of `results.json`.
//!
//! The claim tests run the scenarios in process without files, so they check the
//! simulation itself, not the report code; the last test runs the full `reproduce`
//! once and checks what it writes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use servolab::bundled;
use servolab::metrics::ContourMetrics;
use servolab::run::{self, RunOptions};
use servolab::summary::Summary;
use servolab_report::{self as reproduce, CIRCLE_SCHEMES, MOTOR_SCHEMES, ReproduceOptions};

/// Run a bundled scenario in memory (no files) and return its summary.
fn run_bundled(name: &str) -> Summary {
    let cfg = match bundled::load(name) {
        Some(Ok(c)) => c,
        Some(Err(e)) => panic!("bundled config {name} is invalid: {e}"),
        None => panic!("no bundled config {name}"),
    };
    let opts = RunOptions {
        backend: None,
        out_dir: PathBuf::new(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let r = run::run(&cfg, &bundled::label(name), &opts, &|| false)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(
        r.summary.status, "completed",
        "{name}: {:?}",
        r.summary.fault
    );
    r.summary
}

/// Velocity-error RMS from the true velocity, rad/s.
fn motor_rms(name: &str) -> f64 {
    run_bundled(name)
        .metrics
        .velocity_error_true_rad_s
        .unwrap_or_else(|| panic!("{name}: no true velocity error"))
        .rms
}

/// Contour error from the encoders, um.
fn contour(name: &str) -> ContourMetrics {
    run_bundled(name)
        .metrics
        .contour_error_um
        .unwrap_or_else(|| panic!("{name}: no contour error"))
}

/// Paper Fig. 3: the proposed observer is below the conventional DOB in both
/// disturbance cases, and going from 10 Hz to 80 Hz hurts the DOB more than any other
/// of the paper's schemes (PI alone, PI + proposed).
#[test]
fn motor_proposed_beats_dob_and_dob_degrades_most_at_80_hz() {
    let schemes = ["pi", "pi-dob", "pi-proposed"];
    let rms: Vec<[f64; 2]> = schemes
        .iter()
        .map(|s| {
            [
                motor_rms(&format!("motor-{s}-10hz")),
                motor_rms(&format!("motor-{s}-80hz")),
            ]
        })
        .collect();
    let [pi, dob, prop] = [rms[0], rms[1], rms[2]];
    for (k, hz) in [10, 80].iter().enumerate() {
        assert!(
            prop[k] < dob[k],
            "{hz} Hz: proposed RMS {} rad/s is not below the DOB's {}",
            prop[k],
            dob[k]
        );
        assert!(
            dob[k] < pi[k],
            "{hz} Hz: the DOB ({}) should improve on PI alone ({})",
            dob[k],
            pi[k]
        );
    }
    let ratio = |r: [f64; 2]| r[1] / r[0];
    let (rd, rp, rpi) = (ratio(dob), ratio(prop), ratio(pi));
    assert!(
        rd > rp && rd > rpi,
        "DOB degradation x{rd} is not the largest (proposed x{rp}, PI x{rpi})"
    );
    // "Degrades" must mean something: the 80 Hz DOB is clearly worse than at 10 Hz.
    assert!(rd > 2.0, "DOB 80/10 Hz ratio only x{rd}");
}

/// Paper Table 3: PI > PI + friction > PI + friction + proposed in AIAE, RMS and MAX,
/// each step better by more than 10 % in every metric, and the PI-alone RMS in the
/// paper's decade range (the paper: 103.63 um; accepted 10..1000 um).
#[test]
fn circle_ordering_with_clear_steps_and_plausible_magnitude() {
    let m: Vec<ContourMetrics> = [
        "circle-pi",
        "circle-pi-friction",
        "circle-pi-friction-proposed",
    ]
    .iter()
    .map(|n| contour(n))
    .collect();
    type Get = fn(&ContourMetrics) -> f64;
    let metrics: [(&str, Get); 3] = [("AIAE", |c| c.aiae), ("RMS", |c| c.rms), ("MAX", |c| c.max)];
    for (name, get) in metrics {
        for k in 0..2 {
            let (a, b) = (get(&m[k]), get(&m[k + 1]));
            assert!(
                b < 0.9 * a,
                "{name}: step {} -> {} is {a} -> {b} um, not a >10 % improvement",
                k,
                k + 1
            );
        }
    }
    assert!(
        m[0].rms > 10.0 && m[0].rms < 1000.0,
        "PI-alone RMS {} um outside 10..1000 um",
        m[0].rms
    );
}

fn as_str<'a>(v: &'a serde_json::Value, key: &str) -> &'a str {
    v.get(key)
        .and_then(|x| x.as_str())
        .unwrap_or_else(|| panic!("missing string {key:?} in {v}"))
}

/// Every image and file link in a Markdown text resolves relative to `base`.
fn assert_links_resolve(text: &str, base: &Path) {
    let mut n = 0;
    for (i, _) in text.match_indices("](") {
        let rest = &text[i + 2..];
        let Some(end) = rest.find(')') else { continue };
        let target = &rest[..end];
        if target.starts_with("http") || target.starts_with('#') {
            continue;
        }
        assert!(
            base.join(target).exists(),
            "link {target:?} does not resolve from {}",
            base.display()
        );
        n += 1;
    }
    assert!(n >= 10, "only {n} links found");
}

/// The full `reproduce`: results.json has one entry per bundled paper scenario with the
/// stable keys and scheme names, its metrics are those of the run's summary.json, the
/// sweep covers 1..200 Hz for the DOB, ESO and proposed (and agrees with the paper
/// runs at the paper's frequencies: same config, same numbers), and the report's links
/// resolve both from DIR/report.md and from the copy beside DIR; trajectories.json has
/// both runs of every other bundled trajectory, with the metrics of their summaries.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulation-heavy (100 kHz motor runs): run with --release"
)]
fn full_reproduce_writes_a_consistent_report() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reproduce-claims");
    let _ = std::fs::remove_dir_all(&root);
    let dir = root.join("results");
    let opts = ReproduceOptions {
        out_dir: dir.clone(),
        threads: 2,
        format: Default::default(),
    };
    // Progress: one call per finished task, counting 1..=total with one total, and the
    // total is every run plus the identification study (it runs in the same pool).
    let calls = std::sync::Mutex::new(Vec::new());
    let r = reproduce::reproduce_with_progress(&opts, &|| false, &|done, total| {
        calls.lock().unwrap().push((done, total))
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let mut calls = calls.into_inner().unwrap();
    calls.sort();
    let total = calls.first().map(|c| c.1).expect("progress was reported");
    assert_eq!(
        total,
        r.simulations + 1,
        "simulated runs plus the identification study"
    );
    assert!(
        r.simulations < r.runs && r.simulations > r.runs / 2,
        "{} of {}",
        r.simulations,
        r.runs
    );
    assert_eq!(calls, (1..=total).map(|d| (d, total)).collect::<Vec<_>>());
    assert!(r.incomplete.is_empty(), "{:?}", r.incomplete);
    assert!(r.claims.iter().all(|c| c.holds), "{:#?}", r.claims);

    let text = std::fs::read_to_string(dir.join("results.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let entries = v.as_array().expect("results.json is an array");
    // The other trajectories (trajectories.json): every bundled config that is not a
    // paper scenario, with its scheme and without its compensator; each run's metrics
    // are those of its summary.json, per segment too.
    let traj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("trajectories.json")).unwrap())
            .unwrap();
    let traj = traj.as_array().expect("trajectories.json is an array");
    let traj_names: BTreeSet<&str> = traj.iter().map(|e| as_str(e, "scenario")).collect();
    assert_eq!(traj_names.len(), 6, "{traj_names:?}");
    assert_eq!(traj.len(), 2 * traj_names.len());
    for e in traj {
        let name = as_str(e, "scenario");
        assert_eq!(as_str(e, "status"), "completed", "{name}");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(as_str(e, "dir")).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["metrics"], e["metrics"], "{name}");
        assert!(
            !e["metrics"]["segments"].as_array().unwrap().is_empty(),
            "{name}"
        );
    }
    assert_eq!(entries.len() + traj_names.len(), bundled::BUNDLED.len());
    let mut seen: [BTreeSet<String>; 2] = Default::default();
    for e in entries {
        let scenario = as_str(e, "scenario");
        let experiment = as_str(e, "experiment");
        let scheme = as_str(e, "scheme").to_string();
        let metrics = e.get("metrics").expect("metrics");
        match experiment {
            "motor" => {
                assert!(MOTOR_SCHEMES.contains(&scheme.as_str()), "{scheme}");
                let hz = e["disturbance_hz"].as_f64().expect("motor disturbance_hz");
                assert!(hz == 10.0 || hz == 80.0, "{scenario}: {hz} Hz");
                assert!(metrics["velocity_error_rad_s"]["rms"].is_number());
                seen[0].insert(scheme);
            }
            "circle" => {
                assert!(CIRCLE_SCHEMES.contains(&scheme.as_str()), "{scheme}");
                assert!(e.get("disturbance_hz").is_some());
                for k in ["aiae", "rms", "max"] {
                    assert!(metrics["contour_error_um"][k].is_number(), "{k}");
                }
                seen[1].insert(scheme);
            }
            other => panic!("unexpected experiment {other:?}"),
        }
        let dir_rel = as_str(e, "dir");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(dir_rel).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(&summary["metrics"], metrics, "{scenario}: metrics differ");
    }
    let want = |l: &[&str]| l.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
    assert_eq!(seen[0], want(&MOTOR_SCHEMES));
    assert_eq!(seen[1], want(&CIRCLE_SCHEMES));

    // Sweep coverage and agreement with the table at the paper's frequencies.
    for scheme in ["pi+dob", "pi+eso", "pi+proposed"] {
        let f: Vec<f64> = r
            .sweep
            .iter()
            .filter(|p| p.scheme == scheme)
            .map(|p| p.disturbance_hz)
            .collect();
        assert!(f.len() >= 12, "{scheme}: {} points", f.len());
        let (lo, hi) = (
            f.iter().copied().fold(f64::INFINITY, f64::min),
            f.iter().copied().fold(0.0, f64::max),
        );
        assert!(lo <= 1.0 && hi >= 200.0, "{scheme}: {lo}..{hi} Hz");
        for hz in [10.0, 80.0] {
            let s = r
                .sweep
                .iter()
                .find(|p| p.scheme == scheme && p.disturbance_hz == hz)
                .unwrap();
            let t = r
                .results
                .iter()
                .find(|e| e.scheme == scheme && e.disturbance_hz == Some(hz))
                .unwrap();
            let rms = t.metrics.velocity_error_true_rad_s.unwrap().rms;
            assert_eq!(s.rms_true_rad_s, rms, "{scheme} at {hz} Hz");
        }
    }

    // Encoder study: every row's folder holds its run, with the row's metrics and
    // resolution; the rows at the bundled resolution are the paper runs themselves (the
    // same configuration), so their folders are the paper scenarios' and the study
    // writes no copy of them.
    let bundled_cpr: BTreeSet<u32> = entries
        .iter()
        .filter(|e| e["experiment"] == "motor")
        .map(|e| {
            let cfg =
                std::fs::read_to_string(dir.join(as_str(e, "dir")).join("config.toml")).unwrap();
            let v: toml::Value = toml::from_str(&cfg).unwrap();
            u32::try_from(v["card"]["counts_per_rev"].as_integer().unwrap()).unwrap()
        })
        .collect();
    assert_eq!(bundled_cpr.len(), 1, "{bundled_cpr:?}");
    assert!(!r.encoder.is_empty());
    for p in &r.encoder {
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(&p.dir).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            summary["metrics"],
            serde_json::to_value(&p.metrics).unwrap(),
            "{}",
            p.dir
        );
        let cfg = std::fs::read_to_string(dir.join(&p.dir).join("config.toml")).unwrap();
        let v: toml::Value = toml::from_str(&cfg).unwrap();
        assert_eq!(
            v["card"]["counts_per_rev"].as_integer(),
            Some(i64::from(p.counts_per_rev)),
            "{}",
            p.dir
        );
        let shared = bundled_cpr.contains(&p.counts_per_rev);
        assert_eq!(!p.dir.starts_with("studies/"), shared, "{}", p.dir);
    }
    // (Beside each run folder is its lock file.)
    let study_folders = std::fs::read_dir(dir.join("studies/encoder"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().is_dir())
        .count();
    assert_eq!(
        study_folders,
        r.encoder
            .iter()
            .filter(|p| p.dir.starts_with("studies/"))
            .count()
    );

    // Realism study: the idealised baseline first (it is the paper runs themselves),
    // then each condition with one run per circle scheme and the step keys.
    let realism: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("realism_study.json")).unwrap())
            .unwrap();
    assert!(realism["paper_friction_rms_change_percent"].is_number());
    assert!(realism["paper_proposed_rms_change_percent"].is_number());
    let conds = realism["conditions"].as_array().expect("conditions array");
    assert_eq!(as_str(&conds[0], "condition"), "ideal");
    assert!(conds.len() >= 5, "{} conditions", conds.len());
    for c in conds {
        let name = as_str(c, "condition");
        assert!(c.get("change").is_some_and(|v| v.is_string()), "{name}");
        for k in [
            "friction_rms_change_percent",
            "proposed_rms_change_percent",
            "eso_rms_change_percent",
        ] {
            assert!(c.get(k).is_some(), "{name}: no {k}");
        }
        let runs = c["runs"].as_array().expect("runs array");
        let schemes: BTreeSet<String> = runs.iter().map(|r| as_str(r, "scheme").into()).collect();
        assert_eq!(schemes, want(&CIRCLE_SCHEMES), "{name}");
        for run in runs {
            let st = as_str(run, "status");
            assert!(st == "completed" || st == "faulted", "{name}: {st}");
            if name == "ideal" {
                let e = entries
                    .iter()
                    .find(|e| e["scenario"] == run["scenario"])
                    .unwrap();
                assert_eq!(run["contour_error_um"], e["metrics"]["contour_error_um"]);
            }
        }
    }

    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.starts_with(reproduce::REPORT_MARKER));
    assert!(report.contains("103.63"), "Table 3 is quoted");
    assert_links_resolve(&report, &dir);
    let sibling = std::fs::read_to_string(root.join("results.md")).unwrap();
    assert_links_resolve(&sibling, &root);
    let _ = std::fs::remove_dir_all(&root);
}
