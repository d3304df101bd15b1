//! The paper's adaptive open-loop observer as a disturbance compensator: the motor
//! observer on a motor rig, the two-joint observer on the arm, one spec for both.

use serde::{Deserialize, Serialize};

use super::{BuildCompensator, BuildContext, Compensator, CompensatorInput, RigModel, SpecError};
use crate::ControlError;
use crate::analysis::{EstimatorModel, GainBox, ObserverForm, ObserverModel};
use crate::delay::{DelayLine, MAX_DELAY_TICKS};
use crate::filter::TrackingVelocity;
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
    /// `[[60, 40]]`), or `"auto"`: the largest box `[gamma_min, s gamma_min]` that the
    /// sampled-loop analysis finds stable with the gain margin `auto_gain_margin`, for the
    /// configured rate, feedback, velocity estimate and known delay (the larger of
    /// `nominal_input_delay_ticks` and `predictor_ticks`); `auto_box` picks another
    /// shape (`clip`: the hand-picked `auto_reference` clipped to that target). Resolved
    /// when the scheme is built ([`crate::scheme::SchemeSpec::build`]); `validate` prints
    /// the result.
    pub gamma_max: GammaMax,
    /// Initial gains per axis, within the box.
    pub gamma_init: Vec<Vec<f64>>,
    /// Known command-path latency, ticks, by which the feedback output is delayed on its
    /// way into the nominal model (so the nominal plant sees the torque the real one
    /// gets). Optional; default 0 (the paper's structure). At most 16.
    #[serde(default)]
    pub nominal_input_delay_ticks: u32,
    /// Predict the measured state over this many ticks of known command latency before
    /// it is compared with the nominal model (a Smith-predictor-style compensation: the
    /// commands `u - c` sent but not yet applied are run through the nominal inertia).
    /// Optional; default 0 (none, the paper's structure). At most 16. Use it with
    /// `nominal_input_delay_ticks = 0`: the prediction already aligns the two.
    #[serde(default)]
    pub predictor_ticks: u32,
    /// The velocity the observer compares with the nominal model's. Optional; default:
    /// the feedback law's filtered encoder difference (the paper's structure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_estimator: Option<ObserverVelocitySpec>,
    /// Gain margin (a factor, >= 1) that `gamma_max = "auto"` keeps on the observer's
    /// gains. Optional; default 2 (6 dB).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto_gain_margin: Option<f64>,
    /// Plant inertias `gamma_max = "auto"` designs over, as factors `[lo, hi]` on the
    /// analysed (nominal) inertia: the box must meet the margin target with the plant's
    /// inertia at `lo`, 1 and `hi` times it (a known uncertainty of the inertia, e.g.
    /// `[0.8, 1.25]` for 25 %). Optional; default: the nominal inertia only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto_inertia_range: Option<[f64; 2]>,
    /// The shape of the box `gamma_max = "auto"` finds: `scale` (one scale on
    /// `gamma_min`), `per_entry` (that box, then each entry grown alone), `clip`
    /// (the box `auto_reference` clipped to the margin target with the least change) or
    /// `inside` (the same, its lower bounds free to rise as well). Optional; default
    /// `scale`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto_box: Option<AutoBoxShape>,
    /// With `auto_box = "clip"` or `"inside"` (and only then): the hand-picked upper bounds per axis
    /// that `gamma_max = "auto"` clips to the margin target, changing them as little as
    /// possible (the shape of `gamma_max`, e.g. the paper's `[[60, 30, 50], [50, 20,
    /// 40]]`, each entry at least `gamma_min`'s). A box that meets the target already is
    /// kept as it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto_reference: Option<Vec<Vec<f64>>>,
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

/// The upper corner of the gain box: given, or found by the sampled-loop analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(untagged)]
pub enum GammaMax {
    /// `"auto"`.
    Auto(AutoKeyword),
    /// Per-axis gain lists.
    Values(Vec<Vec<f64>>),
}

impl GammaMax {
    /// The per-axis lists (empty for an unresolved `"auto"`).
    pub fn values(&self) -> &[Vec<f64>] {
        match self {
            GammaMax::Values(v) => v,
            GammaMax::Auto(_) => &[],
        }
    }
}

