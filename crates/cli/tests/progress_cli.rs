//! Progress and logs of the `servolab` binary: progress bars appear on a terminal (a
//! pseudo-terminal made by util-linux `script`) and never in a pipe; log lines of a
//! sweep name their run; `RUST_LOG=debug` shows the set-up decisions.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::process::{Command, Output};

use faults_support::*;

/// `servolab ARGS` with stdout and stderr piped (not a terminal).
fn piped(args: &[&str], rust_log: Option<&str>) -> Output {
    let mut c = Command::new(servolab_binary());
    c.args(args).env("NO_COLOR", "1").env_remove("RUST_LOG");
    if let Some(l) = rust_log {
        c.env("RUST_LOG", l);
    }
    c.output().expect("spawn servolab")
}

/// `servolab ARGS` on a pseudo-terminal (stdin, stdout and stderr all on it), through
/// `script -qec CMD /dev/null`; what the terminal showed. `None` when `script` is not
/// installed (util-linux).
fn on_terminal(args: &[&str]) -> Option<String> {
    let mut cmd = shell_quote(&servolab_binary().display().to_string());
    for a in args {
        cmd.push(' ');
        cmd.push_str(&shell_quote(a));
    }
    let o = Command::new("script")
        .args(["-qec", &cmd, "/dev/null"])
        .env_remove("RUST_LOG")
        .env("NO_COLOR", "1")
        .output();
    match o {
        Ok(o) => {
            assert!(o.status.success(), "{cmd}: {o:?}");
            Some(String::from_utf8_lossy(&o.stdout).into_owned())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!("skipped: `script` (util-linux) is not installed");
            None
        }
        Err(e) => panic!("script: {e}"),
    }
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// A 120 s (simulated) motor run with nothing written: 12 M ticks, about 2 s of wall time
/// at ~170 ns a tick, well past the display's 500 ms before it shows (a 30 s run, 0.5 s
/// since the 100 kHz tick got faster, ended before its bar appeared).
fn long_run(out: &str) -> Vec<String> {
    [
        "run",
        "motor-pi-10hz",
        "--set",
        "scenario.duration_s=120",
        "--set",
        "output.csv=false",
        "--set",
        "output.plots=false",
        "--out",
        out,
    ]
    .map(String::from)
    .to_vec()
}

/// On a terminal a long run shows its simulated time out of the planned and an ETA; in
/// a pipe the same run writes no progress (no bar, no carriage returns, no escape
/// codes) to stderr.
#[test]
fn run_progress_on_a_terminal_only() {
    let out = scratch("progress-run");
    let args = long_run(out.to_str().unwrap());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    if let Some(screen) = on_terminal(&args) {
        assert!(screen.contains("simulated"), "{screen}");
        assert!(screen.contains("/ 120.0 s"), "{screen}");
        assert!(screen.contains("ETA"), "{screen}");
    }
    let o = piped(&args, None);
    assert_eq!(o.status.code(), Some(0));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !e.contains("simulated") && !e.contains("ETA") && !e.contains('\r') && !e.contains('\x1b'),
        "progress in a pipe: {e:?}"
    );
}

/// A `--realtime` run on a terminal shows a live status line with its overruns so far.
#[test]
fn realtime_status_line_names_overruns() {
    let out = scratch("progress-rt");
    let args = [
        "run",
        "motor-pi-10hz",
        "--realtime",
        "--set",
        "scenario.duration_s=1.2",
        "--set",
        "output.csv=false",
        "--set",
        "output.plots=false",
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(screen) = on_terminal(&args) {
        assert!(screen.contains("realtime: "), "{screen}");
        assert!(screen.contains("overruns so far"), "{screen}");
    }
}

/// A sweep on a terminal counts its runs done out of the total; in a pipe it does
/// not.
#[test]
fn sweep_progress_on_a_terminal_only() {
    let out = scratch("progress-sweep");
    let args = [
        "sweep",
        "motor-pi-10hz",
        "--set",
        "scenario.duration_s=0.6",
        "--set",
        "scenario.seed=1,2,3",
        "--jobs",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(screen) = on_terminal(&args) {
        assert!(screen.contains("runs done"), "{screen}");
        assert!(screen.contains("/3 runs done"), "{screen}");
    }
    let o = piped(&args, None);
    assert_eq!(o.status.code(), Some(0));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("runs done") && !e.contains('\r'), "{e:?}");
}

/// In a sweep running points in parallel, every WARN and ERROR line names the point's
/// run (the `run{run=NAME}` span of the log's formatter), and the faulted point's
/// safe-stop line names that point.
#[test]
fn sweep_log_lines_name_their_run() {
    let out = scratch("logs-sweep");
    let o = piped(
        &[
            "sweep",
            "motor-pi-10hz",
            "--set",
            "scenario.duration_s=0.6",
            "--set",
            "card.sim.plant.motor.disturbance.amplitude_nm=15.0,60.0,70.0",
            "--jobs",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(0));
    let e = String::from_utf8_lossy(&o.stderr);
    let flagged: Vec<&str> = e
        .lines()
        .filter(|l| l.contains(" WARN ") || l.contains(" ERROR "))
        .collect();
    assert!(flagged.len() >= 2, "expected the two faults: {e}");
    for l in &flagged {
        assert!(l.contains("run{run=p"), "a log line without its run: {l}");
    }
    for p in [
        "p1_duration_s-0.6_amplitude_nm-60.0",
        "p2_duration_s-0.6_amplitude_nm-70.0",
    ] {
        assert!(
            flagged
                .iter()
                .any(|l| l.contains(&format!("run{{run={p}}}")) && l.contains("safe stop")),
            "{p}: {e}"
        );
    }
}

/// `RUST_LOG=debug` shows the set-up decisions (derived observer values, backend,
/// scheme, pacing) once; the default filter shows none of them.
#[test]
fn debug_log_shows_the_set_up() {
    let out = scratch("logs-debug");
    let args = [
        "run",
        "motor-pi-proposed-10hz",
        "--set",
        "scenario.duration_s=0.6",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = piped(&args, Some("debug"));
    assert_eq!(o.status.code(), Some(0));
    let e = String::from_utf8_lossy(&o.stderr);
    for needle in [
        "set-up: observer: A_k",
        "set-up: backend sim, scheme pi+proposed",
        "set-up: simulated time",
    ] {
        assert_eq!(e.matches(needle).count(), 1, "{needle}: {e}");
    }
    let o = piped(&args, None);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("set-up"));
}
