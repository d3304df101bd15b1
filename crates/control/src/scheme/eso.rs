//! A linear extended-state observer per axis (LADRC-style), registered as a
//! disturbance compensator: `c = f_hat / b0`.

use serde::{Deserialize, Serialize};

use super::{BuildCompensator, BuildContext, Compensator, CompensatorInput, SpecError, per_axis};
use crate::ControlError;
use crate::eso::{Eso, EsoConfig};
use crate::servo::{AXES, Measurement};

/// A third-order linear ESO per axis, all poles at `-2 pi observer_bandwidth_hz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct EsoSpec {
    /// Observer bandwidth, Hz, below Nyquist.
    pub observer_bandwidth_hz: f64,
    /// Nominal inertia per axis, kg m^2 (`b0 = 1 / J`). Optional; default: the nominal
    /// arm's `M_jj` at the start pose (the inertia the cascade is tuned against).
    /// Required for the motor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_inertia_kg_m2: Option<Vec<f64>>,
}

/// The running compensator of an [`EsoSpec`].
#[derive(Debug)]
pub struct EsoCompensator {
    axes: usize,
    eso: [Eso; AXES],
}

impl BuildCompensator for EsoSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Compensator>, SpecError> {
        let n = ctx.axes;
        let inertia = match (&self.nominal_inertia_kg_m2, ctx.tuning_inertia_kg_m2()) {
            (Some(j), _) => per_axis("nominal_inertia_kg_m2", j, n)?,
            (None, Some(j)) => j,
            (None, None) => {
                return Err(SpecError::new(
                    "nominal_inertia_kg_m2",
                    "needed: this rig has no model to take the inertia from",
                ));
            }
        };
        let mk = |a: usize| {
            if !(inertia[a].is_finite() && inertia[a] > 0.0) {
                return Err(SpecError::new(
                    format!("nominal_inertia_kg_m2[{a}]"),
                    format!("must be finite and > 0, got {}", inertia[a]),
                ));
            }
            Eso::new(EsoConfig {
                b0_per_kg_m2: 1.0 / inertia[a],
                observer_bandwidth_hz: self.observer_bandwidth_hz,
                period_s: ctx.period_s,
            })
            .map_err(|e| {
                SpecError::from_control(e, |f| {
                    (f == "b0_per_kg_m2").then(|| format!("nominal_inertia_kg_m2[{a}]"))
                })
            })
        };
        let e0 = mk(0)?;
        let e1 = if n > 1 { mk(1)? } else { e0.clone() };
        Ok(Box::new(EsoCompensator {
            axes: n.min(AXES),
            eso: [e0, e1],
        }))
    }
}

impl Compensator for EsoCompensator {
    fn label(&self) -> &'static str {
        "eso"
    }

    fn reset(&mut self, meas: &Measurement) {
        for a in 0..self.axes {
            self.eso[a].reset(meas.pos_rad[a], 0.0);
        }
    }

    fn step(
        &mut self,
        input: &CompensatorInput<'_>,
        comp_nm: &mut [f64; AXES],
    ) -> Result<(), ControlError> {
        for (a, c) in comp_nm.iter_mut().enumerate().take(self.axes) {
            // The ESO estimates what the feed-forward did not already cancel.
            *c = self.eso[a]
                .step(input.meas.pos_rad[a], input.applied_nm[a] - input.ff_nm[a])
                .disturbance_nm;
        }
        Ok(())
    }
}
