//! The conformance kit's [`FaultHooks`] for a card talking to a board served by
//! [`crate::spawn`]: the board's [`BoardProbe`] provokes what the trait cannot (a lost
//! reply, a malformed reply) and observes the outputs after the card is gone.

use std::sync::Arc;

use servolab_hal::conformance::FaultHooks;

use crate::server::BoardProbe;

/// [`FaultHooks`] through a board's [`BoardProbe`] (from [`crate::BoardHandle::probe`]).
///
/// * `provoke_timeout`: the board withholds its next reply, so the card's next
///   `wait_tick` gets none within its reply timeout (`Timeout`).
/// * `provoke_communication_error`: the board sends its next reply one byte short, so
///   the card's next `wait_tick` gets only a malformed reply (`Communication`).
/// * `watch_outputs` / `outputs_safe`: the board's analog outputs and drive enables as
///   they stand after the last datagram it handled.
///
/// The card's reply timeout bounds how long each provoked check waits: give the card a
/// short one (`timeout_us=` in the address) to keep a test fast.
#[derive(Debug, Clone)]
pub struct BoardFaultHooks {
    probe: Arc<BoardProbe>,
}

impl BoardFaultHooks {
    /// Hooks acting through `probe`.
    pub fn new(probe: Arc<BoardProbe>) -> Self {
        BoardFaultHooks { probe }
    }
}

impl<C: ?Sized> FaultHooks<C> for BoardFaultHooks {
    fn provoke_timeout(&mut self, _card: &mut C) -> bool {
        self.probe.drop_next_replies(1);
        true
    }

    fn provoke_communication_error(&mut self, _card: &mut C) -> bool {
        self.probe.truncate_next_replies(1);
        true
    }

    fn watch_outputs(&mut self, _card: &mut C) -> bool {
        true
    }

    fn outputs_safe(&mut self) -> Option<bool> {
        Some(self.probe.outputs_safe())
    }
}
