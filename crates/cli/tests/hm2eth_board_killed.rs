//! The board dies mid-run: a separate `servolab board-sim` process (free-running) is
//! killed (SIGKILL) or frozen (SIGSTOP) while a run drives it through hm2eth
//! (`pacing=wallclock`). The runner stops safely and its files are complete.
//!
//! In the CLI's package, so that Cargo builds the `servolab` binary these tests run.

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;
#[path = "../../../tests/hm2eth_support/mod.rs"]
mod hm2eth_support;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use faults_support::{Csv, read_summary, scratch, servolab_binary};
use hm2eth_support::*;
use servolab::backend;
use servolab::experiment::Experiment;
use servolab::run::TickSource;
use servolab_hal::{
    Capabilities, CardConfig, CardState, Command as CardCommand, Error as _, ErrorKind, Feedback,
    MotionCard, TickInfo,
};
use servolab_hal_hm2eth::Hm2EthCard;

/// A copy of the bundled circle config written to `dir` (the board process and the CLI
/// read it), with the board's 12-bit DAC, and, because these tests share two cores with
/// the rest of the suite, a missed-tick budget (`supervisor.max_missed_ticks`), a
/// following-error band and a watchdog (`card.watchdog_ticks`) that a busy machine does
/// not exhaust before the board is killed. The loop writes nothing while a tick times
/// out, and each timeout takes its reply bound (2 ms here) plus the pacing, so four of
/// them are also more silent periods than the bundled 5-tick watchdog allows (with it,
/// the driver's watchdog stops a hung-board run first: kind `watchdog`, also safe).
fn config_file(dir: &Path) -> PathBuf {
    let text = servolab::bundled::text("circle-pi-friction-proposed").unwrap();
    let edits = [
        ("\ndac_bits = 16\n", "\ndac_bits = 12\n"),
        ("\nwatchdog_ticks = 5 ", "\nwatchdog_ticks = 200 "),
        (
            "\n[supervisor]\n",
            "\n[supervisor]\nmax_missed_ticks = 150\nmax_missed_ticks_per_s = 500\n",
        ),
        (
            "\nfollowing_error_min_rad = 0.002 ",
            "\nfollowing_error_min_rad = 0.05 ",
        ),
        (
            "\nfollowing_error_max_rad = 0.01\n",
            "\nfollowing_error_max_rad = 0.1\n",
        ),
    ];
    let mut text = text.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?}");
        text = text.replace(from, to);
    }
    let path = dir.join("circle-12bit.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `servolab board-sim CONFIG --clock free` on a free port; returns the process and
/// the address it printed.
fn start_board(bin: &Path, config: &Path) -> (Child, String) {
    let mut child = Command::new(bin)
        .args(["board-sim", config.to_str().unwrap()])
        .args(["--bind", "127.0.0.1:0", "--clock", "free"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn servolab board-sim");
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let address = loop {
        let line = lines
            .next()
            .expect("board-sim printed its address")
            .unwrap();
        if let Some(rest) = line.strip_prefix("host address: ") {
            break rest.to_string();
        }
    };
    // keep draining its stdout so the board never blocks on a full pipe
    std::thread::spawn(move || for _ in lines {});
    (child, address)
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig}");
}

/// The files of a faulted run are complete and agree with each other: `summary.json`
/// has every key; `timeseries.csv` ends with a newline and has one row per tick the
/// summary counts; rows are one period apart or more (missed ticks); the last row is
/// the faulting tick, or the tick before it for a timeout (which logs no row).
fn assert_consistent(out: &Path, kinds: &[&str]) -> serde_json::Value {
    let s = read_summary(out);
    faults_support::assert_summary_complete(&s);
    assert_eq!(s["status"], "faulted", "{s}");
    let kind = s["fault"]["kind"].as_str().unwrap();
    assert!(kinds.contains(&kind), "fault kind {kind}: {s}");
    assert!(s["truth"].is_null());
    let csv = Csv::read(out);
    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    assert_eq!(csv.rows.len() as u64, ticks, "one row per tick");
    let missed = s["loop"]["missed_ticks"].as_u64().unwrap();
    assert!(
        ticks + missed > 200,
        "the run got going before the board died ({ticks} ticks, {missed} missed)"
    );
    let fault_tick = s["fault"]["tick"].as_u64().unwrap();
    assert!(fault_tick < s["loop"]["ticks_planned"].as_u64().unwrap());
    let t = csv.col("time_s");
    let last_s = csv.rows.last().unwrap()[t];
    let period_s = 1e-3;
    let expect_s = if kind == "timeout" {
        (fault_tick - 1) as f64 * period_s
    } else {
        fault_tick as f64 * period_s
    };
    assert!(
        (last_s - expect_s).abs() < 1e-9,
        "last row at {last_s} s, fault at tick {fault_tick} ({kind})"
    );
    for w in csv.rows.windows(2) {
        assert!(w[1][t] > w[0][t]);
    }
    s
}

/// SIGKILL of the board process mid-run: `servolab run --card hm2eth://...` stops with a
/// `communication` fault (on loopback the kernel answers the next datagram with "port
/// unreachable") or a `timeout` fault (where nothing answers at all), exits 3, and its
/// `timeseries.csv` and `summary.json` are complete and consistent.
#[test]
fn the_cli_stops_with_exit_3_when_the_board_is_killed() {
    let bin = servolab_binary();
    let dir = scratch("hm2eth-kill-cli");
    let config = config_file(&dir);
    let (mut board, address) = start_board(&bin, &config);
    let out = dir.join("out");
    let run = Command::new(&bin)
        .args(["run", config.to_str().unwrap(), "--card", &address])
        .args(["--out", out.to_str().unwrap(), "--duration", "5"])
        .env_remove("RUST_LOG")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn servolab run");
    std::thread::sleep(Duration::from_millis(1_000));
    board.kill().unwrap(); // SIGKILL
    let _ = board.wait();
    let started = Instant::now();
    let o = run.wait_with_output().unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "the run stopped promptly"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(3),
        "stdout: {stdout}\nstderr: {stderr}"
    );
    assert!(stdout.contains("faulted"), "{stdout}");
    let s = assert_consistent(&out, &["communication", "timeout"]);
    eprintln!("killed board: {}", s["fault"]);
}

/// What the spy saw of the card.
#[derive(Debug, Default)]
struct Seen {
    /// Error kinds from `wait_tick`, in order.
    tick_errors: Vec<ErrorKind>,
    /// `safe_state` calls: whether each succeeded, and the state after it.
    safe_states: Vec<(bool, CardState)>,
    /// `safe_state` calls that came after the first `wait_tick` error.
    safe_states_after_error: usize,
}

/// An `Hm2EthCard` that records what the loop asks of it.
struct Spy {
    card: Hm2EthCard,
    seen: Arc<Mutex<Seen>>,
}

impl MotionCard for Spy {
    type Error = <Hm2EthCard as MotionCard>::Error;
    fn capabilities(&self) -> Capabilities {
        self.card.capabilities()
    }
    fn state(&self) -> CardState {
        self.card.state()
    }
    fn configure(&mut self, c: &CardConfig) -> Result<(), Self::Error> {
        self.card.configure(c)
    }
    fn enable(&mut self) -> Result<(), Self::Error> {
        self.card.enable()
    }
    fn start(&mut self) -> Result<(), Self::Error> {
        self.card.start()
    }
    fn wait_tick(&mut self) -> Result<TickInfo, Self::Error> {
        let r = self.card.wait_tick();
        if let Err(e) = &r {
            self.seen.lock().unwrap().tick_errors.push(e.kind());
        }
        r
    }
    fn read(&mut self, f: &mut Feedback) -> Result<(), Self::Error> {
        self.card.read(f)
    }
    fn write(&mut self, c: &CardCommand) -> Result<(), Self::Error> {
        self.card.write(c)
    }
    fn disable(&mut self) -> Result<(), Self::Error> {
        self.card.disable()
    }
    fn safe_state(&mut self) -> Result<(), Self::Error> {
        let r = self.card.safe_state();
        let mut seen = self.seen.lock().unwrap();
        let after = !seen.tick_errors.is_empty();
        seen.safe_states.push((r.is_ok(), self.card.state()));
        if after {
            seen.safe_states_after_error += 1;
        }
        r
    }
    fn reset_fault(&mut self) -> Result<(), Self::Error> {
        self.card.reset_fault()
    }
}

/// Runs the 12-bit circle in process through hm2eth (`pacing=wallclock`) on a
/// `servolab board-sim` process, with a spy around the card, and sends the board
/// `signal` 0.8 s into the run (then SIGKILL, to clean up); returns the run's summary
/// and what the spy saw.
fn run_until_the_board_gets(signal_name: &str, tag: &str) -> (serde_json::Value, Seen) {
    let bin = servolab_binary();
    let dir = scratch(tag);
    let config = config_file(&dir);
    let (mut board, address) = start_board(&bin, &config);
    let (cfg, file) = servolab::config::load(&config)
        .map(|c| (c, config.display().to_string()))
        .unwrap();
    let mut cfg = on_hm2eth(&cfg, &address);
    cfg.scenario.duration_s = 5.0;
    let exp = Experiment::from_config(&cfg, &file).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        exp.plan.timeout_retries, 3,
        "the default for a card that is not the simulator"
    );
    let card = backend::open_hm2eth(&exp, &address).unwrap_or_else(|e| panic!("{e}"));
    let seen = Arc::new(Mutex::new(Seen::default()));
    let spy = Spy {
        card,
        seen: Arc::clone(&seen),
    };
    let out = dir.join("out");
    let result = std::thread::scope(|s| {
        let board = &board;
        let h = s.spawn(move || {
            std::thread::sleep(Duration::from_millis(800));
            signal(board, signal_name);
        });
        let r = exp.run_on_with(
            spy,
            None,
            &options(&out, None),
            TickSource::CardWallClock,
            &|| false,
        );
        h.join().unwrap();
        r
    });
    board.kill().unwrap();
    let _ = board.wait();
    let r = result.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.summary.status, "faulted", "{}", r.summary.human());
    let kinds: &[&str] = if signal_name == "-STOP" {
        &["timeout"]
    } else {
        &["communication", "timeout"]
    };
    let s = assert_consistent(&out, kinds);
    let seen = std::mem::take(&mut *seen.lock().unwrap());
    (s, seen)
}

