//! The card backends, chosen by config (`[card] backend`) or on the command line
//! (`--card`): one factory maps a backend to a card and runs the experiment on it.
//!
//! Adding a backend is one crate (the driver, implementing `servolab_hal::MotionCard`)
//! plus one variant of [`Backend`] and one arm in [`run`].

use std::fmt;
use std::str::FromStr;

use servolab_control::AXES;
use servolab_hal::MAX_AXES;
use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
use servolab_hal_sim::SimCard;
use servolab_loop::truth::{TrueState, TruthProbe};
use servolab_plant::Plant;

use crate::config::{ConfigError, ConfigErrors};
use crate::experiment::{Experiment, SimBackendCard};
use crate::run::{RunError, RunOptions, RunResult, TickSource};

/// A card backend.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Backend {
    /// The simulated EPCIO-style card in this process, hosting the config's plant
    /// (the default).
    #[default]
    Sim,
    /// A Mesa HostMot2 Ethernet board (a 7I97, or `servolab board-sim`) at this address:
    /// `hm2eth://HOST[:PORT][?KEY=VALUE&...]`, the options of
    /// [`Hm2EthOptions::parse`] (checked when the backend is parsed).
    Hm2Eth(String),
}

/// The backends [`Backend::from_str`] knows, as they are written.
pub const BACKENDS: &[&str] = &["sim", "hm2eth://HOST[:PORT][?KEY=VALUE&...]"];

impl Backend {
    /// True for the in-process simulated card.
    pub fn is_sim(&self) -> bool {
        matches!(self, Backend::Sim)
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Backend::Sim => f.write_str("sim"),
            Backend::Hm2Eth(address) => f.write_str(address),
        }
    }
}

/// A backend string that names no backend, or a backend with a bad address.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BackendError {
    /// Not a known backend.
    #[error("unknown card backend `{0}` (known: {known})", known = BACKENDS.join(", "))]
    Unknown(String),
    /// A known backend whose address or options are wrong.
    #[error("card backend `{address}`: {problem}")]
    Address {
        /// The string given.
        address: String,
        /// What is wrong with it.
        problem: String,
    },
}

/// The scheme of the hm2eth backend's addresses.
const HM2ETH_SCHEME: &str = "hm2eth://";

impl FromStr for Backend {
    type Err = BackendError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "sim" {
            return Ok(Backend::Sim);
        }
        if s == "hm2eth" || s == "hm2eth:" {
            return Err(BackendError::Address {
                address: s.to_string(),
                problem: "the hm2eth backend needs the board's address: hm2eth://HOST[:PORT][?KEY=VALUE&...] (e.g. hm2eth://192.168.1.121?cpr=10000)".into(),
            });
        }
        if s.starts_with(HM2ETH_SCHEME) {
            return match Hm2EthOptions::parse(s) {
                Ok(_) => Ok(Backend::Hm2Eth(s.to_string())),
                Err(e) => Err(BackendError::Address {
                    address: s.to_string(),
                    problem: e.to_string(),
                }),
            };
        }
        Err(BackendError::Unknown(s.to_string()))
    }
}

