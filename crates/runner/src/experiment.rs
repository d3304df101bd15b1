//! An experiment built from a config, ready to run on any card.
//!
//! [`Experiment::from_config`] turns a config into everything the loop needs except the
//! card: the controller (a composed [`Scheme`]), the reference, the supervisor's limits,
//! the loop plan and what evaluation measures, plus the simulated plant for the `sim`
//! backend. It builds every part once, through the constructors of the library crates
//! (which hold every rule), collects every error with its config field, and derives what
//! `servolab validate` prints. [`Experiment::run_on`] then runs it on a card through the
//! `MotionCard` trait and writes the outputs; the backend factory ([`crate::backend`])
//! picks the card. A driver author with a card of their own calls `run_on` directly:
//! the experiment does not care what is behind the trait.
//!
//! ```no_run
//! # fn my_card() -> servolab_hal_sim::SimCard<servolab_plant::Motor> { unimplemented!() }
//! use servolab::experiment::Experiment;
//! use servolab::run::RunOptions;
//! let name = "motor-pi-proposed-80hz";
//! let cfg = servolab::bundled::load(name).expect("bundled")?;
//! let exp = Experiment::from_config(&cfg, &servolab::bundled::label(name))?;
//! let card = my_card(); // anything that implements servolab_hal::MotionCard + Send
//! let opts = RunOptions::new("out/my-card");
//! let result = exp.run_on(card, None, &opts, &|| false)?;
//! println!("{}", result.summary.human());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use servolab_control::scheme::{BuildContext, CompensatorSpec, RigModel, Scheme};
use servolab_control::{AXES, ServoController};
use servolab_hal::{Capabilities, CardConfig, DacSpec, MAX_AXES, MotionCard};
use servolab_hal_sim::{SimCard, SimCardConfig};
use std::sync::Arc;

use servolab_loop::eval::{EvalMode, EvalOptions};
use servolab_loop::pacer::WallPacer;
use servolab_loop::reference::{RefSample, Reference, ToolPath};
use servolab_loop::sink::Sink;
use servolab_loop::supervisor::{Supervisor, SupervisorLimits};
use servolab_loop::truth::TruthProbe;
use servolab_loop::{LoopOutcome, LoopPlan, MissedTickPolicy, ServoLoop};
use servolab_plant::{ArmParams, Elbow, Motor, MotorParams, TwoLinkArm};
use servolab_reference::{
    NominalModel, ReferenceContext, ReferenceRig, ReferenceSpec, ValidationLimits,
    validate_reference,
};

use crate::backend::Backend;
use crate::build::{self, BuildError};
use crate::config::*;
use crate::record::Layout;

/// What kind of mechanism an experiment drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExperimentKind {
    /// One motor, velocity control (paper Sec. 4.1).
    Motor,
    /// The two-link arm tracking a reference (paper Sec. 4.2: the circle).
    Arm,
}

impl ExperimentKind {
    /// The name of the mechanism (`motor`, `arm`).
    pub fn as_str(self) -> &'static str {
        match self {
            ExperimentKind::Motor => "motor",
            ExperimentKind::Arm => "arm",
        }
    }

    /// Number of axes.
    pub fn axes(self) -> usize {
        match self {
            ExperimentKind::Motor => 1,
            ExperimentKind::Arm => 2,
        }
    }
}

/// What validation derived from a good config: the run's size and the lines
/// `servolab validate` prints.
#[derive(Debug, Clone, Default)]
pub struct Derived {
    /// Number of ticks.
    pub ticks: u64,
    /// Period, s.
    pub period_s: f64,
    /// Lines to print (derived values). [`Experiment::for_run`] leaves out the
    /// sampled-loop analysis lines unless debug logging is on.
    pub lines: Vec<String>,
    /// Warnings (sampled-loop margins close to or past their limit; the same omission).
    pub warnings: Vec<String>,
}

/// The simulated plant of the `sim` backend, built and validated.
// Built once per run: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum SimPlant {
    /// The motor.
    Motor(Motor),
    /// The two-link arm, at the start of the reference.
    Arm(TwoLinkArm),
}

/// The `sim` backend's parts: the plant and the card model.
#[derive(Debug, Clone)]
pub struct SimParts {
    /// The true plant, in its start state.
    pub plant: SimPlant,
    /// The simulated card's configuration.
    pub card: SimCardConfig,
}

/// A config turned into the parts of a run (everything but the card).
pub struct Experiment {
    /// The mechanism.
    pub kind: ExperimentKind,
    /// The config, with any overrides applied.
    pub cfg: Config,
    /// The config's file name (for errors and the summary).
    pub file: String,
    /// What validation derived (ticks, period, the lines `validate` prints).
    pub derived: Derived,
    /// The controller.
    pub controller: Scheme,
    /// The reference.
    pub reference: Box<dyn Reference>,
    /// The supervisor's limits.
    pub limits: SupervisorLimits,
    /// The loop plan.
    pub plan: LoopPlan,
    /// The commanded tool path (Cartesian and joint-move references of the arm), for
    /// contour error, lag and plots.
    pub tool_path: Option<Arc<dyn ToolPath>>,
    /// Where each reference segment comes from (the spec field, the file line), by
    /// segment index: the names of the per-segment metrics.
    pub segment_names: Vec<String>,
    /// Warnings about the reference (a run much longer than the motion, ...), printed by
    /// `validate` and logged at the start of a run.
    pub reference_warnings: Vec<String>,
    /// The simulated plant and card (when the config has a `[card.sim]` section).
    pub sim: Option<SimParts>,
    /// The joint position the run starts from, rad: the reference's start pose (the
    /// arm) or 0 (the motor). The simulated plant is placed there; on a card whose
    /// counters are narrower than 32 bits it fixes the whole counter turns of the first
    /// reading (see [`Experiment::run_on`]).
    pub start_pos_rad: [f64; AXES],
    /// The arm's kinematics (arm experiments), for evaluation.
    arm: Option<ArmParams>,
}

impl core::fmt::Debug for Experiment {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Experiment")
            .field("kind", &self.kind)
            .field("scenario", &self.cfg.scenario.name)
            .field("controller", &self.controller.label())
            .finish_non_exhaustive()
    }
}

/// The card configuration of a config's `[card]` section for `axes` axes at `rate_hz`:
/// what the run expects of any card (`configure` refuses a card that does not fit).
pub fn card_config(c: &CardSection, axes: usize, rate_hz: f64) -> CardConfig {
    let mut cpr = [0u32; MAX_AXES];
    for v in cpr.iter_mut().take(axes) {
        *v = c.counts_per_rev;
    }
    CardConfig {
        axes,
        period_ns: if rate_hz.is_finite() && rate_hz > 0.0 {
            (1e9 / rate_hz).round() as u64
        } else {
            0
        },
        counts_per_rev: cpr,
        dac: DacSpec {
            bits: c.dac_bits,
            range_v: c.dac_range_v,
        },
        watchdog_ticks: c.watchdog_ticks,
    }
}

