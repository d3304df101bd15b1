//! Schemes assembled from parts: a feedback law, an optional friction feed-forward and
//! at most one disturbance compensator, composed into one [`ServoController`].
//!
//! ```text
//! tau = u + tau_ff - c      u      = feedback (velocity PI, or the position/velocity cascade)
//!                           tau_ff = LuGre friction feed-forward (optional)
//!                           c      = disturbance compensation (DOB, ESO, the observer; optional)
//! ```
//!
//! Each part is described by a *spec*: plain data with serde (the form a config file
//! gives it), turned into a running part by `build` with a [`BuildContext`] (sample
//! period, torque limits, what the controller knows of the mechanism). The specs hold
//! no rules of their own: `build` calls the validating constructors of the control laws
//! and maps their errors onto the spec's field names ([`SpecError`]).
//!
//! The parts are found in two registries, [`FeedbackSpec`] and [`CompensatorSpec`], each
//! generated from one list (the `registry!` invocations below). Adding a compensator
//! is one new file here (its spec, implementing [`BuildCompensator`], and its adapter,
//! implementing [`Compensator`]) and one line in that list; nothing else changes. In a
//! config file a part is a table named after its registry entry, e.g.
//! `[controller.compensator.observer]`.

mod cascade;
mod dob;
mod eso;
mod friction;
mod observer;
mod velocity_pi;

pub use cascade::{CascadeFeedback, CascadeSpec};
pub use dob::{DobCompensator, DobSpec};
pub use eso::{EsoCompensator, EsoSpec};
pub use friction::{FrictionFeedForward, FrictionSpec};
pub use observer::{
    AutoBoxShape, AutoKeyword, GammaMax, ObserverCompensator, ObserverSpec, ObserverVelocitySpec,
};
pub use velocity_pi::{VelocityPiFeedback, VelocityPiSpec};

use serde::{Deserialize, Serialize};
use servolab_plant::ArmParams;

use crate::ControlError;
use crate::analysis::{
    BoxSearch, FeedbackModel, GainBox, LoopModel, MarginTarget, ObserverModel, clip_box_inside,
    clip_box_to_target, grow_box_entries, largest_box_scale,
};
use crate::servo::{AXES, ControlOutput, Measurement, ServoController, Setpoint};

/// A spec field that does not build: the field path inside the spec (e.g.
/// `velocity_bandwidth_hz[1]`) and the problem. The runner prefixes the path with the
/// spec's place in the config file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError {
    /// Dotted path of the field inside the spec (empty: the spec as a whole).
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

impl SpecError {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        SpecError {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The same error with `prefix` put in front of its field path.
    pub fn within(self, prefix: &str) -> Self {
        let field = match (prefix.is_empty(), self.field.is_empty()) {
            (true, _) => self.field,
            (false, true) => prefix.to_string(),
            (false, false) if self.field.starts_with('[') => format!("{prefix}{}", self.field),
            (false, false) => format!("{prefix}.{}", self.field),
        };
        SpecError { field, ..self }
    }

    /// A control-law error, its field renamed by `rename` (the law's field name to the
    /// spec's; `None` keeps the law's name, which is then the spec's as well).
    pub fn from_control(e: ControlError, rename: impl Fn(&str) -> Option<String>) -> Self {
        match e {
            ControlError::InvalidParameter { field, problem } => SpecError {
                field: rename(field).unwrap_or_else(|| field.to_string()),
                problem,
            },
            other => SpecError::new("", other.to_string()),
        }
    }
}

impl core::fmt::Display for SpecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.field.is_empty() {
            f.write_str(&self.problem)
        } else {
            write!(f, "{}: {}", self.field, self.problem)
        }
    }
}

impl std::error::Error for SpecError {}

