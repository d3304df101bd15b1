//! The servo-controller boundary: what a controller sees at one tick, what it computes,
//! and the [`ServoController`] trait every scheme implements.
//!
//! Plant input convention (docs/algorithm.md): `tau = u + tau_ff - c`, where `u` is the
//! feedback output, `tau_ff` the friction feed-forward and `c` the disturbance
//! compensation. A controller sees measurements (from the encoders) and the setpoint,
//! never the plant's true state. Everything is joint side and SI.

use crate::ControlError;

/// Axes a controller may drive (the arm has two; the motor uses the first). Arrays are
/// this long; entries past a controller's [`ServoController::axes`] are zero.
pub const AXES: usize = 2;

/// What a controller sees at one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measurement {
    /// Joint angles from the encoders, rad.
    pub pos_rad: [f64; AXES],
}

/// The joint-space setpoint at one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Setpoint {
    /// Joint angle references, rad (the motor: the integral of the velocity reference).
    pub pos_rad: [f64; AXES],
    /// Joint velocity references, rad/s.
    pub vel_rad_s: [f64; AXES],
    /// Joint acceleration references, rad/s^2 (for acceleration feed-forward; zero
    /// where a reference does not provide it).
    pub acc_rad_s2: [f64; AXES],
}

/// What a controller computed at one tick (all joint side, N m).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlOutput {
    /// Feedback output `u`.
    pub u_nm: [f64; AXES],
    /// Friction feed-forward `tau_ff`.
    pub ff_nm: [f64; AXES],
    /// Disturbance compensation `c`.
    pub comp_nm: [f64; AXES],
    /// `u + tau_ff - c`, before the supervisor's saturation.
    pub torque_nm: [f64; AXES],
    /// Velocity the controller estimated from the encoders, rad/s.
    pub vel_est_rad_s: [f64; AXES],
    /// Adaptive gains `[p, i, d]` per axis (zero for schemes without them).
    pub gains: [[f64; 3]; AXES],
}

/// A servo controller: allocation-free, clock-free, deterministic.
///
/// Realtime methods: [`ServoController::step`]. Non-realtime: everything else.
pub trait ServoController: Send {
    /// Number of axes.
    fn axes(&self) -> usize;
    /// Start from the measured state without a bump: filters primed with the measured
    /// position, integrators and adaptive gains at their initial values.
    fn reset(&mut self, meas: &Measurement);
    /// One tick. `applied_nm` is the torque actually applied over the last period (after
    /// the supervisor's saturation and the DAC's quantisation), which DOB/ESO-type
    /// observers need.
    fn step(
        &mut self,
        meas: &Measurement,
        setpoint: &Setpoint,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError>;
    /// True when [`ControlOutput::gains`] carries adaptive gains worth recording.
    fn has_adaptive_gains(&self) -> bool {
        false
    }
    /// `periods` servo periods passed without a tick (the card missed them): called
    /// before the next `step`, so that estimators difference over the true elapsed time.
    /// Realtime. Default: nothing.
    fn missed_periods(&mut self, periods: u64) {
        let _ = periods;
    }
}

impl<T: ServoController + ?Sized> ServoController for Box<T> {
    fn axes(&self) -> usize {
        (**self).axes()
    }
    fn reset(&mut self, meas: &Measurement) {
        (**self).reset(meas)
    }
    fn step(
        &mut self,
        meas: &Measurement,
        setpoint: &Setpoint,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        (**self).step(meas, setpoint, applied_nm, out)
    }
    fn has_adaptive_gains(&self) -> bool {
        (**self).has_adaptive_gains()
    }
    fn missed_periods(&mut self, periods: u64) {
        (**self).missed_periods(periods)
    }
}