/// The simulated card of an experiment, with the plant the config describes inside.
// Built once and moved into the run: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum SimBackendCard {
    /// The motor.
    Motor(SimCard<Motor>),
    /// The two-link arm.
    Arm(SimCard<TwoLinkArm>),
}

/// Collects the errors of every part and what validation derives.
struct Checks<'a> {
    file: &'a str,
    errors: Vec<ConfigError>,
    d: Derived,
}

impl Checks<'_> {
    fn err(&mut self, field: impl Into<String>, problem: impl Into<String>) {
        self.errors.push(ConfigError {
            file: self.file.to_string(),
            field: field.into(),
            problem: crate::config::tidy_numbers(&problem.into()),
            line_col: None,
        });
    }

    /// `Some(x)` for `Ok(x)`; the error is recorded otherwise.
    fn take<T>(&mut self, r: Result<T, BuildError>) -> Option<T> {
        match r {
            Ok(x) => Some(x),
            Err(e) => {
                self.err(e.field, e.problem);
                None
            }
        }
    }

    /// One value per axis from a config list: exactly `axes` entries.
    fn per_axis<T: Copy + Default>(&mut self, field: &str, v: &[T], axes: usize) -> [T; AXES] {
        let mut out = [T::default(); AXES];
        if v.len() == axes {
            out[..axes].copy_from_slice(v);
        } else {
            self.err(
                field,
                format!("needs {axes} entries (one per axis), got {}", v.len()),
            );
        }
        out
    }

    fn finite(&mut self, field: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.err(field, format!("must be a finite number, got {x}"));
            false
        }
    }

    /// The scenario's own rules (the runner's: what a run may be).
    fn scenario(&mut self, s: &Scenario) {
        if !s.name.starts_with(|c: char| c.is_ascii_alphanumeric())
            || s.name.len() > MAX_NAME_LEN
            || !s
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.+".contains(c))
        {
            self.err(
                "scenario.name",
                format!(
                    "must start with a letter or digit, use only letters, digits and - _ . + and be at most {MAX_NAME_LEN} characters (it names the output folder), got {:?}",
                    crate::config::shorten(&s.name)
                ),
            );
        }
        if self.finite("scenario.rate_hz", s.rate_hz)
            && !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&s.rate_hz)
        {
            self.err(
                "scenario.rate_hz",
                format!(
                    "must be in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] (a servo loop between 10 Hz and 1 MHz), got {}",
                    s.rate_hz
                ),
            );
        }
        if self.finite("scenario.duration_s", s.duration_s) && s.duration_s <= 0.0 {
            self.err(
                "scenario.duration_s",
                format!("must be > 0, got {}", s.duration_s),
            );
        }
        if s.rate_hz.is_finite() && s.duration_s.is_finite() && s.duration_s * s.rate_hz > MAX_TICKS
        {
            self.err(
                "scenario.duration_s",
                format!(
                    "{} s at {} Hz is {:.3e} ticks; at most {MAX_TICKS:.0e} ticks are allowed (one CSV row each)",
                    s.duration_s,
                    s.rate_hz,
                    s.duration_s * s.rate_hz
                ),
            );
        }
        if self.finite("scenario.metrics_start_s", s.metrics_start_s) && s.metrics_start_s < 0.0 {
            self.err(
                "scenario.metrics_start_s",
                format!("must be >= 0, got {}", s.metrics_start_s),
            );
        }
        if s.metrics_start_s.is_finite()
            && s.duration_s.is_finite()
            && s.metrics_start_s >= s.duration_s
        {
            self.err(
                "scenario.metrics_start_s",
                format!(
                    "must be before the end of the run ({} s), got {}",
                    s.duration_s, s.metrics_start_s
                ),
            );
        }
        if let Some(end) = s.metrics_end_s {
            if !end.is_finite() {
                self.err(
                    "scenario.metrics_end_s",
                    format!("must be a finite number, got {end}"),
                );
            } else if s.metrics_start_s.is_finite() && end <= s.metrics_start_s {
                self.err(
                    "scenario.metrics_end_s",
                    format!(
                        "must be after scenario.metrics_start_s ({} s), got {end}",
                        s.metrics_start_s
                    ),
                );
            }
        }
        if s.realtime.spin_us > 10_000 {
            self.err(
                "scenario.realtime.spin_us",
                format!("at most 10000 us, got {}", s.realtime.spin_us),
            );
        }
        self.d.period_s = 1.0 / s.rate_hz;
        self.d.ticks = if s.duration_s.is_finite() && s.rate_hz.is_finite() {
            (s.duration_s * s.rate_hz).round().max(0.0) as u64
        } else {
            0
        };
        if s.duration_s.is_finite() && s.duration_s > 0.0 && s.rate_hz.is_finite() {
            // The run has ticks at k T, k = 1..=ticks, and the metrics cover those at or
            // after metrics_start_s: no tick, or none in the window, is no result.
            let last_tick_s = self.d.ticks as f64 / s.rate_hz;
            if self.d.ticks == 0 {
                self.err(
                    "scenario.duration_s",
                    format!(
                        "{} s at {} Hz is less than one tick: nothing would run (give at least one period, {} s)",
                        s.duration_s,
                        s.rate_hz,
                        1.0 / s.rate_hz
                    ),
                );
            } else if s.metrics_start_s.is_finite()
                && s.metrics_start_s < s.duration_s
                && s.metrics_start_s > last_tick_s
            {
                self.err(
                    "scenario.metrics_start_s",
                    format!(
                        "the metrics window starts at {} s, after the last tick ({last_tick_s} s): it would hold no sample",
                        s.metrics_start_s
                    ),
                );
            }
        }
    }

    /// The output budget: the CSV's worst-case size must fit `output.max_output_bytes`.
    fn output_budget(&mut self, cfg: &Config) {
        if cfg.output.record_every == 0 {
            self.err(
                "output.record_every",
                "must be at least 1 (1 records every tick, 10 every tenth)",
            );
            return;
        }
        let rows = crate::record::recorded_rows(self.d.ticks, cfg.output.record_every);
        let bytes = if cfg.output.csv {
            crate::timeseries::bytes_bound(self.layout_of(cfg), rows, cfg.output.format)
        } else {
            0
        };
        if bytes > cfg.output.max_output_bytes {
            self.err(
                "output.max_output_bytes",
                format!(
                    "the run would write up to {:.3e} bytes of {} ({} ticks), more than the cap of {:.3e} bytes: shorten the run, record fewer ticks (output.record_every), raise output.max_output_bytes, or set output.csv = false",
                    bytes as f64, cfg.output.format.file_name(), self.d.ticks, cfg.output.max_output_bytes as f64
                ),
            );
        }
    }

    /// The simulator's work: ticks x RK4 sub-steps, each bounded alone, must stay below
    /// [`MAX_PLANT_STEPS`] together (a long run with many sub-steps would run for hours).
    fn work_budget(&mut self, cfg: &Config) {
        let Some(sim) = &cfg.card.sim else { return };
        let (substeps, field) = match &sim.plant {
            SimPlantSection::Motor { substeps, .. } => (*substeps, "card.sim.plant.motor.substeps"),
            SimPlantSection::Arm { substeps, .. } => (*substeps, "card.sim.plant.arm.substeps"),
        };
        let steps = self.d.ticks as f64 * f64::from(substeps);
        if steps > MAX_PLANT_STEPS {
            self.err(
                field,
                format!(
                    "{substeps} sub-steps per tick over {} ticks is {steps:.3e} plant steps; at most {MAX_PLANT_STEPS:.0e} per run (fewer sub-steps, or a shorter run)",
                    self.d.ticks
                ),
            );
        }
    }

    fn layout_of(&self, cfg: &Config) -> crate::record::Layout {
        match cfg.rig {
            RigSection::Motor {} => crate::record::Layout::Motor,
            _ => crate::record::Layout::Arm,
        }
    }

    /// A margin line `g T / J` and its warning (see docs/algorithm.md): a proportional
    /// velocity gain `g` on a pure inertia `J`, sampled with period `T`, has the discrete
    /// pole `1 - g T / J`: stable below 2, oscillatory above 1.
    fn margin(&mut self, what: &str, g: f64, j: f64) {
        let t = self.d.period_s;
        let m = g * t / j;
        self.d.lines.push(format!("  {what}: g T / J = {m:.3}"));
        if m >= 2.0 {
            self.d.warnings.push(format!(
                "{what}: g T / J = {m:.2} >= 2: the sampled loop is unstable at this rate (raise rate_hz above {:.0} Hz)",
                g / (2.0 * j)
            ));
        } else if m >= 1.0 {
            self.d.warnings.push(format!(
                "{what}: g T / J = {m:.2} >= 1: the sampled loop rings (discrete pole on the negative real axis)"
            ));
        }
    }
}