/// What the controller knows of the mechanism it drives (its nominal model).
// Built once per run and passed by reference: the size of the arm variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigModel {
    /// A single motor on axis 0. The parts that need an inertia carry their own nominal
    /// value in their spec (the paper uses a different one for the DOB and the observer).
    Motor,
    /// The two-link arm: its nominal rigid body (links, drives' gear ratios and reflected
    /// rotor inertia; friction fields ignored), and the pose the cascade and the ESO are
    /// tuned at (the start of the reference).
    Arm {
        /// The nominal arm, joint side.
        nominal: ArmParams,
        /// Joint angles the per-joint loops are tuned at, rad.
        tuning_pose_rad: [f64; 2],
    },
}

/// Everything a part needs from outside its spec to be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildContext {
    /// Axes the scheme drives (1 for the motor, 2 for the arm).
    pub axes: usize,
    /// Sample period, s.
    pub period_s: f64,
    /// Joint-side torque limit per axis, N m (the supervisor's saturation).
    pub torque_limit_nm: [f64; AXES],
    /// The controller's model of the mechanism.
    pub rig: RigModel,
}

impl BuildContext {
    /// Diagonal joint inertia the per-joint loops are tuned against, kg m^2: `M_jj` of
    /// the nominal arm at the tuning pose. `None` for the motor (no model).
    pub fn tuning_inertia_kg_m2(&self) -> Option<[f64; AXES]> {
        match self.rig {
            RigModel::Motor => None,
            RigModel::Arm {
                nominal,
                tuning_pose_rad,
            } => {
                let m = nominal.mass_matrix(tuning_pose_rad);
                Some([m[0][0], m[1][1]])
            }
        }
    }

    /// Gear ratio of axis `a`, motor rad per joint rad (1 for the motor).
    pub fn gear_ratio(&self, a: usize) -> f64 {
        match self.rig {
            RigModel::Motor => 1.0,
            RigModel::Arm { nominal, .. } => nominal.drives.get(a).map_or(1.0, |d| d.gear_ratio),
        }
    }
}

/// One value per axis from a config list: exactly `ctx.axes` entries, no more, no fewer.
pub fn per_axis(field: &str, values: &[f64], axes: usize) -> Result<[f64; AXES], SpecError> {
    if values.len() != axes {
        return Err(SpecError::new(
            field,
            format!(
                "needs {axes} entr{} (one per axis), got {}",
                if axes == 1 { "y" } else { "ies" },
                values.len()
            ),
        ));
    }
    let mut out = [0.0; AXES];
    out[..axes].copy_from_slice(values);
    Ok(out)
}

/// The feedback output of one tick, per axis.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeedbackOutput {
    /// Feedback torque `u`, N m.
    pub u_nm: [f64; AXES],
    /// Velocity estimated from the encoders, rad/s.
    pub vel_est_rad_s: [f64; AXES],
}

/// A feedback law: from the measured position and the setpoint, the feedback torque `u`
/// and the velocity estimate the other parts share. Realtime: `step`.
pub trait FeedbackLaw: Send + core::fmt::Debug {
    /// Short name in scheme labels (`pi` for both the velocity PI and the cascade: the
    /// paper calls the industrial cascade "PI").
    fn label(&self) -> &'static str;
    /// Bumpless restart at the measured position.
    fn reset(&mut self, meas: &Measurement);
    /// One tick (the caller has checked `meas` is finite).
    fn step(&mut self, meas: &Measurement, setpoint: &Setpoint, out: &mut FeedbackOutput);
    /// Proportional gain on each axis' velocity error, N m s/rad (for the sampled-loop
    /// margin `g T / J` that `validate` reports).
    fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES];
    /// `periods` servo periods passed without a sample (the card missed ticks): the
    /// velocity estimate of the next step spans the whole gap.
    fn skip_periods(&mut self, periods: u64);
    /// The law on axis `axis`, linearised for the sampled-loop analysis
    /// ([`crate::analysis`]). `None`: not modelled.
    fn loop_model(&self, axis: usize) -> Option<FeedbackModel> {
        let _ = axis;
        None
    }
}

