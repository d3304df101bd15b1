//! The card lifecycle as one reusable state machine.
//!
//! Every backend has to accept exactly the transitions of the documented model (see
//! [`CardState`]) and refuse everything else, changing nothing. [`Lifecycle`] holds the
//! state and [`Lifecycle::transition`] is the model written down once; a backend asks
//! it whether a call is allowed before touching the hardware, and commits the resulting
//! state after the hardware work succeeded. A refusal is a [`Refusal`]: the operation,
//! the state it was refused in, and whether it is an `InvalidState` or a `NotEnabled`
//! refusal. The backend maps it into its own error type.

use crate::{CardState, ErrorKind};
use core::fmt;

/// A call of the [`crate::MotionCard`] lifecycle, as [`Lifecycle`] judges it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Operation {
    /// [`crate::MotionCard::configure`].
    Configure,
    /// [`crate::MotionCard::enable`].
    Enable,
    /// [`crate::MotionCard::start`].
    Start,
    /// [`crate::MotionCard::wait_tick`].
    WaitTick,
    /// [`crate::MotionCard::read`].
    Read,
    /// [`crate::MotionCard::write`].
    Write,
    /// [`crate::MotionCard::disable`].
    Disable,
    /// [`crate::MotionCard::safe_state`].
    SafeState,
    /// [`crate::MotionCard::reset_fault`].
    ResetFault,
}

impl Operation {
    /// Every operation, in the order of the trait's methods.
    pub const ALL: [Operation; 9] = [
        Operation::Configure,
        Operation::Enable,
        Operation::Start,
        Operation::WaitTick,
        Operation::Read,
        Operation::Write,
        Operation::Disable,
        Operation::SafeState,
        Operation::ResetFault,
    ];

    /// The method's name, e.g. `"wait_tick"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Operation::Configure => "configure",
            Operation::Enable => "enable",
            Operation::Start => "start",
            Operation::WaitTick => "wait_tick",
            Operation::Read => "read",
            Operation::Write => "write",
            Operation::Disable => "disable",
            Operation::SafeState => "safe_state",
            Operation::ResetFault => "reset_fault",
        }
    }
}

impl fmt::Display for Operation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which of the two lifecycle error kinds a [`Refusal`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RefusalKind {
    /// The call is not allowed in this state ([`ErrorKind::InvalidState`]).
    InvalidState,
    /// A `write` while the outputs are not enabled ([`ErrorKind::NotEnabled`]).
    NotEnabled,
}

impl From<RefusalKind> for ErrorKind {
    fn from(kind: RefusalKind) -> ErrorKind {
        match kind {
            RefusalKind::InvalidState => ErrorKind::InvalidState,
            RefusalKind::NotEnabled => ErrorKind::NotEnabled,
        }
    }
}

/// A call the lifecycle does not allow: which call, in which state, and which kind of
/// refusal. `Copy` and allocation-free; a backend maps it into its own error (see
/// [`Lifecycle`]), or returns it as is: it implements [`crate::Error`].
///
/// A `write` outside Enabled/Running is refused with [`RefusalKind::NotEnabled`];
/// every other refusal is [`RefusalKind::InvalidState`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Refusal {
    operation: Operation,
    state: CardState,
}

impl Refusal {
    /// The refused call.
    pub const fn operation(self) -> Operation {
        self.operation
    }

    /// The state the card was in when the call was refused (and still is).
    pub const fn state(self) -> CardState {
        self.state
    }

    /// `NotEnabled` for a refused `write`, `InvalidState` for everything else.
    pub const fn refusal_kind(self) -> RefusalKind {
        match self.operation {
            Operation::Write => RefusalKind::NotEnabled,
            Operation::Configure
            | Operation::Enable
            | Operation::Start
            | Operation::WaitTick
            | Operation::Read
            | Operation::Disable
            | Operation::SafeState
            | Operation::ResetFault => RefusalKind::InvalidState,
        }
    }

