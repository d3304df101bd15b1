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
    /// `feed_forward` mode only: evaluate the model at the desired velocity this many
    /// ticks ahead, `v_ref + lead_ticks T a_ref` (first-order extrapolation with the
    /// reference acceleration), so that a torque that reaches the plant `d` ticks late
    /// (known command latency) cancels the friction of the motion it meets there.
    /// Optional; default 0 (the paper's structure). At most 16.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lead_ticks: u32,
}

fn is_zero(v: &u32) -> bool {
    *v == 0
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
        if self.lead_ticks > 16 {
            return Err(SpecError::new(
                "lead_ticks",
                format!("at most 16 ticks, got {}", self.lead_ticks),
            ));
        }
        if self.lead_ticks > 0 && self.mode != FrictionCompMode::FeedForward {
            return Err(SpecError::new(
                "lead_ticks",
                "only in `feed_forward` mode (it extrapolates the desired velocity)",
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
            lead_s: f64::from(self.lead_ticks) * ctx.period_s,
        })
    }
}

/// The running feed-forward of a [`FrictionSpec`].
#[derive(Debug, Clone)]
pub struct FrictionFeedForward {
    axes: usize,
    comp: [FrictionCompensator; AXES],
    /// `lead_ticks T`, s.
    lead_s: f64,
}

impl FrictionFeedForward {
    /// Restart the bristle states at rest.
    pub fn reset(&mut self) {
        for c in self.comp.iter_mut().take(self.axes) {
            c.reset();
        }
    }

    /// One tick: the feed-forward torque per axis from the desired (led by `lead_ticks`)
    /// and the estimated velocity (which one drives the model is the spec's `mode`).
    pub fn step(
        &mut self,
        setpoint: &Setpoint,
        vel_est_rad_s: &[f64; AXES],
        ff_nm: &mut [f64; AXES],
    ) {
        for a in 0..self.axes {
            let acc = setpoint.acc_rad_s2[a];
            // (a reference without an acceleration leaves the lead out)
            let v_des = if self.lead_s > 0.0 && acc.is_finite() {
                setpoint.vel_rad_s[a] + self.lead_s * acc
            } else {
                setpoint.vel_rad_s[a]
            };
            ff_nm[a] = self.comp[a].step(v_des, vel_est_rad_s[a]);
        }
    }
}
