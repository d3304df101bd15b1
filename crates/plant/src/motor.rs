//! A single motor: inertia, viscous friction and an external load torque,
//! `J w' = tau - B w + d(t)`, `theta' = w` (the paper's Sec. 4.1 plant).
//!
//! Direct drive: gear ratio 1, so the motor angle is the load angle. The state is
//! integrated with RK4; a sine/step disturbance is evaluated at the RK4 stage times,
//! a random one is held per `advance` (see [`crate::disturbance`]).

use serde::{Deserialize, Serialize};

use crate::Plant;
use crate::clock::SimClock;
use crate::disturbance::{Disturbance, DisturbanceSource};
use crate::error::{PlantError, check_non_negative, check_positive};
use crate::rk4::rk4_step_with_k1;

/// Motor parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    /// Rotor + load inertia `J`, kg m^2. `> 0`. Paper: 3.2964e-4.
    pub inertia_kg_m2: f64,
    /// Viscous friction `B`, N m s/rad. `>= 0`. Paper: 2.7312e-4.
    pub viscous_nm_s_per_rad: f64,
}

impl MotorParams {
    /// The paper's true motor (Sec. 4.1): J = 3.2964e-4 kg m^2, B = 2.7312e-4 N m s/rad.
    pub fn paper() -> Self {
        Self {
            inertia_kg_m2: 3.2964e-4,
            viscous_nm_s_per_rad: 2.7312e-4,
        }
    }

    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_positive("inertia_kg_m2", self.inertia_kg_m2)?;
        check_non_negative("viscous_nm_s_per_rad", self.viscous_nm_s_per_rad)
    }
}

/// The motor plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Motor {
    params: MotorParams,
    disturbance: DisturbanceSource,
    substeps: u32,
    clock: SimClock,
    time_s: f64,
    pos_rad: f64,
    vel_rad_s: f64,
    non_finite_inputs: u64,
}

impl Motor {
    /// Default RK4 sub-steps per `advance`. One is enough: the motor scenario ticks at
    /// 100 kHz (10 us), where `B h / J` is ~1e-5 and an 80 Hz sine has `w h` ~ 5e-3.
    pub const DEFAULT_SUBSTEPS: u32 = 1;

    /// A motor at rest at angle 0. `substeps >= 1` RK4 steps per `advance`.
    pub fn new(
        params: MotorParams,
        disturbance: Disturbance,
        substeps: u32,
    ) -> Result<Self, PlantError> {
        params.validate()?;
        crate::check_substeps(substeps)?;
        let disturbance =
            DisturbanceSource::new(disturbance).map_err(|e| e.within("disturbance"))?;
        Ok(Self {
            params,
            disturbance,
            substeps,
            clock: SimClock::default(),
            time_s: 0.0,
            pos_rad: 0.0,
            vel_rad_s: 0.0,
            non_finite_inputs: 0,
        })
    }

    /// Set angle (rad) and velocity (rad/s). Non-finite values are ignored.
    pub fn set_state(&mut self, pos_rad: f64, vel_rad_s: f64) {
        if pos_rad.is_finite() && vel_rad_s.is_finite() {
            self.pos_rad = pos_rad;
            self.vel_rad_s = vel_rad_s;
        }
    }

    /// The parameters.
    pub fn params(&self) -> &MotorParams {
        &self.params
    }

    /// RK4 sub-steps per `advance`.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Motor angle, rad.
    pub fn position_rad(&self) -> f64 {
        self.pos_rad
    }

    /// Motor velocity, rad/s.
    pub fn velocity_rad_s(&self) -> f64 {
        self.vel_rad_s
    }

    /// How many `advance` calls got a non-finite torque (applied as 0) or a non-finite /
    /// non-positive `dt` (ignored). Non-zero means the caller has a bug.
    pub fn non_finite_inputs(&self) -> u64 {
        self.non_finite_inputs
    }
}

impl Plant for Motor {
    fn axes(&self) -> usize {
        1
    }

    fn advance(&mut self, dt_s: f64, motor_torque_nm: &[f64]) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            self.non_finite_inputs += 1;
            return;
        }
        let mut tau = motor_torque_nm.first().copied().unwrap_or(0.0);
        if !tau.is_finite() {
            self.non_finite_inputs += 1;
            tau = 0.0;
        }
        let h = dt_s / f64::from(self.substeps);
        let inv_j = 1.0 / self.params.inertia_kg_m2;
        let b = self.params.viscous_nm_s_per_rad;
        let t0 = self.time_s;
        let mut x = [self.pos_rad, self.vel_rad_s];
        // d(t) at the RK4 stage times t0 + j h/2; each distinct time sampled once.
        let mut samples = self.disturbance.sampler_cached(t0, 0.5 * h);
        let mut d_start = samples.next_nm();
        for k in 0..self.substeps {
            let t = t0 + f64::from(k) * h;
            let t_mid = t + 0.5 * h;
            let (d_mid, d_end) = (samples.next_nm(), samples.next_nm());
            let k1 = [x[1], (tau - b * x[1] + d_start) * inv_j];
            x = rk4_step_with_k1(
                |t, x| {
                    let d = if t > t_mid { d_end } else { d_mid };
                    [x[1], (tau - b * x[1] + d) * inv_j]
                },
                t,
                &x,
                &k1,
                h,
            );
            d_start = d_end;
        }
        self.pos_rad = x[0];
        self.vel_rad_s = x[1];
        self.clock.advance(dt_s);
        self.time_s = self.clock.now_s();
        self.disturbance.end_tick(dt_s);
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn motor_angle_rad(&self, axis: usize) -> f64 {
        if axis == 0 { self.pos_rad } else { 0.0 }
    }

    fn joint_position_rad(&self, axis: usize) -> f64 {
        self.motor_angle_rad(axis)
    }

    fn joint_velocity_rad_s(&self, axis: usize) -> f64 {
        if axis == 0 { self.vel_rad_s } else { 0.0 }
    }

    fn gear_ratio(&self, _axis: usize) -> f64 {
        1.0
    }

    /// Viscous friction `B w` (positive when it opposes positive motion).
    fn friction_torque_nm(&self, axis: usize) -> f64 {
        if axis == 0 {
            self.params.viscous_nm_s_per_rad * self.vel_rad_s
        } else {
            0.0
        }
    }

    fn disturbance_torque_nm(&self, axis: usize) -> f64 {
        if axis == 0 {
            self.disturbance.torque_nm(self.time_s)
        } else {
            0.0
        }
    }
}
