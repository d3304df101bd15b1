//! LuGre friction feed-forward per axis with identified parameters, reflected through
//! each axis' gear ratio exactly as the plant's friction is.

use serde::{Deserialize, Serialize};
use servolab_plant::{LuGreParams, PlantError};

use super::{BuildContext, SpecError};
use crate::friction::{FrictionCompConfig, FrictionCompMode, FrictionCompensator};
use crate::servo::{AXES, Setpoint};

/// Friction feed-forward: one identified LuGre model per axis (motor-shaft units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// Which velocity drives the model: `feed_forward` (desired) or `observer` (measured).
    pub mode: FrictionCompMode,
    /// Identified LuGre parameters per axis, on the motor shaft (paper: Table 2).
    pub identified: Vec<LuGreParams>,
}

/// A [`PlantError`] as a spec error under `prefix`.
pub(crate) fn plant_error(e: PlantError, prefix: &str) -> SpecError {
    match e {
        PlantError::InvalidParameter { field, problem } => {
            SpecError::new(format!("{prefix}.{field}"), problem)
        }
        other => SpecError::new(prefix, other.to_string()),
    }
}

impl FrictionSpec {
    /// Build the feed-forward for `ctx`.
    pub fn build(&self, ctx: &BuildContext) -> Result<FrictionFeedForward, SpecError> {
        if self.identified.len() != ctx.axes {
            return Err(SpecError::new(
                "identified",
                format!(
                    "needs {} LuGre parameter sets (one per axis), got {}",
                    ctx.axes,
                    self.identified.len()
                ),
            ));
        }
        let mk = |j: usize| -> Result<FrictionCompensator, SpecError> {
            let lugre = self.identified[j];
            lugre
                .validate()
                .map_err(|e| plant_error(e, &format!("identified[{j}]")))?;
            FrictionCompensator::new(FrictionCompConfig {
                lugre,
                gear_ratio: ctx.gear_ratio(j),
                mode: self.mode,
                period_s: ctx.period_s,
            })
            .map_err(|e| SpecError::from_control(e, |_| None))
        };
        let c0 = mk(0)?;
        let c1 = if ctx.axes > 1 { mk(1)? } else { c0.clone() };
        Ok(FrictionFeedForward {
            axes: ctx.axes.min(AXES),
            comp: [c0, c1],
        })
    }
}

/// The running feed-forward of a [`FrictionSpec`].
#[derive(Debug, Clone)]
pub struct FrictionFeedForward {
    axes: usize,
    comp: [FrictionCompensator; AXES],
}

impl FrictionFeedForward {
    /// Restart the bristle states at rest.
    pub fn reset(&mut self) {
        for c in self.comp.iter_mut().take(self.axes) {
            c.reset();
        }
    }

    /// One tick: the feed-forward torque per axis from the desired and the estimated
    /// velocity (which one drives the model is the spec's `mode`).
    pub fn step(
        &mut self,
        setpoint: &Setpoint,
        vel_est_rad_s: &[f64; AXES],
        ff_nm: &mut [f64; AXES],
    ) {
        for a in 0..self.axes {
            ff_nm[a] = self.comp[a].step(setpoint.vel_rad_s[a], vel_est_rad_s[a]);
        }
    }
}
