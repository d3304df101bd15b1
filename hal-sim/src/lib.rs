//! # servolab-hal-sim
//!
//! A simulated EPCIO-style motion card (under construction).
#![deny(missing_docs)]
