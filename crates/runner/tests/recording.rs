//! The time-series file of a run: decimation (`output.record_every`) and the formats
//! (`output.format`), each read back and compared with the full-rate CSV.

use std::path::PathBuf;

use servolab::bundled;
use servolab::config::Config;
use servolab::run::{RunOptions, RunResult, run};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servolab-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run bundled `scenario` for `duration_s` with `edit` applied to its config.
fn run_with(scenario: &str, name: &str, duration_s: f64, edit: impl Fn(&mut Config)) -> RunResult {
    let mut cfg = bundled::load(scenario).unwrap().unwrap();
    cfg.scenario.metrics_start_s = 0.0;
    edit(&mut cfg);
    let o = RunOptions {
        duration_s: Some(duration_s),
        ..RunOptions::new(tmp_dir(name))
    };
    let r = run(&cfg, scenario, &o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed", "{name}");
    r
}

/// With `record_every = 10` the file holds exactly the rows 0, 10, 20, ... of the
/// full-rate file (byte for byte), the manifest says so, and the metrics of
/// summary.json are the full-rate run's (they are computed from every tick).
#[test]
fn decimation_keeps_every_nth_row_and_the_metrics() {
    for (scenario, duration_s) in [
        ("circle-pi-friction-proposed", 0.5),
        ("motor-pi-proposed-80hz", 0.05),
    ] {
        let full = run_with(scenario, &format!("{scenario}-full"), duration_s, |_| {});
        let dec = run_with(scenario, &format!("{scenario}-dec"), duration_s, |c| {
            c.output.record_every = 10
        });
        let a = std::fs::read_to_string(full.out_dir.join("timeseries.csv")).unwrap();
        let b = std::fs::read_to_string(dec.out_dir.join("timeseries.csv")).unwrap();
        let a: Vec<&str> = a.lines().collect();
        let b: Vec<&str> = b.lines().collect();
        assert_eq!(a[0], b[0], "{scenario}: header");
        let want: Vec<&str> = a[1..].iter().step_by(10).copied().collect();
        assert!(want.len() > 10, "{scenario}: a meaningful number of rows");
        assert_eq!(&b[1..], &want[..], "{scenario}: rows 0, 10, 20, ...");
        assert_eq!(full.summary.metrics, dec.summary.metrics, "{scenario}");
        assert_eq!(full.summary.loop_stats.ticks, dec.summary.loop_stats.ticks);
        let entry = |r: &RunResult| {
            r.summary
                .manifest
                .iter()
                .find(|m| m.file == "timeseries.csv")
                .cloned()
                .unwrap()
        };
        assert_eq!(entry(&dec).rows, Some(want.len() as u64));
        assert_eq!(entry(&dec).every_ticks, Some(10));
        assert_eq!(entry(&full).every_ticks, Some(1));
        // the effective config says so too, and only when it is not the default
        let text = std::fs::read_to_string(dec.out_dir.join("config.toml")).unwrap();
        assert!(text.contains("record_every = 10"), "{text}");
        let text = std::fs::read_to_string(full.out_dir.join("config.toml")).unwrap();
        assert!(!text.contains("record_every"), "{text}");
        servolab::run_dir::verify(&dec.out_dir).unwrap().unwrap();
        for r in [full, dec] {
            let _ = std::fs::remove_dir_all(r.out_dir);
        }
    }
}