/// The keyword `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum AutoKeyword {
    /// Let the analysis choose.
    Auto,
}

/// How `gamma_max = "auto"` shapes the box above `gamma_min`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum AutoBoxShape {
    /// `[gamma_min, s gamma_min]`: one scale `s` for every entry, the largest meeting the
    /// margin target on the box's vertices.
    #[default]
    Scale,
    /// That box, then each entry's upper bound grown alone (p, i, d in turn, the others
    /// held, repeated until none grows) to the largest value meeting the target on a
    /// 5-level grid of the box (`crate::analysis::grow_box_entries`). Measured on the
    /// circle it grows only the entries that do not bind (docs/algorithm.md 12.3).
    PerEntry,
    /// The hand-picked box `auto_reference`, its upper bounds lowered (never raised,
    /// never below `gamma_min`) to a box meeting the margin target on the same 5-level
    /// grid, with the least sum of squared log-shrinks `ln(reference / gamma_max)^2`
    /// over the entries (`crate::analysis::clip_box_to_target`); unchanged if it meets
    /// the target already.
    Clip,
    /// The box `[gamma_min, auto_reference]` narrowed from both ends: upper bounds
    /// lowered and lower bounds raised (a lower bound of 0 stays), to the box inside it
    /// that meets the margin target on the 5-level grid with the least sum of squared
    /// log-changes of all its bounds (`crate::analysis::clip_box_inside`). `gamma_min`
    /// resolves with `gamma_max`, and `gamma_init` is projected into the resolved box.
    Inside,
}

impl AutoBoxShape {
    /// Its name in a config.
    pub fn name(self) -> &'static str {
        match self {
            AutoBoxShape::Scale => "scale",
            AutoBoxShape::PerEntry => "per_entry",
            AutoBoxShape::Clip => "clip",
            AutoBoxShape::Inside => "inside",
        }
    }

    /// Whether the shape narrows the hand-picked box `auto_reference`.
    pub fn uses_reference(self) -> bool {
        matches!(self, AutoBoxShape::Clip | AutoBoxShape::Inside)
    }
}