/// What a disturbance compensator sees at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompensatorInput<'a> {
    /// The encoder measurement.
    pub meas: &'a Measurement,
    /// The feedback's velocity estimate, rad/s.
    pub vel_est_rad_s: [f64; AXES],
    /// The feedback output `u` of this tick, N m.
    pub u_nm: [f64; AXES],
    /// The friction feed-forward of this tick, N m (zero without one).
    pub ff_nm: [f64; AXES],
    /// The torque applied over the last period (after saturation and DAC), N m.
    pub applied_nm: [f64; AXES],
}

/// A disturbance compensator: its output `c` is subtracted from the command.
/// Realtime: `step`.
pub trait Compensator: Send + core::fmt::Debug {
    /// Short name in scheme labels (`dob`, `eso`, `proposed`).
    fn label(&self) -> &'static str;
    /// Bumpless restart at the measured position (at rest).
    fn reset(&mut self, meas: &Measurement);
    /// One tick: write `c` per axis into `comp_nm`. On error nothing is written and the
    /// state is unchanged.
    fn step(
        &mut self,
        input: &CompensatorInput<'_>,
        comp_nm: &mut [f64; AXES],
    ) -> Result<(), ControlError>;
    /// Adaptive gains `[p, i, d]` per axis, for compensators that adapt.
    fn gains(&self) -> Option<[[f64; 3]; AXES]> {
        None
    }
    /// The largest gain the compensator can put on each axis' velocity error,
    /// N m s/rad (adds to the feedback's in the sampled-loop margin).
    fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES] {
        [0.0; AXES]
    }
    /// The compensator on axis `axis` linearised at frozen gains (its upper bounds) for the
    /// sampled-loop analysis, with its gain box; `inertia_kg_m2` is the nominal inertia
    /// of the axis for compensators that take it from the rig's model (the arm: `M_jj`).
    /// `None`: not modelled.
    fn loop_model(&self, axis: usize, inertia_kg_m2: f64) -> Option<(ObserverModel, GainBox)> {
        let _ = (axis, inertia_kg_m2);
        None
    }
    /// The gain box on axis `axis`: the box of [`Compensator::loop_model`], which does
    /// not depend on the inertia. `None`: not modelled.
    fn gain_box(&self, axis: usize) -> Option<GainBox> {
        self.loop_model(axis, 1.0).map(|(_, b)| b)
    }
    /// Derived quantities worth showing before a run (e.g. the Lyapunov matrix `P`).
    fn describe(&self, lines: &mut Vec<String>) {
        let _ = lines;
    }
}

/// How a feedback spec becomes a running law.
pub trait BuildFeedback {
    /// Build it for `ctx`; errors name the spec's fields.
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn FeedbackLaw>, SpecError>;
}

/// How a compensator spec becomes a running compensator.
pub trait BuildCompensator {
    /// Build it for `ctx`; errors name the spec's fields.
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Compensator>, SpecError>;
}

/// Generates a registry: an enum over the specs (externally tagged: the part's table is
/// named after its entry, so a config error inside it keeps its full path and line), its `build` dispatch, and
/// the list of names. One line per part.
macro_rules! registry {
    (
        $(#[$meta:meta])*
        $enum:ident: $build_trait:ident -> $part:ident, $names:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $name:literal / $label:literal => $spec:ty, )*
        }
    ) => {
        $(#[$meta])*
        // Config data, built into the running parts once per run: the size of the
        // observer's spec (its gain boxes) against the others' does not matter.
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
        #[serde(deny_unknown_fields)]
        pub enum $enum {
            $( $(#[$vmeta])* #[serde(rename = $name)] $variant($spec), )*
        }

        impl $enum {
            /// The registry name of this part (the name of its table).
            pub fn kind(&self) -> &'static str {
                match self { $( Self::$variant(_) => $name, )* }
            }

            /// The part's short name in scheme labels (`pi`, `dob`, `proposed`, ...): the
            /// same as the built part's `label()`.
            pub fn label(&self) -> &'static str {
                match self { $( Self::$variant(_) => $label, )* }
            }

            /// Build the part for `ctx`.
            pub fn build(&self, ctx: &BuildContext) -> Result<Box<dyn $part>, SpecError> {
                match self { $( Self::$variant(s) => $build_trait::build(s, ctx), )* }
            }
        }

        /// The registered names, in registry order.
        pub const $names: &[&str] = &[$($name),*];
    };
}

