//! # servolab-hm2-board
//!
//! A simulated Mesa HostMot2 Ethernet board that a HostMot2 client (the servolab
//! driver `servolab-hal-hm2eth`, or LinuxCNC's own `hm2_eth`) can talk to over LBP16
//! on UDP, with the servolab simulated plant behind its encoder inputs and analog
//! outputs.
//!
//! * [`Identity`]: a 7I97-like board: its name, IDROM, a watchdog, three I/O ports,
//!   six QCOUNT encoders and six PWM generators driving ±10 V analog outputs.
//! * [`Board`]: the register file and the LBP16 interpreter. It hosts any
//!   [`servolab_hal::MotionCard`] (normally a `servolab_hal_sim::SimCard`: motor or
//!   two-link arm, LuGre friction, quantisation) and drives it through the trait: each
//!   plant period it writes the analog voltages the PWM registers encode, calls
//!   `wait_tick`, and puts the counters into the encoder registers. Two clocks
//!   ([`Clock`]): lock-step (one period per write transaction, deterministic) and
//!   free-running (the wall clock; the watchdog bites when the host stops).
//!   Malformed, truncated and out-of-range datagrams are rejected whole and counted
//!   ([`BoardStats`], [`Reject`]).
//! * [`BoardServer`] / [`spawn`]: the board on a UDP socket (default 127.0.0.1:27181),
//!   reporting the real MAC of the interface it listens on. A [`BoardProbe`] shows its
//!   outputs and withholds or truncates replies on request; [`BoardFaultHooks`] makes
//!   that the conformance kit's `FaultHooks`, so its timeout, communication-error and
//!   drop checks run against the board.
//! * The `servolab-board-sim` binary: the same from the command line (the paper's
//!   motor or arm). `servolab board-sim CONFIG` (the `servolab` CLI) hosts the plant of
//!   an experiment config instead.
//!
//! ```
//! use servolab_hal::{CardConfig, Command, MotionCard};
//! use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
//! use servolab_hm2_board::{BoardConfig, Clock, PlantKind, ServerConfig, SimSetup, spawn};
//! use std::net::{Ipv4Addr, SocketAddrV4};
//!
//! let card = SimSetup::new(PlantKind::Motor).build().unwrap();
//! let cfg = ServerConfig::new(BoardConfig::new(Clock::LockStep, 1_000_000))
//!     .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
//! let board = spawn(cfg, card).unwrap();
//!
//! let mut opts = Hm2EthOptions::new(board.addr());
//! opts.pacing = Pacing::LockStep;
//! opts.max_axes = Some(1);
//! let mut hm2 = Hm2EthCard::open(opts).unwrap();
//! hm2.configure(&CardConfig::matching(&hm2.capabilities(), 1_000_000, 5)).unwrap();
//! hm2.enable().unwrap();
//! hm2.start().unwrap();
//! let mut cmd = Command::zero(1);
//! cmd.dac_v[0] = 0.5;
//! for _ in 0..10 {
//!     hm2.write(&cmd).unwrap();
//!     hm2.wait_tick().unwrap();
//! }
//! hm2.safe_state().unwrap();
//! drop(hm2);
//! let board = board.stop().unwrap();
//! assert_eq!(board.stats().write_transactions, 10);
//! ```

#![deny(missing_docs)]

mod board;
mod hooks;
mod identity;
pub mod netif;
mod server;
mod stats;

pub use board::{Board, BoardConfig, BoardError, Clock, Handled, StepHook};
pub use hooks::BoardFaultHooks;
pub use identity::{
    CHANNELS, ENCODER_BASE, IDROM_OFFSET, IOPORT_BASE, Identity, PINS, PORT_WIDTH, PORTS,
    PWMGEN_BASE, WATCHDOG_BASE, encoder_pin, pwm_enable_pin, pwm_out_pin,
};
pub use server::{
    BoardEvent, BoardHandle, BoardProbe, BoardServer, IDLE_POLL, MAX_CATCH_UP_STEPS, ServerConfig,
    spawn, spawn_with_hook,
};
pub use stats::{BoardStats, Reject};

use servolab_hal_sim::{SimCard, SimCardConfig};
use servolab_plant::{ArmParams, Disturbance, Motor, MotorParams, Plant, TwoLinkArm};

/// The DAC resolution the hosted card should have: the board's analog outputs are
/// 12-bit PWM (the widest the PWM generator has), and a 12-bit card DAC takes every
/// PWM level exactly.
pub const ANALOG_BITS: u8 = 12;

/// A simulated card with a plant chosen at run time, as the board hosts it.
pub type HostedSimCard = Box<SimCard<dyn Plant + Send>>;

/// Which plant the board hosts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantKind {
    /// The paper's motor (one axis).
    Motor,
    /// The paper's two-link arm (two axes) with LuGre friction.
    Arm,
}

/// A hosted simulated card, described by the few parameters a command line sets.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSetup {
    /// The plant.
    pub plant: PlantKind,
    /// Encoder counts per motor revolution (default 10000).
    pub counts_per_rev: u32,
    /// Drive gains in torque mode, N m/V, one or one per axis (default: motor 1.0,
    /// arm 0.38 and 0.19, as the bundled configs).
    pub torque_constant_nm_per_v: Vec<f64>,
    /// Seed of the card's random processes.
    pub seed: u64,
}

impl SimSetup {
    /// Defaults for `plant`.
    pub fn new(plant: PlantKind) -> Self {
        SimSetup {
            plant,
            counts_per_rev: 10_000,
            torque_constant_nm_per_v: match plant {
                PlantKind::Motor => vec![1.0],
                PlantKind::Arm => vec![0.38, 0.19],
            },
            seed: 0,
        }
    }

    /// The simulated card's configuration: 32-bit counters, a 12-bit DAC over ±10 V
    /// ([`ANALOG_BITS`]), no faults.
    pub fn card_config(&self) -> SimCardConfig {
        SimCardConfig {
            counts_per_rev: self.counts_per_rev,
            encoder_counter_bits: 32,
            dac_bits: ANALOG_BITS,
            dac_range_v: 10.0,
            torque_constant_nm_per_v: self.torque_constant_nm_per_v.clone(),
            seed: self.seed,
            ..SimCardConfig::default()
        }
    }

    /// Builds the card.
    pub fn build(&self) -> Result<HostedSimCard, BoardError> {
        let bad = |e: &dyn std::fmt::Display| BoardError::Card {
            step: "build",
            message: e.to_string(),
        };
        let config = self.card_config();
        Ok(match self.plant {
            PlantKind::Motor => {
                let motor = Motor::new(
                    MotorParams::paper(),
                    Disturbance::None,
                    Motor::DEFAULT_SUBSTEPS,
                )
                .map_err(|e| bad(&e))?;
                Box::new(SimCard::new(motor, config).map_err(|e| bad(&e))?)
            }
            PlantKind::Arm => {
                let arm = TwoLinkArm::new(
                    ArmParams::paper(),
                    [Disturbance::None; 2],
                    TwoLinkArm::DEFAULT_SUBSTEPS,
                )
                .map_err(|e| bad(&e))?;
                Box::new(SimCard::new(arm, config).map_err(|e| bad(&e))?)
            }
        })
    }
}
