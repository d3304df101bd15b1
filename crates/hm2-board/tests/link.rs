//! The link going away, the free-running clock and its watchdog, and the board
//! binary's life cycle.

use std::io::{BufRead, BufReader};
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use servolab_hal::{CardConfig, CardState, Command, Error as _, ErrorKind, MotionCard};
use servolab_hal_hm2eth::lbp16::{Packet, le_u32};
use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
use servolab_hm2_board::{
    BoardConfig, Clock, PlantKind, ServerConfig, SimSetup, WATCHDOG_BASE, spawn,
};

const REPLY_TIMEOUT: Duration = Duration::from_millis(20);
const SETUP_TIMEOUT: Duration = Duration::from_millis(50);
/// Slack for a socket wait rounded up to kernel timer ticks, and a busy machine.
const SLACK: Duration = Duration::from_millis(150);

fn local(port: u16) -> SocketAddrV4 {
    SocketAddrV4::new(Ipv4Addr::LOCALHOST, port)
}

fn lockstep_options(addr: SocketAddrV4) -> Hm2EthOptions {
    let mut o = Hm2EthOptions::new(addr);
    o.pacing = Pacing::LockStep;
    o.max_axes = Some(1);
    o.reply_timeout_ns = Some(REPLY_TIMEOUT.as_nanos() as u64);
    o.setup_timeout_ns = SETUP_TIMEOUT.as_nanos() as u64;
    o
}

fn running(card: &mut Hm2EthCard, period_ns: u64, watchdog_ticks: u32) {
    let cfg = CardConfig::matching(&card.capabilities(), period_ns, watchdog_ticks);
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.start().unwrap();
}

fn ticks(card: &mut Hm2EthCard, n: usize, volts: f64) {
    let mut cmd = Command::zero(1);
    cmd.dac_v[0] = volts;
    for k in 0..n {
        card.write(&cmd).unwrap();
        if let Err(e) = card.wait_tick() {
            panic!("tick {k}: {e}");
        }
    }
}

/// After the board is gone: the next tick fails with `Timeout` or `Communication`
/// (on loopback the kernel may report the closed port) within the reply bound, and
/// `safe_state` still returns, within its own bound, leaving the card Configured.
fn assert_fails_fast_and_safes(card: &mut Hm2EthCard) {
    let t = Instant::now();
    let e = card.wait_tick().unwrap_err();
    let took = t.elapsed();
    assert!(
        matches!(e.kind(), ErrorKind::Timeout | ErrorKind::Communication),
        "{e}"
    );
    assert!(took < REPLY_TIMEOUT + SLACK, "wait_tick took {took:?}: {e}");
    let t = Instant::now();
    let r = card.safe_state();
    let took = t.elapsed();
    assert!(took < SETUP_TIMEOUT + SLACK, "safe_state took {took:?}");
    let e = r.unwrap_err();
    assert!(
        matches!(e.kind(), ErrorKind::Timeout | ErrorKind::Communication),
        "{e}"
    );
    assert_eq!(card.state(), CardState::Configured);
    // And again: safe_state is idempotent even with the link down.
    assert!(card.safe_state().is_err());
    assert_eq!(card.state(), CardState::Configured);
}

/// A board (library, own thread) stopped in the middle of a run.
#[test]
fn board_stopped_mid_run_gives_timeout_or_communication_and_safe_state_returns() {
    let cfg = ServerConfig::new(BoardConfig::new(Clock::LockStep, 1_000_000)).with_bind(local(0));
    let board = spawn(cfg, SimSetup::new(PlantKind::Motor).build().unwrap()).unwrap();
    let mut card = Hm2EthCard::open(lockstep_options(board.addr())).unwrap();
    running(&mut card, 1_000_000, 5);
    ticks(&mut card, 100, 0.2);
    let stopped = board.stop().unwrap();
    assert_eq!(stopped.stats().write_transactions, 100);
    assert_fails_fast_and_safes(&mut card);
    let t = Instant::now();
    drop(card);
    assert!(
        t.elapsed() < SETUP_TIMEOUT + SLACK,
        "drop took {:?}",
        t.elapsed()
    );
}

fn start_binary(args: &[&str]) -> (Child, SocketAddrV4, String) {
    let mut child = Process::new(env!("CARGO_BIN_EXE_servolab-board-sim"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut first)
        .unwrap();
    let addr = first
        .strip_prefix("listening on ")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("unexpected first line {first:?}"));
    (child, addr, first)
}

fn wait_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let end = Instant::now() + within;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            Instant::now() < end,
            "the board sim did not exit within {within:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The board process killed (SIGKILL) in the middle of a run: same bounds.
#[test]
fn board_process_killed_mid_run_gives_timeout_or_communication() {
    let (mut child, addr, line) = start_binary(&[
        "--bind",
        "127.0.0.1:0",
        "--clock",
        "lockstep",
        "--plant",
        "motor",
    ]);
    assert!(
        line.contains("interface lo, MAC 00:00:00:00:00:00"),
        "{line}"
    );
    let mut card = Hm2EthCard::open(lockstep_options(addr)).unwrap();
    running(&mut card, 1_000_000, 5);
    ticks(&mut card, 50, 0.2);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_fails_fast_and_safes(&mut card);
}

