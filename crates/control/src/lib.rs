//! # servolab-control
//!
//! Discrete-time control laws for servolab, each a typed, validated config and a state
//! struct whose `step` takes measurements in SI units and returns (or writes) its
//! outputs. No I/O, no clock (the sample period comes from the config), no allocation
//! per step, no panic on finite input; non-finite inputs are reported, not propagated.
//!
//! Sign convention shared by every law (see `docs/algorithm.md`): the plant input is
//! `tau = u + tau_ff - c`, with `u` the feedback output, `tau_ff` friction compensation
//! and `c` the disturbance compensation of an observer (`c = d_hat` for the DOB and ESO,
//! `c = u_hat_d + u_rc` for the adaptive open-loop observer).

#![deny(missing_docs)]

pub mod analysis;
pub mod cascade;
pub mod delay;
pub mod dob;
pub mod error;
pub mod eso;
pub mod filter;
pub mod friction;
pub mod lyapunov;
pub mod observer;
pub mod pi;
pub mod scheme;
pub mod servo;

pub use error::ControlError;
pub use servo::{AXES, ControlOutput, Measurement, ServoController, Setpoint};
