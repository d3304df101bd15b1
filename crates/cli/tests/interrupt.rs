//! An interrupt (Ctrl-C, SIGTERM) stops the loop in order: the card is made safe,
//! `status: "interrupted"` with no fault, exit 130, and the files are complete (one CSV
//! row per executed tick, flushed; `summary.json` with every contract key).

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::cell::Cell;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use faults_support::*;
use servolab::run::RunOptions;

/// Run `configs/faults/ok-added-latency.toml` (a clean circle until tick 1000) in-process,
/// with an interrupt check that turns true when `stop` says so.
fn interrupted_run(realtime: bool, stop: &dyn Fn() -> bool) -> (serde_json::Value, Csv) {
    let (mut cfg, file) = load_fault_config("ok-added-latency");
    cfg.card.sim.as_mut().unwrap().faults = Default::default();
    let out = scratch(&format!("interrupt-{realtime}"));
    let opts = RunOptions {
        backend: None,
        out_dir: out.clone(),
        realtime,
        duration_s: None,
        seed: None,
        write_files: true,
        keep_series: false,
    };
    let r = servolab::run::run(&cfg, &file, &opts, stop).unwrap();
    assert_eq!(r.summary.status, "interrupted");
    (read_summary(&out), Csv::read(&out))
}

/// Complete files of an interrupted run: rows == ticks < planned.
fn check_interrupted(s: &serde_json::Value, csv: &Csv) -> u64 {
    assert_summary_complete(s);
    assert_eq!(s["status"], "interrupted");
    assert!(s["fault"].is_null());
    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    assert_eq!(csv.rows.len() as u64, ticks);
    assert!(s["loop"]["ticks_planned"].as_u64().unwrap() > ticks);
    ticks
}

/// Simulated time: the loop polls the check once per tick, before the tick, so the
/// interrupt stops after exactly the ticks before it.
#[test]
fn interrupt_in_simulated_time_keeps_complete_files() {
    let n = Cell::new(0u64);
    let stop = || {
        n.set(n.get() + 1);
        n.get() > 700
    };
    let (s, csv) = interrupted_run(false, &stop);
    assert_eq!(check_interrupted(&s, &csv), 700);
}

/// `--realtime` pacing (the loop on its own thread, the check relayed to it): the same
/// orderly stop, after about as many ticks as the wall time allowed.
#[test]
fn interrupt_in_realtime_keeps_complete_files() {
    let t0 = Instant::now();
    let stop = || t0.elapsed() >= Duration::from_millis(400);
    let (s, csv) = interrupted_run(true, &stop);
    let ticks = check_interrupted(&s, &csv);
    assert_eq!(s["loop"]["clock"], "realtime");
    // paced at 1 kHz: 400 ms of wall time is about 400 ticks, never thousands
    assert!((100..=1000).contains(&ticks), "{ticks} ticks");
}

/// The binary under `--realtime`, sent SIGINT and SIGTERM mid-run: exit 130,
/// `status: "interrupted"`, rows == ticks < planned.
#[test]
fn signals_stop_the_binary_in_order_with_exit_130() {
    let bin = servolab_binary();
    for signal in ["INT", "TERM"] {
        let out = scratch(&format!("interrupt-cli-{signal}"));
        let cfg = fault_config_path("ok-added-latency");
        let child = Command::new(&bin)
            .args(["run", cfg.to_str().unwrap(), "--realtime", "--out"])
            .arg(&out)
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // wait until the loop is running (the run writes into `<out>~incomplete` until
        // it is over, and rows reach the CSV through its 64 KiB buffer only later, so
        // wait on the file's creation there, then a little longer)
        let mut work = out.clone().into_os_string();
        work.push("~incomplete");
        let csv_path = std::path::PathBuf::from(work).join("timeseries.csv");
        let t0 = Instant::now();
        while !csv_path.exists() && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(600));
        let st = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(st.success());
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(130), "SIG{signal}: {stderr}");
        let s = read_summary(&out);
        assert_summary_complete(&s);
        assert_eq!(s["status"], "interrupted");
        let ticks = s["loop"]["ticks"].as_u64().unwrap();
        assert!(ticks > 100 && ticks < s["loop"]["ticks_planned"].as_u64().unwrap());
        assert_eq!(Csv::read(&out).rows.len() as u64, ticks, "SIG{signal}");
    }
}
