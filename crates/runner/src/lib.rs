//! # servolab (runner library)
//!
//! Turns an experiment config into numbers and plots: it builds the simulated card (or
//! would open a real one) and the controller, closes the servo loop through the
//! [`servolab_hal::MotionCard`] trait at the configured rate, supervises it, and writes
//! `timeseries.csv`, `summary.json` and SVG plots.
//!
//! * [`config`]: the TOML schema, loading with file/field/line errors;
//!   [`validate`]: range checks and derived quantities (P, sampled-loop margins).
//! * [`reference`](mod@reference): velocity set-point and circle trajectories.
//! * [`controller`]: the schemes (PI, cascade, + friction, + DOB/ESO/proposed observer).
//! * [`servo_loop`]: the tick (`wait_tick -> read -> control -> supervise -> write`),
//!   [`supervisor`]: safety limits, [`pacer`]: wall-clock pacing.
//! * [`record`], [`summary`], [`output`], [`plot`]: what a run writes.
//! * [`run`]: one run end to end (with [`build`] and [`faults`] turning a config into
//!   objects); [`bundled`]: the configs shipped in the binary; [`rt`]: real-time set-up
//!   for `--realtime`.
//! * [`reproduce`]: every paper scenario, the studies beyond it, and the report.
//!
//! ```no_run
//! let (cfg, file) = servolab::bundled::default_config();
//! let opts = servolab::run::RunOptions {
//!     backend: None,
//!     out_dir: "out/example".into(),
//!     realtime: false,
//!     duration_s: Some(1.0),
//!     seed: None,
//!     write_files: true,
//! };
//! let result = servolab::run::run(&cfg, &file, &opts, &|| false).unwrap();
//! println!("{}", result.summary.human());
//! ```
#![deny(missing_docs)]

pub mod backend;
pub mod build;
pub mod bundled;
pub mod config;
pub mod controller;
pub mod experiment;
pub mod faults;
pub mod metrics;
pub mod output;
pub mod plot;
pub mod record;
pub mod reproduce;
pub mod run;
pub mod signal;
pub mod summary;
pub mod validate;
