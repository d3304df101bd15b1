//! The paper's adaptive open-loop observer as a disturbance compensator: the motor
//! observer on a motor rig, the two-joint observer on the arm, one spec for both.

use serde::{Deserialize, Serialize};

use super::{BuildCompensator, BuildContext, Compensator, CompensatorInput, RigModel, SpecError};
use crate::ControlError;
use crate::delay::{DelayLine, MAX_DELAY_TICKS};
use crate::observer::{
    AdaptiveLawConfig, ArmObserver, ArmObserverConfig, GammaType, MotorObserver,
    MotorObserverConfig, MotorOutput,
};
use crate::servo::{AXES, Measurement};

/// The adaptive open-loop observer. Gain lists are per axis, each the `[p, i, d]`
/// prefix the law's `gamma_type` uses (`p`: 1 entry, `pi`: 2, `pid`: 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ObserverSpec {
    /// Lower bounds of the projection box per axis (paper, arm: `[[20, 6, 10], [10, 5,
    /// 4]]`; motor: `[[10, 5]]`).
    pub gamma_min: Vec<Vec<f64>>,
    /// Upper bounds per axis (paper, arm: `[[60, 30, 50], [50, 20, 40]]`; motor:
    /// `[[60, 40]]`).
    pub gamma_max: Vec<Vec<f64>>,
    /// Initial gains per axis, within the box.
    pub gamma_init: Vec<Vec<f64>>,
    /// Known command-path latency, ticks, by which the feedback output is delayed on its
    /// way into the nominal model (so the nominal plant sees the torque the real one
    /// gets). Optional; default 0 (the paper's structure). At most 16.
    #[serde(default)]
    pub nominal_input_delay_ticks: u32,
    /// Motor rig only: nominal inertia `J_n`, kg m^2 (paper: 2.747e-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_inertia_kg_m2: Option<f64>,
    /// Motor rig only: nominal viscous friction `B_n`, N m s/rad (paper: 2.7312e-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_viscous_nm_s_per_rad: Option<f64>,
    /// Motor rig only: the regulated output. Optional; default `velocity` (the reading
    /// this project implements; `position` for comparison).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<MotorOutput>,
    /// The adaptive law, robust term and target error dynamics (shared by every axis).
    pub law: AdaptiveLawConfig,
}

/// How many `[p, i, d]` entries a gain structure uses.
fn gamma_len(t: GammaType) -> usize {
    t.active().iter().filter(|a| **a).count()
}

impl ObserverSpec {
    /// The per-axis gain boxes as `[p, i, d]` arrays (unused entries zero).
    fn boxes(&self, axes: usize) -> Result<[[[f64; 3]; AXES]; 3], SpecError> {
        let n = gamma_len(self.law.gamma_type);
        let mut out = [[[0.0; 3]; AXES]; 3];
        for (k, (name, g)) in [
            ("gamma_min", &self.gamma_min),
            ("gamma_max", &self.gamma_max),
            ("gamma_init", &self.gamma_init),
        ]
        .into_iter()
        .enumerate()
        {
            if g.len() != axes {
                return Err(SpecError::new(
                    name,
                    format!("needs {axes} gain lists (one per axis), got {}", g.len()),
                ));
            }
            for (a, v) in g.iter().enumerate() {
                if v.len() != n {
                    return Err(SpecError::new(
                        format!("{name}[{a}]"),
                        format!(
                            "gamma_type `{:?}` needs {n} entries ([p, i, d] prefix), got {}",
                            self.law.gamma_type,
                            v.len()
                        ),
                    ));
                }
                // A configured box lies in Gamma >= 0: the compensation opposes the
                // estimated disturbance, and a negative gain would turn it around (the
                // laws themselves accept any box, for studies of the law alone).
                if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| **x < 0.0) {
                    return Err(SpecError::new(
                        format!("{name}[{a}][{i}]"),
                        format!(
                            "must be >= 0 (a negative gain turns the compensation around), got {x}"
                        ),
                    ));
                }
                out[k][a][..n].copy_from_slice(v);
            }
        }
        Ok(out)
    }
}

/// The law's error field (e.g. `gamma_min[0][1]`, `a_k_lower_row`) as a spec path: gain
/// boxes keep their name, law fields go under `law`.
fn rename(field: &str) -> Option<String> {
    if field.starts_with("gamma_") {
        None
    } else {
        Some(format!("law.{field}"))
    }
}

// The compensator lives in a `Box<dyn Compensator>` already: no need to box a variant.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
enum Inner {
    Motor(MotorObserver),
    Arm(ArmObserver),
}

/// The running compensator of an [`ObserverSpec`].
#[derive(Debug)]
pub struct ObserverCompensator {
    inner: Inner,
    /// Delays the feedback output on its way into the nominal model by the command
    /// path's known latency (0 ticks: `u_k` drives the nominal over `[k, k+1]`).
    nominal_delay: DelayLine,
}