    /// True for `wait_tick` refused because a fault is latched (state Faulted): the
    /// contract asks the backend to return its latched fault (e.g. `Watchdog`) then,
    /// rather than this refusal.
    pub const fn fault_latched(self) -> bool {
        matches!(
            (self.operation, self.state),
            (Operation::WaitTick, CardState::Faulted)
        )
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.refusal_kind() {
            RefusalKind::NotEnabled => write!(
                f,
                "`{}` refused: outputs are not enabled (state {:?})",
                self.operation, self.state
            ),
            RefusalKind::InvalidState => write!(
                f,
                "`{}` is not allowed in state {:?}",
                self.operation, self.state
            ),
        }
    }
}

impl core::error::Error for Refusal {}

impl crate::Error for Refusal {
    fn kind(&self) -> ErrorKind {
        self.refusal_kind().into()
    }
}

/// The lifecycle state of one card, and the only code that changes it.
///
/// ```text
/// Unconfigured --configure--> Configured --enable--> Enabled --start--> Running
///                             Configured --configure--> Configured (reconfigure)
///                             Configured <--disable-- Enabled | Running
///                             Configured <--reset_fault-- Faulted
///   latch_fault: Enabled | Running (| Faulted) -> Faulted
///   safe_state: Enabled | Running -> Configured; Unconfigured, Configured, Faulted unchanged
///   wait_tick: Running; read: all but Unconfigured; write: Enabled | Running (else NotEnabled)
/// ```
///
/// A backend keeps one `Lifecycle` in place of its own state field and, for each trait
/// method:
/// 1. calls [`Lifecycle::check`] first and returns the (mapped) [`Refusal`] before
///    touching the hardware, so a refused call changes nothing;
/// 2. does the hardware work, which may still fail for its own reasons (a config that
///    does not fit, an amplifier fault at `enable`, a fault that persists at
///    `reset_fault`): the state is still unchanged;
/// 3. calls [`Lifecycle::commit`] with the same operation. `commit` re-checks, so a
///    fault latched in between (by [`Lifecycle::latch_fault`]) is not overwritten.
///
/// `wait_tick`, `read` and `write` change no state: step 1 is all they need, and it is
/// a `match` on two one-byte enums (cheap enough for the tick path). `safe_state` is
/// never refused: call [`Lifecycle::safe_state`] after zeroing the outputs. A fault the
/// card detects while Enabled or Running goes through [`Lifecycle::latch_fault`].
///
/// A backend's error type takes a [`Refusal`] through `From`, so `?` maps it:
/// ```
/// use servolab_hal::{CardState, Lifecycle, Operation, Refusal, RefusalKind};
///
/// #[derive(Debug)]
/// enum MyError {
///     InvalidState { operation: &'static str, state: CardState },
///     NotEnabled { state: CardState },
///     // ... the backend's own conditions
/// }
///
/// impl From<Refusal> for MyError {
///     fn from(r: Refusal) -> Self {
///         match r.refusal_kind() {
///             RefusalKind::InvalidState => MyError::InvalidState {
///                 operation: r.operation().as_str(),
///                 state: r.state(),
///             },
///             RefusalKind::NotEnabled => MyError::NotEnabled { state: r.state() },
///         }
///     }
/// }
///
/// struct Card {
///     life: Lifecycle,
/// }
///
/// impl Card {
///     fn enable(&mut self) -> Result<(), MyError> {
///         self.life.check(Operation::Enable)?; // refused: nothing touched
///         // ... DACs to zero, then amplifier enable on (may fail: state unchanged)
///         self.life.commit(Operation::Enable)?; // now Enabled
///         Ok(())
///     }
///
///     fn write(&mut self) -> Result<(), MyError> {
///         self.life.check(Operation::Write)?; // NotEnabled outside Enabled/Running
///         // ... latch the DAC codes
///         Ok(())
///     }
/// }
///
/// let mut card = Card { life: Lifecycle::new() };
/// assert!(matches!(card.enable(), Err(MyError::InvalidState { operation: "enable", .. })));
/// assert!(matches!(card.write(), Err(MyError::NotEnabled { state: CardState::Unconfigured })));
/// assert_eq!(card.life.state(), CardState::Unconfigured);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Lifecycle {
    state: CardState,
}