/// The config path of a loop-plan field (the plan is derived from the card and rig).
fn plan_field(field: &str) -> String {
    let (name, idx) = match field.find('[') {
        Some(i) => (&field[..i], &field[i..]),
        None => (field, ""),
    };
    match name {
        "end_seq" => "scenario.duration_s".into(),
        "period_s" => "scenario.rate_hz".into(),
        "counter_bits" => "card.encoder_counter_bits".into(),
        "rad_per_count" => "card.counts_per_rev".into(),
        "volts_per_nm" => format!("card.torque_constant_nm_per_v{idx}"),
        _ => format!("supervisor.{field}"),
    }
}

/// The config path of a `CardConfig` field.
fn card_field(field: &str) -> String {
    match field {
        "axes" => "rig".into(),
        "period_ns" => "scenario.rate_hz".into(),
        "dac.bits" => "card.dac_bits".into(),
        "dac.range_v" => "card.dac_range_v".into(),
        f => format!("card.{f}"),
    }
}

impl Experiment {
    /// Validate `cfg` and build every part of its run but the card: bad input is a list
    /// of errors naming the file, the field and the problem (every part's, not just the
    /// first).
    pub fn from_config(cfg: &Config, file: &str) -> Result<Experiment, ConfigErrors> {
        Self::build(cfg, file, true)
    }

    /// [`Experiment::from_config`] for a run: the same checks and parts, but the
    /// sampled-loop analysis lines of `servolab validate` (the gain-box scale searches,
    /// most of the set-up's time) are derived only when `RUST_LOG=debug` logs the
    /// derived lines; a run reads nothing else of them (its warnings are `validate`'s).
    /// What the controller needs of the analysis (`gamma_max = "auto"`) is resolved
    /// either way.
    pub fn for_run(cfg: &Config, file: &str) -> Result<Experiment, ConfigErrors> {
        Self::build(cfg, file, tracing::enabled!(tracing::Level::DEBUG))
    }

