//! `servolab-board-sim`: a simulated Mesa HostMot2 Ethernet board (7I97-like) on UDP,
//! hosting the servolab simulated motor or two-link arm.
//!
//! Prints one `listening on ADDR ...` line when the socket is bound, serves until
//! SIGINT/SIGTERM (or `--duration-s`), then prints its counters and exits with 0.

use std::io::Write as _;
use std::net::SocketAddrV4;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use servolab_hal_hm2eth::lbp16::{Command, le_u16};
use servolab_hm2_board::{
    BoardConfig, BoardEvent, BoardServer, Clock, Handled, PlantKind, ServerConfig, SimSetup,
};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ClockArg {
    /// One plant period per write transaction (deterministic).
    Lockstep,
    /// The plant advances on the wall clock; the watchdog bites when the host stops.
    Free,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PlantArg {
    /// The paper's motor (one axis).
    Motor,
    /// The paper's two-link arm (two axes), LuGre friction.
    Arm,
}

/// A simulated Mesa HostMot2 Ethernet board serving LBP16 on UDP.
#[derive(Debug, Parser)]
#[command(name = "servolab-board-sim", version)]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:27181")]
    bind: SocketAddrV4,
    /// Clock mode.
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Plant behind the encoders and analog outputs.
    #[arg(long, value_enum, default_value = "arm")]
    plant: PlantArg,
    /// Plant period, microseconds.
    #[arg(long, default_value_t = 1000)]
    period_us: u64,
    /// Encoder counts per motor revolution.
    #[arg(long, default_value_t = 10_000)]
    cpr: u32,
    /// Drive gains, N m/V (one, or one per axis, comma separated).
    #[arg(long, value_delimiter = ',')]
    torque_constant: Option<Vec<f64>>,
    /// Interface whose MAC to report (default: the one carrying the bind address).
    #[arg(long)]
    interface: Option<String>,
    /// Stop after this many seconds.
    #[arg(long)]
    duration_s: Option<f64>,
    /// Log peers, watchdog bites and rejected datagrams to stderr.
    #[arg(long)]
    verbose: bool,
    /// Also log every datagram's commands.
    #[arg(long)]
    trace: bool,
}

fn describe(bytes: &[u8]) -> String {
    let mut out = String::new();
    let mut pos = 0;
    while pos + 4 <= bytes.len() {
        let c = Command::decode(le_u16(bytes, pos));
        let addr = le_u16(bytes, pos + 2);
        let w = c.width.bytes();
        out.push_str(&format!(
            " {}{:?}@{addr:#06x}x{}",
            if c.write { "W" } else { "R" },
            c.space,
            c.count
        ));
        pos += 4;
        if c.write {
            let n = c.data_bytes().min(bytes.len() - pos);
            if w == 4 && n >= 4 {
                out.push_str(&format!(
                    "={:#010x}",
                    u32::from_le_bytes([
                        bytes[pos],
                        bytes[pos + 1],
                        bytes[pos + 2],
                        bytes[pos + 3]
                    ])
                ));
            } else if w == 2 && n >= 2 {
                out.push_str(&format!("={:#06x}", le_u16(bytes, pos)));
            }
            pos += n;
        }
    }
    out
}

fn main() -> ExitCode {
    let args = Args::parse();
    let clock = match args.clock {
        ClockArg::Lockstep => Clock::LockStep,
        ClockArg::Free => Clock::FreeRunning,
    };
    let mut setup = SimSetup::new(match args.plant {
        PlantArg::Motor => PlantKind::Motor,
        PlantArg::Arm => PlantKind::Arm,
    });
    setup.counts_per_rev = args.cpr;
    if let Some(kt) = &args.torque_constant {
        setup.torque_constant_nm_per_v = kt.clone();
    }
    if args.period_us == 0 {
        eprintln!("servolab-board-sim: --period-us must be at least 1");
        return ExitCode::from(2);
    }
    let card = match setup.build() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("servolab-board-sim: {e}");
            return ExitCode::from(2);
        }
    };
    let mut cfg =
        ServerConfig::new(BoardConfig::new(clock, args.period_us * 1_000)).with_bind(args.bind);
    cfg.interface = args.interface.clone();
    let mut server = match BoardServer::bind(cfg, card) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("servolab-board-sim: {e}");
            return ExitCode::from(1);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        eprintln!("servolab-board-sim: cannot install the signal handler: {e}");
        return ExitCode::from(1);
    }
    let mac = server.board().config().mac;
    println!(
        "listening on {} ({:?} clock, {:?} plant, period {} us, interface {}, MAC {:02x}:{:02x}:{:02x}:{:02x}:{:02x}:{:02x})",
        server.local_addr(),
        clock,
        setup.plant,
        args.period_us,
        server.interface().unwrap_or("per peer"),
        mac[0],
        mac[1],
        mac[2],
        mac[3],
        mac[4],
        mac[5]
    );
    let _ = std::io::stdout().flush();

    if let Some(d) = args.duration_s.filter(|d| d.is_finite() && *d > 0.0) {
        let flag = Arc::clone(&stop);
        let end = Instant::now() + Duration::from_secs_f64(d.min(1e6));
        std::thread::spawn(move || {
            while Instant::now() < end && !flag.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(10));
            }
            flag.store(true, Ordering::Relaxed);
        });
    }

    let verbose = args.verbose || args.trace;
    let trace = args.trace;
    let started = Instant::now();
    let mut log = |e: BoardEvent<'_>| {
        if !verbose {
            return;
        }
        let t = started.elapsed().as_secs_f64();
        match e {
            BoardEvent::Datagram {
                peer,
                bytes,
                handled,
            } => match handled {
                Handled::Rejected(r) => eprintln!(
                    "[{t:10.6}] {peer}: rejected ({r}), {} bytes:{}",
                    bytes.len(),
                    describe(bytes)
                ),
                _ if trace => eprintln!("[{t:10.6}] {peer}: {:?}:{}", handled, describe(bytes)),
                _ => {}
            },
            BoardEvent::WatchdogBite { time_ns, pet_ns } => {
                let epoch = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64());
                eprintln!(
                    "[{t:10.6}] watchdog bit at board time {:.6} s (epoch {epoch:.6}), {:.3} ms after the last pet",
                    time_ns as f64 * 1e-9,
                    time_ns.saturating_sub(pet_ns) as f64 * 1e-6
                )
            }
            BoardEvent::Peer {
                peer,
                interface,
                mac,
            } => eprintln!(
                "[{t:10.6}] peer {}: interface {}, MAC {:02x}:{:02x}:{:02x}:{:02x}:{:02x}:{:02x}",
                peer.ip(),
                interface.unwrap_or("?"),
                mac[0],
                mac[1],
                mac[2],
                mac[3],
                mac[4],
                mac[5]
            ),
        }
    };
    server.run_with(&stop, &mut log);
    let board = server.into_board();
    println!("stopped: {}", board.stats());
    if board.stats().watchdog_bites > 0 {
        println!("watchdog bites: {}", board.stats().watchdog_bites);
    }
    ExitCode::SUCCESS
}
