//! Helpers shared by the `hal_*` integration tests: two tiny plants whose motion is
//! known in closed form, and a bring-up helper that uses the card only through the
//! `MotionCard` trait.
#![allow(dead_code)]

use servolab_hal::{CardConfig, Command, MotionCard};
use servolab_plant::Plant;

/// Frictionless inertias, one per axis, integrated exactly under zero-order hold:
/// `theta += w dt + tau/J dt^2/2`, `w += tau/J dt`. Lets a test predict the angle a
/// given torque produces without trusting an integrator.
#[derive(Debug, Clone)]
pub struct Inertia {
    pub inertia_kg_m2: f64,
    pub axes: usize,
    pub time_s: f64,
    pub angle_rad: [f64; 2],
    pub velocity_rad_s: [f64; 2],
}

impl Inertia {
    pub fn new(axes: usize, inertia_kg_m2: f64) -> Self {
        Inertia {
            inertia_kg_m2,
            axes,
            time_s: 0.0,
            angle_rad: [0.0; 2],
            velocity_rad_s: [0.0; 2],
        }
    }
}

impl Plant for Inertia {
    fn axes(&self) -> usize {
        self.axes
    }
    fn advance(&mut self, dt_s: f64, motor_torque_nm: &[f64]) {
        for axis in 0..self.axes {
            let acc = motor_torque_nm.get(axis).copied().unwrap_or(0.0) / self.inertia_kg_m2;
            self.angle_rad[axis] += self.velocity_rad_s[axis] * dt_s + 0.5 * acc * dt_s * dt_s;
            self.velocity_rad_s[axis] += acc * dt_s;
        }
        self.time_s += dt_s;
    }
    fn time_s(&self) -> f64 {
        self.time_s
    }
    fn motor_angle_rad(&self, axis: usize) -> f64 {
        self.angle_rad.get(axis).copied().unwrap_or(0.0)
    }
    fn joint_position_rad(&self, axis: usize) -> f64 {
        self.motor_angle_rad(axis)
    }
    fn joint_velocity_rad_s(&self, axis: usize) -> f64 {
        self.velocity_rad_s.get(axis).copied().unwrap_or(0.0)
    }
    fn gear_ratio(&self, _axis: usize) -> f64 {
        1.0
    }
    fn friction_torque_nm(&self, _axis: usize) -> f64 {
        0.0
    }
    fn disturbance_torque_nm(&self, _axis: usize) -> f64 {
        0.0
    }
}

/// A plant whose motor angles follow a fixed function of time, whatever the torque:
/// `offset + rate t + amplitude sin(omega t)` per axis. Lets a test sweep the encoder
/// over any angles it likes (negative, huge, slow ramps).
#[derive(Debug, Clone)]
pub struct Scripted {
    pub axes: usize,
    pub time_s: f64,
    pub offset_rad: [f64; 2],
    pub rate_rad_s: [f64; 2],
    pub amplitude_rad: [f64; 2],
    pub omega_rad_s: f64,
}

impl Scripted {
    /// A ramp `offset + rate t` on every axis.
    pub fn ramp(axes: usize, offset_rad: f64, rate_rad_s: f64) -> Self {
        Scripted {
            axes,
            time_s: 0.0,
            offset_rad: [offset_rad; 2],
            rate_rad_s: [rate_rad_s; 2],
            amplitude_rad: [0.0; 2],
            omega_rad_s: 0.0,
        }
    }
}

impl Plant for Scripted {
    fn axes(&self) -> usize {
        self.axes
    }
    fn advance(&mut self, dt_s: f64, _motor_torque_nm: &[f64]) {
        self.time_s += dt_s;
    }
    fn time_s(&self) -> f64 {
        self.time_s
    }
    fn motor_angle_rad(&self, axis: usize) -> f64 {
        let i = axis.min(1);
        self.offset_rad[i]
            + self.rate_rad_s[i] * self.time_s
            + self.amplitude_rad[i] * (self.omega_rad_s * self.time_s).sin()
    }
    fn joint_position_rad(&self, axis: usize) -> f64 {
        self.motor_angle_rad(axis)
    }
    fn joint_velocity_rad_s(&self, _axis: usize) -> f64 {
        0.0
    }
    fn gear_ratio(&self, _axis: usize) -> f64 {
        1.0
    }
    fn friction_torque_nm(&self, _axis: usize) -> f64 {
        0.0
    }
    fn disturbance_torque_nm(&self, _axis: usize) -> f64 {
        0.0
    }
}

/// The encoder reading the card must report for a motor angle: the specification.
pub fn expected_count(angle_rad: f64, counts_per_rev: u32) -> i64 {
    (angle_rad * f64::from(counts_per_rev) / std::f64::consts::TAU).floor() as i64
}

/// Configure with every axis at `period_ns` and `watchdog_ticks`, enable, write zero,
/// start. Returns the config used.
pub fn bring_up<C: MotionCard>(card: &mut C, period_ns: u64, watchdog_ticks: u32) -> CardConfig
where
    C::Error: std::fmt::Debug,
{
    let cfg = CardConfig::matching(&card.capabilities(), period_ns, watchdog_ticks);
    card.configure(&cfg).unwrap();
    card.enable().unwrap();
    card.write(&Command::zero(cfg.axes)).unwrap();
    card.start().unwrap();
    cfg
}

/// A command with `volts` on every one of `axes` axes.
pub fn command(axes: usize, volts: &[f64]) -> Command {
    let mut c = Command::zero(axes);
    c.dac_v[..volts.len()].copy_from_slice(volts);
    c
}
