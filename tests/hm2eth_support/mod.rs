//! Shared helpers for the `hm2eth_*` tests: servolab through the network driver and the
//! simulated Mesa board, against the in-process simulated card.
//!
//! * [`twelve_bit`]: a bundled config with the board's 12-bit DAC (`card.dac_bits = 12`),
//!   so the in-process card model is the one the board hosts.
//! * [`Board`]: the board serving in this process (`servolab_hm2_board::spawn_with_hook`),
//!   hosting the config's own `[card.sim]` plant, with a [`BoardTruth`] fed by the board
//!   after every plant period.
//! * [`BoardTruth`]: a `TruthProbe<Hm2EthCard>`: the hosted plant's true state at the end
//!   of the period the card's last tick reports (lock-step), read as the in-process
//!   `SimTruth` reads it; "unknown" if the board's last period is not that tick's.
#![allow(dead_code)]

use std::net::{Ipv4Addr, SocketAddrV4};
use std::path::Path;
use std::sync::{Arc, Mutex};

use servolab::backend::{self, Backend, SimTruth};
use servolab::config::Config;
use servolab::experiment::{Experiment, SimBackendCard};
use servolab::run::{RunOptions, RunResult, TickSource};
use servolab_hal_hm2eth::Hm2EthCard;
use servolab_hm2_board::{
    BoardConfig, BoardHandle, Clock, HostedSimCard, ServerConfig, StepHook, spawn_with_hook,
};
use servolab_loop::truth::{TrueState, TruthProbe};

/// The bundled config `name`, with its file label.
pub fn bundled(name: &str) -> (Config, String) {
    let cfg = servolab::bundled::load(name)
        .unwrap_or_else(|| panic!("{name} is not bundled"))
        .unwrap_or_else(|e| panic!("{e}"));
    (cfg, servolab::bundled::label(name))
}

/// The bundled config `name` with the board's 12-bit DAC.
pub fn twelve_bit(name: &str) -> (Config, String) {
    let (mut cfg, file) = bundled(name);
    cfg.card.dac_bits = servolab_hm2_board::ANALOG_BITS;
    (cfg, file)
}

/// Every bundled scenario whose name starts with `prefix`.
pub fn scenarios(prefix: &str) -> Vec<&'static str> {
    let v: Vec<&'static str> = servolab::bundled::BUNDLED
        .iter()
        .map(|(name, _)| *name)
        .filter(|n| n.starts_with(prefix))
        .collect();
    assert!(!v.is_empty(), "no bundled {prefix}* scenario");
    v
}

/// The latest true state the board published, and the board time it belongs to.
#[derive(Debug, Default)]
struct Stamped {
    t_ns: u64,
    state: TrueState,
    valid: bool,
}

/// The hosted plant's true state, for the host's `Hm2EthCard` (see the module doc).
#[derive(Debug, Clone)]
pub struct BoardTruth {
    cell: Arc<Mutex<Stamped>>,
}

impl TruthProbe<Hm2EthCard> for BoardTruth {
    fn true_state(&self, card: &Hm2EthCard, out: &mut TrueState) -> bool {
        let Ok(s) = self.cell.lock() else {
            return false;
        };
        // Lock-step: tick k reports `k x period`, the board's k-th period ends then.
        if !s.valid || s.t_ns != card.last_tick().timestamp_ns {
            return false;
        }
        *out = s.state;
        true
    }
}

/// A board serving in this process.
pub struct Board {
    /// The board.
    pub handle: BoardHandle<HostedSimCard>,
    /// Its truth, for the host.
    pub truth: BoardTruth,
}

impl Board {
    /// A board (lock-step or free-running) hosting the `[card.sim]` plant of `cfg`, with
    /// the config's card model (its `dac_bits` must be the board's 12), at the
    /// config's period, on a free port of 127.0.0.1.
    pub fn host(cfg: &Config, file: &str, clock: Clock) -> Board {
        assert_eq!(cfg.card.dac_bits, servolab_hm2_board::ANALOG_BITS);
        let exp = Experiment::from_config(cfg, file).unwrap_or_else(|e| panic!("{e}"));
        let card: HostedSimCard = match exp.sim_card().unwrap_or_else(|e| panic!("{e}")) {
            SimBackendCard::Motor(c) => Box::new(c),
            SimBackendCard::Arm(c) => Box::new(c),
        };
        let cell = Arc::new(Mutex::new(Stamped::default()));
        let sink = Arc::clone(&cell);
        let hook: StepHook<HostedSimCard> = Box::new(move |card, t_ns| {
            let mut state = TrueState::default();
            SimTruth.true_state(card.as_ref(), &mut state);
            if let Ok(mut s) = sink.lock() {
                *s = Stamped {
                    t_ns,
                    state,
                    valid: true,
                };
            }
        });
        let server = ServerConfig::new(BoardConfig::new(clock, exp.plan.card.period_ns))
            .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
        let handle = spawn_with_hook(server, card, Some(hook)).unwrap();
        Board {
            handle,
            truth: BoardTruth { cell },
        }
    }

    /// The host's address of this board, with `pacing` (`lockstep` or `wallclock`).
    pub fn address(&self, pacing: &str) -> String {
        format!(
            "hm2eth://{}?pacing={pacing}&min_period_us=1",
            self.handle.addr()
        )
    }
}

/// Options for a run into `out`, with `backend`.
pub fn options(out: &Path, backend: Option<Backend>) -> RunOptions {
    RunOptions {
        backend,
        ..RunOptions::new(out)
    }
}

/// `cfg` with the hm2eth backend at `address`.
pub fn on_hm2eth(cfg: &Config, address: &str) -> Config {
    let mut cfg = cfg.clone();
    cfg.card.backend = address.parse().unwrap();
    cfg
}

/// Run `cfg` through the hm2eth backend's own open (`backend::open_hm2eth`) against
/// `board` in lock-step, with the board's truth, into `out`.
pub fn run_hm2eth_with_truth(cfg: &Config, file: &str, board: &Board, out: &Path) -> RunResult {
    let address = board.address("lockstep");
    let cfg = on_hm2eth(cfg, &address);
    let exp = Experiment::from_config(&cfg, file).unwrap_or_else(|e| panic!("{e}"));
    let card = backend::open_hm2eth(&exp, &address).unwrap_or_else(|e| panic!("{e}"));
    exp.run_on_with(
        card,
        Some(&board.truth),
        &options(out, None),
        TickSource::Simulated,
        &|| false,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Run `cfg` in-process on the simulated card into `out`.
pub fn run_sim(cfg: &Config, file: &str, out: &Path) -> RunResult {
    servolab::run::run(cfg, file, &options(out, None), &|| false).unwrap_or_else(|e| panic!("{e}"))
}

/// The first line where two CSV files differ, for a message.
pub fn first_difference(a: &str, b: &str) -> String {
    for (k, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  sim:    {x}\n  hm2eth: {y}", k + 1);
        }
    }
    format!(
        "same prefix; {} vs {} lines",
        a.lines().count(),
        b.lines().count()
    )
}
