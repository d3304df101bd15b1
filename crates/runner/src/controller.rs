//! The controllers the runner closes the loop with: each composes laws from
//! `servolab-control` into one scheme, in joint coordinates and SI units.
//!
//! Plant input convention (docs/algorithm.md): `tau = u + tau_ff - c`, where `u` is the
//! feedback output, `tau_ff` the friction feed-forward and `c` the disturbance
//! compensation. A controller sees measurements (from the encoders) and the reference,
//! never the plant's true state.

use servolab_control::ControlError;
use servolab_control::cascade::Cascade;
use servolab_control::dob::Dob;
use servolab_control::eso::Eso;
use servolab_control::filter::VelocityEstimator;
use servolab_control::friction::FrictionCompensator;
use servolab_control::observer::{ArmObserver, MotorObserver};
use servolab_control::pi::VelocityPi;

/// Axes a controller may drive (the arm has two; the motor uses the first).
pub const AXES: usize = 2;

/// What a controller sees at one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measurement {
    /// Joint angles from the encoders, rad.
    pub pos_rad: [f64; AXES],
}

/// The reference at one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reference {
    /// Joint angle references, rad (the motor: the integral of the velocity reference).
    pub pos_rad: [f64; AXES],
    /// Joint velocity references, rad/s.
    pub vel_rad_s: [f64; AXES],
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
    /// Observer gains `[p, i, d]` per axis (zero for schemes without one).
    pub gains: [[f64; 3]; AXES],
}

/// A servo controller: allocation-free, clock-free, deterministic.
pub trait ServoController {
    /// Number of axes.
    fn axes(&self) -> usize;
    /// Start from the measured state without a bump: filters primed with the measured
    /// position, integrators and adaptive gains at their initial values.
    fn reset(&mut self, meas: &Measurement);
    /// One tick. `applied_nm` is the torque actually applied over the last period (after
    /// the supervisor's saturation), which DOB/ESO-type observers need.
    fn step(
        &mut self,
        meas: &Measurement,
        reference: &Reference,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError>;
}

/// The disturbance compensation of the motor experiment.
#[derive(Debug)]
pub enum MotorCompensation {
    /// None (PI alone).
    None,
    /// Conventional DOB.
    Dob(Dob),
    /// Linear ESO.
    Eso(Eso),
    /// Adaptive open-loop observer.
    Proposed(MotorObserver),
}

/// Velocity PI on an encoder-difference velocity, plus one disturbance compensation.
#[derive(Debug)]
pub struct MotorController {
    /// Velocity estimator (encoder difference + low-pass).
    pub estimator: VelocityEstimator,
    /// Velocity PI.
    pub pi: VelocityPi,
    /// Compensation.
    pub comp: MotorCompensation,
}

impl ServoController for MotorController {
    fn axes(&self) -> usize {
        1
    }

    fn reset(&mut self, meas: &Measurement) {
        self.estimator.reset(meas.pos_rad[0]);
        self.pi.reset();
        match &mut self.comp {
            MotorCompensation::None => {}
            MotorCompensation::Dob(d) => d.reset(0.0),
            MotorCompensation::Eso(e) => e.reset(meas.pos_rad[0], 0.0),
            MotorCompensation::Proposed(o) => o.reset(meas.pos_rad[0], 0.0),
        }
    }

    fn step(
        &mut self,
        meas: &Measurement,
        reference: &Reference,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        let pos = meas.pos_rad[0];
        if !pos.is_finite() {
            return Err(ControlError::NonFiniteInput("pos_rad"));
        }
        let vel = self.estimator.update(pos);
        let u = self.pi.step(reference.vel_rad_s[0], vel);
        let mut gains = [0.0; 3];
        let c = match &mut self.comp {
            MotorCompensation::None => 0.0,
            MotorCompensation::Dob(d) => d.step(vel, applied_nm[0]),
            MotorCompensation::Eso(e) => e.step(pos, applied_nm[0]).disturbance_nm,
            MotorCompensation::Proposed(o) => {
                let r = o.step(pos, vel, u)?;
                gains = o.gains();
                r.compensation_nm
            }
        };
        *out = ControlOutput {
            u_nm: [u, 0.0],
            ff_nm: [0.0; AXES],
            comp_nm: [c, 0.0],
            torque_nm: [u - c, 0.0],
            vel_est_rad_s: [vel, 0.0],
            gains: [gains, [0.0; 3]],
        };
        Ok(())
    }
}

/// The disturbance compensation of the circle experiment.
#[derive(Debug)]
pub enum ArmCompensation {
    /// None.
    None,
    /// Adaptive open-loop observer over both joints.
    Proposed(Box<ArmObserver>),
    /// One linear ESO per joint.
    Eso([Eso; 2]),
}

/// Most ticks of known command latency the observer's nominal model can be delayed by.
pub const MAX_NOMINAL_DELAY_TICKS: usize = 16;

/// A fixed-length delay line of joint torques (no allocation): `push(u_k)` returns
/// `u_{k-d}`, zero before the first `d` pushes (the plant got no torque before start).
#[derive(Debug, Clone, Copy)]
pub struct DelayLine {
    buf: [[f64; AXES]; MAX_NOMINAL_DELAY_TICKS + 1],
    delay: usize,
    head: usize,
}

impl DelayLine {
    /// A line of `delay_ticks` (clamped to [`MAX_NOMINAL_DELAY_TICKS`]).
    pub fn new(delay_ticks: usize) -> Self {
        DelayLine {
            buf: [[0.0; AXES]; MAX_NOMINAL_DELAY_TICKS + 1],
            delay: delay_ticks.min(MAX_NOMINAL_DELAY_TICKS),
            head: 0,
        }
    }