    /// `analysis`: derive the sampled-loop analysis lines and their warnings.
    fn build(cfg: &Config, file: &str, analysis: bool) -> Result<Experiment, ConfigErrors> {
        let mut c = Checks {
            file,
            errors: Vec::new(),
            d: Derived::default(),
        };
        c.scenario(&cfg.scenario);
        let period_s = c.d.period_s;
        c.output_budget(cfg);
        c.work_budget(cfg);

        // --- the rig: the experiment kind and the controller's model -------------------
        let (kind, nominal) = match &cfg.rig {
            RigSection::Motor {} => (ExperimentKind::Motor, None),
            RigSection::Arm {
                link1,
                link2,
                gear_ratio,
                rotor_inertia_kg_m2,
                ..
            } => (
                ExperimentKind::Arm,
                c.take(build::nominal_arm(
                    link1,
                    link2,
                    gear_ratio,
                    rotor_inertia_kg_m2,
                )),
            ),
        };
        let axes = kind.axes();
        let gear = match &nominal {
            Some(a) => [a.drives[0].gear_ratio, a.drives[1].gear_ratio],
            None => [1.0; 2],
        };

        // --- the card every backend must match, and the loop plan -------------------------
        let card_cfg = card_config(&cfg.card, axes, cfg.scenario.rate_hz);
        if let Some((field, problem)) = card_cfg.check() {
            c.err(card_field(field), problem);
        }
        let kt = c.per_axis(
            "card.torque_constant_nm_per_v",
            &cfg.card.torque_constant_nm_per_v,
            axes,
        );
        let sv = &cfg.supervisor;
        let strict = cfg.card.backend == Backend::Sim;
        let tolerant = MissedTickPolicy::tolerant(cfg.scenario.rate_hz);
        let missed = MissedTickPolicy {
            max_per_event: sv.max_missed_ticks.unwrap_or(if strict {
                0
            } else {
                tolerant.max_per_event
            }),
            max_per_second: sv.max_missed_ticks_per_s.unwrap_or(if strict {
                0
            } else {
                tolerant.max_per_second
            }),
        };
        // A per-event budget larger than the per-second one would be dead: the event
        // alone exceeds the second's budget. Keep the second's at least the event's.
        let missed = MissedTickPolicy {
            max_per_second: missed.max_per_second.max(missed.max_per_event),
            ..missed
        };
        let cpr = f64::from(cfg.card.counts_per_rev);
        let mut rad_per_count = [0.0; AXES];
        let mut volts_per_nm = [0.0; AXES];
        for a in 0..axes {
            rad_per_count[a] = std::f64::consts::TAU / (cpr * gear[a]);
            volts_per_nm[a] = 1.0 / (gear[a] * kt[a]);
        }
        let plan = LoopPlan {
            card: card_cfg,
            counter_bits: cfg.card.encoder_counter_bits,
            end_seq: c.d.ticks,
            period_s,
            axes,
            rad_per_count,
            volts_per_nm,
            check_following: kind == ExperimentKind::Arm,
            stop_writing_at_tick: cfg.scenario.stop_writing_at_tick,
            missed,
            timeout_retries: sv.timeout_retries.unwrap_or(if strict { 0 } else { 3 }),
        };

        // --- the supervisor ----------------------------------------------------------------
        let limits = SupervisorLimits {
            torque_limit_nm: c.per_axis("supervisor.torque_limit_nm", &sv.torque_limit_nm, axes),
            position_limit_rad: c.per_axis(
                "supervisor.position_limit_rad",
                &sv.position_limit_rad,
                axes,
            ),
            velocity_limit_rad_s: c.per_axis(
                "supervisor.velocity_limit_rad_s",
                &sv.velocity_limit_rad_s,
                axes,
            ),
            following_error_min_rad: sv.following_error_min_rad,
            following_error_max_rad: sv.following_error_max_rad,
            following_error_speed_rad_s: sv.following_error_speed_rad_s,
            max_encoder_step_counts: sv.max_encoder_step_counts,
        };
        let mut limits_ok = true;
        for e in limits.check(axes) {
            limits_ok = false;
            c.err(format!("supervisor.{}", e.field), e.problem);
        }
        if c.errors.is_empty() {
            for e in plan.check(&limits) {
                c.err(plan_field(&e.field), e.problem);
            }
        }
        if c.errors.is_empty() {
            counter_checks(&mut c, cfg, &plan, &limits, plan.counter_bits, "");
        }

        // --- the reference -----------------------------------------------------------------
        // Built once by the reference crate's spec (every field checked there, files read
        // and paths planned), then validated on the loop's own tick grid against the
        // supervisor's limits with the nominal model.
        let ref_field = format!("reference.{}", cfg.reference.kind());
        let ref_rig = match (kind, &nominal, &cfg.rig) {
            (ExperimentKind::Motor, _, _) => Some(ReferenceRig::Motor),
            (ExperimentKind::Arm, Some(arm), RigSection::Arm { elbow, .. }) => {
                Some(ReferenceRig::Arm {
                    arm: *arm,
                    elbow: elbow.unwrap_or(Elbow::Down),
                })
            }
            // The rig has errors of its own (reported above): the reference's fields are
            // still checked, against a stand-in arm with the configured link lengths (the
            // workspace depends on nothing else; the dynamic checks below need the real
            // nominal model and are skipped). Without usable lengths, nothing is built.
            (
                ExperimentKind::Arm,
                None,
                RigSection::Arm {
                    link1,
                    link2,
                    elbow,
                    ..
                },
            ) => {
                let ok = |l: f64| l.is_finite() && l > 0.0;
                (ok(link1.length_m) && ok(link2.length_m)).then(|| {
                    let mut arm = ArmParams::paper();
                    arm.links[0].length_m = link1.length_m;
                    arm.links[1].length_m = link2.length_m;
                    ReferenceRig::Arm {
                        arm,
                        elbow: elbow.unwrap_or(Elbow::Down),
                    }
                })
            }
            _ => None,
        };
        let mut reference: Option<Box<dyn Reference>> = None;
        if let Some(rig) = ref_rig {
            let ctx = ReferenceContext {
                rig,
                // a bad rate is the scenario's error; build the spec's fields anyway
                period_s: if period_s.is_finite() && period_s > 0.0 {
                    period_s
                } else {
                    1e-3
                },
                base_dir: cfg.origin.base_dir.clone().unwrap_or_default(),
                files: cfg.origin.files.clone(),
            };
            match cfg.reference.build(&ctx) {
                Ok(r) => reference = Some(r),
                Err(errs) => {
                    for e in errs {
                        let e = e.within(&ref_field);
                        c.err(e.field, e.problem);
                    }
                }
            }
        }
        // The run starts where the reference does: the arm's references are absolute (the
        // simulated arm is placed at their start pose), the motor's relative to the
        // measured start.
        let mut start_q = [0.0; AXES];
        if kind == ExperimentKind::Arm
            && let Some(r) = reference.as_mut()
        {
            let mut s = RefSample::default();
            if r.sample(0.0, &mut s).is_ok() {
                start_q = s.setpoint.pos_rad;
            }
        }
        let mut reference_warnings = Vec::new();
        // (a run refused for its length is not checked tick by tick: its error is
        // already reported, and 2e7 samples of a huge rate would cost seconds)
        let scenario_ok = period_s.is_finite()
            && period_s > 0.0
            && cfg.scenario.duration_s.is_finite()
            && cfg.scenario.duration_s > 0.0
            && cfg.scenario.duration_s * cfg.scenario.rate_hz <= MAX_TICKS;
        if let Some(r) = reference.as_mut()
            && limits_ok
            && scenario_ok
            && (kind == ExperimentKind::Motor || nominal.is_some())
        {
            let vl = ValidationLimits {
                period_s,
                duration_s: cfg.scenario.duration_s,
                metrics_end_s: cfg.scenario.metrics_end_s,
                velocity_limit_rad_s: limits.velocity_limit_rad_s,
                torque_limit_nm: limits.torque_limit_nm,
                position_limit_rad: Some(limits.position_limit_rad),
                nominal: match &nominal {
                    Some(arm) => NominalModel::Arm(*arm),
                    None => motor_nominal(&cfg.controller),
                },
                singularity_margin_rad: ValidationLimits::SINGULARITY_MARGIN_RAD,
                start_pos_rad: start_q,
            };
            let check = validate_reference(r.as_mut(), &vl);
            for e in check.errors {
                let e = e.within(&ref_field);
                c.err(e.field, e.problem);
            }
            if let NominalModel::None = vl.nominal {
                c.d.lines.push(format!(
                    "{ref_field}: planned torques not checked (no part of the scheme has a nominal inertia)"
                ));
            }
            reference_warnings = check.warnings;
            c.d.warnings.extend(reference_warnings.iter().cloned());
        }
        let tool_path = reference.as_ref().and_then(|r| r.tool_path());
        let segment_names: Vec<String> = match &reference {
            Some(r) => (0..r.segments().max(1))
                .map(|i| match r.segment_origin(i) {
                    Some(o) => o.to_string(),
                    None if r.segments() > 1 => format!("segment {i}"),
                    None => cfg.reference.kind().to_string(),
                })
                .collect(),
            None => Vec::new(),
        };

        // --- the simulated plant (the sim backend) -----------------------------------------
        let sim = match &cfg.card.sim {
            Some(s) => sim_parts(&mut c, cfg, s, kind, nominal.as_ref(), start_q),
            None => {
                if cfg.card.backend == Backend::Sim {
                    c.err(
                        "card.sim",
                        "the `sim` backend needs a [card.sim] section with the simulated plant",
                    );
                }
                None
            }
        };

        // --- the controller ----------------------------------------------------------------
        let ctx = BuildContext {
            axes,
            period_s,
            torque_limit_nm: limits.torque_limit_nm,
            rig: match nominal {
                Some(nominal) => RigModel::Arm {
                    nominal,
                    tuning_pose_rad: start_q,
                },
                None => RigModel::Motor,
            },
        };
        let controller = if c.errors.is_empty() {
            match cfg.controller.build(&ctx) {
                Ok(s) => Some(s),
                Err(errs) => {
                    for e in errs {
                        c.err(format!("controller.{}", e.field), e.problem);
                    }
                    None
                }
            }
        } else {
            None
        };

        match (controller, reference, c.errors.is_empty()) {
            (Some(controller), Some(reference), true) => {
                let mut reference = reference;
                derive_lines(
                    &mut c,
                    cfg,
                    kind,
                    &controller,
                    &plan,
                    &limits,
                    nominal.as_ref(),
                    sim.as_ref(),
                    reference.as_mut(),
                    analysis,
                );
                let mut exp = Experiment {
                    kind,
                    cfg: cfg.clone(),
                    file: file.to_string(),
                    derived: c.d,
                    controller,
                    reference,
                    limits,
                    plan,
                    tool_path,
                    segment_names,
                    reference_warnings,
                    sim,
                    start_pos_rad: start_q,
                    arm: nominal,
                };
                // The `sim` backend's card is known now: build it and fit the run to it,
                // so what the card would refuse at `configure` is refused by `validate`.
                if matches!(cfg.card.backend, Backend::Sim) {
                    let caps = match exp.build_sim_card(false)? {
                        SimBackendCard::Motor(card) => card.capabilities(),
                        SimBackendCard::Arm(card) => card.capabilities(),
                    };
                    exp.fit_card(&caps)?;
                }
                Ok(exp)
            }
            _ => Err(ConfigErrors(c.errors)),
        }
    }