/// The velocity source of the observer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum ObserverVelocitySpec {
    /// The type-2 tracking estimator on the encoder angle ([`TrackingVelocity`]): less
    /// lag than the feedback's filtered difference at the same noise bandwidth.
    Tracking {
        /// Bandwidth (both discrete poles at `exp(-2 pi f T)`), Hz, below Nyquist.
        bandwidth_hz: f64,
    },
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
        // With `gamma_max = "auto"` not yet resolved, the box is built up to the larger of
        // gamma_min and gamma_init (the scheme resolves it before the final build).
        let provisional: Vec<Vec<f64>>;
        let max = match &self.gamma_max {
            GammaMax::Values(v) => v,
            GammaMax::Auto(_) => {
                provisional = self
                    .gamma_min
                    .iter()
                    .zip(self.gamma_init.iter().chain(std::iter::repeat(&Vec::new())))
                    .map(|(lo, init)| {
                        lo.iter()
                            .enumerate()
                            .map(|(i, x)| x.max(init.get(i).copied().unwrap_or(*x)))
                            .collect()
                    })
                    .collect();
                &provisional
            }
        };
        for (k, (name, g)) in [
            ("gamma_min", &self.gamma_min),
            ("gamma_max", max),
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

impl ObserverSpec {
    /// `auto_box = "clip"` and `auto_reference` go together, with `gamma_max = "auto"`;
    /// the reference has `gamma_max`'s shape, finite entries >= `gamma_min` (`min`, per
    /// axis as `[p, i, d]`).
    fn check_reference(&self, axes: usize, min: &[[f64; 3]; AXES]) -> Result<(), SpecError> {
        let shape = self.auto_box.filter(|s| s.uses_reference());
        let clip = shape.is_some();
        let name = shape.map_or("clip", AutoBoxShape::name);
        let auto = matches!(self.gamma_max, GammaMax::Auto(_));
        let reference = match (&self.auto_reference, clip) {
            (_, true) if !auto => {
                return Err(SpecError::new(
                    "auto_box",
                    format!(
                        "\"{name}\" is a shape of gamma_max = \"auto\" (it narrows the box \
                         auto_reference to the margin target): set gamma_max = \"auto\" and \
                         put the box to narrow in auto_reference"
                    ),
                ));
            }
            (None, true) => {
                return Err(SpecError::new(
                    "auto_reference",
                    format!(
                        "needed with auto_box = \"{name}\": the hand-picked upper bounds to \
                         narrow to the margin target, one list per axis like gamma_max"
                    ),
                ));
            }
            (Some(_), false) => {
                return Err(SpecError::new(
                    "auto_reference",
                    "only with gamma_max = \"auto\" and auto_box = \"clip\" or \"inside\" \
                     (the box those shapes narrow): remove it, or set both",
                ));
            }
            (None, false) => return Ok(()),
            (Some(r), true) => r,
        };
        let n = gamma_len(self.law.gamma_type);
        if reference.len() != axes {
            return Err(SpecError::new(
                "auto_reference",
                format!(
                    "needs {axes} gain lists (one per axis), got {}",
                    reference.len()
                ),
            ));
        }
        for (a, v) in reference.iter().enumerate() {
            if v.len() != n {
                return Err(SpecError::new(
                    format!("auto_reference[{a}]"),
                    format!(
                        "gamma_type `{:?}` needs {n} entries ([p, i, d] prefix), got {}",
                        self.law.gamma_type,
                        v.len()
                    ),
                ));
            }
            for (i, x) in v.iter().enumerate() {
                if !(x.is_finite() && *x >= min[a][i]) {
                    return Err(SpecError::new(
                        format!("auto_reference[{a}][{i}]"),
                        format!(
                            "must be finite and >= gamma_min[{a}][{i}] = {} (the clipped box \
                             lies between the two), got {x}",
                            min[a][i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Axis `a`'s lower bounds set to `lo` and its initial gains projected into
    /// `[lo, hi]` (both as `[p, i, d]`; the first entries of `gamma_type`'s count): how a
    /// box that moves its lower corner (`auto_box = "inside"`) takes effect.
    pub fn set_lower_bounds(&mut self, a: usize, lo: [f64; 3], hi: [f64; 3]) {
        let n = gamma_len(self.law.gamma_type);
        if let Some(min) = self.gamma_min.get_mut(a) {
            *min = lo[..n.min(3)].to_vec();
        }
        if let Some(init) = self.gamma_init.get_mut(a) {
            for (i, g) in init.iter_mut().enumerate().take(n.min(3)) {
                *g = g.clamp(lo[i], hi[i]);
            }
        }
    }

    /// The reference box of `auto_box = "clip"` on axis `a`, as `[p, i, d]` (unused
    /// entries zero); `None` without one.
    pub(super) fn reference_box(&self, a: usize) -> Option<[f64; 3]> {
        let v = self.auto_reference.as_ref()?.get(a)?;
        let mut out = [0.0; 3];
        for (o, x) in out.iter_mut().zip(v) {
            *o = *x;
        }
        Some(out)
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
    /// The commands `u - c` of the last `predictor.ticks` ticks, for the prediction.
    predictor: Predictor,
    /// The observer's own velocity estimator, per axis (None: the feedback's estimate).
    tracking: Option<[TrackingVelocity; AXES]>,
    axes: usize,
    gamma_min: [[f64; 3]; AXES],
    gamma_max: [[f64; 3]; AXES],
    active: [bool; 3],
}

/// The commands sent but not yet applied, newest first, and the prediction over them.
#[derive(Debug, Clone, Copy)]
struct Predictor {
    ticks: usize,
    /// Ring of the last `ticks` commands; `head` is where the next one goes.
    buf: [[f64; AXES]; MAX_DELAY_TICKS],
    head: usize,
}

impl Predictor {
    fn new(ticks: usize) -> Self {
        Predictor {
            ticks: ticks.min(MAX_DELAY_TICKS),
            buf: [[0.0; AXES]; MAX_DELAY_TICKS],
            head: 0,
        }
    }

    fn push(&mut self, tau: [f64; AXES]) {
        if self.ticks == 0 {
            return;
        }
        self.buf[self.head] = tau;
        self.head = (self.head + 1) % self.ticks;
    }

    /// The `j`-th oldest pending command (`j = 0`: the one sent `ticks` ticks ago).
    fn oldest(&self, j: usize) -> [f64; AXES] {
        self.buf[(self.head + j) % self.ticks]
    }
}

impl BuildCompensator for ObserverSpec {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Compensator>, SpecError> {
        for (name, v) in [
            ("nominal_input_delay_ticks", self.nominal_input_delay_ticks),
            ("predictor_ticks", self.predictor_ticks),
        ] {
            if v as usize > MAX_DELAY_TICKS {
                return Err(SpecError::new(
                    name,
                    format!("at most {MAX_DELAY_TICKS} ticks (the delay line's length), got {v}"),
                ));
            }
        }
        if let Some(g) = self.auto_gain_margin
            && !(g.is_finite() && g >= 1.0)
        {
            return Err(SpecError::new(
                "auto_gain_margin",
                format!("must be a finite factor >= 1, got {g}"),
            ));
        }
        if let Some([lo, hi]) = self.auto_inertia_range
            && !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= 1.0 && hi >= 1.0)
        {
            return Err(SpecError::new(
                "auto_inertia_range",
                format!("must be finite factors [lo, hi] with 0 < lo <= 1 <= hi, got [{lo}, {hi}]"),
            ));
        }
        let tracking = match self.velocity_estimator {
            None => None,
            Some(ObserverVelocitySpec::Tracking { bandwidth_hz }) => {
                let t = TrackingVelocity::new(bandwidth_hz, ctx.period_s).map_err(|e| {
                    SpecError::from_control(e, |_| {
                        Some("velocity_estimator.tracking.bandwidth_hz".into())
                    })
                })?;
                Some([t.clone(), t])
            }
        };
        let [min, max, init] = self.boxes(ctx.axes)?;
        self.check_reference(ctx.axes, &min)?;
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
            predictor: Predictor::new(self.predictor_ticks as usize),
            tracking,
            axes: ctx.axes.min(AXES),
            gamma_min: min,
            gamma_max: max,
            active: self.law.gamma_type.active(),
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
        self.predictor = Predictor::new(self.predictor.ticks);
        if let Some(t) = &mut self.tracking {
            for (a, est) in t.iter_mut().enumerate() {
                est.reset(meas.pos_rad[a], 0.0);
            }
        }
    }

    fn step(
        &mut self,
        input: &CompensatorInput<'_>,
        comp_nm: &mut [f64; AXES],
    ) -> Result<(), ControlError> {
        // Work on copies: a rejected step must leave every part unchanged.
        let mut vel = input.vel_est_rad_s;
        let tracking = self.tracking.as_ref().map(|t| {
            let mut t = t.clone();
            for a in 0..self.axes {
                vel[a] = t[a].update(input.meas.pos_rad[a]);
            }
            t
        });
        let mut pos = input.meas.pos_rad;
        if self.predictor.ticks > 0 {
            self.predict(&mut pos, &mut vel);
        }
        // Pushed below, once the step has succeeded (a rejected step changes nothing).
        let u_nominal = self.nominal_delay.peek_push(input.u_nm);
        let mut comp = [0.0; AXES];
        match &mut self.inner {
            Inner::Motor(o) => {
                let r = o.step(pos[0], vel[0], u_nominal[0])?;
                comp[0] = r.compensation_nm;
            }
            Inner::Arm(o) => {
                let r = o.step(pos, vel, u_nominal)?;
                comp = r.compensation_nm;
            }
        }
        if tracking.is_some() {
            self.tracking = tracking;
        }
        self.nominal_delay.push(input.u_nm);
        let mut pending = [0.0; AXES];
        for a in 0..self.axes {
            pending[a] = input.u_nm[a] - comp[a];
        }
        self.predictor.push(pending);
        *comp_nm = comp;
        Ok(())
    }

    fn loop_model(&self, axis: usize, inertia_kg_m2: f64) -> Option<(ObserverModel, GainBox)> {
        if axis >= self.axes {
            return None;
        }
        let (law, form, j_n, b_n) = match &self.inner {
            Inner::Motor(o) => {
                let c = o.config();
                let form = match c.output {
                    MotorOutput::Velocity => ObserverForm::Velocity,
                    MotorOutput::Position => ObserverForm::Position,
                };
                (
                    c.law,
                    form,
                    c.nominal_inertia_kg_m2,
                    c.nominal_viscous_nm_s_per_rad,
                )
            }
            Inner::Arm(o) => (o.config().law, ObserverForm::Position, inertia_kg_m2, 0.0),
        };
        let velocity = match &self.tracking {
            None => EstimatorModel::Feedback,
            Some(t) => {
                let [l1, l2_per_s] = t[axis].gain_pair();
                EstimatorModel::Tracking { l1, l2_per_s }
            }
        };
        let model = ObserverModel {
            form,
            gains: self.gamma_max[axis],
            robust_a_k_lower_row: law.robust_term.then_some(law.a_k_lower_row),
            nominal_inertia_kg_m2: j_n,
            nominal_viscous_nm_s_per_rad: b_n,
            nominal_input_delay_ticks: self.nominal_delay.delay_ticks(),
            predictor_ticks: self.predictor.ticks,
            velocity,
        };
        let gain_box = GainBox {
            min: self.gamma_min[axis],
            max: self.gamma_max[axis],
            active: self.active,
        };
        Some((model, gain_box))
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
        for a in 0..self.axes {
            lines.push(format!(
                "observer: axis {number} gain box [{}] .. [{}]",
                fmt_gains(self.gamma_min[a], self.active),
                fmt_gains(self.gamma_max[a], self.active),
                number = a + 1
            ));
        }
        if self.predictor.ticks > 0 {
            lines.push(format!(
                "observer: measured state predicted over {} ticks of pending commands",
                self.predictor.ticks
            ));
        }
        if let Some(t) = &self.tracking {
            let [l1, l2] = t[0].gain_pair();
            lines.push(format!(
                "observer: velocity from a tracking estimator (l1 = {l1:.4}, l2 = {l2:.1} 1/s)"
            ));
        }
        if self.nominal_delay.delay_ticks() > 0 {
            lines.push(format!(
                "observer: nominal model driven by the feedback output delayed {} ticks",
                self.nominal_delay.delay_ticks()
            ));
        }
    }
}

impl ObserverCompensator {
    /// Predict `(pos, vel)` over the pending commands, oldest first, through the nominal
    /// inertia (the arm: `M_r(q)^-1` at the measured pose; the motor: the exact ZOH of
    /// `J_n`, `B_n`). The friction feed-forward is left out of the commands: it is
    /// meant to cancel the friction it models, which the prediction leaves out too.
    fn predict(&self, pos: &mut [f64; AXES], vel: &mut [f64; AXES]) {
        let t = match &self.inner {
            Inner::Motor(o) => o.config().period_s,
            Inner::Arm(o) => o.config().period_s,
        };
        match &self.inner {
            Inner::Motor(o) => {
                let c = o.config();
                let z = crate::observer::MotorZoh::new(
                    c.nominal_inertia_kg_m2,
                    c.nominal_viscous_nm_s_per_rad,
                    t,
                );
                for j in 0..self.predictor.ticks {
                    let p = self.predictor.oldest(j)[0];
                    pos[0] += z.c * vel[0] + z.d * p;
                    vel[0] = z.a * vel[0] + z.b * p;
                }
            }
            Inner::Arm(o) => {
                let m = o.config().nominal.mass_matrix(*pos);
                let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
                for j in 0..self.predictor.ticks {
                    let p = self.predictor.oldest(j);
                    let acc = [
                        (m[1][1] * p[0] - m[0][1] * p[1]) / det,
                        (m[0][0] * p[1] - m[1][0] * p[0]) / det,
                    ];
                    for a in 0..2 {
                        pos[a] += t * vel[a] + 0.5 * t * t * acc[a];
                        vel[a] += t * acc[a];
                    }
                }
            }
        }
    }
}

/// The active entries of a gain vector, `p, i, d` order.
fn fmt_gains(g: [f64; 3], active: [bool; 3]) -> String {
    (0..3)
        .filter(|&i| active[i])
        .map(|i| format!("{:.4}", g[i]))
        .collect::<Vec<_>>()
        .join(", ")
}