impl TryFrom<String> for Backend {
    type Error = BackendError;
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

/// [`SimTruth`] without the forces: the true joint state only, friction and
/// disturbance not evaluated (written as 0, finite, so that the recorder's divergence
/// check, which scans every column, passes). The evaluation needs the joint state
/// alone; the true forces (a LuGre evaluation and the disturbance per axis and tick)
/// reach only the recorded columns (CSV, plot series), so a run that records nothing
/// skips them.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimTruthState;

impl<P: Plant + ?Sized> TruthProbe<SimCard<P>> for SimTruthState {
    fn true_state(&self, card: &SimCard<P>, out: &mut TrueState) -> bool {
        let p = card.plant();
        for a in 0..p.axes().min(AXES) {
            out.q_rad[a] = p.joint_position_rad(a);
            out.qd_rad_s[a] = p.joint_velocity_rad_s(a);
            out.friction_nm[a] = 0.0;
            out.disturbance_nm[a] = 0.0;
        }
        true
    }
}

/// Whether an hm2eth address sets option `key` itself.
fn address_sets(address: &str, key: &str) -> bool {
    address
        .split_once('?')
        .is_some_and(|(_, q)| q.split('&').any(|kv| kv.split('=').next() == Some(key)))
}

/// The hm2eth driver's options for `address` as `exp` needs them: the address's own
/// options, with the encoder resolution of the config (`card.counts_per_rev`) unless
/// the address sets `cpr`, and no more axes than the experiment drives unless it sets
/// `axes`.
pub fn hm2eth_options(exp: &Experiment, address: &str) -> Result<Hm2EthOptions, ConfigErrors> {
    let mut opts = Hm2EthOptions::parse(address).map_err(|e| backend_error(exp, e.to_string()))?;
    if !address_sets(address, "cpr") {
        opts.counts_per_rev = [exp.cfg.card.counts_per_rev; MAX_AXES];
    }
    if !address_sets(address, "axes") {
        opts.max_axes = Some(exp.kind.axes());
    }
    Ok(opts)
}

/// Open the Mesa HostMot2 Ethernet board at `address` for `exp` (see
/// [`hm2eth_options`]). A board that does not answer or is not a usable HostMot2
/// board is an error of `card.backend`: nothing has run.
pub fn open_hm2eth(exp: &Experiment, address: &str) -> Result<Hm2EthCard, ConfigErrors> {
    let opts = hm2eth_options(exp, address)?;
    Hm2EthCard::open(opts).map_err(|e| backend_error(exp, format!("cannot open the board: {e}")))
}

fn backend_error(exp: &Experiment, problem: String) -> ConfigErrors {
    ConfigErrors(vec![ConfigError {
        file: exp.file.clone(),
        field: "card.backend".into(),
        problem: format!("{}: {problem}", exp.cfg.card.backend),
        line_col: None,
    }])
}

/// Open the experiment's backend and run the experiment on it.
pub fn run(
    exp: Experiment,
    opts: &RunOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<RunResult, RunError> {
    match &exp.cfg.card.backend {
        Backend::Sim => {
            // The true forces go to the recorded columns only (CSV, plot series).
            let records = opts.write_files && (exp.cfg.output.csv || exp.cfg.output.plots);
            match (exp.sim_card()?, records) {
                (SimBackendCard::Motor(card), true) => {
                    exp.run_on(card, Some(&SimTruth), opts, interrupted)
                }
                (SimBackendCard::Arm(card), true) => {
                    exp.run_on(card, Some(&SimTruth), opts, interrupted)
                }
                (SimBackendCard::Motor(card), false) => {
                    exp.run_on(card, Some(&SimTruthState), opts, interrupted)
                }
                (SimBackendCard::Arm(card), false) => {
                    exp.run_on(card, Some(&SimTruthState), opts, interrupted)
                }
            }
        }
        Backend::Hm2Eth(address) => {
            let card = open_hm2eth(&exp, address)?;
            // A real board knows nothing beyond its encoders: no truth.
            let source = match card.options().pacing {
                Pacing::LockStep => TickSource::Simulated,
                Pacing::WallClock => TickSource::CardWallClock,
            };
            exp.run_on_with(card, None, opts, source, interrupted)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `sim` and hm2eth addresses parse and print back as written; an hm2eth backend
    /// without an address, with a bad option, or an unknown name is refused saying why.
    #[test]
    fn backend_strings() {
        assert_eq!("sim".parse::<Backend>(), Ok(Backend::Sim));
        let a = "hm2eth://198.51.100.2:27181?pacing=lockstep&cpr=10000";
        let b: Backend = a.parse().unwrap();
        assert_eq!(b, Backend::Hm2Eth(a.into()));
        assert_eq!(b.to_string(), a);
        assert!(!b.is_sim());
        let e = "hm2eth".parse::<Backend>().unwrap_err();
        assert!(e.to_string().contains("needs the board's address"), "{e}");
        let e = "hm2eth://198.51.100.2?colour=blue"
            .parse::<Backend>()
            .unwrap_err();
        assert!(e.to_string().contains("unknown option"), "{e}");
        let e = "epcio".parse::<Backend>().unwrap_err();
        assert!(matches!(e, BackendError::Unknown(_)), "{e}");
    }

    /// Only options the address itself names count as set: `cpr` in `?cpr=..`, not in
    /// a host name or another option's value.
    #[test]
    fn address_options_set_by_the_address() {
        assert!(address_sets("hm2eth://1.2.3.4?cpr=4096", "cpr"));
        assert!(address_sets(
            "hm2eth://1.2.3.4?pacing=lockstep&cpr=4096",
            "cpr"
        ));
        assert!(!address_sets("hm2eth://1.2.3.4?pacing=lockstep", "cpr"));
        assert!(!address_sets("hm2eth://1.2.3.4", "cpr"));
        assert!(!address_sets("hm2eth://1.2.3.4?axes=2", "ax"));
    }
}
