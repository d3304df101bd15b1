//! # servolab (runner library)
//!
//! Configs, trajectories, the servo loop through the HAL, metrics and outputs.
#![deny(missing_docs)]