    /// Fit the experiment to the card it is about to run on, from the card's
    /// capabilities: what `configure` would refuse is refused here first, with the
    /// config field and both values (the DAC resolution and range, the encoder
    /// resolution, the axes, the period, the watchdog); and the loop takes the card's
    /// counter width (`Capabilities::encoder_counter_bits`, e.g. 16 on a HostMot2
    /// QCOUNT) in place of `card.encoder_counter_bits`, which describes the simulated
    /// card. At that width every axis speed the run allows must stay below half a
    /// counter range per tick, or the count could not be unwrapped: a config that
    /// needs more is refused (naming the speed, the counts per tick and the limit).
    pub fn fit_card(&mut self, caps: &Capabilities) -> Result<(), ConfigErrors> {
        let file = self.file.clone();
        let mut c = Checks {
            file: &file,
            errors: Vec::new(),
            d: Derived::default(),
        };
        let want = self.plan.card;
        let card = &self.cfg.card;
        let on = match &card.backend {
            Backend::Sim => "the simulated card".to_string(),
            b => format!("the card ({b})"),
        };
        if want.axes > caps.axes {
            c.err(
                "rig",
                format!("the run drives {} axes, {on} has {}", want.axes, caps.axes),
            );
        }
        if want.period_ns < caps.min_period_ns || want.period_ns > caps.max_period_ns {
            c.err(
                "scenario.rate_hz",
                format!(
                    "{} Hz is a period of {} ns; {on} accepts {}..={} ns",
                    self.cfg.scenario.rate_hz,
                    want.period_ns,
                    caps.min_period_ns,
                    caps.max_period_ns
                ),
            );
        }
        let axes = want.axes.min(caps.axes);
        if want.counts_per_rev[..axes] != caps.counts_per_rev[..axes] {
            c.err(
                "card.counts_per_rev",
                format!(
                    "{} counts/rev asked, {on} is set up for {:?} per axis",
                    card.counts_per_rev,
                    &caps.counts_per_rev[..axes]
                ),
            );
        }
        if want.dac.bits != caps.dac.bits {
            c.err(
                "card.dac_bits",
                format!(
                    "the config asks for a {}-bit DAC, {on} has {} bits: set card.dac_bits = {}",
                    want.dac.bits, caps.dac.bits, caps.dac.bits
                ),
            );
        }
        if want.dac.range_v != caps.dac.range_v {
            c.err(
                "card.dac_range_v",
                format!(
                    "the config asks for +-{} V, {on} spans +-{} V",
                    want.dac.range_v, caps.dac.range_v
                ),
            );
        }
        if want.watchdog_ticks > caps.max_watchdog_ticks {
            c.err(
                "card.watchdog_ticks",
                format!(
                    "{} ticks asked, {on} allows at most {}",
                    want.watchdog_ticks, caps.max_watchdog_ticks
                ),
            );
        }
        let bits = caps.encoder_counter_bits;
        if !(1..=32).contains(&bits) {
            c.err(
                "card.encoder_counter_bits",
                format!("{on} reports {bits}-bit counters (1..=32 expected)"),
            );
        } else {
            if bits != self.plan.counter_bits {
                tracing::info!(
                    config_bits = self.plan.counter_bits,
                    card_bits = bits,
                    "the loop unwraps the card's own counter width, not card.encoder_counter_bits"
                );
            }
            counter_checks(&mut c, &self.cfg, &self.plan, &self.limits, bits, &on);
        }
        if !c.errors.is_empty() {
            return Err(ConfigErrors(c.errors));
        }
        self.plan.counter_bits = bits;
        Ok(())
    }

    /// The scheme's name (`pi+friction+proposed`).
    pub fn scheme(&self) -> &str {
        self.controller.label()
    }

    /// Whether the run records adaptive gains.
    pub fn with_gains(&self) -> bool {
        self.controller.has_adaptive_gains()
    }

    /// Which columns the run records.
    pub fn layout(&self) -> Layout {
        match self.kind {
            ExperimentKind::Motor => Layout::Motor,
            ExperimentKind::Arm => Layout::Arm,
        }
    }

