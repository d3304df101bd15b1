//! An experiment built from a config, ready to run on any card.
//!
//! [`Experiment::from_config`] turns a config into everything the loop needs except the
//! card: the controller (a composed [`Scheme`]), the reference, the supervisor's limits,
//! the loop plan and what evaluation measures. [`Experiment::run_on`] then runs it on a
//! card through the `MotionCard` trait and writes the outputs; the backend factory
//! ([`crate::backend`]) picks the card. A driver author with a card of their own calls
//! `run_on` directly: the experiment does not care what is behind the trait.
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

use servolab_control::scheme::Scheme;
use servolab_control::{AXES, ServoController};
use servolab_hal::{CardConfig, DacSpec, MAX_AXES, MotionCard};
use servolab_hal_sim::SimCard;
use servolab_loop::eval::EvalMode;
use servolab_loop::pacer::WallPacer;
use servolab_loop::reference::Reference;
use servolab_loop::sink::Sink;
use servolab_loop::supervisor::{Supervisor, SupervisorLimits};
use servolab_loop::truth::TruthProbe;
use servolab_loop::{LoopOutcome, LoopPlan, MissedTickPolicy, ServoLoop};
use servolab_plant::{ArmParams, Motor, TwoLinkArm};
use servolab_reference::{CircleToolPath, CircleTrajectory, VelocitySetpoint};

use crate::build;
use crate::config::*;
use crate::record::Layout;
use crate::validate::{Derived, validate};

/// What kind of mechanism an experiment drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExperimentKind {
    /// One motor, velocity control (paper Sec. 4.1).
    Motor,
    /// The two-link arm tracking a tool path (paper Sec. 4.2).
    Arm,
}

