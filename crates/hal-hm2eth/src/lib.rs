//! # servolab-hal-hm2eth
//!
//! A [`servolab_hal::MotionCard`] driver for Mesa's Ethernet "Anything I/O" boards
//! running HostMot2 firmware: the 7I97 (six ±10 V analog outputs, six encoder inputs)
//! and its relatives (7I92, 7I96S, 7I76E with the right firmware), over the LBP16
//! protocol on UDP port 27181.
//!
//! * [`lbp16`]: the wire format (command words, memory spaces, fixed-size packets).
//! * [`regmap`]: the HostMot2 register map, IDROM, module and pin descriptors, and the
//!   registers of the watchdog, I/O ports, QCOUNT encoders and PWM generators.
//! * [`Hm2EthCard`]: the card. [`Hm2EthCard::open`] probes the board and reports its
//!   [`servolab_hal::Capabilities`]; every servo tick is one write transaction and one
//!   read transaction, with no allocation.
//! * [`Hm2EthOptions`]: what the board cannot tell (encoder resolution, analog range,
//!   pacing), parsed from an address such as `hm2eth://198.51.100.2?pacing=lockstep`.
//!
//! The protocol facts (addresses, layouts, timing) follow LinuxCNC's `hm2_eth` and
//! `hostmot2` drivers; this crate is an independent implementation. See
//! `docs/hm2eth.md` for the register map, what is unsupported, and how to point it at
//! a real board.
//!
//! ```no_run
//! use servolab_hal::{CardConfig, Command, Feedback, MotionCard};
//! use servolab_hal_hm2eth::Hm2EthCard;
//!
//! # fn main() -> Result<(), servolab_hal_hm2eth::Hm2Error> {
//! let mut card = Hm2EthCard::open_address("hm2eth://198.51.100.2?cpr=10000&axes=2")?;
//! let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
//! card.configure(&cfg)?;
//! card.enable()?;
//! card.start()?;
//! let mut fb = Feedback::default();
//! for _ in 0..1000 {
//!     card.wait_tick()?;
//!     card.read(&mut fb)?;
//!     card.write(&Command::zero(2))?;
//! }
//! card.safe_state()?;
//! # Ok(())
//! # }
//! ```

#![deny(missing_docs)]

mod card;
mod error;
pub mod lbp16;
mod link;
mod options;
mod probe;
pub mod regmap;

pub use card::{Hm2EthCard, LOCK_STEP_REPLY_TIMEOUT_NS, LinkStats};
pub use error::Hm2Error;
pub use options::{Hm2EthOptions, Pacing};
pub use probe::{BoardLayout, EncoderRegs, IoPortRegs, MAX_PORTS, PwmRegs, WatchdogRegs};
