//! The card backends, chosen by config (`[card] backend`) or on the command line
//! (`--card`): one factory maps a backend to a card and runs the experiment on it.
//!
//! Adding a backend is one crate (the driver, implementing `servolab_hal::MotionCard`)
//! plus one variant of [`Backend`] and one arm in [`run`].

use std::fmt;
use std::str::FromStr;

use servolab_control::AXES;
use servolab_hal_sim::SimCard;
use servolab_loop::truth::{TrueState, TruthProbe};
use servolab_plant::Plant;

use crate::experiment::{Experiment, SimBackendCard};
use crate::run::{RunError, RunOptions, RunResult};

/// A card backend.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Backend {
    /// The simulated EPCIO-style card in this process, hosting the config's plant
    /// (the default).
    #[default]
    Sim,
}

/// The names [`Backend::from_str`] knows.
pub const BACKENDS: &[&str] = &["sim"];

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Backend::Sim => f.write_str("sim"),
        }
    }
}

/// A backend name that is not known.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown card backend `{0}` (known: {known})", known = BACKENDS.join(", "))]
pub struct UnknownBackend(pub String);

impl FromStr for Backend {
    type Err = UnknownBackend;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sim" => Ok(Backend::Sim),
            other => Err(UnknownBackend(other.to_string())),
        }
    }
}

impl TryFrom<String> for Backend {
    type Error = UnknownBackend;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Backend> for String {
    fn from(b: Backend) -> String {
        b.to_string()
    }
}

/// The truth of a simulated card: the hosted plant's true joint state (evaluation
/// only; the controller never sees it).
#[derive(Debug, Clone, Copy, Default)]
pub struct SimTruth;

impl<P: Plant + ?Sized> TruthProbe<SimCard<P>> for SimTruth {
    fn true_state(&self, card: &SimCard<P>, out: &mut TrueState) -> bool {
        let p = card.plant();
        for a in 0..p.axes().min(AXES) {
            out.q_rad[a] = p.joint_position_rad(a);
            out.qd_rad_s[a] = p.joint_velocity_rad_s(a);
            out.friction_nm[a] = p.friction_torque_nm(a);
            out.disturbance_nm[a] = p.disturbance_torque_nm(a);
        }
        true
    }
}

/// Open the experiment's backend and run the experiment on it.
pub fn run(
    exp: Experiment,
    opts: &RunOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<RunResult, RunError> {
    match &exp.cfg.card.backend {
        Backend::Sim => match exp.sim_card()? {
            SimBackendCard::Motor(card) => exp.run_on(card, Some(&SimTruth), opts, interrupted),
            SimBackendCard::Arm(card) => exp.run_on(card, Some(&SimTruth), opts, interrupted),
        },
    }
}
