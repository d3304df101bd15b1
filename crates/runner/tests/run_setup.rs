//! `Experiment::for_run` (what `servolab run` builds) skips only the sampled-loop
//! analysis lines of `Experiment::from_config` (what `servolab validate` prints): for
//! every bundled config both accept or refuse alike, build the same controller (the
//! `gamma_max = "auto"` box included), the same run size, and the same derived lines
//! but the analysis ones; and the analysis lines are there in `from_config`'s.
//! (No tracing subscriber is installed here, so debug logging is off.)

use servolab::bundled::{self, BUNDLED};
use servolab::experiment::Experiment;

#[test]
fn for_run_builds_what_from_config_builds_but_the_analysis_lines() {
    let mut analysed = 0;
    for (name, _) in BUNDLED {
        let cfg = bundled::load(name).unwrap().unwrap();
        let file = bundled::label(name);
        let full = Experiment::from_config(&cfg, &file);
        let lean = Experiment::for_run(&cfg, &file);
        let (full, lean) = match (full, lean) {
            (Ok(f), Ok(l)) => (f, l),
            (Err(f), Err(l)) => {
                assert_eq!(f.to_string(), l.to_string(), "{name}: the same errors");
                continue;
            }
            (f, l) => panic!(
                "{name}: from_config ok {} but for_run ok {}",
                f.is_ok(),
                l.is_ok()
            ),
        };
        assert_eq!(
            format!("{:?}", full.controller),
            format!("{:?}", lean.controller),
            "{name}: the same controller"
        );
        assert_eq!(full.derived.ticks, lean.derived.ticks, "{name}");
        assert_eq!(full.derived.period_s, lean.derived.period_s, "{name}");
        assert_eq!(full.start_pos_rad, lean.start_pos_rad, "{name}");
        assert_eq!(full.reference_warnings, lean.reference_warnings, "{name}");
        let is_analysis = |l: &String| l.starts_with("sampled-loop analysis");
        let kept: Vec<&String> = full
            .derived
            .lines
            .iter()
            .filter(|l| !is_analysis(l))
            .collect();
        let lean_lines: Vec<&String> = lean.derived.lines.iter().collect();
        assert_eq!(kept, lean_lines, "{name}: the other derived lines");
        assert!(!lean.derived.lines.iter().any(is_analysis), "{name}");
        for w in &lean.derived.warnings {
            assert!(full.derived.warnings.contains(w), "{name}: {w}");
        }
        if full.derived.lines.iter().any(is_analysis) {
            analysed += 1;
        }
    }
    assert!(
        analysed > 0,
        "some bundled config has the sampled-loop analysis"
    );
}

/// The reference's joint accelerations are skipped only for runs that do not read them:
/// the default circle (no feed-forward lead) does not; with `friction.lead_ticks = 1` the
/// run reads them, and they reach the feed-forward (`v_ref + T a_ref`): its metrics
/// differ from the unled run's, which they would not if the accelerations were zeros.
#[test]
fn a_led_feed_forward_gets_the_reference_accelerations() {
    use servolab::run::{RunOptions, run};
    let (cfg, file) = bundled::default_config();
    let opts = RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join("servolab-test-unused"),
        realtime: false,
        duration_s: Some(1.0),
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let mut led = cfg.clone();
    led.controller
        .friction
        .as_mut()
        .expect("the default circle has a friction feed-forward")
        .lead_ticks = 1;
    assert!(
        !Experiment::for_run(&cfg, &file)
            .unwrap()
            .reads_reference_acceleration()
    );
    assert!(
        Experiment::for_run(&led, &file)
            .unwrap()
            .reads_reference_acceleration()
    );
    let plain = run(&cfg, &file, &opts, &|| false).unwrap();
    let led = run(&led, &file, &opts, &|| false).unwrap();
    assert_eq!(plain.summary.status, "completed");
    assert_eq!(led.summary.status, "completed");
    assert_ne!(
        format!("{:?}", plain.summary.metrics),
        format!("{:?}", led.summary.metrics),
        "the lead changes the run"
    );
}
