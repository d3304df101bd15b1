//! `servolab sweep` at the binary level: the grid, one run folder per point, the
//! tables and plots, a faulted point recorded as a row, `--shard` + `--merge` giving
//! the unsharded table byte for byte, and bad sweep input refused with exit 2.
//! Runs are short (`scenario.duration_s=0.6` on the 100 kHz motor).

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::path::Path;
use std::process::Output;

use faults_support::servolab_plain as servolab;
use faults_support::*;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The grid of the tests: 2 x 2 points, one of them faulting (60 N m of disturbance
/// drives the motor past its velocity limit).
const GRID: &[&str] = &[
    "motor-pi-10hz",
    "--set",
    "scenario.duration_s=0.6",
    "--set",
    "card.sim.plant.motor.disturbance.amplitude_nm=15.0,60.0",
    "--set",
    "controller.feedback.velocity_pi.kp_nm_s_per_rad=2.0,2.5",
];

fn sweep(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["sweep"];
    args.extend_from_slice(GRID);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    servolab(&args)
}

/// A sweep runs every point of the Cartesian product into its own complete run folder
/// (its config.toml holding the point's values), writes one table row per point in
/// nested-loop order with the swept values, the status and the metrics, records the
/// faulting points as rows with their fault kind (exit 0), and draws one plot per swept
/// key with more than one value.
#[test]
fn a_sweep_runs_every_point_and_tabulates_it() {
    let out = scratch("sweep-full");
    let o = sweep(&out, &["--jobs", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = read(&out.join("sweep.csv"));
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "{csv}");
    let head: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(
        &head[..7],
        &[
            "point",
            "run",
            "scenario.duration_s",
            "card.sim.plant.motor.disturbance.amplitude_nm",
            "controller.feedback.velocity_pi.kp_nm_s_per_rad",
            "status",
            "fault"
        ]
    );
    assert!(head.contains(&"velocity_rms_rad_s"), "{csv}");
    let want = [
        ("15.0", "2.0"),
        ("15.0", "2.5"),
        ("60.0", "2.0"),
        ("60.0", "2.5"),
    ];
    let json: serde_json::Value = serde_json::from_str(&read(&out.join("sweep.json"))).unwrap();
    let rows = json["rows"].as_array().unwrap();
    for (i, (line, (amp, kp))) in lines[1..].iter().zip(want).enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[0], i.to_string());
        assert_eq!((cells[3], cells[4]), (amp, kp), "{line}");
        // the run folder is complete and ran the point's values
        let dir = out.join(cells[1]);
        let s = read_summary(&dir);
        assert_eq!(s["status"].as_str(), Some(cells[5]), "{line}");
        if cells[5] == "completed" {
            assert_summary_complete(&s);
        }
        let cfg: toml::Table = read(&dir.join("config.toml")).parse().unwrap();
        let amp_run = cfg["card"]["sim"]["plant"]["motor"]["disturbance"]["amplitude_nm"]
            .as_float()
            .unwrap();
        assert_eq!(amp_run, amp.parse::<f64>().unwrap());
        assert_eq!(rows[i]["status"], s["status"]);
        if cells[5] == "faulted" {
            assert_eq!(cells[6], s["fault"]["kind"].as_str().unwrap());
        } else {
            let rms = s["metrics"]["velocity_error_rad_s"]["rms"]
                .as_f64()
                .unwrap();
            let col = head
                .iter()
                .position(|h| *h == "velocity_rms_rad_s")
                .unwrap();
            assert_eq!(cells[col].parse::<f64>().unwrap(), rms, "{line}");
        }
    }
    assert!(
        lines[1..].iter().any(|l| l.contains(",faulted,")),
        "the 60 N m points should fault: {csv}"
    );
    assert!(
        lines[1..].iter().any(|l| l.contains(",completed,")),
        "{csv}"
    );
    assert_eq!(json["not_completed"].as_u64().unwrap() as usize, {
        lines[1..]
            .iter()
            .filter(|l| !l.contains(",completed,"))
            .count()
    });
    for key in [
        "card.sim.plant.motor.disturbance.amplitude_nm",
        "controller.feedback.velocity_pi.kp_nm_s_per_rad",
    ] {
        let svg = read(&out.join(format!("sweep_{key}.svg")));
        assert!(svg.contains("<svg"), "{key}");
    }
    // a key with one value is set, not plotted
    assert!(!out.join("sweep_scenario.duration_s.svg").exists());
}

