//! `servolab board-sim CONFIG`: the simulated Mesa HostMot2 Ethernet board (7I97-like,
//! `servolab-hm2-board`) hosting the plant of a config's `[card.sim]` section, for a
//! host that runs the same config with `--card hm2eth://ADDR`.

use std::net::SocketAddrV4;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use servolab::config::{Config, ConfigError, ConfigErrors};
use servolab::experiment::{Experiment, SimBackendCard};
use servolab_hm2_board::{
    ANALOG_BITS, BoardConfig, BoardServer, Clock, HostedSimCard, ServerConfig,
};

/// How the board's time advances (`--clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockArg {
    /// One plant period per write transaction of the host: deterministic, as fast as the
    /// host drives it (host: `pacing=lockstep`).
    Lockstep,
    /// The plant advances on the wall clock and the board's watchdog bites when the host
    /// stops (host: `pacing=wallclock`).
    Free,
}

/// What `servolab board-sim` was asked to do.
#[derive(Debug)]
pub struct BoardSimArgs {
    /// The config (already loaded) and its file label.
    pub config: (Config, String),
    /// Address to listen on.
    pub bind: SocketAddrV4,
    /// The clock.
    pub clock: ClockArg,
    /// Interface whose MAC to report.
    pub interface: Option<String>,
}

fn config_error(file: &str, field: &str, problem: String) -> ConfigErrors {
    ConfigErrors(vec![ConfigError {
        file: file.to_string(),
        field: field.to_string(),
        problem,
        line_col: None,
    }])
}

/// The card the board hosts: the config's simulated plant and card model, behind the
/// board's 12-bit analog outputs. A `card.dac_bits` other than 12 is adapted (the
/// board cannot output more levels than its 12-bit PWM has) and said so on stderr;
/// a `card.dac_range_v` other than the board's +-10 V is refused.
pub fn hosted_card(cfg: &Config, file: &str) -> Result<(HostedSimCard, u64), ConfigErrors> {
    let mut exp = Experiment::for_run(cfg, file)?;
    let range_v = servolab_hm2_board::Identity::mesa_7i97().analog_range_v;
    let Some(sim) = exp.sim.as_mut() else {
        return Err(config_error(
            file,
            "card.sim",
            "board-sim hosts the plant of the config's [card.sim] section, and this config has none".into(),
        ));
    };
    if sim.card.dac_range_v != range_v {
        return Err(config_error(
            file,
            "card.dac_range_v",
            format!(
                "the board's analog outputs span +-{range_v} V, the config asks for +-{} V",
                sim.card.dac_range_v
            ),
        ));
    }
    if sim.card.dac_bits != ANALOG_BITS {
        err!(
            "note: {file}: card.dac_bits = {}, but the board's analog outputs are {ANALOG_BITS}-bit PWM: the plant is hosted behind a {ANALOG_BITS}-bit DAC (run the host with card.dac_bits = {ANALOG_BITS}; `servolab run` refuses another width against this board)",
            sim.card.dac_bits
        );
        sim.card.dac_bits = ANALOG_BITS;
    }
    let card: HostedSimCard = match exp.sim_card()? {
        SimBackendCard::Motor(c) => Box::new(c),
        SimBackendCard::Arm(c) => Box::new(c),
    };
    Ok((card, exp.plan.card.period_ns))
}

/// Serve until SIGINT/SIGTERM; exit 0 then, 2 for a bad config or an address that
/// cannot be bound.
pub fn run(args: BoardSimArgs) -> ExitCode {
    let (cfg, file) = &args.config;
    let (card, period_ns) = match hosted_card(cfg, file) {
        Ok(x) => x,
        Err(e) => return crate::report_config_errors(&e),
    };
    let clock = match args.clock {
        ClockArg::Lockstep => Clock::LockStep,
        ClockArg::Free => Clock::FreeRunning,
    };
    let mut server_cfg = ServerConfig::new(BoardConfig::new(clock, period_ns)).with_bind(args.bind);
    server_cfg.interface = args.interface.clone();
    let mut server = match BoardServer::bind(server_cfg, card) {
        Ok(s) => s,
        Err(e) => {
            err!("error: board-sim: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        err!("error: board-sim: cannot install the SIGINT/SIGTERM handler: {e}");
        return ExitCode::from(2);
    }
    let caps = servolab_hal::MotionCard::capabilities(server.board().card());
    let mac = server.board().config().mac;
    out!(
        "listening on {} ({} {:?}, {} axes, {} counts/rev, period {} ns, {:?} clock, interface {}, MAC {:02x}:{:02x}:{:02x}:{:02x}:{:02x}:{:02x})",
        server.local_addr(),
        file,
        cfg.scenario.name,
        caps.axes,
        cfg.card.counts_per_rev,
        period_ns,
        clock,
        server.interface().unwrap_or("per peer"),
        mac[0],
        mac[1],
        mac[2],
        mac[3],
        mac[4],
        mac[5]
    );
    out!(
        "host address: hm2eth://{}?pacing={}",
        server.local_addr(),
        match args.clock {
            ClockArg::Lockstep => "lockstep",
            ClockArg::Free => "wallclock",
        }
    );
    server.run(&stop);
    let board = server.into_board();
    out!("stopped: {}", board.stats());
    ExitCode::SUCCESS
}