    /// Forget the history (all zero).
    pub fn reset(&mut self) {
        *self = DelayLine::new(self.delay);
    }

    /// Store `x` and return the value pushed `delay` ticks ago.
    pub fn push(&mut self, x: [f64; AXES]) -> [f64; AXES] {
        let n = self.buf.len();
        self.buf[self.head] = x;
        let out = self.buf[(self.head + n - self.delay) % n];
        self.head = (self.head + 1) % n;
        out
    }
}

/// The industrial cascade per joint, optional LuGre friction feed-forward, and an
/// optional disturbance compensation.
#[derive(Debug)]
pub struct ArmController {
    /// One cascade per joint.
    pub cascade: [Cascade; 2],
    /// Friction compensation per joint.
    pub friction: Option<[FrictionCompensator; 2]>,
    /// Compensation.
    pub comp: ArmCompensation,
    /// Delays the feedback output `u` on its way into the observer's nominal model by the
    /// command path's known latency, so that the nominal arm is driven by the torque the
    /// real arm is receiving now (0 ticks: `u_k` drives the nominal over `[k, k+1]`).
    pub nominal_delay: DelayLine,
}

impl ServoController for ArmController {
    fn axes(&self) -> usize {
        2
    }

    fn reset(&mut self, meas: &Measurement) {
        for (c, &q) in self.cascade.iter_mut().zip(meas.pos_rad.iter()) {
            c.reset(q);
        }
        if let Some(f) = &mut self.friction {
            for fc in f.iter_mut() {
                fc.reset();
            }
        }
        match &mut self.comp {
            ArmCompensation::None => {}
            ArmCompensation::Proposed(o) => {
                o.reset(meas.pos_rad, [0.0; 2]);
                self.nominal_delay.reset();
            }
            ArmCompensation::Eso(e) => {
                for (eso, &q) in e.iter_mut().zip(meas.pos_rad.iter()) {
                    eso.reset(q, 0.0);
                }
            }
        }
    }

    fn step(
        &mut self,
        meas: &Measurement,
        reference: &Reference,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        if !(meas.pos_rad[0].is_finite() && meas.pos_rad[1].is_finite()) {
            return Err(ControlError::NonFiniteInput("pos_rad"));
        }
        let mut u = [0.0; 2];
        let mut vel = [0.0; 2];
        for j in 0..2 {
            let o = self.cascade[j].step(
                reference.pos_rad[j],
                reference.vel_rad_s[j],
                meas.pos_rad[j],
            );
            u[j] = o.torque_nm;
            vel[j] = o.velocity_est_rad_s;
        }
        let mut ff = [0.0; 2];
        if let Some(f) = &mut self.friction {
            for j in 0..2 {
                ff[j] = f[j].step(reference.vel_rad_s[j], vel[j]);
            }
        }
        let mut gains = [[0.0; 3]; 2];
        let comp = match &mut self.comp {
            ArmCompensation::None => [0.0; 2],
            ArmCompensation::Proposed(o) => {
                let u_nominal = self.nominal_delay.push(u);
                let r = o.step(meas.pos_rad, vel, u_nominal)?;
                gains = o.gains();
                r.compensation_nm
            }
            ArmCompensation::Eso(e) => [
                e[0].step(meas.pos_rad[0], applied_nm[0] - ff[0])
                    .disturbance_nm,
                e[1].step(meas.pos_rad[1], applied_nm[1] - ff[1])
                    .disturbance_nm,
            ],
        };
        *out = ControlOutput {
            u_nm: u,
            ff_nm: ff,
            comp_nm: comp,
            torque_nm: [u[0] + ff[0] - comp[0], u[1] + ff[1] - comp[1]],
            vel_est_rad_s: vel,
            gains,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `push(u_k)` returns `u_{k-d}`: zero for the first `d` ticks (no torque before the
    /// start), then the input exactly `d` ticks late; `d = 0` passes the input through.
    #[test]
    fn delay_line_delays_by_exactly_d_ticks() {
        for d in [0usize, 1, 2, 5, MAX_NOMINAL_DELAY_TICKS] {
            let mut line = DelayLine::new(d);
            for k in 0..40usize {
                let x = [k as f64 + 1.0, -(k as f64) - 1.0];
                let y = line.push(x);
                if k < d {
                    assert_eq!(y, [0.0, 0.0], "d={d} k={k}");
                } else {
                    assert_eq!(y, [(k - d) as f64 + 1.0, -((k - d) as f64) - 1.0]);
                }
            }
            line.reset();
            assert_eq!(
                line.push([7.0, 7.0]),
                if d == 0 { [7.0, 7.0] } else { [0.0; 2] }
            );
        }
        assert_eq!(
            DelayLine::new(1000).delay,
            MAX_NOMINAL_DELAY_TICKS,
            "clamped"
        );
    }
}