/// Shards 1/3, 2/3 and 3/3 run into separate folders (as on separate machines) and
/// into one shared folder; `--merge` of either gives the sweep.csv and sweep.json of
/// the unsharded sweep byte for byte, with every point folder in the merged folder.
#[test]
fn shards_merge_into_the_unsharded_table() {
    let whole = scratch("sweep-whole");
    assert_eq!(sweep(&whole, &[]).status.code(), Some(0));
    let parts: Vec<_> = (1..=3)
        .map(|k| {
            let d = scratch(&format!("sweep-shard{k}"));
            let o = sweep(&d, &["--shard", &format!("{k}/3")]);
            assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
            assert!(d.join(format!("shard-{k}-of-3.json")).exists());
            assert!(!d.join("sweep.csv").exists());
            d
        })
        .collect();
    let merged = scratch("sweep-merged");
    let mut args = vec!["sweep", "--merge"];
    args.extend(parts.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = servolab(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let shared = scratch("sweep-shared");
    for k in 1..=3 {
        let o = sweep(&shared, &["--shard", &format!("{k}/3"), "--jobs", "1"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let o = servolab(&["sweep", "--merge", shared.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for dir in [&merged, &shared] {
        for f in ["sweep.csv", "sweep.json"] {
            assert_eq!(
                read(&dir.join(f)),
                read(&whole.join(f)),
                "{f} of {}",
                dir.display()
            );
        }
        let json: serde_json::Value = serde_json::from_str(&read(&dir.join("sweep.json"))).unwrap();
        for r in json["rows"].as_array().unwrap() {
            let s = read_summary(&dir.join(r["run"].as_str().unwrap()));
            assert_eq!(s["status"], r["status"]);
        }
    }
}

/// Bad sweep input exits 2 with the problem named, and runs nothing: an unknown key, a
/// value of the wrong type, an unbalanced array, a bad shard spec; merging shards of
/// different grids, the same shard twice, or with a shard missing, is refused.
#[test]
fn bad_sweep_input_exits_2() {
    let out = scratch("sweep-bad");
    let cases: &[(&[&str], &str)] = &[
        (&["--set", "scenario.no_such_key=1,2"], "no_such_key"),
        (&["--set", "scenario.duration_s=0.6,fast"], "duration_s"),
        (
            &["--set", "supervisor.velocity_limit_rad_s=[400.0,[50.0]"],
            "unclosed",
        ),
        (&["--set", "scenario.seed=1,2", "--shard", "3/2"], "K/N"),
        (&["--set", "scenario.seed=1,2", "--shard", "0/2"], "1-based"),
        (&["--set", "scenario.seed=1,1"], "twice"),
    ];
    for (extra, needle) in cases {
        let dir = out.join("run");
        let mut args = vec!["sweep", "motor-pi-10hz", "--out", dir.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = servolab(&args);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
        assert!(!dir.exists(), "{extra:?} ran something");
    }
    // shards of two different grids
    let a = scratch("sweep-bad-a");
    let b = scratch("sweep-bad-b");
    let base = ["sweep", "motor-pi-10hz", "--set", "scenario.duration_s=0.6"];
    let run = |dir: &Path, seeds: &str, shard: &str| {
        let mut args = base.to_vec();
        args.extend([
            "--set",
            seeds,
            "--shard",
            shard,
            "--out",
            dir.to_str().unwrap(),
        ]);
        let o = servolab(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    };
    run(&a, "scenario.seed=1,2", "1/2");
    run(&b, "scenario.seed=1,3", "2/2");
    let o = servolab(&["sweep", "--merge", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("another sweep"), "{}", stderr(&o));
    // the same shard twice
    let o = servolab(&["sweep", "--merge", a.to_str().unwrap(), a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("given twice"), "{}", stderr(&o));
    // a shard missing
    let o = servolab(&["sweep", "--merge", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("2/2 missing"), "{}", stderr(&o));
    assert!(!a.join("sweep.csv").exists());
}