impl BuildCompensator for ObserverSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Compensator>, SpecError> {
        if self.nominal_input_delay_ticks as usize > MAX_DELAY_TICKS {
            return Err(SpecError::new(
                "nominal_input_delay_ticks",
                format!(
                    "at most {MAX_DELAY_TICKS} ticks (the delay line's length), got {}",
                    self.nominal_input_delay_ticks
                ),
            ));
        }
        let [min, max, init] = self.boxes(ctx.axes)?;
        let motor_only = |field: &str, present: bool| {
            if present {
                Err(SpecError::new(field, "only for a motor rig"))
            } else {
                Ok(())
            }
        };
        let inner = match ctx.rig {
            RigModel::Motor => {
                let need = |field: &str, v: Option<f64>| {
                    v.ok_or_else(|| SpecError::new(field, "needed for a motor rig"))
                };
                let cfg = MotorObserverConfig {
                    period_s: ctx.period_s,
                    nominal_inertia_kg_m2: need(
                        "nominal_inertia_kg_m2",
                        self.nominal_inertia_kg_m2,
                    )?,
                    nominal_viscous_nm_s_per_rad: need(
                        "nominal_viscous_nm_s_per_rad",
                        self.nominal_viscous_nm_s_per_rad,
                    )?,
                    output: self.output.unwrap_or(MotorOutput::Velocity),
                    gamma_init: init[0],
                    gamma_min: min[0],
                    gamma_max: max[0],
                    law: self.law,
                };
                // The motor observer names its gains `gamma_min[k]`; the spec lists them
                // per axis.
                Inner::Motor(MotorObserver::new(cfg).map_err(|e| {
                    SpecError::from_control(e, |f| {
                        if f.starts_with("gamma_") {
                            f.find('[').map(|i| format!("{}[0]{}", &f[..i], &f[i..]))
                        } else {
                            rename(f)
                        }
                    })
                })?)
            }
            RigModel::Arm { nominal, .. } => {
                motor_only(
                    "nominal_inertia_kg_m2",
                    self.nominal_inertia_kg_m2.is_some(),
                )?;
                motor_only(
                    "nominal_viscous_nm_s_per_rad",
                    self.nominal_viscous_nm_s_per_rad.is_some(),
                )?;
                motor_only("output", self.output.is_some())?;
                let cfg = ArmObserverConfig {
                    period_s: ctx.period_s,
                    nominal: nominal.without_friction(),
                    gamma_init: [init[0], init[1]],
                    gamma_min: [min[0], min[1]],
                    gamma_max: [max[0], max[1]],
                    law: self.law,
                };
                Inner::Arm(ArmObserver::new(cfg).map_err(|e| SpecError::from_control(e, rename))?)
            }
        };
        Ok(Box::new(ObserverCompensator {
            inner,
            nominal_delay: DelayLine::new(self.nominal_input_delay_ticks as usize),
        }))
    }
}

impl Compensator for ObserverCompensator {
    fn label(&self) -> &'static str {
        "proposed"
    }

    fn reset(&mut self, meas: &Measurement) {
        match &mut self.inner {
            Inner::Motor(o) => o.reset(meas.pos_rad[0], 0.0),
            Inner::Arm(o) => o.reset(meas.pos_rad, [0.0; 2]),
        }
        self.nominal_delay.reset();
    }

    fn step(
        &mut self,
        input: &CompensatorInput<'_>,
        comp_nm: &mut [f64; AXES],
    ) -> Result<(), ControlError> {
        let u_nominal = self.nominal_delay.push(input.u_nm);
        match &mut self.inner {
            Inner::Motor(o) => {
                let r = o.step(input.meas.pos_rad[0], input.vel_est_rad_s[0], u_nominal[0])?;
                comp_nm[0] = r.compensation_nm;
            }
            Inner::Arm(o) => {
                let r = o.step(input.meas.pos_rad, input.vel_est_rad_s, u_nominal)?;
                *comp_nm = r.compensation_nm;
            }
        }
        Ok(())
    }

    fn gains(&self) -> Option<[[f64; 3]; AXES]> {
        Some(match &self.inner {
            Inner::Motor(o) => [o.gains(), [0.0; 3]],
            Inner::Arm(o) => o.gains(),
        })
    }

    fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES] {
        match &self.inner {
            Inner::Motor(o) => [o.config().velocity_gain_nm_s_per_rad(), 0.0],
            Inner::Arm(o) => o.config().velocity_gain_nm_s_per_rad(),
        }
    }

    fn describe(&self, lines: &mut Vec<String>) {
        let (law, p) = match &self.inner {
            Inner::Motor(o) => (o.config().law, o.p_matrix()),
            Inner::Arm(o) => (o.config().law, o.p_matrix()),
        };
        let a = law.a_k_lower_row;
        let q = law.q_lyapunov;
        lines.push(format!(
            "observer: A_k = [[0, 1], [{}, {}]], Q = [[{}, {}], [{}, {}]], P = [[{:.4}, {:.4}], [{:.4}, {:.4}]]",
            a[0], a[1], q[0][0], q[0][1], q[1][0], q[1][1], p[0][0], p[0][1], p[1][0], p[1][1]
        ));
        if self.nominal_delay.delay_ticks() > 0 {
            lines.push(format!(
                "observer: nominal model driven by the feedback output delayed {} ticks",
                self.nominal_delay.delay_ticks()
            ));
        }
    }
}
