//! Sampled-loop analysis of one axis: the feedback law, the adaptive observer at frozen
//! gains, the velocity estimator and the command latency, linearised and closed around
//! the plant, in discrete time.
//!
//! # What is modelled
//! One axis: a plant `J w' = p - B w`, `q' = w` driven by the torque `p` held over each
//! period (exact zero-order hold), which receives the command computed `d` ticks earlier
//! (`p_k = tau_{k-d}`: the card's transport delay). The controller at tick `k` reads
//! `q_k`, forms the velocity estimate ([`EstimatorModel`]), the feedback output `u_k`
//! ([`FeedbackModel`]) and the observer's compensation `c_k` ([`ObserverModel`], gains
//! frozen), and commands `tau_k = u_k - c_k`. Reference, friction feed-forward and
//! disturbances are inputs that do not change stability and are left out; saturation,
//! quantisation and the adaptation itself (slow against the loop) are not modelled.
//!
//! The closed loop is built the way the controller runs: [`LoopModel`] has a linear
//! *tick function* that does, on a state vector, exactly what the control laws do on
//! their own state (the same difference equations, in the same order). Being linear, it
//! is its own matrix: the state matrix is read off by applying it to the unit vectors.
//! A test runs the real laws (`Scheme` with frozen gains) against this model tick by tick.
//!
//! # What is computed
//! * Stability: the spectral radius of the closed-loop state matrix (eigenvalues by
//!   nalgebra's real Schur form). For a velocity loop (no position feedback) the absolute
//!   position is a pure integrator nothing depends on; that exact eigenvalue 1 is removed
//!   by working on the quotient by the translation of every position-like state.
//! * Margins ([`MarginTarget`]): the loop must stay stable when the plant's input gain
//!   (`1 / J`) is multiplied by any factor in `[1 / g, g]` (a gain margin `g`), checked
//!   on a log-spaced grid of factors.
//! * The largest box of observer gains meeting a margin target: one scale on a direction
//!   ([`largest_box_scale`]), then optionally each entry grown alone
//!   ([`grow_box_entries`]); or a given box clipped to the target with the least change
//!   ([`clip_box_to_target`]).
//!
//! The arm is analysed per joint with the diagonal inertia `M_jj` (with the paper's
//! `N = 50` transmission the rotor inertia dominates and the off-diagonal coupling
//! changes the effective inertia by about 1 %; see `docs/algorithm.md`).

mod bounds;
mod model;

pub use bounds::{
    BoxSearch, BoxVerdict, GROWTH_GRID_LEVELS, GainBox, MarginTarget, box_grid, box_meets_target,
    box_vertices, check_box, clip_box_inside, clip_box_to_target, grow_box_entries,
    largest_box_scale, largest_gain_scale, stable_with_margin,
};
pub use model::{EstimatorModel, FeedbackModel, LoopModel, ObserverForm, ObserverModel};