impl Default for Lifecycle {
    fn default() -> Self {
        Lifecycle::new()
    }
}

impl Lifecycle {
    /// A freshly opened card: Unconfigured.
    pub const fn new() -> Self {
        Lifecycle {
            state: CardState::Unconfigured,
        }
    }

    /// The current state (what [`crate::MotionCard::state`] should return).
    #[inline]
    pub const fn state(&self) -> CardState {
        self.state
    }

    /// The documented model: the state `operation` leads to from `from`, or the
    /// refusal. `safe_state` is allowed everywhere; `wait_tick`, `read` and `write`
    /// leave the state as it is when allowed.
    #[inline]
    pub const fn transition(from: CardState, operation: Operation) -> Result<CardState, Refusal> {
        use CardState as S;
        use Operation as Op;
        let to = match (operation, from) {
            (Op::Configure, S::Unconfigured | S::Configured) => S::Configured,
            (Op::Enable, S::Configured) => S::Enabled,
            (Op::Start, S::Enabled) => S::Running,
            (Op::WaitTick, S::Running) => S::Running,
            (Op::Read, S::Configured | S::Enabled | S::Running | S::Faulted) => from,
            (Op::Write, S::Enabled | S::Running) => from,
            (Op::Disable, S::Enabled | S::Running) => S::Configured,
            (Op::SafeState, _) => Self::safe_target(from),
            (Op::ResetFault, S::Faulted) => S::Configured,
            (
                Op::Configure
                | Op::Enable
                | Op::Start
                | Op::WaitTick
                | Op::Read
                | Op::Write
                | Op::Disable
                | Op::ResetFault,
                _,
            ) => {
                return Err(Refusal {
                    operation,
                    state: from,
                });
            }
        };
        Ok(to)
    }

    /// Where `safe_state` leaves a card in `from`.
    const fn safe_target(from: CardState) -> CardState {
        match from {
            CardState::Enabled | CardState::Running => CardState::Configured,
            CardState::Unconfigured | CardState::Configured | CardState::Faulted => from,
        }
    }

    /// Whether `operation` is allowed now, and the state it would lead to. Changes
    /// nothing.
    #[inline]
    pub const fn check(&self, operation: Operation) -> Result<CardState, Refusal> {
        Self::transition(self.state, operation)
    }

    /// Performs `operation`'s transition (after the backend's hardware work succeeded)
    /// and returns the new state; refuses, changing nothing, if it is not allowed from
    /// the current state (for instance because a fault was latched since
    /// [`Lifecycle::check`]).
    #[inline]
    pub fn commit(&mut self, operation: Operation) -> Result<CardState, Refusal> {
        let to = self.check(operation)?;
        self.state = to;
        Ok(to)
    }

    /// The state change of `safe_state`, which is never refused: Enabled/Running become
    /// Configured, every other state (a latched fault included) stays. Returns the new
    /// state.
    #[inline]
    pub fn safe_state(&mut self) -> CardState {
        self.state = Self::safe_target(self.state);
        self.state
    }

    /// Latches a fault the card detected: Enabled or Running become Faulted (a card
    /// already Faulted stays so). Returns whether the card is now Faulted; in
    /// Unconfigured or Configured (outputs already off) nothing is latched and it
    /// returns false.
    #[inline]
    pub fn latch_fault(&mut self) -> bool {
        match self.state {
            CardState::Enabled | CardState::Running | CardState::Faulted => {
                self.state = CardState::Faulted;
                true
            }
            CardState::Unconfigured | CardState::Configured => false,
        }
    }
}