    /// The experiment's name in `summary.json`: `motor`, `circle` (the paper's arm
    /// experiment) or `arm` (the arm on any other reference).
    pub fn experiment_name(&self) -> &'static str {
        match (self.kind, &self.cfg.reference) {
            (ExperimentKind::Arm, ReferenceSpec::Circle(_)) => "circle",
            (k, _) => k.as_str(),
        }
    }

    /// What evaluation measures: the contour error of the commanded path (the arm) or
    /// the velocity error (the motor).
    pub fn eval_mode(&self) -> EvalMode {
        match (self.arm, &self.tool_path) {
            (Some(arm), Some(path)) => EvalMode::Contour {
                fk: Box::new(move |q| arm.forward_kinematics(q)),
                path: Arc::clone(path),
            },
            _ => EvalMode::Velocity { axis: 0 },
        }
    }

    /// The evaluator's window and per-segment table: from `scenario.metrics_start_s` to
    /// `scenario.metrics_end_s` (or the end of the run), one entry per reference segment.
    pub fn eval_options(&self) -> EvalOptions {
        EvalOptions {
            window_start_s: self.cfg.scenario.metrics_start_s,
            metrics_end_s: self.cfg.scenario.metrics_end_s,
            segments: self.reference.segments().max(1),
        }
    }

    /// The simulated card the config's `[card.sim]` section describes (the `sim`
    /// backend), with the plant at the start of the reference. Announces every injected
    /// fault in the log.
    pub fn sim_card(&self) -> Result<SimBackendCard, ConfigErrors> {
        self.build_sim_card(true)
    }

    /// [`Experiment::sim_card`], announcing the fault plan only when `announce`.
    fn build_sim_card(&self, announce: bool) -> Result<SimBackendCard, ConfigErrors> {
        let Some(sim) = &self.sim else {
            return Err(ConfigErrors(vec![ConfigError {
                file: self.file.clone(),
                field: "card.sim".into(),
                problem: "the `sim` backend needs a [card.sim] section with the simulated plant"
                    .into(),
                line_col: None,
            }]));
        };
        if announce {
            crate::faults::log_fault_plan(&sim.card.faults, self.cfg.scenario.stop_writing_at_tick);
        }
        let err = |e: servolab_hal_sim::SimError| {
            ConfigErrors(vec![ConfigError {
                file: self.file.clone(),
                field: "card".into(),
                problem: e.to_string(),
                line_col: None,
            }])
        };
        match &sim.plant {
            SimPlant::Motor(m) => SimCard::new(m.clone(), sim.card.clone())
                .map(SimBackendCard::Motor)
                .map_err(err),
            SimPlant::Arm(a) => SimCard::new(a.clone(), sim.card.clone())
                .map(SimBackendCard::Arm)
                .map_err(err),
        }
    }

    /// Run the bare loop on `card` into `sink` (no files, no summary): the seam tests and
    /// benches use. The supervisor is built fresh for the run.
    pub fn run_loop<C: MotionCard, S: Sink + ?Sized>(
        &mut self,
        card: &mut C,
        truth: Option<&dyn TruthProbe<C>>,
        sink: &mut S,
        pacer: Option<&mut WallPacer>,
        interrupted: &dyn Fn() -> bool,
    ) -> LoopOutcome {
        // The limits were checked when the experiment was built.
        let mut supervisor = match Supervisor::new(&self.limits, self.kind.axes()) {
            Ok(s) => s,
            Err(e) => unreachable!("validated supervisor limits refused: {e}"),
        };
        // Only the friction feed-forward's lead reads the reference's accelerations (no
        // other controller part and no recorded column does): without it the reference
        // may skip them for this run.
        let acceleration = self.reads_reference_acceleration();
        self.reference.set_acceleration_needed(acceleration);
        let outcome = ServoLoop {
            card,
            controller: &mut self.controller,
            reference: &mut self.reference,
            sink,
            truth,
            supervisor: &mut supervisor,
            pacer,
            interrupted,
        }
        .run(&self.plan);
        self.reference.set_acceleration_needed(true);
        outcome
    }

    /// Whether the run's controller reads the reference's joint accelerations: the
    /// friction feed-forward led by `lead_ticks > 0` (`v_ref + lead T a_ref`).
    pub fn reads_reference_acceleration(&self) -> bool {
        self.cfg
            .controller
            .friction
            .as_ref()
            .is_some_and(|f| f.lead_ticks > 0)
    }
}

/// The rules a `bits`-wide encoder counter sets for the run (`on` names the card in
/// messages, empty for the config's own `card.encoder_counter_bits`): every speed the
/// run allows (the supervisor's velocity limit, a velocity setpoint) must move less
/// than half a counter range per tick, or the unwrapped count aliases; and the
/// encoder-jump limit must be below half a range, or an unwrapped step can never
/// exceed it and the check is dead.
fn counter_checks(
    c: &mut Checks<'_>,
    cfg: &Config,
    plan: &LoopPlan,
    limits: &SupervisorLimits,
    bits: u8,
    on: &str,
) {
    let half = 2f64.powi(i32::from(bits) - 1);
    let counter = if on.is_empty() {
        format!("the {bits}-bit counter (card.encoder_counter_bits)")
    } else {
        format!("the {bits}-bit counter of {on}")
    };
    let rate = cfg.scenario.rate_hz;
    let speed = |c: &mut Checks<'_>, field: String, a: usize, v_rad_s: f64, what: &str| {
        let rpc = plan.rad_per_count[a];
        let per_tick = v_rad_s.abs() * plan.period_s / rpc;
        if per_tick.is_finite() && per_tick >= half {
            let max_rad_s = (half - 1.0) * rpc / plan.period_s;
            c.err(
                field,
                format!(
                    "{what} {} rad/s is {per_tick:.0} encoder counts per tick (at {rate} Hz with {} counts/rev), not below half the range of {counter} ({half:.0}): the loop could not unwrap the count; the counter follows at most {max_rad_s:.4} rad/s here (lower card.counts_per_rev or raise scenario.rate_hz)",
                    v_rad_s.abs(),
                    cfg.card.counts_per_rev,
                ),
            );
        }
    };
    for a in 0..plan.axes.min(AXES) {
        speed(
            c,
            format!("supervisor.velocity_limit_rad_s[{a}]"),
            a,
            limits.velocity_limit_rad_s[a],
            "the velocity limit",
        );
    }
    if let ReferenceSpec::VelocitySetpoint(v) = &cfg.reference {
        speed(
            c,
            "reference.velocity_setpoint.velocity_rad_s".into(),
            0,
            v.velocity_rad_s,
            "the setpoint",
        );
    }
    if limits.max_encoder_step_counts as f64 >= half {
        c.err(
            "supervisor.max_encoder_step_counts",
            format!(
                "{} counts can never be exceeded: an unwrapped step of {counter} is at most {:.0} counts, so the encoder-jump check would be dead (use less than {half:.0})",
                limits.max_encoder_step_counts,
                half - 1.0
            ),
        );
    }
}

/// The nominal model a motor scheme's parts carry (the first of the compensator's
/// nominal inertia), for the torque check of the planned reference; none for a scheme
/// without one.
fn motor_nominal(spec: &servolab_control::scheme::SchemeSpec) -> NominalModel {
    let j = match &spec.compensator {
        Some(CompensatorSpec::Dob(d)) => d.nominal_inertia_kg_m2.first().copied(),
        Some(CompensatorSpec::Observer(o)) => o.nominal_inertia_kg_m2,
        Some(CompensatorSpec::Eso(e)) => e
            .nominal_inertia_kg_m2
            .as_ref()
            .and_then(|v| v.first().copied()),
        _ => None,
    };
    match j {
        Some(inertia_kg_m2) if inertia_kg_m2.is_finite() && inertia_kg_m2 > 0.0 => {
            NominalModel::Motor { inertia_kg_m2 }
        }
        _ => NominalModel::None,
    }
}

