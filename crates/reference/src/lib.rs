//! # servolab-reference
//!
//! Every reference servolab runs, each behind the loop's one
//! [`servolab_loop::reference::Reference`] trait, and the spec layer that builds them
//! from a config's `[reference.<kind>]` table ([`ReferenceSpec`], [`ReferenceSpec::build`]),
//! with a validation pass over the planned motion ([`validate_reference`]).
//!
//! * the arm (through the inverse kinematics with the configured elbow): the circle
//!   ([`CircleTrajectory`]), Cartesian paths of lines and arcs with a trapezoidal or
//!   S-curve profile and blended or exact-stop corners ([`path`]), joint-space
//!   point-to-point moves arriving together ([`joint_move`]), waypoint files
//!   interpolated by cubic or quintic splines ([`waypoints`]), and a G-code subset
//!   ([`gcode`]);
//! * the motor (axis 0): the velocity set-point ([`VelocitySetpoint`]), step, ramp,
//!   sine, chirp, multi-sine, trapezoidal position moves and set-point files
//!   ([`motor`]).
//!
//! Each is prepared once (planned at build, relative ones anchored at
//! [`servolab_loop::reference::Reference::start`]) and then sampled per tick without
//! allocation: closed-form profiles and polynomials, the active segment cached, no search
//! of the whole path. Each sample gives joint positions, velocities and accelerations,
//! the commanded tool point and the active segment; each Cartesian reference also gives
//! its commanded path as a [`servolab_loop::reference::ToolPath`] (contour error and arc
//! length along the path, [`geometry`]).
//!
//! The language, the file formats and the definitions of contour error and lag are in
//! `docs/trajectories.md`.
#![deny(missing_docs)]
// Numerical code over small fixed-size arrays reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod band;
mod circle;
pub mod csv;
pub mod gcode;
pub mod geometry;
pub mod joint_move;
pub mod kinematics;
pub mod motor;
pub mod path;
pub mod poly;
pub mod profile;
mod setpoint;
mod spec;
pub mod spline;
mod validate;
pub mod waypoints;

pub use circle::{CirclePath, CirclePoint, CircleToolPath, CircleTrajectory};
pub use setpoint::VelocitySetpoint;
pub use spec::{
    ArcSpec, ChirpSpec, CircleSegmentSpec, Direction, GcodeSpec, JointMoveSpec, LineSpec,
    MultiSineSpec, PathSpec, PositionMoveSpec, REFERENCE_KINDS, RampSpec, ReferenceContext,
    ReferenceRig, ReferenceSpec, SegmentSpec, SetpointFileSpec, SineSpec, StepSpec, Sweep,
    VelocitySetpointSpec, WaypointsSpec,
};
pub use validate::{
    MAX_SAMPLES, NominalModel, ReferenceCheck, ValidationLimits, validate_reference,
};

use servolab_loop::reference::ReferenceError;
use servolab_plant::KinematicsError;

/// A smooth 0 -> 1 blend with zero slope at both ends: `3x^2 - 2x^3` (smoothstep), and its
/// integral. Used as the speed profile so that acceleration starts and ends at zero
/// (no step in the torque demand at the start of the circle).
pub(crate) fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// `int_0^x smoothstep(u) du` for x in [0, 1].
pub(crate) fn smoothstep_integral(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x - 0.5 * x * x * x * x
}

/// A [`KinematicsError`] at `t_s` as the loop's reference error.
pub fn kinematics_error(t_s: f64, e: KinematicsError) -> ReferenceError {
    match e {
        KinematicsError::Unreachable {
            distance_m,
            min_reach_m,
            max_reach_m,
        } => ReferenceError::Unreachable {
            t_s,
            distance_m,
            min_reach_m,
            max_reach_m,
        },
        _ => ReferenceError::NonFinite { t_s },
    }
}
