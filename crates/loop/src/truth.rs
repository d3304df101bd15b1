//! The true plant state, known only to a simulated card, for evaluation and logging.
//!
//! The loop never gives it to the controller. A backend without truth (every real
//! card) passes `None`, and everything derived from truth is then reported as unknown,
//! not as zero.

use servolab_control::AXES;

/// The true plant state at one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrueState {
    /// Joint angles, rad.
    pub q_rad: [f64; AXES],
    /// Joint velocities, rad/s.
    pub qd_rad_s: [f64; AXES],
    /// Friction torque at the joints, N m.
    pub friction_nm: [f64; AXES],
    /// External disturbance at the joints, N m.
    pub disturbance_nm: [f64; AXES],
}

/// Reads the true state of a card `C` that has one (a simulator). The probe is handed
/// the card by the loop, so it needs no borrow of its own, and it may be implemented
/// outside the card's crate.
pub trait TruthProbe<C: ?Sized>: Sync {
    /// Fill `out` with the true state after the last tick; `false` when unknown.
    fn true_state(&self, card: &C, out: &mut TrueState) -> bool;
}
