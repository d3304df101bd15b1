//! # servolab (the runner library: the composition root)
//!
//! Turns an experiment config into a run on a card and its outputs. It is the one
//! crate that knows the config file format and the output files; the loop itself
//! (`servolab-loop`), the control laws (`servolab-control`), the references
//! (`servolab-reference`) and the cards (`servolab-hal-sim`, `servolab-hal-hm2eth`)
//! know none of it.
//!
//! * [`config`]: the TOML format, loading with file/field/line errors; [`bundled`]: the
//!   configs shipped in the binary.
//! * [`experiment`]: a config built into the parts of a run ([`experiment::Experiment`]:
//!   controller, reference, supervisor limits, loop plan, the simulated plant), every
//!   part through the constructor that holds its rules; [`validate`] is that build.
//!   [`build`] and [`faults`] map config sections onto library types.
//! * [`backend`]: the card backends by name (`[card] backend`, `--card`), and the
//!   simulator's truth probe.
//! * [`identify`]: `servolab identify`, friction identification on the config's card
//!   (`servolab-identify`) and its outputs.
//! * [`run`]: one run end to end ([`experiment::Experiment::run_on`] any card);
//!   [`record`], [`summary`], [`output`], [`metrics`]: what a run writes;
//!   [`run_dir`]: the run folder, locked and written atomically.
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
//!     keep_series: false,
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
pub mod identify;
pub mod metrics;
pub mod output;
pub mod overrides;
pub mod progress;
pub mod record;
pub mod run;
pub mod run_dir;
pub mod stability;
pub mod summary;
pub mod timeseries;
pub mod validate;
