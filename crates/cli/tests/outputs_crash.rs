//! Run folders that cannot lie, exercised through the binary: a run killed with SIGKILL
//! at any point leaves its folder absent, visibly incomplete (`<out>~incomplete`) or
//! complete and consistent with its `summary.json`; a second run into a busy folder is
//! refused (exit 2); a wall-clock stall is counted as the periods it lost.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use faults_support::*;
use servolab::run_dir;

fn spawn_run(out: &Path, args: &[&str]) -> Child {
    Command::new(servolab_binary())
        .arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn incomplete(out: &Path) -> PathBuf {
    let mut p = out.as_os_str().to_owned();
    p.push(run_dir::INCOMPLETE_SUFFIX);
    PathBuf::from(p)
}

/// A folder as the contract allows it after any kill: no `summary.json`, or one that
/// matches every file beside it (sizes, CSV rows, no torn line, nothing unlisted).
fn assert_never_lies(dir: &Path, what: &str) -> Option<serde_json::Value> {
    match run_dir::verify(dir) {
        Ok(None) => None,
        Ok(Some(_)) => Some(read_summary(dir)),
        Err(e) => panic!("{what}: {} contradicts its summary: {e}", dir.display()),
    }
}

/// A tiny deterministic generator for the kill points (reproducible failures).
struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// SIGKILL at random points of a run (from process start through the loop, the plots,
/// the summary and the rename) into a folder that holds an earlier complete run: after
/// every kill, `<out>` either has no summary or a summary that matches its files, the
/// same holds for `<out>~incomplete` (incomplete by its name), and the next run into
/// `<out>` succeeds (the kernel dropped the lock, the leftovers are cleared) with a
/// consistent folder. `SERVOLAB_KILL_POINTS` sets the number of kills (default 12).
#[test]
fn sigkill_at_random_points_never_leaves_a_contradicting_folder() {
    let base = scratch("crash-kill");
    let out = base.join("r");
    let args = [
        "motor-pi-proposed-80hz",
        "--duration",
        "0.6", // 60 000 ticks at 100 kHz, about half a second here
    ];
    // a complete earlier run, and the wall time of one run (the kill window)
    let t0 = Instant::now();
    let o = spawn_run(&out, &args).wait_with_output().unwrap();
    let wall = t0.elapsed().as_secs_f64();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        assert_never_lies(&out, "the first run").unwrap()["status"],
        "completed"
    );
    let kills: u32 = std::env::var("SERVOLAB_KILL_POINTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    let mut rng = Lcg(0x5eed_0015);
    let (mut absent, mut old_or_new, mut mid_run) = (0u32, 0u32, 0u32);
    for k in 0..kills {
        let delay = Duration::from_secs_f64(wall * 1.2 * rng.unit());
        let mut child = spawn_run(&out, &args);
        std::thread::sleep(delay);
        child.kill().unwrap(); // SIGKILL
        let _ = child.wait();
        let what = format!("kill {k} after {delay:?}");
        match assert_never_lies(&out, &what) {
            None => absent += 1,
            Some(s) => {
                old_or_new += 1;
                assert_eq!(s["status"], "completed", "{what}");
            }
        }
        if incomplete(&out).join("timeseries.csv").exists() {
            mid_run += 1;
        }
        let _ = assert_never_lies(&incomplete(&out), &what);
    }
    assert!(mid_run > 0, "no kill landed while the run was writing");
    // a run after the last kill: not blocked, leftovers gone, folder consistent
    let o = spawn_run(&out, &args).wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(assert_never_lies(&out, "the last run").is_some());
    assert!(
        !incomplete(&out).exists(),
        "the killed run's folder is cleared"
    );
    eprintln!(
        "{kills} kills: {absent} without a summary, {old_or_new} complete, {mid_run} left a half-written {}",
        incomplete(&out).display()
    );
}

/// Two runs into one folder: the second is refused at once (exit 2, naming the folder
/// and the lock) while the first runs, and the first completes with a consistent folder.
#[test]
fn a_second_run_into_a_busy_folder_exits_2() {
    let base = scratch("crash-busy");
    let out = base.join("r");
    let first = spawn_run(&out, &["motor-pi-proposed-80hz", "--duration", "3"]);
    let t0 = Instant::now();
    while !incomplete(&out).exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(incomplete(&out).exists(), "the first run started");
    let o = spawn_run(&out, &["motor-pi-proposed-80hz", "--duration", "0.6"])
        .wait_with_output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("in use by another servolab run"),
        "{stderr}"
    );
    assert!(stderr.contains(&out.display().to_string()), "{stderr}");
    let o = first.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = assert_never_lies(&out, "the first run").unwrap();
    assert_eq!(s["loop"]["ticks"], 300_000);
}