/// The simulated plant and card of a `[card.sim]` section.
fn sim_parts(
    c: &mut Checks<'_>,
    cfg: &Config,
    s: &SimSection,
    kind: ExperimentKind,
    nominal: Option<&ArmParams>,
    start_q: [f64; AXES],
) -> Option<SimParts> {
    let seed = cfg.scenario.seed;
    let plant = match (&s.plant, kind) {
        (
            SimPlantSection::Motor {
                inertia_kg_m2,
                viscous_nm_s_per_rad,
                substeps,
                disturbance,
            },
            ExperimentKind::Motor,
        ) => {
            let params = MotorParams {
                inertia_kg_m2: *inertia_kg_m2,
                viscous_nm_s_per_rad: *viscous_nm_s_per_rad,
            };
            let m = Motor::new(params, build::disturbance(disturbance, seed), *substeps)
                .map_err(|e| build::plant_error(e, |f| format!("card.sim.plant.motor.{f}")));
            c.take(m).map(SimPlant::Motor)
        }
        (
            SimPlantSection::Arm {
                substeps,
                friction,
                disturbance,
            },
            ExperimentKind::Arm,
        ) => {
            let arm = nominal.and_then(|n| c.take(build::true_arm(n, friction)));
            if disturbance.len() != 2 {
                c.err(
                    "card.sim.plant.arm.disturbance",
                    format!("needs 2 entries (one per joint), got {}", disturbance.len()),
                );
                return None;
            }
            let arm = arm?;
            let plant = TwoLinkArm::new(
                arm,
                [
                    build::disturbance(&disturbance[0], seed),
                    build::disturbance(&disturbance[1], seed.wrapping_add(1)),
                ],
                *substeps,
            )
            .map_err(|e| build::plant_error(e, build::arm_field));
            c.take(plant).map(|mut p| {
                p.set_state([start_q[0], start_q[1]], [0.0; 2]);
                SimPlant::Arm(p)
            })
        }
        (p, _) => {
            c.err(
                "card.sim.plant",
                format!(
                    "`{}` does not match the rig (`{}`)",
                    p.kind(),
                    cfg.rig.kind()
                ),
            );
            None
        }
    };
    let card = crate::faults::sim_card_config(&cfg.card, s, seed);
    if let Err(e) = card.validate(kind.axes()) {
        let field = match &e {
            servolab_hal_sim::SimError::InvalidConfig { field, .. } => match *field {
                f @ ("transport_delay_ticks" | "faults") => format!("card.sim.{f}"),
                f if f.starts_with("faults.") => format!("card.sim.{f}"),
                f => format!("card.{f}"),
            },
            _ => "card".to_string(),
        };
        c.err(field, e.to_string());
        return None;
    }
    Some(SimParts {
        plant: plant?,
        card,
    })
}