registry! {
    /// The feedback part of a scheme (its `kind` picks the law).
    FeedbackSpec: BuildFeedback -> FeedbackLaw, FEEDBACK_KINDS {
        /// Velocity PI on a filtered encoder-difference velocity (the motor's loop).
        VelocityPi = "velocity_pi" / "pi" => VelocityPiSpec,
        /// The industrial position/velocity cascade per joint.
        Cascade = "cascade" / "pi" => CascadeSpec,
    }
}

registry! {
    /// The disturbance compensator of a scheme (its `kind` picks it).
    CompensatorSpec: BuildCompensator -> Compensator, COMPENSATOR_KINDS {
        /// The conventional disturbance observer (Q-filtered inverse nominal model).
        Dob = "dob" / "dob" => DobSpec,
        /// A linear extended-state observer per axis.
        Eso = "eso" / "eso" => EsoSpec,
        /// The paper's adaptive open-loop observer with projection and backstepping.
        Observer = "observer" / "proposed" => ObserverSpec,
    }
}

/// A scheme: one feedback, optional friction feed-forward, at most one compensator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SchemeSpec {
    /// The feedback law (`velocity_pi` or `cascade`).
    pub feedback: FeedbackSpec,
    /// LuGre friction feed-forward with identified parameters. Optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionSpec>,
    /// The disturbance compensator (`dob`, `eso` or `observer`). Optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compensator: Option<CompensatorSpec>,
}

/// A scheme's name from its parts' labels: `pi`, `pi+friction`, `pi+friction+proposed`.
fn join_label(feedback: &str, friction: bool, compensator: Option<&str>) -> String {
    let mut label = feedback.to_string();
    if friction {
        label.push_str("+friction");
    }
    if let Some(c) = compensator {
        label.push('+');
        label.push_str(c);
    }
    label
}

impl SchemeSpec {
    /// The name of the scheme this spec builds (what [`Scheme::label`] returns).
    pub fn label(&self) -> String {
        join_label(
            self.feedback.label(),
            self.friction.is_some(),
            self.compensator.as_ref().map(|c| c.label()),
        )
    }

    /// Build every part; collects the errors of all parts (paths as in a config file:
    /// `feedback.<kind>.<field>`, `friction.<field>`, `compensator.<kind>.<field>`).
    pub fn build(&self, ctx: &BuildContext) -> Result<Scheme, Vec<SpecError>> {
        let mut errors = Vec::new();
        let feedback = self
            .feedback
            .build(ctx)
            .map_err(|e| errors.push(e.within(&format!("feedback.{}", self.feedback.kind()))))
            .ok();
        let friction = match &self.friction {
            Some(f) => f
                .build(ctx)
                .map(Some)
                .map_err(|e| errors.push(e.within("friction")))
                .unwrap_or(None),
            None => None,
        };
        let resolved = match (&self.compensator, &feedback) {
            (Some(CompensatorSpec::Observer(o)), Some(fb))
                if matches!(o.gamma_max, GammaMax::Auto(_)) =>
            {
                match resolve_auto_gamma_max(o, fb.as_ref(), ctx) {
                    Ok(o) => Some(CompensatorSpec::Observer(o)),
                    Err(e) => {
                        errors.push(e.within("compensator.observer"));
                        None
                    }
                }
            }
            _ => None,
        };
        let compensator = match resolved.as_ref().or(self.compensator.as_ref()) {
            Some(c) => c
                .build(ctx)
                .map(Some)
                .map_err(|e| errors.push(e.within(&format!("compensator.{}", c.kind()))))
                .unwrap_or(None),
            None => None,
        };
        match feedback {
            Some(feedback) if errors.is_empty() => {
                Ok(Scheme::new(ctx.axes, feedback, friction, compensator))
            }
            _ => Err(errors),
        }
    }
}