/// Run `configs/circle-pi.toml` (1 kHz) with `--realtime` for `duration_s`, with
/// `extra` appended to the config, stop the process with SIGSTOP for 1.5 s once the loop
/// runs, and return its exit code and summary.
fn stalled_run(tag: &str, extra: &str, duration_s: &str) -> (Option<i32>, serde_json::Value) {
    let base = scratch(tag);
    let out = base.join("r");
    let text = std::fs::read_to_string(root().join("configs/circle-pi.toml")).unwrap();
    let cfg = base.join("stall.toml");
    std::fs::write(&cfg, format!("{text}\n{extra}\n")).unwrap();
    let child = spawn_run(
        &out,
        &[
            cfg.to_str().unwrap(),
            "--realtime",
            "--duration",
            duration_s,
        ],
    );
    let csv = incomplete(&out).join("timeseries.csv");
    let t0 = Instant::now();
    while !csv.exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-STOP", &pid])
            .status()
            .unwrap()
            .success()
    );
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        Command::new("kill")
            .args(["-CONT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let o = child.wait_with_output().unwrap();
    eprintln!("{}", String::from_utf8_lossy(&o.stderr));
    (o.status.code(), read_summary(&out))
}

/// A 1.5 s SIGSTOP of a 1 kHz wall-clock run (policy `skip`) is one or two overruns but
/// about 1500 lost periods, and the summary says so (`loop.missed_periods`); the run
/// still completes every planned tick in simulated time.
#[test]
fn a_stopped_process_reports_the_periods_it_lost() {
    let (code, s) = stalled_run("crash-stall-skip", "", "3");
    assert_eq!(code, Some(0));
    assert_eq!(s["status"], "completed");
    let missed = s["loop"]["missed_periods"].as_u64().unwrap();
    let overruns = s["loop"]["overruns"].as_u64().unwrap();
    // at least the 1.5 s the test held the process (less one period at each end); more
    // only by what a loaded host adds
    assert!(
        (1450..=2900).contains(&missed),
        "{missed} missed periods, {overruns} overruns"
    );
    assert!(overruns < missed);
}

/// With `overrun_policy = "fault"`, one long stall trips the fault policy on the periods
/// it lost although it is a single overrun: `overrun_fault_after = 500` is far above what
/// host noise loses in a row, far below the 1500 periods of the stall.
#[test]
fn a_stall_trips_the_fault_policy_on_lost_periods() {
    let (code, s) = stalled_run(
        "crash-stall-fault",
        "[scenario.realtime]\noverrun_policy = \"fault\"\noverrun_fault_after = 500",
        "6",
    );
    assert_eq!(code, Some(3), "{s}");
    assert_eq!(s["status"], "faulted");
    assert_eq!(s["fault"]["kind"], "overrun");
    assert!(s["loop"]["missed_periods"].as_u64().unwrap() >= 500);
    assert!(s["loop"]["ticks"].as_u64().unwrap() < 6000);
}

/// A run replaces its folder whole: after an observer run (with `gains.svg` and a CSV),
/// a run of a scheme without an observer and with `output.csv = false` leaves neither
/// file behind, only its own files, all listed in its summary.
#[test]
fn no_file_of_an_earlier_run_survives_beside_a_new_one() {
    let base = scratch("crash-stale");
    let out = base.join("r");
    let o = spawn_run(&out, &["motor-pi-proposed-80hz", "--duration", "0.6"])
        .wait_with_output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert!(out.join("gains.svg").exists() && out.join("timeseries.csv").exists());
    let text = std::fs::read_to_string(root().join("configs/motor-pi-80hz.toml")).unwrap();
    let cfg = base.join("no-csv.toml");
    std::fs::write(&cfg, format!("{text}\n[output]\ncsv = false\n")).unwrap();
    let o = spawn_run(&out, &[cfg.to_str().unwrap(), "--duration", "0.6"])
        .wait_with_output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !out.join("gains.svg").exists(),
        "the observer run's gains.svg is gone"
    );
    assert!(
        !out.join("timeseries.csv").exists(),
        "the earlier CSV is gone"
    );
    let s = assert_never_lies(&out, "the csv-less run").unwrap();
    assert_eq!(s["controller"], "pi");
}

/// Logging never takes a run down: with stderr a closed pipe (`2>&1 | true`) or a full
/// device (`2>/dev/full`), a run whose log warns (a brief DAC saturation) exits with the
/// contract's code (0, not Rust's 101 for a panic) and writes a consistent folder.
#[test]
fn a_broken_stderr_does_not_lose_the_run() {
    let cfg = fault_config_path("ok-brief-dac-saturation");
    for how in ["closed-pipe", "dev-full"] {
        let out = scratch(&format!("crash-stderr-{how}")).join("r");
        let mut cmd = Command::new(servolab_binary());
        cmd.args(["run", cfg.to_str().unwrap(), "--out"])
            .arg(&out)
            .stdout(Stdio::null());
        let status = if how == "closed-pipe" {
            let mut child = cmd.stderr(Stdio::piped()).spawn().unwrap();
            drop(child.stderr.take());
            child.wait().unwrap()
        } else {
            let full = std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .unwrap();
            cmd.stderr(full).status().unwrap()
        };
        assert_eq!(status.code(), Some(0), "{how}");
        let s = assert_never_lies(&out, how).expect("summary.json written");
        assert_eq!(s["status"], "completed", "{how}");
    }
}

/// Only regular files are read as configs, at most 1 MiB: `/dev/zero` (which never
/// ends), a FIFO with no writer (which would block forever) and a 2 MB file are refused
/// at once with exit 2, naming the file and the problem.
#[test]
fn devices_fifos_and_huge_files_are_refused_with_exit_2() {
    let base = scratch("input-bounded");
    let fifo = base.join("fifo.toml");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let big = base.join("big.toml");
    std::fs::write(&big, vec![b'#'; 2_000_000]).unwrap();
    for (path, problem) in [
        (PathBuf::from("/dev/zero"), "not a regular file"),
        (fifo, "not a regular file"),
        (big, "at most 1048576 bytes"),
    ] {
        let t0 = Instant::now();
        let o = Command::new(servolab_binary())
            .arg("validate")
            .arg(&path)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {stderr}", path.display());
        assert!(stderr.contains(&path.display().to_string()), "{stderr}");
        assert!(stderr.contains(problem), "{stderr}");
        // refused before reading: no 8 GB of /dev/zero, no wait for a FIFO writer
        assert!(t0.elapsed() < Duration::from_secs(30));
    }
}
