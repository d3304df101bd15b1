//! The controllers the runner closes the loop with. The trait and the schemes live in
//! `servolab-control` ([`servolab_control::scheme`]); this module re-exports the
//! controller-facing types the loop uses.

pub use servolab_control::scheme::Scheme;
pub use servolab_control::servo::{AXES, ControlOutput, Measurement, ServoController, Setpoint};
