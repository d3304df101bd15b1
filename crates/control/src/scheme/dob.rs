//! The conventional disturbance observer per axis: the inverse nominal model with a
//! low-pass `Q` (the paper's baseline in Fig. 3).

use serde::{Deserialize, Serialize};

use super::{BuildCompensator, BuildContext, Compensator, CompensatorInput, SpecError, per_axis};
use crate::ControlError;
use crate::dob::{Dob, DobConfig, QOrder};
use crate::servo::{AXES, Measurement};

/// A DOB per axis. Per-axis lists have one entry per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct DobSpec {
    /// Nominal inertia per axis, kg m^2 (paper: `J_DOB` = 2e-4).
    pub nominal_inertia_kg_m2: Vec<f64>,
    /// Nominal viscous friction per axis, N m s/rad (paper: none, 0).
    pub nominal_viscous_nm_s_per_rad: Vec<f64>,
    /// Q-filter bandwidth, Hz (paper: 100), below Nyquist.
    pub bandwidth_hz: f64,
    /// Q-filter order (paper: not given; `first`).
    pub order: QOrder,
}

/// The running compensator of a [`DobSpec`].
#[derive(Debug)]
pub struct DobCompensator {
    axes: usize,
    dob: [Dob; AXES],
}

impl BuildCompensator for DobSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Compensator>, SpecError> {
        let n = ctx.axes;
        let j = per_axis("nominal_inertia_kg_m2", &self.nominal_inertia_kg_m2, n)?;
        let b = per_axis(
            "nominal_viscous_nm_s_per_rad",
            &self.nominal_viscous_nm_s_per_rad,
            n,
        )?;
        let mk = |a: usize| {
            Dob::new(DobConfig {
                nominal_inertia_kg_m2: j[a],
                nominal_viscous_nm_s_per_rad: b[a],
                bandwidth_hz: self.bandwidth_hz,
                order: self.order,
                period_s: ctx.period_s,
            })
            .map_err(|e| {
                SpecError::from_control(e, |f| match f {
                    "nominal_inertia_kg_m2" | "nominal_viscous_nm_s_per_rad" => {
                        Some(format!("{f}[{a}]"))
                    }
                    _ => None,
                })
            })
        };
        let d0 = mk(0)?;
        let d1 = if n > 1 { mk(1)? } else { d0.clone() };
        Ok(Box::new(DobCompensator {
            axes: n.min(AXES),
            dob: [d0, d1],
        }))
    }
}

impl Compensator for DobCompensator {
    fn label(&self) -> &'static str {
        "dob"
    }

    fn reset(&mut self, _meas: &Measurement) {
        for d in self.dob.iter_mut().take(self.axes) {
            d.reset(0.0);
        }
    }

    fn step(
        &mut self,
        input: &CompensatorInput<'_>,
        comp_nm: &mut [f64; AXES],
    ) -> Result<(), ControlError> {
        for (a, c) in comp_nm.iter_mut().enumerate().take(self.axes) {
            // The DOB inverts the nominal model on the torque the feed-forward did not
            // already account for.
            *c = self.dob[a].step(input.vel_est_rad_s[a], input.applied_nm[a] - input.ff_nm[a]);
        }
        Ok(())
    }
}