/// Nominal inertia of axis `a` the analysis uses: the arm's `M_jj` at the tuning pose;
/// for the motor, `motor_j` (the observer's nominal inertia).
fn analysis_inertia(ctx: &BuildContext, a: usize, motor_j: Option<f64>) -> Option<f64> {
    match ctx.tuning_inertia_kg_m2() {
        Some(j) => Some(j[a]),
        None => motor_j,
    }
}

/// `gamma_max = "auto"`: per axis, the largest box `[gamma_min, s gamma_min]` the
/// sampled-loop analysis finds stable with the spec's gain margin, on the nominal
/// plant, with the delay the observer is told about (`auto_box = "per_entry"`: then
/// grown entry by entry; `"clip"`: instead `auto_reference` clipped to the target).
fn resolve_auto_gamma_max(
    spec: &ObserverSpec,
    feedback: &dyn FeedbackLaw,
    ctx: &BuildContext,
) -> Result<ObserverSpec, SpecError> {
    let provisional = spec.build(ctx)?;
    let target = MarginTarget {
        gain_factor: spec
            .auto_gain_margin
            .unwrap_or(MarginTarget::DEFAULT.gain_factor),
        ..MarginTarget::DEFAULT
    };
    let delay = spec.nominal_input_delay_ticks.max(spec.predictor_ticks) as usize;
    let mut out = spec.clone();
    let mut max = Vec::with_capacity(ctx.axes);
    for a in 0..ctx.axes {
        let j = analysis_inertia(ctx, a, spec.nominal_inertia_kg_m2)
            .ok_or_else(|| SpecError::new("gamma_max", "auto: no nominal inertia to analyse"))?;
        let (fb, (obs, gbox)) = match (feedback.loop_model(a), provisional.loop_model(a, j)) {
            (Some(f), Some(o)) => (f, o),
            _ => {
                return Err(SpecError::new(
                    "gamma_max",
                    "auto: this feedback law has no sampled-loop model",
                ));
            }
        };
        let model = LoopModel {
            period_s: ctx.period_s,
            plant_inertia_kg_m2: j,
            plant_viscous_nm_s_per_rad: obs.nominal_viscous_nm_s_per_rad,
            transport_delay_ticks: delay,
            feedback: fb,
            observer: Some(obs),
        };
        let search = BoxSearch {
            gamma_min: gbox.min,
            direction: gbox.min,
            active: gbox.active,
            max_scale: 1e3,
        };
        let lo_ok = gbox
            .min
            .iter()
            .zip(gbox.active)
            .any(|(g, on)| on && *g > 0.0);
        // The nominal inertia, and the ends of the uncertainty range if one is given:
        // the box must meet the target at every one of them.
        let factors = spec
            .auto_inertia_range
            .map_or([1.0; 3], |[lo, hi]| [lo, 1.0, hi]);
        let models = factors.map(|k| LoopModel {
            plant_inertia_kg_m2: j * k,
            ..model
        });
        let no_box = || {
            SpecError::new(
                format!("gamma_max[{a}]"),
                format!(
                    "auto: no box above gamma_min[{a}] meets the margin target (gain margin {}, \
                     damping ratio {}) at this rate and {delay} ticks of delay (gamma_min must be \
                     > 0 and meet it itself: lower it)",
                    target.gain_factor, target.min_damping_ratio
                ),
            )
        };
        let shape = spec.auto_box.unwrap_or_default();
        let mut bottom = gbox.min;
        let top = if shape.uses_reference() {
            // The reference is checked by the provisional build above.
            let reference = spec.reference_box(a).ok_or_else(|| {
                SpecError::new(
                    "auto_reference",
                    format!("needed with auto_box = \"{}\"", shape.name()),
                )
            })?;
            if shape == AutoBoxShape::Inside {
                let (b, t) = clip_box_inside(&models, gbox.min, reference, gbox.active, &target)
                    .ok_or_else(no_box)?;
                bottom = b;
                t
            } else {
                clip_box_to_target(&models, gbox.min, reference, gbox.active, &target)
                    .ok_or_else(no_box)?
            }
        } else {
            // The common scale: the smallest over the inertias.
            let mut s = Some(f64::INFINITY);
            for m in &models {
                s = match (s, largest_box_scale(m, &search, &target)) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    _ => None,
                };
            }
            let s = s.filter(|s| lo_ok && *s >= 1.0).ok_or_else(no_box)?;
            let scaled = gbox.min.map(|g| s * g);
            match shape {
                AutoBoxShape::PerEntry => grow_box_entries(
                    &models,
                    gbox.min,
                    scaled,
                    gbox.active,
                    &target,
                    gbox.min.map(|g| search.max_scale * g),
                ),
                AutoBoxShape::Scale | AutoBoxShape::Clip | AutoBoxShape::Inside => scaled,
            }
        };
        let n = spec.gamma_min[a].len();
        let hi: Vec<f64> = top[..n].to_vec();
        if shape == AutoBoxShape::Inside {
            // The lower corner resolves too; the gains start inside the resolved box.
            out.set_lower_bounds(a, bottom, top);
        }
        if let Some(i) = (0..n).find(|&i| out.gamma_init[a].get(i).is_some_and(|g| *g > hi[i])) {
            return Err(SpecError::new(
                format!("gamma_init[{a}][{i}]"),
                format!(
                    "above the automatic bound gamma_max[{a}][{i}] = {:.4}: lower it",
                    hi[i]
                ),
            ));
        }
        max.push(hi);
    }
    out.gamma_max = GammaMax::Values(max);
    // Resolved: the final build sees a plain numeric box (the shape and its reference
    // belong to "auto").
    out.auto_box = None;
    out.auto_reference = None;
    Ok(out)
}

