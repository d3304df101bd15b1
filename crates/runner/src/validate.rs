//! `servolab validate`: a config is valid when every part of its run builds
//! ([`Experiment::from_config`] builds them, through the constructors that hold the
//! rules, and collects every error); what it derives on the way is printed.

use crate::config::{Config, ConfigErrors};
pub use crate::experiment::Derived;
use crate::experiment::Experiment;

/// Validate a parsed config; `file` names it in errors.
pub fn validate(cfg: &Config, file: &str) -> Result<Derived, ConfigErrors> {
    Experiment::from_config(cfg, file).map(|e| e.derived)
}