/// The card's safe state was attempted after the card's first error, failed (the board
/// is gone and cannot confirm it), and left the card Configured on the host's side.
fn assert_safe_state_attempted(seen: &Seen) {
    assert!(
        seen.safe_states_after_error >= 1,
        "safe_state attempted: {seen:?}"
    );
    let (ok, state) = *seen.safe_states.last().unwrap();
    assert!(!ok, "a dead board cannot confirm the safe state: {seen:?}");
    assert_eq!(state, CardState::Configured, "{seen:?}");
}

/// A board that hangs (SIGSTOP) mid-run, then is killed: the runner retries the
/// timeouts (3 by default on a non-simulated card), stops with a `timeout` fault at the
/// 4th in a row, then puts the card in its safe state (attempted although the board
/// cannot confirm it: it fails, and the card is Configured locally, its drives off as
/// far as the host is concerned; the board's own watchdog drops its outputs); the files
/// are complete and consistent (the config's watchdog is long enough to see the four
/// timeouts through: see [`config_file`]).
#[test]
fn a_hung_board_times_out_after_the_retries_and_the_card_is_made_safe() {
    let (s, seen) = run_until_the_board_gets("-STOP", "hm2eth-hang");
    let msg = s["fault"]["message"].as_str().unwrap();
    assert!(msg.contains("4 consecutive timeouts"), "{msg}");
    // each retried timeout is counted in the summary, the faulting one included (a
    // loaded host may add an isolated, recovered timeout before the hang: at least 4)
    let timeouts = s["loop"]["timeouts"].as_u64().unwrap();
    assert!(timeouts >= 4, "{}", s["loop"]);
    let n = seen.tick_errors.len();
    assert!(n >= 4, "{seen:?}");
    assert!(
        seen.tick_errors[n - 4..]
            .iter()
            .all(|k| *k == ErrorKind::Timeout),
        "{seen:?}"
    );
    assert_safe_state_attempted(&seen);
}

/// A board killed (SIGKILL) under an in-process run: the run stops at the card's error
/// (`communication` on loopback), the safe state is attempted and fails with the board
/// gone, and the files are complete and consistent.
#[test]
fn a_killed_board_stops_the_run_and_the_card_is_made_safe() {
    let (s, seen) = run_until_the_board_gets("-KILL", "hm2eth-kill-inproc");
    assert!(!seen.tick_errors.is_empty(), "{seen:?}");
    eprintln!(
        "killed board (in process): {} after {:?}",
        s["fault"], seen.tick_errors
    );
    assert_safe_state_attempted(&seen);
}
