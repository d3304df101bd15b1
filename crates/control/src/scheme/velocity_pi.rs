//! The velocity PI feedback: a filtered encoder-difference velocity into a PI per axis
//! (the paper's motor loop, Sec. 4.1).

use serde::{Deserialize, Serialize};

use super::{BuildContext, BuildFeedback, FeedbackLaw, FeedbackOutput, SpecError};
use crate::analysis::FeedbackModel;
use crate::filter::VelocityEstimator;
use crate::pi::{VelocityPi, VelocityPiConfig};
use crate::servo::{AXES, Measurement, Setpoint};

/// Velocity PI, the same gains on every axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct VelocityPiSpec {
    /// Proportional gain on the velocity error, N m s/rad (paper: 2).
    pub kp_nm_s_per_rad: f64,
    /// Integral gain, N m/rad (paper: 0.8).
    pub ki_nm_per_rad: f64,
    /// Cut-off of the first-order filter on the encoder-difference velocity, Hz (below
    /// the Nyquist frequency).
    pub velocity_filter_hz: f64,
}

/// The running law of a [`VelocityPiSpec`].
#[derive(Debug)]
pub struct VelocityPiFeedback {
    axes: usize,
    estimator: [VelocityEstimator; AXES],
    pi: [VelocityPi; AXES],
    kp_nm_s_per_rad: f64,
    ki_nm_per_rad: f64,
    velocity_filter_hz: f64,
}

impl BuildFeedback for VelocityPiSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn FeedbackLaw>, SpecError> {
        let mk = |a: usize| -> Result<(VelocityEstimator, VelocityPi), SpecError> {
            let est = VelocityEstimator::new(self.velocity_filter_hz, ctx.period_s)
                .map_err(|e| SpecError::from_control(e, |_| Some("velocity_filter_hz".into())))?;
            let pi = VelocityPi::new(VelocityPiConfig {
                kp_nm_s_per_rad: self.kp_nm_s_per_rad,
                ki_nm_per_rad: self.ki_nm_per_rad,
                torque_limit_nm: ctx.torque_limit_nm[a],
                period_s: ctx.period_s,
            })
            .map_err(|e| SpecError::from_control(e, |_| None))?;
            Ok((est, pi))
        };
        let (e0, p0) = mk(0)?;
        let (e1, p1) = if ctx.axes > 1 {
            mk(1)?
        } else {
            (e0.clone(), p0.clone())
        };
        Ok(Box::new(VelocityPiFeedback {
            axes: ctx.axes.min(AXES),
            estimator: [e0, e1],
            pi: [p0, p1],
            kp_nm_s_per_rad: self.kp_nm_s_per_rad,
            ki_nm_per_rad: self.ki_nm_per_rad,
            velocity_filter_hz: self.velocity_filter_hz,
        }))
    }
}

impl FeedbackLaw for VelocityPiFeedback {
    fn label(&self) -> &'static str {
        "pi"
    }

    fn reset(&mut self, meas: &Measurement) {
        for a in 0..self.axes {
            self.estimator[a].reset(meas.pos_rad[a]);
            self.pi[a].reset();
        }
    }

    fn step(&mut self, meas: &Measurement, setpoint: &Setpoint, out: &mut FeedbackOutput) {
        for a in 0..self.axes {
            let vel = self.estimator[a].update(meas.pos_rad[a]);
            out.u_nm[a] = self.pi[a].step(setpoint.vel_rad_s[a], vel);
            out.vel_est_rad_s[a] = vel;
        }
    }

    fn skip_periods(&mut self, periods: u64) {
        for e in self.estimator.iter_mut().take(self.axes) {
            e.skip_periods(periods);
        }
    }

    fn loop_model(&self, axis: usize) -> Option<FeedbackModel> {
        (axis < self.axes).then_some(FeedbackModel::VelocityPi {
            kp_nm_s_per_rad: self.kp_nm_s_per_rad,
            ki_nm_per_rad: self.ki_nm_per_rad,
            velocity_filter_hz: self.velocity_filter_hz,
        })
    }

    fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES] {
        let mut g = [0.0; AXES];
        g[..self.axes].fill(self.kp_nm_s_per_rad);
        g
    }
}