/// A composed servo controller: `tau = u + tau_ff - c`.
#[derive(Debug)]
pub struct Scheme {
    axes: usize,
    label: String,
    feedback: Box<dyn FeedbackLaw>,
    friction: Option<FrictionFeedForward>,
    compensator: Option<Box<dyn Compensator>>,
}

impl Scheme {
    /// Compose running parts for `axes` axes.
    pub fn new(
        axes: usize,
        feedback: Box<dyn FeedbackLaw>,
        friction: Option<FrictionFeedForward>,
        compensator: Option<Box<dyn Compensator>>,
    ) -> Self {
        let label = join_label(
            feedback.label(),
            friction.is_some(),
            compensator.as_ref().map(|c| c.label()),
        );
        Scheme {
            axes: axes.min(AXES),
            label,
            feedback,
            friction,
            compensator,
        }
    }

    /// The scheme's name: its parts' labels joined by `+` (`pi+friction+proposed`).
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The feedback part.
    pub fn feedback(&self) -> &dyn FeedbackLaw {
        self.feedback.as_ref()
    }

    /// The compensator, if any.
    pub fn compensator(&self) -> Option<&dyn Compensator> {
        self.compensator.as_deref()
    }

    /// The largest proportional gain the scheme puts on each axis' velocity error,
    /// N m s/rad: the feedback's plus the compensator's.
    pub fn velocity_gain_nm_s_per_rad(&self) -> [f64; AXES] {
        let f = self.feedback.velocity_gain_nm_s_per_rad();
        let c = self
            .compensator
            .as_ref()
            .map_or([0.0; AXES], |c| c.velocity_gain_nm_s_per_rad());
        [f[0] + c[0], f[1] + c[1]]
    }

