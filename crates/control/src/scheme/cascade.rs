//! The industrial position/velocity cascade per joint, tuned by loop bandwidths against
//! the diagonal joint inertia (Table 3's "PI").

use serde::{Deserialize, Serialize};

use super::{BuildContext, BuildFeedback, FeedbackLaw, FeedbackOutput, SpecError, per_axis};
use crate::analysis::FeedbackModel;
use crate::cascade::{Cascade, CascadeConfig};
use crate::filter::below_nyquist;
use crate::servo::{AXES, Measurement, Setpoint};

/// Position P(I) with velocity feed-forward into a velocity PI on a filtered
/// encoder-difference velocity, one per axis. Per-axis lists have one entry per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct CascadeSpec {
    /// Position-loop bandwidth per axis, Hz (`kp_pos = 2 pi f`), below Nyquist.
    pub position_bandwidth_hz: Vec<f64>,
    /// Position-loop integral gain per axis, 1/s^2 (0 = P only).
    pub ki_pos_per_s2: Vec<f64>,
    /// Velocity-loop bandwidth per axis, Hz (`kp_vel = 2 pi f J`), below Nyquist.
    pub velocity_bandwidth_hz: Vec<f64>,
    /// Cut-off of the encoder-difference velocity filter, Hz, below Nyquist.
    pub velocity_filter_hz: f64,
    /// Limit of the velocity command per axis, rad/s.
    pub velocity_limit_rad_s: Vec<f64>,
    /// Inertia per axis the loops are tuned against, kg m^2. Optional; default: the
    /// nominal arm's `M_jj` at the start pose of the reference (required for the motor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<Vec<f64>>,
}

/// The running law of a [`CascadeSpec`].
#[derive(Debug)]
pub struct CascadeFeedback {
    axes: usize,
    cascade: [Cascade; AXES],
}

impl BuildFeedback for CascadeSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn FeedbackLaw>, SpecError> {
        let n = ctx.axes;
        let pos_bw = per_axis("position_bandwidth_hz", &self.position_bandwidth_hz, n)?;
        let ki_pos = per_axis("ki_pos_per_s2", &self.ki_pos_per_s2, n)?;
        let vel_bw = per_axis("velocity_bandwidth_hz", &self.velocity_bandwidth_hz, n)?;
        let vel_lim = per_axis("velocity_limit_rad_s", &self.velocity_limit_rad_s, n)?;
        let inertia = match (&self.inertia_kg_m2, ctx.tuning_inertia_kg_m2()) {
            (Some(j), _) => per_axis("inertia_kg_m2", j, n)?,
            (None, Some(j)) => j,
            (None, None) => {
                return Err(SpecError::new(
                    "inertia_kg_m2",
                    "needed: this rig has no model to take the tuning inertia from",
                ));
            }
        };
        let mk = |j: usize| -> Result<Cascade, SpecError> {
            // A loop bandwidth at or past Nyquist cannot be realised by a sampled loop
            // (and an absurd one overflows the derived gains to infinity).
            for (name, f) in [
                ("position_bandwidth_hz", pos_bw[j]),
                ("velocity_bandwidth_hz", vel_bw[j]),
            ] {
                below_nyquist("", f, ctx.period_s)
                    .map_err(|e| SpecError::from_control(e, |_| Some(format!("{name}[{j}]"))))?;
            }
            let mut cfg = CascadeConfig::from_bandwidths(
                inertia[j],
                pos_bw[j],
                vel_bw[j],
                self.velocity_filter_hz,
                ctx.torque_limit_nm[j],
                ctx.period_s,
            );
            cfg.ki_pos_per_s2 = ki_pos[j];
            cfg.velocity_limit_rad_s = vel_lim[j];
            Cascade::new(cfg).map_err(|e| {
                SpecError::from_control(e, |f| match f {
                    "kp_pos_per_s" => Some(format!("position_bandwidth_hz[{j}]")),
                    "kp_vel_nm_s_per_rad" | "ki_vel_nm_per_rad" => {
                        Some(format!("velocity_bandwidth_hz[{j}]"))
                    }
                    "ki_pos_per_s2" | "velocity_limit_rad_s" => Some(format!("{f}[{j}]")),
                    _ => None,
                })
            })
        };
        let c0 = mk(0)?;
        let c1 = if n > 1 { mk(1)? } else { c0.clone() };
        Ok(Box::new(CascadeFeedback {
            axes: n.min(AXES),
            cascade: [c0, c1],
        }))
    }
}

impl FeedbackLaw for CascadeFeedback {
    fn label(&self) -> &'static str {
        "pi"
    }

    fn reset(&mut self, meas: &Measurement) {
        for a in 0..self.axes {
            self.cascade[a].reset(meas.pos_rad[a]);
        }
    }

    fn step(&mut self, meas: &Measurement, setpoint: &Setpoint, out: &mut FeedbackOutput) {
        for a in 0..self.axes {
            let o =
                self.cascade[a].step(setpoint.pos_rad[a], setpoint.vel_rad_s[a], meas.pos_rad[a]);
            out.u_nm[a] = o.torque_nm;
            out.vel_est_rad_s[a] = o.velocity_est_rad_s;
        }
    }

    fn skip_periods(&mut self, periods: u64) {
        for c in self.cascade.iter_mut().take(self.axes) {
            c.skip_periods(periods);
        }
    }

    fn loop_model(&self, axis: usize) -> Option<FeedbackModel> {
        let c = self
            .cascade
            .get(axis)
            .filter(|_| axis < self.axes)?
            .config();
        Some(FeedbackModel::Cascade {
            kp_pos_per_s: c.kp_pos_per_s,
            ki_pos_per_s2: c.ki_pos_per_s2,
            kp_vel_nm_s_per_rad: c.kp_vel_nm_s_per_rad,
            ki_vel_nm_per_rad: c.ki_vel_nm_per_rad,
            velocity_filter_hz: c.velocity_filter_hz,
        })
    }

    fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES] {
        let mut g = [0.0; AXES];
        for (a, gain) in g.iter_mut().enumerate().take(self.axes) {
            *gain = self.cascade[a].config().kp_vel_nm_s_per_rad;
        }
        g
    }
}