/// SIGTERM and SIGINT both stop the board sim cleanly: exit status 0 and its final
/// counters printed, within a second.
#[test]
fn board_binary_exits_cleanly_on_sigterm_and_sigint() {
    for signal in ["-TERM", "-INT"] {
        let (mut child, addr, _) = start_binary(&["--bind", "127.0.0.1:0", "--plant", "arm"]);
        // talk to it first, so the counters have something in them
        let card = Hm2EthCard::open(lockstep_options(addr)).unwrap();
        drop(card);
        let status = Process::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let status = wait_exit(&mut child, Duration::from_secs(2));
        assert!(status.success(), "{signal}: exit status {status:?}");
        let mut rest = String::new();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        while out.read_line(&mut rest).unwrap_or(0) > 0 {}
        assert!(rest.contains("stopped: received"), "{signal}: {rest:?}");
        assert!(rest.contains("rejected 0"), "{signal}: {rest:?}");
    }
}

/// Reads the watchdog status and PWM enable registers with a bare LBP16 datagram.
fn board_status(addr: SocketAddrV4) -> (u32, u32) {
    let sock = UdpSocket::bind(local(0)).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut p = Packet::new();
    p.read_hm2(WATCHDOG_BASE + 0x100, 1).unwrap();
    p.read_hm2(0x4400, 1).unwrap();
    sock.send_to(p.bytes(), addr).unwrap();
    let mut buf = [0u8; 64];
    let n = sock.recv(&mut buf).unwrap();
    assert_eq!(n, 8);
    (le_u32(&buf, 0), le_u32(&buf, 4))
}

/// Free-running clock: while the host ticks and writes (paced by the wall clock),
/// the board's watchdog does not bite; when the host stops, it bites within its
/// timeout ((N + 2) periods): the status register reads bitten, the PWM outputs are
/// dropped to 0 V, and the driver's next tick returns `Watchdog`.
#[test]
fn free_running_watchdog_bites_when_the_host_stops_writing() {
    let cfg = ServerConfig::new(BoardConfig::new(Clock::FreeRunning, 500_000)).with_bind(local(0));
    let board = spawn(cfg, SimSetup::new(PlantKind::Motor).build().unwrap()).unwrap();
    let mut opts = Hm2EthOptions::new(board.addr());
    opts.pacing = Pacing::WallClock;
    opts.max_axes = Some(1);
    let mut card = Hm2EthCard::open(opts).unwrap();
    // 2 ms period, watchdog 20 ticks: the board's own timeout is 44 ms.
    running(&mut card, 2_000_000, 20);
    ticks(&mut card, 100, 0.2);
    let (status, enable) = board_status(board.addr());
    assert_eq!(
        (status & 1, enable & 1),
        (0, 1),
        "no bite while the host writes"
    );
    std::thread::sleep(Duration::from_millis(200));
    let (status, _) = board_status(board.addr());
    assert_eq!(status & 1, 1, "the watchdog bit while the host was silent");
    let e = card.wait_tick().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Watchdog, "{e}");
    assert_eq!(card.state(), CardState::Faulted);
    card.safe_state().unwrap();
    drop(card);
    let stopped = board.stop().unwrap();
    // One bite for the silence; then each safe_state (the explicit one and the one in
    // Drop) makes the watchdog bite on purpose, so the board drops its outputs even
    // if the zero-output datagrams were lost.
    assert_eq!(stopped.stats().watchdog_bites, 3, "{}", stopped.stats());
    assert!(stopped.watchdog_bitten());
    assert_eq!(stopped.output_volts(), [0.0; 6]);
}

/// The board answers LinuxCNC's MAC read (LBP16 0x4983 at 0x0002) on loopback: each of
/// 500 requests gets exactly one answer, the loopback MAC (all zero), six bytes. The
/// round-trip time matters too (hm2_eth's probe allows about 100 us), but a timing
/// bound in a unit test flakes on a loaded machine, so the median is only reported
/// here; the LinuxCNC interop script (`tests/interop/linuxcnc.sh`) is the real check.
#[test]
fn mac_read_is_answered_once_with_the_loopback_mac() {
    let cfg =
        ServerConfig::new(BoardConfig::new(Clock::FreeRunning, 1_000_000)).with_bind(local(0));
    let board = spawn(cfg, SimSetup::new(PlantKind::Arm).build().unwrap()).unwrap();
    let sock = UdpSocket::bind(local(0)).unwrap();
    sock.connect(board.addr()).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let mut rtt = Vec::with_capacity(500);
    let mut buf = [0u8; 16];
    for _ in 0..500 {
        let t = Instant::now();
        sock.send(&[0x83, 0x49, 0x02, 0x00]).unwrap();
        let n = sock.recv(&mut buf).unwrap();
        rtt.push(t.elapsed());
        assert_eq!(&buf[..n], &[0; 6]);
    }
    rtt.sort_unstable();
    let median = rtt[rtt.len() / 2];
    eprintln!("median MAC-read round trip on loopback: {median:?}");
}

/// A lock-step board whose period is not the host's is refused at the first tick
/// (kind `Config`): it would run the plant at the wrong rate.
#[test]
fn lock_step_period_mismatch_is_refused() {
    let cfg = ServerConfig::new(BoardConfig::new(Clock::LockStep, 500_000)).with_bind(local(0));
    let board = spawn(cfg, SimSetup::new(PlantKind::Motor).build().unwrap()).unwrap();
    let mut card = Hm2EthCard::open(lockstep_options(board.addr())).unwrap();
    running(&mut card, 1_000_000, 5);
    card.write(&Command::zero(1)).unwrap();
    let e = card.wait_tick().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Config, "{e}");
    // the same board at its own period is fine
    let cfg = CardConfig::matching(&card.capabilities(), 500_000, 5);
    card.safe_state().unwrap();
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.start().unwrap();
    ticks(&mut card, 10, 0.1);
}