impl ExperimentKind {
    /// The name used in `summary.json` (`motor`, `circle`).
    pub fn as_str(self) -> &'static str {
        match self {
            ExperimentKind::Motor => "motor",
            ExperimentKind::Arm => "circle",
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
    /// The commanded circle (arm experiments), for evaluation and plots.
    pub circle: Option<CircleToolPath>,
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

fn config_err(file: &str, field: &str, problem: impl Into<String>) -> ConfigErrors {
    ConfigErrors(vec![ConfigError {
        file: file.to_string(),
        field: field.to_string(),
        problem: problem.into(),
        line_col: None,
    }])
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
        period_ns: (1e9 / rate_hz).round() as u64,
        counts_per_rev: cpr,
        dac: DacSpec {
            bits: c.dac_bits,
            range_v: c.dac_range_v,
        },
        watchdog_ticks: c.watchdog_ticks,
    }
}

/// The supervisor's limits of a config section (per-axis lists into arrays; their
/// lengths are checked by validation).
pub fn supervisor_limits(s: &SupervisorSection, axes: usize) -> SupervisorLimits {
    let mut l = SupervisorLimits {
        torque_limit_nm: [0.0; AXES],
        position_limit_rad: [[f64::NEG_INFINITY, f64::INFINITY]; AXES],
        velocity_limit_rad_s: [f64::INFINITY; AXES],
        following_error_min_rad: s.following_error_min_rad,
        following_error_max_rad: s.following_error_max_rad,
        following_error_speed_rad_s: s.following_error_speed_rad_s,
        max_encoder_step_counts: s.max_encoder_step_counts,
    };
    for a in 0..axes.min(AXES) {
        l.torque_limit_nm[a] = s.torque_limit_nm.get(a).copied().unwrap_or(f64::NAN);
        l.position_limit_rad[a] = s
            .position_limit_rad
            .get(a)
            .copied()
            .unwrap_or([f64::NAN; 2]);
        l.velocity_limit_rad_s[a] = s.velocity_limit_rad_s.get(a).copied().unwrap_or(f64::NAN);
    }
    l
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

impl Experiment {
    /// Validate `cfg` and build every part of its run but the card. Bad input is an
    /// error naming the file, the field and the problem.
    pub fn from_config(cfg: &Config, file: &str) -> Result<Experiment, ConfigErrors> {
        let derived = validate(cfg, file)?;
        let period_s = derived.period_s;
        let sv = &cfg.supervisor;
        if let Some(m) = &cfg.motor {
            let kind = ExperimentKind::Motor;
            let controller = build::motor_controller(m, sv.torque_limit_nm[0], period_s)
                .map_err(|e| config_err(file, &e.field, e.problem))?;
            let reference = VelocitySetpoint::new(m.velocity_setpoint_rad_s, m.setpoint_ramp_s);
            let plan = loop_plan(cfg, &derived, kind, [1.0; 2]);
            return Ok(Experiment {
                kind,
                cfg: cfg.clone(),
                file: file.to_string(),
                derived,
                controller,
                reference: Box::new(reference),
                limits: supervisor_limits(sv, kind.axes()),
                plan,
                circle: None,
                arm: None,
            });
        }
        let Some(ci) = &cfg.circle else {
            return Err(config_err(file, "motor", "no experiment section"));
        };
        let kind = ExperimentKind::Arm;
        let arm = build::true_arm(&ci.arm);
        let traj = CircleTrajectory::new(arm, &ci.path);
        let start = traj
            .at(0.0)
            .map_err(|e| config_err(file, "circle.path", e.to_string()))?;
        let torque_limit = [sv.torque_limit_nm[0], sv.torque_limit_nm[1]];
        let controller = build::arm_controller(ci, start.q_rad, torque_limit, period_s)
            .map_err(|e| config_err(file, &e.field, e.problem))?;
        let plan = loop_plan(cfg, &derived, kind, ci.arm.gear_ratio);
        Ok(Experiment {
            kind,
            cfg: cfg.clone(),
            file: file.to_string(),
            derived,
            controller,
            circle: Some(traj.circle()),
            reference: Box::new(traj),
            limits: supervisor_limits(sv, kind.axes()),
            plan,
            arm: Some(arm),
        })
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
            ExperimentKind::Arm => Layout::Circle,
        }
    }

    /// What evaluation measures: the contour error of the commanded path (the arm) or
    /// the velocity error (the motor).
    pub fn eval_mode(&self) -> EvalMode {
        match (self.arm, self.circle) {
            (Some(arm), Some(circle)) => EvalMode::Contour {
                fk: Box::new(move |q| arm.forward_kinematics(q)),
                path: std::sync::Arc::new(circle),
            },
            _ => EvalMode::Velocity { axis: 0 },
        }
    }

    /// The simulated card the config's plant, card and fault sections describe (the
    /// `sim` backend), with the plant at the start of the reference. Announces every
    /// injected fault in the log.
    pub fn sim_card(&self) -> Result<SimBackendCard, ConfigErrors> {
        let cfg = &self.cfg;
        let file = &self.file;
        let seed = cfg.scenario.seed;
        let mut kt = [1.0; MAX_AXES];
        for (k, v) in cfg
            .card
            .torque_constant_nm_per_v
            .iter()
            .enumerate()
            .take(MAX_AXES)
        {
            kt[k] = *v;
        }
        let sim = crate::faults::sim_card_config(&cfg.card, kt, seed);
        let card_err = |e: servolab_hal_sim::SimError| config_err(file, "card", e.to_string());
        if let Some(m) = &cfg.motor {
            let plant = Motor::new(
                build::motor_params(&m.plant),
                build::disturbance(&m.disturbance, seed),
                m.plant.substeps,
            )
            .map_err(|e| config_err(file, "motor.plant", e.to_string()))?;
            return SimCard::new(plant, sim)
                .map(SimBackendCard::Motor)
                .map_err(card_err);
        }
        let Some(ci) = &cfg.circle else {
            return Err(config_err(file, "motor", "no experiment section"));
        };
        let arm = build::true_arm(&ci.arm);
        let start = CircleTrajectory::new(arm, &ci.path)
            .at(0.0)
            .map_err(|e| config_err(file, "circle.path", e.to_string()))?;
        let mut plant = TwoLinkArm::new(
            arm,
            [
                build::disturbance(&ci.disturbance[0], seed),
                build::disturbance(&ci.disturbance[1], seed.wrapping_add(1)),
            ],
            ci.arm.substeps,
        )
        .map_err(|e| config_err(file, "circle.arm", e.to_string()))?;
        plant.set_state(start.q_rad, [0.0; 2]);
        SimCard::new(plant, sim)
            .map(SimBackendCard::Arm)
            .map_err(card_err)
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
        ServoLoop {
            card,
            controller: &mut self.controller,
            reference: &mut self.reference,
            sink,
            truth,
            supervisor: &mut supervisor,
            pacer,
            interrupted,
        }
        .run(&self.plan)
    }
}

/// The loop plan of a config: the card it expects, the duration in card ticks, the
/// scaling from counts to joint radians and from joint torque to DAC volts.
fn loop_plan(cfg: &Config, derived: &Derived, kind: ExperimentKind, gear: [f64; 2]) -> LoopPlan {
    let axes = kind.axes();
    let cpr = f64::from(cfg.card.counts_per_rev);
    let mut rad_per_count = [0.0; AXES];
    let mut volts_per_nm = [0.0; AXES];
    for a in 0..axes {
        rad_per_count[a] = 2.0 * std::f64::consts::PI / (cpr * gear[a]);
        volts_per_nm[a] = 1.0 / (gear[a] * cfg.card.torque_constant_nm_per_v[a]);
    }
    LoopPlan {
        card: card_config(&cfg.card, axes, cfg.scenario.rate_hz),
        counter_bits: cfg.card.encoder_counter_bits,
        end_seq: derived.ticks,
        period_s: derived.period_s,
        axes,
        rad_per_count,
        volts_per_nm,
        check_following: kind == ExperimentKind::Arm,
        stop_writing_at_tick: cfg.card.faults.stop_writing_at_tick,
        missed: MissedTickPolicy {
            max_per_event: cfg.supervisor.max_missed_ticks,
            max_per_second: u64::MAX,
        },
        timeout_retries: 0,
    }
}