    /// Axis `axis` of this scheme closed around a plant of inertia `plant_inertia_kg_m2`
    /// (viscous `plant_viscous_nm_s_per_rad`) with `transport_delay_ticks` of command
    /// latency, linearised for the sampled-loop analysis, with the observer's gain box
    /// (the observer's gains frozen at its upper bounds). `nominal_inertia_kg_m2` is the
    /// axis inertia of the rig's model (the arm: `M_jj`). `None` if a part has no model.
    pub fn loop_model(
        &self,
        axis: usize,
        nominal_inertia_kg_m2: f64,
        plant_inertia_kg_m2: f64,
        plant_viscous_nm_s_per_rad: f64,
        transport_delay_ticks: usize,
        period_s: f64,
    ) -> Option<(LoopModel, Option<GainBox>)> {
        let feedback = self.feedback.loop_model(axis)?;
        let (observer, gain_box) = match &self.compensator {
            None => (None, None),
            Some(c) => {
                let (o, b) = c.loop_model(axis, nominal_inertia_kg_m2)?;
                (Some(o), Some(b))
            }
        };
        Some((
            LoopModel {
                period_s,
                plant_inertia_kg_m2,
                plant_viscous_nm_s_per_rad,
                transport_delay_ticks,
                feedback,
                observer,
            },
            gain_box,
        ))
    }

    /// Derived quantities of the parts, for `validate`.
    pub fn describe(&self) -> Vec<String> {
        let mut lines = Vec::new();
        if let Some(c) = &self.compensator {
            c.describe(&mut lines);
        }
        lines
    }
}

impl ServoController for Scheme {
    fn axes(&self) -> usize {
        self.axes
    }

    fn reset(&mut self, meas: &Measurement) {
        self.feedback.reset(meas);
        if let Some(f) = &mut self.friction {
            f.reset();
        }
        if let Some(c) = &mut self.compensator {
            c.reset(meas);
        }
    }

    fn step(
        &mut self,
        meas: &Measurement,
        setpoint: &Setpoint,
        applied_nm: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        if !meas.pos_rad[..self.axes].iter().all(|p| p.is_finite()) {
            return Err(ControlError::NonFiniteInput("pos_rad"));
        }
        let mut fb = FeedbackOutput::default();
        self.feedback.step(meas, setpoint, &mut fb);
        let mut ff = [0.0; AXES];
        if let Some(f) = &mut self.friction {
            f.step(setpoint, &fb.vel_est_rad_s, &mut ff);
        }
        let mut comp = [0.0; AXES];
        let mut gains = [[0.0; 3]; AXES];
        if let Some(c) = &mut self.compensator {
            let input = CompensatorInput {
                meas,
                vel_est_rad_s: fb.vel_est_rad_s,
                u_nm: fb.u_nm,
                ff_nm: ff,
                applied_nm: *applied_nm,
            };
            c.step(&input, &mut comp)?;
            if let Some(g) = c.gains() {
                gains = g;
            }
        }
        let mut torque = [0.0; AXES];
        for a in 0..self.axes {
            torque[a] = fb.u_nm[a] + ff[a] - comp[a];
        }
        *out = ControlOutput {
            u_nm: fb.u_nm,
            ff_nm: ff,
            comp_nm: comp,
            torque_nm: torque,
            vel_est_rad_s: fb.vel_est_rad_s,
            gains,
        };
        Ok(())
    }

    fn missed_periods(&mut self, periods: u64) {
        // The feedback law's velocity estimate differences positions; the compensators
        // work from that estimate and the applied torque, so they follow.
        self.feedback.skip_periods(periods);
    }

    fn has_adaptive_gains(&self) -> bool {
        self.compensator
            .as_ref()
            .is_some_and(|c| c.gains().is_some())
    }
}
