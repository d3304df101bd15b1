//! # servolab-hal-sim
//!
//! A simulated EPCIO-style PC motion card: a [`servolab_plant::Plant`] inside, and
//! around it what a controller would meet on the real rig, behind the same
//! [`servolab_hal::MotionCard`] trait a real card driver implements:
//!
//! * incremental encoders on the motor shafts, `floor(angle * counts_per_rev / 2 pi)`
//!   counts (default 10000 per motor revolution: 2500 lines x 4), in counters that wrap
//!   modulo `2^encoder_counter_bits`;
//! * a DAC per axis ([`servolab_hal::DacSpec`], default 16 bits over +-10 V) into
//!   amplifiers in torque mode (a torque constant per axis, N m/V), saturating at the
//!   rails, with zero-order hold over each servo period and an optional transport delay;
//! * a servo timer that `wait_tick` "waits" on by advancing the plant one period;
//! * a watchdog, amplifier-fault inputs and encoder line-break detection;
//! * typed, seeded fault injection ([`FaultPlan`]): encoder glitches, noise, a stuck
//!   counter, a lost encoder, missed ticks, added latency, an amplifier fault.
//!
//! Everything is deterministic: the same plant, config and seed give bit-identical
//! counts. Nothing allocates after [`SimCard::new`].
//!
//! The true plant state is available through [`SimCard::plant`] and
//! [`SimCard::applied_motor_torque_nm`]: a sim-only path for evaluation, outside the
//! trait, that a controller must never use.
//!
//! ## Example
//! ```
//! use servolab_hal::{CardConfig, Command, EncoderUnwrapper, Feedback, MotionCard};
//! use servolab_hal_sim::{SimCard, SimCardConfig};
//! use servolab_plant::{Disturbance, Motor, MotorParams, Plant};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let motor = Motor::new(MotorParams::paper(), Disturbance::None, 1)?;
//! let mut card = SimCard::new(motor, SimCardConfig::default())?;
//!
//! // 10 kHz loop, 5-tick watchdog; the config must match the card's capabilities.
//! let cfg = CardConfig::matching(&card.capabilities(), 100_000, 5);
//! card.configure(&cfg)?;
//! card.enable()?;
//! card.start()?;
//!
//! let mut fb = Feedback::default();
//! let mut unwrap = EncoderUnwrapper::new(card.capabilities().encoder_counter_bits);
//! let mut cmd = Command::zero(1);
//! cmd.dac_v[0] = 0.5; // 0.5 V x 1 N m/V = 0.5 N m on the motor shaft
//! for _ in 0..1000 {
//!     card.write(&cmd)?;
//!     card.wait_tick()?;
//!     card.read(&mut fb)?;
//! }
//! let counts = unwrap.update(fb.raw_counts[0]);
//! card.safe_state()?;
//!
//! // Evaluation only: the encoder is the floor of the true motor angle in counts.
//! let angle_rad = card.plant().motor_angle_rad(0);
//! assert_eq!(counts, (angle_rad * 10_000.0 / std::f64::consts::TAU).floor() as i64);
//! assert!(counts > 0);
//! # Ok(())
//! # }
//! ```
//!
//! See `docs/drivers.md` for the card contract this crate is the worked example of.

#![deny(missing_docs)]

mod card;
mod config;
mod error;
mod noise;

pub use card::{MAX_PERIOD_NS, MAX_WATCHDOG_TICKS, MIN_PERIOD_NS, SimCard};
pub use config::{
    AddedLatency, AmplifierFaultAt, EncoderGlitch, EncoderLoss, EncoderNoise, FaultPlan,
    GlitchMode, MAX_DELAY_TICKS, MAX_MISSED_TICKS, MissedTicks, SimCardConfig, StuckEncoder,
};
pub use error::SimError;
