//! The simulated card's error type.

use servolab_hal::{CardState, ErrorKind, Refusal, RefusalKind};

/// Everything the simulated card can refuse or report. Generic code asks
/// [`servolab_hal::Error::kind`]; [`SimError::tick`] and [`SimError::axis`] give the
/// details a fault report wants. `Copy`, so a latched fault is returned again by every
/// later `wait_tick` without allocating.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SimError {
    /// A [`crate::SimCardConfig`] field is out of range (kind `Config`).
    #[error("invalid sim card config: `{field}` {reason}")]
    InvalidConfig {
        /// The offending field, as spelt in the config.
        field: &'static str,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// `configure` got a [`servolab_hal::CardConfig`] that does not fit the card's
    /// capabilities (kind `Config`).
    #[error("configure refused: `{field}` does not fit the card's capabilities")]
    CapabilityMismatch {
        /// The `CardConfig` field that does not fit.
        field: &'static str,
    },
    /// A lifecycle call in a state that does not allow it (kind `InvalidState`).
    #[error("`{operation}` is not allowed in state {state:?}")]
    InvalidState {
        /// The refused call.
        operation: &'static str,
        /// The card's state at the call.
        state: CardState,
    },
    /// `write` while the outputs are not enabled; nothing was latched (kind `NotEnabled`).
    #[error("write refused: outputs are not enabled (state {state:?})")]
    NotEnabled {
        /// The card's state at the call.
        state: CardState,
    },
    /// `write` with an axis count other than the configured one (kind `InvalidCommand`).
    #[error("write refused: command has {got} axes, the card is configured for {expected}")]
    AxisCount {
        /// Configured axes.
        expected: usize,
        /// Axes in the command.
        got: usize,
    },
    /// `write` with a non-finite voltage (kind `InvalidCommand`).
    #[error("write refused: non-finite DAC voltage on axis {number}", number = .axis + 1)]
    NonFiniteCommand {
        /// First offending axis.
        axis: usize,
    },
    /// The watchdog expired: outputs zeroed, fault latched (kind `Watchdog`).
    #[error(
        "watchdog expired at tick {tick}: no command written for {silent_ticks} ticks (limit {watchdog_ticks})"
    )]
    Watchdog {
        /// Tick at which it tripped.
        tick: u64,
        /// Consecutive ticks without a write.
        silent_ticks: u64,
        /// The configured limit.
        watchdog_ticks: u32,
    },
    /// A drive raised its fault input: outputs zeroed, fault latched (kind
    /// `AmplifierFault`).
    #[error("amplifier fault on axis {number} at tick {tick}", number = .axis + 1)]
    AmplifierFault {
        /// Axis whose drive faulted.
        axis: usize,
        /// Tick of the fault.
        tick: u64,
    },
    /// An encoder line broke (line-break detection): outputs zeroed, fault latched, not
    /// resettable (kind `EncoderFault`).
    #[error("encoder signal lost on axis {number} at tick {tick}", number = .axis + 1)]
    EncoderLost {
        /// Axis whose encoder failed.
        axis: usize,
        /// Tick of the loss.
        tick: u64,
    },
    /// The hosted plant produced a non-finite motor angle (a plant or parameter bug):
    /// outputs zeroed, fault latched, not resettable (kind `Other`).
    #[error("simulated plant diverged (non-finite motor angle) on axis {number} at tick {tick}", number = .axis + 1)]
    PlantDiverged {
        /// First axis with a non-finite angle.
        axis: usize,
        /// Tick at which it was sampled.
        tick: u64,
    },
}

/// A call the card's [`servolab_hal::Lifecycle`] refused: [`SimError::NotEnabled`] for a
/// `write`, [`SimError::InvalidState`] naming the call for everything else.
impl From<Refusal> for SimError {
    fn from(refusal: Refusal) -> Self {
        match refusal.refusal_kind() {
            RefusalKind::InvalidState => SimError::InvalidState {
                operation: refusal.operation().as_str(),
                state: refusal.state(),
            },
            RefusalKind::NotEnabled => SimError::NotEnabled {
                state: refusal.state(),
            },
        }
    }
}

impl servolab_hal::Error for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::InvalidConfig { .. } | SimError::CapabilityMismatch { .. } => {
                ErrorKind::Config
            }
            SimError::InvalidState { .. } => ErrorKind::InvalidState,
            SimError::NotEnabled { .. } => ErrorKind::NotEnabled,
            SimError::AxisCount { .. } | SimError::NonFiniteCommand { .. } => {
                ErrorKind::InvalidCommand
            }
            SimError::Watchdog { .. } => ErrorKind::Watchdog,
            SimError::AmplifierFault { .. } => ErrorKind::AmplifierFault,
            SimError::EncoderLost { .. } => ErrorKind::EncoderFault,
            SimError::PlantDiverged { .. } => ErrorKind::Other,
        }
    }
}

impl SimError {
    /// The tick a fault happened at (`TickInfo::seq`), for the faults that have one.
    pub fn tick(&self) -> Option<u64> {
        match self {
            SimError::Watchdog { tick, .. }
            | SimError::AmplifierFault { tick, .. }
            | SimError::EncoderLost { tick, .. }
            | SimError::PlantDiverged { tick, .. } => Some(*tick),
            _ => None,
        }
    }

    /// The axis an error concerns, when it concerns one.
    pub fn axis(&self) -> Option<usize> {
        match self {
            SimError::AmplifierFault { axis, .. }
            | SimError::EncoderLost { axis, .. }
            | SimError::PlantDiverged { axis, .. }
            | SimError::NonFiniteCommand { axis } => Some(*axis),
            _ => None,
        }
    }

    /// True for the faults that latch the card into `Faulted`.
    pub fn is_latched_fault(&self) -> bool {
        self.tick().is_some()
    }
}
