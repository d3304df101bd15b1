//! The driver's error type.

use servolab_hal::{CardState, ErrorKind, Refusal, RefusalKind};

/// Everything the HostMot2 Ethernet driver can refuse or report. `Copy` and free of
/// `String`, so a latched fault is returned again by every later `wait_tick` without
/// allocating; generic code asks [`servolab_hal::Error::kind`].
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Hm2Error {
    /// The board address or a driver option is malformed (kind `Config`).
    #[error("bad hm2eth address or option: {reason}")]
    BadOption {
        /// What is wrong.
        reason: &'static str,
    },
    /// A socket operation failed: the link is down, the board's port is closed, the
    /// network is unreachable (kind `Communication`).
    #[error("hm2eth {op}: socket error ({kind})")]
    Io {
        /// The operation that failed.
        op: &'static str,
        /// The operating system's error kind.
        kind: std::io::ErrorKind,
    },
    /// No reply arrived within the bound (kind `Timeout`). Not latched: the board's
    /// hardware watchdog covers the outputs if the link stays down.
    #[error("hm2eth {op}: no reply from the board within {waited_us} us (tick {tick})")]
    Timeout {
        /// The transaction that timed out.
        op: &'static str,
        /// Tick it belonged to (0 outside the servo loop).
        tick: u64,
        /// Time waited, microseconds.
        waited_us: u64,
    },
    /// Replies arrived but none was the expected one: wrong size, or its confirmation
    /// counter did not match the request (kind `Communication`).
    #[error(
        "hm2eth {op}: malformed or mismatched reply ({got} bytes, expected {expected}) at tick {tick}"
    )]
    BadReply {
        /// The transaction.
        op: &'static str,
        /// Tick it belonged to.
        tick: u64,
        /// Size of the last datagram received, bytes.
        got: usize,
        /// Size expected, bytes.
        expected: usize,
    },
    /// The board's read-back of the write-transaction counter shows that this tick's
    /// outputs did not arrive (kind `Communication`).
    #[error(
        "hm2eth: write transaction {expected} not confirmed by the board (it reports {got}) at tick {tick}"
    )]
    WriteNotConfirmed {
        /// Tick of the lost write.
        tick: u64,
        /// Counter sent.
        expected: u32,
        /// Counter the board reported.
        got: u32,
    },
    /// The device answers but is not a HostMot2 board (kind `Communication`).
    #[error("hm2eth: the device is not a HostMot2 board: {what}")]
    NotHostMot2 {
        /// What did not match.
        what: &'static str,
    },
    /// A HostMot2 board without what this driver needs, or an inconsistent IDROM
    /// (kind `Config`).
    #[error("hm2eth: unsupported board: {what}")]
    UnsupportedBoard {
        /// What is missing or inconsistent.
        what: &'static str,
    },
    /// `configure` got a config that does not fit the card (kind `Config`).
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
    /// The driver's watchdog count expired: no command written for the configured
    /// number of ticks. Outputs zeroed, drives disabled, fault latched (kind `Watchdog`).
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
    /// The board's hardware watchdog bit: its I/O pins went to inputs and the drives are
    /// disabled. Fault latched (kind `Watchdog`).
    #[error("the board's hardware watchdog has bitten (seen at tick {tick})")]
    HardwareWatchdog {
        /// Tick at which the driver saw it.
        tick: u64,
    },
}

impl servolab_hal::Error for Hm2Error {
    fn kind(&self) -> ErrorKind {
        match self {
            Hm2Error::BadOption { .. }
            | Hm2Error::UnsupportedBoard { .. }
            | Hm2Error::CapabilityMismatch { .. } => ErrorKind::Config,
            Hm2Error::Io { .. }
            | Hm2Error::BadReply { .. }
            | Hm2Error::WriteNotConfirmed { .. }
            | Hm2Error::NotHostMot2 { .. } => ErrorKind::Communication,
            Hm2Error::Timeout { .. } => ErrorKind::Timeout,
            Hm2Error::InvalidState { .. } => ErrorKind::InvalidState,
            Hm2Error::NotEnabled { .. } => ErrorKind::NotEnabled,
            Hm2Error::AxisCount { .. } | Hm2Error::NonFiniteCommand { .. } => {
                ErrorKind::InvalidCommand
            }
            Hm2Error::Watchdog { .. } | Hm2Error::HardwareWatchdog { .. } => ErrorKind::Watchdog,
        }
    }
}

/// A call the lifecycle refused ([`servolab_hal::Lifecycle`]): `InvalidState` with the
/// operation and state, or `NotEnabled` for a `write`.
impl From<Refusal> for Hm2Error {
    fn from(r: Refusal) -> Self {
        match r.refusal_kind() {
            RefusalKind::InvalidState => Hm2Error::InvalidState {
                operation: r.operation().as_str(),
                state: r.state(),
            },
            RefusalKind::NotEnabled => Hm2Error::NotEnabled { state: r.state() },
        }
    }
}

impl Hm2Error {
    /// An [`Hm2Error::Io`] for `err` during `op` (keeps only the error kind: no
    /// allocation).
    pub fn io(op: &'static str, err: &std::io::Error) -> Hm2Error {
        Hm2Error::Io {
            op,
            kind: err.kind(),
        }
    }

    /// True for the faults that latch the card into `Faulted`.
    pub fn is_latched_fault(&self) -> bool {
        matches!(
            self,
            Hm2Error::Watchdog { .. } | Hm2Error::HardwareWatchdog { .. }
        )
    }
}
