//! # servolab-plant
//!
//! Plant dynamics for servolab: the "truth" the simulated motion card hosts, and the
//! model equations (arm inertia matrix, LuGre friction) that controllers reuse as their
//! nominal/identified models.
//!
//! * `Motor`: a single inertia with viscous friction and an external disturbance,
//!   `J w' = tau - B w + d(t)`.
//! * `TwoLinkArm`: the paper's horizontal two-link arm (Table 1), each joint driven by
//!   a motor through a gear ratio `N` with the rotor inertia reflected as `N^2 J_rotor`,
//!   and LuGre friction (Table 2) acting on the motor shaft.
//! * `lugre`: the LuGre friction model with a bristle update that stays bounded for
//!   stiff parameter sets.
//! * `rk4`: the fixed-step integrator.
//!
//! Everything is SI (rad, rad/s, N m, kg m^2, s). Nothing here allocates per step, reads
//! a clock, does I/O, or panics on finite input.
//!
//! ## Example
//! ```
//! use servolab_plant::{ArmParams, Disturbance, Plant, TwoLinkArm};
//!
//! // The paper's arm: Table 1 links, N = 50 drives, Table 2 LuGre on the motor shafts.
//! let mut arm = TwoLinkArm::new(
//!     ArmParams::paper(),
//!     [Disturbance::None, Disturbance::sine(0.2, 5.0)],
//!     TwoLinkArm::DEFAULT_SUBSTEPS,
//! )?;
//! for _ in 0..1000 {
//!     // One 1 ms control tick with motor-shaft torques held (ZOH).
//!     arm.advance(1e-3, &[0.2, -0.1]);
//! }
//! assert!((arm.time_s() - 1.0).abs() < 1e-12);
//! // The encoder sits on the motor shaft: it sees N q.
//! assert_eq!(arm.motor_angle_rad(0), 50.0 * arm.joint_position_rad(0));
//! # Ok::<(), servolab_plant::PlantError>(())
//! ```
//!
//! ## The boundary every plant shares
//! A [`Plant`] is advanced by one control period with the motor-shaft torques held
//! constant (zero-order hold). It exposes the motor-shaft angle (what an encoder on the
//! motor sees) and the true joint state (for evaluation only).

#![deny(missing_docs)]

pub mod arm;
mod clock;
pub mod disturbance;
mod error;
pub mod lugre;
pub mod motor;
pub mod rk4;

pub use arm::{ArmParams, DriveParams, Elbow, KinematicsError, LinkParams, TwoLinkArm};
pub use disturbance::{
    Disturbance, DisturbanceSampler, DisturbanceSource, DisturbanceTerm, MAX_DISTURBANCE_TERMS,
};
pub use error::PlantError;
pub use lugre::{LuGre, LuGreParams, Stribeck};
pub use motor::{Motor, MotorParams};
pub use rk4::rk4_step;

/// The most axes any plant in this crate has (the two-link arm).
pub const MAX_AXES: usize = 2;

/// Upper bound on RK4 sub-steps per `advance`, for every plant. At the 1 kHz loop this
/// is a 1 us step, three orders of magnitude below the fastest mode of the bundled
/// models; more only multiplies the work (a mistyped `substeps = 1000000` at 100 kHz
/// would take hours per simulated second), so it is refused at construction.
pub const MAX_SUBSTEPS: u32 = 1000;

/// `substeps` within `1..=MAX_SUBSTEPS`.
pub(crate) fn check_substeps(substeps: u32) -> Result<(), PlantError> {
    if substeps == 0 || substeps > MAX_SUBSTEPS {
        return Err(PlantError::invalid(
            "substeps",
            format!("must be in 1..={MAX_SUBSTEPS}, got {substeps}"),
        ));
    }
    Ok(())
}

/// A plant that a simulated card can host.
///
/// Axis `i` is one motor (and, for the arm, the joint it drives through gear ratio
/// `gear_ratio(i)`). Inputs are motor-shaft torques; the plant reflects them to the
/// joint (`tau_joint = N tau_motor`).
pub trait Plant {
    /// Number of axes (motors).
    fn axes(&self) -> usize;

    /// Advance the plant by `dt_s` seconds with `motor_torque_nm[i]` applied to motor `i`
    /// for the whole interval (zero-order hold). `motor_torque_nm.len()` must equal
    /// [`Plant::axes`]; extra entries are ignored and missing ones are taken as zero.
    /// Uses the plant's configured number of RK4 sub-steps.
    fn advance(&mut self, dt_s: f64, motor_torque_nm: &[f64]);

    /// Simulated time since construction, seconds.
    fn time_s(&self) -> f64;

    /// Motor-shaft angle of axis `i`, rad (`N q_i` for a geared joint).
    fn motor_angle_rad(&self, axis: usize) -> f64;

    /// True joint angle of axis `i`, rad. Evaluation only: a controller never reads it.
    fn joint_position_rad(&self, axis: usize) -> f64;

    /// True joint velocity of axis `i`, rad/s. Evaluation only.
    fn joint_velocity_rad_s(&self, axis: usize) -> f64;

    /// Gear ratio `N` of axis `i` (motor rad per joint rad); 1 for a direct drive.
    fn gear_ratio(&self, axis: usize) -> f64;

    /// Friction torque currently acting at joint `i` (joint side), N m. Evaluation only.
    fn friction_torque_nm(&self, axis: usize) -> f64;

    /// External disturbance torque at joint `i` at the current time, N m. Evaluation only.
    fn disturbance_torque_nm(&self, axis: usize) -> f64;
}