/// The derived quantities `servolab validate` prints, from the built parts.
#[allow(clippy::too_many_arguments)]
fn derive_lines(
    c: &mut Checks<'_>,
    cfg: &Config,
    kind: ExperimentKind,
    controller: &Scheme,
    plan: &LoopPlan,
    limits: &SupervisorLimits,
    nominal: Option<&ArmParams>,
    sim: Option<&SimParts>,
    reference: &mut dyn Reference,
    analysis: bool,
) {
    let card = &cfg.card;
    let mut lines = vec![format!(
        "ticks: {} at {} Hz (T = {:.3e} s)",
        c.d.ticks, cfg.scenario.rate_hz, c.d.period_s
    )];
    let probe = probe_reference(reference, nominal, cfg.scenario.duration_s);
    lines.push(reference_line(cfg, reference, &probe));
    lines.append(&mut c.d.lines);
    c.d.lines = lines;
    for l in controller.describe() {
        c.d.lines.push(l);
    }
    // `auto_box = "inside"` moves the lower bounds too: say which, against the config.
    if let Some(servolab_control::scheme::CompensatorSpec::Observer(o)) =
        &cfg.controller.compensator
        && o.auto_box == Some(servolab_control::scheme::AutoBoxShape::Inside)
        && let Some(comp) = controller.compensator()
    {
        for (a, configured) in o.gamma_min.iter().enumerate() {
            let Some(b) = comp.gain_box(a) else {
                continue;
            };
            if configured.iter().zip(b.min).any(|(g, r)| *g != r) {
                let show = |v: &[f64]| {
                    v.iter()
                        .map(|g| format!("{g:.4}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                c.d.lines.push(format!(
                    "observer: axis {} auto_box = \"inside\" raised gamma_min [{}] to [{}] (gamma_init is projected into the box)",
                    a + 1,
                    show(configured),
                    show(&b.min[..configured.len().min(3)])
                ));
            }
        }
    }
    let lsb_v = plan.card.dac.lsb_v();
    let gains = controller.velocity_gain_nm_s_per_rad();
    let fb = controller.feedback().velocity_gain_nm_s_per_rad();
    match kind {
        ExperimentKind::Motor => {
            c.d.lines
                .push("sampled-loop margins (g T / J < 2 for stability):".into());
            let j_true = match sim.map(|s| &s.plant) {
                Some(SimPlant::Motor(m)) => Some(m.params().inertia_kg_m2),
                _ => None,
            };
            if let Some(j) = j_true {
                c.margin("velocity PI Kp on J", fb[0], j);
            }
            let j_n = match &cfg.controller.compensator {
                Some(CompensatorSpec::Observer(o)) => o.nominal_inertia_kg_m2,
                _ => None,
            };
            if let Some(jn) = j_true.or(j_n) {
                let b = match sim.map(|s| &s.plant) {
                    Some(SimPlant::Motor(m)) => m.params().viscous_nm_s_per_rad,
                    _ => 0.0,
                };
                let axis = crate::stability::AxisPlant {
                    nominal_inertia_kg_m2: j_n.unwrap_or(jn),
                    plant_inertia_kg_m2: jn,
                    plant_viscous_nm_s_per_rad: b,
                };
                let d = sim.map(|s| s.card.transport_delay_ticks as usize);
                let (l, w) = (&mut c.d.lines, &mut c.d.warnings);
                if analysis {
                    crate::stability::analysis_lines(controller, c.d.period_s, &[axis], d, l, w);
                }
            }
            if let Some(CompensatorSpec::Observer(o)) = &cfg.controller.compensator {
                // The observer's largest velocity-error gain (Gamma bound + J_n k2 of the
                // robust term) adds to the PI's Kp on the same velocity error.
                if let Some(j) = j_true {
                    c.margin("PI Kp + observer velocity gain (bounds) on J", gains[0], j);
                }
                if let Some(jn) = o.nominal_inertia_kg_m2 {
                    c.margin("the same on the observer's nominal J_n", gains[0], jn);
                }
            }
            let kt = card.torque_constant_nm_per_v[0];
            c.d.lines.push(format!(
                "torque: DAC span +-{:.4} N m, resolution {:.3e} N m per code; supervisor limit {} N m",
                card.dac_range_v * kt,
                lsb_v * kt,
                limits.torque_limit_nm[0]
            ));
            c.d.lines.push(format!(
                "encoder: {:.3e} rad per count; velocity quantum at this rate {:.4} rad/s",
                plan.rad_per_count[0],
                plan.rad_per_count[0] / c.d.period_s
            ));
        }
        ExperimentKind::Arm => {
            let Some(a) = nominal else { return };
            let (jeff_min, jeff_max) = (probe.jeff_min, probe.jeff_max);
            let mut r = RefSample::default();
            let _ = reference.sample(0.0, &mut r);
            let inertia = build::tuning_inertia(a, [r.setpoint.pos_rad[0], r.setpoint.pos_rad[1]]);
            c.d.lines.push(format!(
                "joint inertia (incl. N^2 J_rotor): tuning M_jj = [{:.4e}, {:.4e}] kg m^2, effective 1/(M^-1)_jj over the reference [{:.4e}..{:.4e}], [{:.4e}..{:.4e}]",
                inertia[0], inertia[1], jeff_min[0], jeff_max[0], jeff_min[1], jeff_max[1]
            ));
            let axes = inertia.map(|j| crate::stability::AxisPlant {
                nominal_inertia_kg_m2: j,
                plant_inertia_kg_m2: j,
                plant_viscous_nm_s_per_rad: 0.0,
            });
            let d = sim.map(|s| s.card.transport_delay_ticks as usize);
            let (l, w) = (&mut c.d.lines, &mut c.d.warnings);
            if analysis {
                crate::stability::analysis_lines(controller, c.d.period_s, &axes, d, l, w);
            }
            let reach = a.links[0].length_m + a.links[1].length_m;
            let gear_min = a.drives[0].gear_ratio.min(a.drives[1].gear_ratio);
            c.d.lines.push(format!(
                "encoder: {} counts per joint rev on joint 1, <= {:.2} um at the tool per count",
                f64::from(card.counts_per_rev) * a.drives[0].gear_ratio,
                1e6 * std::f64::consts::TAU / (f64::from(card.counts_per_rev) * gear_min) * reach
            ));
            c.d.lines
                .push("sampled-loop margins (g T / J < 2 for stability):".into());
            for j in 0..2 {
                c.margin(
                    &format!(
                        "joint {} velocity loop kp_vel = {:.3} N m s/rad",
                        j + 1,
                        fb[j]
                    ),
                    fb[j],
                    jeff_min[j],
                );
                if controller
                    .compensator()
                    .is_some_and(|k| k.label() == "proposed")
                {
                    c.margin(
                        &format!(
                            "joint {} kp_vel + observer velocity gain (Gamma_d bound + robust term)",
                            j + 1
                        ),
                        gains[j],
                        jeff_min[j],
                    );
                }
                let n = a.drives[j].gear_ratio;
                let kt = card.torque_constant_nm_per_v[j];
                c.d.lines.push(format!(
                    "joint {} torque: DAC span +-{:.3} N m at the joint, {:.3e} N m per code; supervisor limit {} N m",
                    j + 1,
                    card.dac_range_v * kt * n,
                    lsb_v * kt * n,
                    limits.torque_limit_nm[j]
                ));
            }
        }
    }
}

/// What `validate` prints about the planned reference, from samples of it.
struct Probe {
    /// Samples taken over `[0, horizon_s]`.
    horizon_s: f64,
    /// Largest joint speed per axis, rad/s.
    qd_max: [f64; AXES],
    /// Largest tool speed (arm), m/s.
    tool_speed_max_m_s: f64,
    /// Effective joint inertia `1 / (M^-1)_jj` over the reference (arm), kg m^2.
    jeff_min: [f64; 2],
    jeff_max: [f64; 2],
}

/// Sample the built reference (720 points over its motion, or over the run for one
/// that never ends) for the derived lines: peak joint and tool speeds, and the range of
/// the arm's effective joint inertia.
fn probe_reference(r: &mut dyn Reference, arm: Option<&ArmParams>, duration_s: f64) -> Probe {
    let end = r.motion_end_s();
    let horizon_s = if end.is_finite() {
        end.min(duration_s)
    } else {
        duration_s
    };
    let mut p = Probe {
        horizon_s,
        qd_max: [0.0; AXES],
        tool_speed_max_m_s: 0.0,
        jeff_min: [f64::INFINITY; 2],
        jeff_max: [0.0; 2],
    };
    let n = 720;
    let mut s = RefSample::default();
    for k in 0..=n {
        let t = horizon_s * k as f64 / n as f64;
        if r.sample(t, &mut s).is_err() {
            continue;
        }
        for (m, v) in p.qd_max.iter_mut().zip(s.setpoint.vel_rad_s) {
            *m = m.max(v.abs());
        }
        if let Some(a) = arm {
            let q = [s.setpoint.pos_rad[0], s.setpoint.pos_rad[1]];
            let qd = [s.setpoint.vel_rad_s[0], s.setpoint.vel_rad_s[1]];
            // tool velocity J(q) q'
            let (l1, l2) = (a.links[0].length_m, a.links[1].length_m);
            let (s1, c1) = q[0].sin_cos();
            let (s12, c12) = (q[0] + q[1]).sin_cos();
            let vx = -(l1 * s1 + l2 * s12) * qd[0] - l2 * s12 * qd[1];
            let vy = (l1 * c1 + l2 * c12) * qd[0] + l2 * c12 * qd[1];
            p.tool_speed_max_m_s = p.tool_speed_max_m_s.max(vx.hypot(vy));
            let m = a.mass_matrix(q);
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            let je = [det / m[1][1], det / m[0][0]];
            for (j, e) in je.into_iter().enumerate() {
                p.jeff_min[j] = p.jeff_min[j].min(e);
                p.jeff_max[j] = p.jeff_max[j].max(e);
            }
        }
    }
    p
}

/// One line on the reference: its kind, segments, motion and peak speeds.
fn reference_line(cfg: &Config, r: &dyn Reference, p: &Probe) -> String {
    let end = r.motion_end_s();
    let motion = if end.is_finite() {
        format!("{end:.3} s of motion")
    } else {
        "no end (a set-point held to the end of the run)".to_string()
    };
    let segs = r.segments();
    let mut s = format!(
        "reference `{}`: {segs} segment{}, {motion}",
        cfg.reference.kind(),
        if segs == 1 { "" } else { "s" }
    );
    if let Some(path) = r.tool_path() {
        let l = path.length_m();
        if l.is_finite() {
            s += &format!(", path {:.1} mm", 1e3 * l);
        }
        s += &format!(
            ", peak tool speed {:.1} mm/s, peak joint speeds [{:.3}, {:.3}] rad/s",
            1e3 * p.tool_speed_max_m_s,
            p.qd_max[0],
            p.qd_max[1]
        );
    } else {
        s += &format!(", peak speed {:.3} rad/s", p.qd_max[0]);
    }
    if p.horizon_s < end && end.is_finite() {
        s += &format!(" (sampled to the end of the run at {} s)", p.horizon_s);
    }
    s
}
