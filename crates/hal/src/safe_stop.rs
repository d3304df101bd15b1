//! An RAII guard that puts a card in its safe state on every exit path.

use crate::MotionCard;
use core::ops::{Deref, DerefMut};

/// Holds a card (`&mut C`, or an owned `C`) and calls
/// [`MotionCard::safe_state`] when it goes out of scope: on normal exit, on an early
/// return through `?`, and while a panic unwinds. So no exit path of a servo loop
/// depends on a hand-written `safe_state()` call.
///
/// It derefs to the card, so the loop uses it as the card. End it with
/// [`SafeStop::finish`] on the normal path to learn whether the final `safe_state`
/// succeeded (the `Drop` path has nowhere to report an error, and ignores it).
///
/// ```
/// use servolab_hal::{CardConfig, Command, Feedback, MotionCard, SafeStop};
///
/// fn run<C: MotionCard>(card: &mut C, cfg: &CardConfig, ticks: u64) -> Result<(), C::Error> {
///     let mut card = SafeStop::new(card);
///     card.configure(cfg)?; // any `?` below leaves through Drop: safe_state()
///     card.enable()?;
///     card.write(&Command::zero(cfg.axes))?;
///     card.start()?;
///     let mut fb = Feedback::default();
///     for _ in 0..ticks {
///         card.wait_tick()?;
///         card.read(&mut fb)?;
///         // ... controller; a panic here also ends in safe_state()
///         card.write(&Command::zero(cfg.axes))?;
///     }
///     card.finish() // the final safe_state(), with its result
/// }
/// ```
///
/// With a borrowed card the caller gets it back, in its safe state, when the guard
/// ends; an owned card is dropped right after the final `safe_state` (its own `Drop`
/// runs then). `safe_state` is idempotent, so a card that also calls it from its own
/// `Drop` is fine. Only unwinding panics run the guard: with `panic = "abort"` nothing
/// runs, which is what a card's hardware watchdog is for.
#[must_use = "a guard dropped at once puts the card in its safe state at once"]
pub struct SafeStop<C: MotionCard> {
    card: C,
    armed: bool,
}

impl<C: MotionCard> SafeStop<C> {
    /// Guards `card` (typically `&mut card`, or an owned card) until the guard ends.
    pub fn new(card: C) -> Self {
        SafeStop { card, armed: true }
    }

    /// Ends the guard on the normal path: calls `safe_state` once and returns its
    /// result (`Drop` then does nothing more).
    pub fn finish(mut self) -> Result<(), C::Error> {
        self.armed = false;
        self.card.safe_state()
    }
}

impl<C: MotionCard> Deref for SafeStop<C> {
    type Target = C;
    fn deref(&self) -> &C {
        &self.card
    }
}

impl<C: MotionCard> DerefMut for SafeStop<C> {
    fn deref_mut(&mut self) -> &mut C {
        &mut self.card
    }
}

impl<C: MotionCard> Drop for SafeStop<C> {
    fn drop(&mut self) {
        if self.armed {
            // Nothing to report the error to here; `finish` is the path that reports.
            let _ = self.card.safe_state();
        }
    }
}

impl<C: MotionCard> core::fmt::Debug for SafeStop<C> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SafeStop")
            .field("state", &self.card.state())
            .field("armed", &self.armed)
            .finish_non_exhaustive()
    }
}
