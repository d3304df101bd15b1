//! Friction identification through the [`MotionCard`] trait: the friction-velocity map
//! (the paper's Fig. 5), the static LuGre parameters fitted to it, and the dynamic
//! (pre-sliding) parameters `sigma0`, `sigma1`.
//!
//! [`identify`] runs two experiments on any card, each one an ordinary
//! [`ServoLoop`] run (the supervisor active, the card left in its safe state on every
//! exit path), using only the encoder counts and the torque the drive applies:
//!
//! 1. the **map**: each joint in turn holds a series of constant velocities in both
//!    directions with a stiff position/velocity loop, the other joint held still
//!    ([`Schedule::map`]); each plateau's mean torque minus the nominal rigid-body torque
//!    is one point of the map ([`map`]); the static LuGre curve is fitted to the points
//!    by Levenberg-Marquardt ([`static_fit`]);
//! 2. **pre-sliding**: each joint in turn is released and driven open loop by torque
//!    steps below its fitted Coulomb level ([`Schedule::presliding`]); `sigma0` and
//!    `sigma1` are fitted to the micro-displacement ([`presliding`]).
//!
//! 3. **latency** (when `settings.latency.enabled`): each joint in turn slides at a
//!    constant velocity with a binary torque dither added to its loop; the card's input
//!    delay in ticks is read off the encoder's response ([`latency`]).
//!
//! Everything on the friction is in MOTOR-shaft units, like the paper's Table 2 and the
//! configs' `[[controller.friction.identified]]` blocks.

pub mod controller;
pub mod latency;
mod lsq;
pub mod map;
pub mod presliding;
pub mod schedule;
pub mod settings;
pub mod static_fit;

use std::sync::Arc;

use servolab_control::AXES;
use servolab_hal::MotionCard;
use servolab_loop::supervisor::{Supervisor, SupervisorLimits};
use servolab_loop::{LoopEnd, LoopFault, LoopPlan, ServoLoop};
use servolab_plant::{ArmParams, LuGreParams, Stribeck};

pub use controller::{IdentController, Recorder, Row};
pub use latency::LatencyEstimate;
pub use map::MapPoint;
pub use presliding::DynamicFit;
pub use schedule::Schedule;
pub use settings::{
    LatencySettings, LoopGains, MapSettings, PreslidingSettings, QualitySettings, SettingError,
    Settings,
};
pub use static_fit::{StaticFit, static_map};

use crate::map::Geometry;

/// The rig an identification runs on: what the runner derives from an experiment
/// config (the card's loop plan, the supervisor's limits, the nominal arm).
#[derive(Debug, Clone)]
pub struct Rig {
    /// The loop plan of the config (its `end_seq` is replaced by each experiment's).
    pub plan: LoopPlan,
    /// The supervisor's limits (kept for the identification; the controller's own
    /// torque is held to `torque_limit_fraction` of them).
    pub limits: SupervisorLimits,
    /// The nominal rigid body (its friction, if any, is ignored).
    pub nominal: ArmParams,
    /// Where the rig stands when the identification starts, joint rad: the loops are
    /// tuned against the nominal inertia there, and every planned excursion from it
    /// must stay inside the supervisor's position limits.
    pub start_pos_rad: [f64; AXES],
}

/// Why an identification stopped without a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// A setting cannot be used.
    #[error("identify.{}: {}", .0.field, .0.problem)]
    Setting(SettingError),
    /// The rig is not an arm of two axes (the only mechanism identified so far).
    #[error("{0}")]
    Rig(String),
    /// A run faulted or was interrupted; the card is in its safe state.
    #[error("the {experiment} experiment stopped: {kind} at tick {tick}: {message}")]
    Run {
        /// `map`, `presliding` or `latency`.
        experiment: &'static str,
        /// The fault kind (`interrupted` for an interrupt).
        kind: String,
        /// Tick.
        tick: u64,
        /// What happened.
        message: String,
    },
}

/// One axis' result.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisResult {
    /// The axis.
    pub axis: usize,
    /// The measured points, in the order measured.
    pub points: Vec<MapPoint>,
    /// The static fit (`None` with fewer than 6 settled points).
    pub static_fit: Option<StaticFit>,
    /// The dynamic fit (`None` if the pre-sliding experiment was not run on this axis).
    pub dynamic_fit: Option<DynamicFit>,
}

impl AxisResult {
    /// The identified LuGre parameters (`None` unless both fits exist).
    pub fn lugre(&self) -> Option<LuGreParams> {
        let s = self.static_fit.as_ref()?;
        let d = self.dynamic_fit.as_ref()?;
        Some(LuGreParams {
            sigma0_nm_per_rad: d.sigma0_nm_per_rad.0,
            sigma1_nm_s_per_rad: d.sigma1_nm_s_per_rad.0,
            sigma2_nm_s_per_rad: s.sigma2_nm_s_per_rad.0,
            coulomb_nm: s.coulomb_nm.0,
            stiction_nm: s.stiction_nm.0,
            stribeck: Stribeck::Exponential {
                alpha_s_per_rad: s.alpha_s_per_rad.0,
            },
        })
    }
}

/// What an identification found.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// Per axis.
    pub axes: Vec<AxisResult>,
    /// Every reason the result fails its quality tests (empty: it passes). A result
    /// with problems is still returned, so that its map can be inspected.
    pub problems: Vec<String>,
    /// Card time of the map experiment, s.
    pub map_duration_s: f64,
    /// Card time of the pre-sliding experiment, s.
    pub presliding_duration_s: f64,
    /// The input delay per axis (empty when the latency experiment was not run).
    pub latency: Vec<LatencyEstimate>,
    /// Card time of the latency experiment, s (0 when not run).
    pub latency_duration_s: f64,
}

impl Identification {
    /// The card's input delay in ticks, when every axis measured it alike and passed
    /// its quality test.
    pub fn delay_ticks(&self) -> Option<usize> {
        let first = self.latency.first()?.delay_ticks;
        self.latency
            .iter()
            .all(|l| l.delay_ticks == first && l.issues().is_empty())
            .then_some(first)
    }
}

impl Identification {
    /// The identified LuGre parameters of every axis (`None` unless every axis has both
    /// fits, or when the friction was not identified).
    pub fn lugre(&self) -> Option<Vec<LuGreParams>> {
        if self.axes.is_empty() {
            return None;
        }
        self.axes.iter().map(AxisResult::lugre).collect()
    }
}

/// `x <= limit`, false when either is NaN (a NaN never passes a quality test).
pub(crate) fn at_most(x: f64, limit: f64) -> bool {
    x <= limit
}

/// Run one schedule on `card`; the recorded rows.
fn run_schedule<C: MotionCard>(
    card: &mut C,
    rig: &Rig,
    settings: &Settings,
    schedule: Schedule,
    experiment: &'static str,
    interrupted: &dyn Fn() -> bool,
) -> Result<Vec<Row>, IdentifyError> {
    let mut plan = rig.plan.clone();
    let axes = plan.axes.min(AXES);
    // One tick past the end, so the last segment's end is recorded.
    plan.end_seq = (schedule.duration_s() / plan.period_s).ceil() as u64 + 1;
    let schedule = Arc::new(schedule);
    // The open-loop axis of the pre-sliding experiment does not follow the reference:
    // the following-error check is off for that run, and the controller bounds the
    // open-loop travel instead. Every other supervisor check stays on.
    plan.check_following &= schedule.presliding.is_empty();
    let mut torque = [0.0; AXES];
    let mut excursion = [0.0; AXES];
    for a in 0..axes {
        torque[a] = rig.limits.torque_limit_nm[a] * settings.torque_limit_fraction;
        excursion[a] =
            settings.presliding.max_excursion_motor_rad / rig.nominal.drives[a].gear_ratio;
    }
    let mut controller = IdentController::new(
        schedule.clone(),
        rig.nominal,
        rig.start_pos_rad,
        &settings.gains,
        torque,
        excursion,
        plan.period_s,
    )
    .map_err(|e| IdentifyError::Rig(format!("the identification's velocity loop: {e}")))?;
    let mut reference = schedule::ScheduleReference::new(schedule);
    let mut sink = Recorder::new(plan.end_seq, plan.card.dac, plan.volts_per_nm);
    let mut supervisor = Supervisor::new(&rig.limits, axes)
        .map_err(|e| IdentifyError::Rig(format!("supervisor.{}: {}", e.field, e.problem)))?;
    let outcome = ServoLoop {
        card,
        controller: &mut controller,
        reference: &mut reference,
        sink: &mut sink,
        truth: None,
        supervisor: &mut supervisor,
        pacer: None,
        interrupted,
    }
    .run(&plan);
    match outcome.end {
        LoopEnd::Completed => Ok(sink.rows().to_vec()),
        LoopEnd::Faulted(LoopFault {
            kind,
            tick,
            message,
        }) => Err(IdentifyError::Run {
            experiment,
            kind,
            tick,
            message,
        }),
        LoopEnd::Interrupted => Err(IdentifyError::Run {
            experiment,
            kind: "interrupted".into(),
            tick: outcome.ticks,
            message: "interrupted; the card is in its safe state".into(),
        }),
    }
}

/// Identify the friction of every axis of `rig` on `card` (see the crate docs). A
/// run that faults returns [`IdentifyError::Run`] (the card is in its safe state); a
/// completed identification whose fits fail their quality tests returns `Ok` with
/// [`Identification::problems`] saying why.
pub fn identify<C: MotionCard>(
    card: &mut C,
    rig: &Rig,
    settings: &Settings,
    interrupted: &dyn Fn() -> bool,
) -> Result<Identification, IdentifyError> {
    if let Some(e) = settings.check().into_iter().next() {
        return Err(IdentifyError::Setting(e));
    }
    let axes = rig.plan.axes;
    if axes != 2 {
        return Err(IdentifyError::Rig(format!(
            "identification drives the two-link arm; this rig has {axes} axis/axes"
        )));
    }
    let g = Geometry::of(rig);
    let gear = g.gear_ratio;
    if !settings.friction {
        let (latency, problems, latency_duration_s) = if settings.latency.enabled {
            measure_latency(card, rig, settings, interrupted)?
        } else {
            (Vec::new(), Vec::new(), 0.0)
        };
        return Ok(Identification {
            axes: Vec::new(),
            problems,
            map_duration_s: 0.0,
            presliding_duration_s: 0.0,
            latency,
            latency_duration_s,
        });
    }
    // 1. The friction-velocity map and the static fits.
    let sched = Schedule::map(settings, axes, gear).map_err(IdentifyError::Setting)?;
    for a in 0..axes {
        let (reach, _) = sched.max_excursion_rad(a);
        let q = rig.start_pos_rad[a];
        let [lo, hi] = rig.limits.position_limit_rad[a];
        if !(q - reach > lo && q + reach < hi) {
            return Err(IdentifyError::Setting(SettingError {
                field: "travel_rad".into(),
                problem: format!(
                    "the map moves joint {number} up to {reach:.3} rad either side of its start pose {q:.3} rad, outside the supervisor's position limits [{lo}, {hi}] rad (lower travel_rad or max_velocity_motor_rad_s, or start elsewhere)",
                    number = a + 1
                ),
            }));
        }
    }
    let map_duration_s = sched.duration_s();
    let plans = sched.map_points.clone();
    let rows = run_schedule(card, rig, settings, sched, "map", interrupted)?;
    let mut problems = Vec::new();
    let mut results = Vec::new();
    for axis in 0..axes {
        let points: Vec<MapPoint> = plans
            .iter()
            .filter(|p| p.axis == axis)
            .map(|p| map::point(&rows, p, &g, &settings.quality))
            .collect();
        for p in points.iter().filter(|p| !p.settled) {
            tracing::warn!(
                "axis {number}: map point at {:.3} motor rad/s left out: {}",
                p.velocity_cmd_motor_rad_s,
                p.reason.as_deref().unwrap_or("?"),
                number = axis + 1
            );
        }
        let refs: Vec<&MapPoint> = points.iter().collect();
        let fit = static_fit::fit(&refs);
        match &fit {
            None => problems.push(format!(
                "axis {number}: fewer than 6 map points passed the settling test",
                number = axis + 1
            )),
            Some(f) => problems.extend(
                f.issues(&settings.quality)
                    .into_iter()
                    .map(|s| format!("axis {number}: {s}", number = axis + 1)),
            ),
        }
        results.push(AxisResult {
            axis,
            points,
            static_fit: fit,
            dynamic_fit: None,
        });
    }
    // 2. Pre-sliding on the axes whose static fit passed.
    let mut amp = [None; AXES];
    for r in &results {
        if let Some(f) = &r.static_fit
            && f.issues(&settings.quality).is_empty()
        {
            amp[r.axis] = Some(settings.presliding.torque_fraction * f.coulomb_nm.0 * gear[r.axis]);
        }
    }
    let mut presliding_duration_s = 0.0;
    if amp.iter().any(Option::is_some) {
        let sched = Schedule::presliding(settings, axes, amp).map_err(IdentifyError::Setting)?;
        presliding_duration_s = sched.duration_s();
        let plans = sched.presliding.clone();
        let rows = run_schedule(card, rig, settings, sched, "presliding", interrupted)?;
        for p in &plans {
            let r = &mut results[p.axis];
            let Some(stat) = &r.static_fit else { continue };
            match presliding::fit(&rows, p, &g, stat) {
                Some(d) => {
                    problems.extend(d.issues(&settings.quality));
                    r.dynamic_fit = Some(d);
                }
                None => problems.push(format!(
                    "axis {}: too few ticks recorded in the pre-sliding steps",
                    p.axis + 1
                )),
            }
        }
    }
    // 3. The input delay.
    let (latency, latency_problems, latency_duration_s) = if settings.latency.enabled {
        measure_latency(card, rig, settings, interrupted)?
    } else {
        (Vec::new(), Vec::new(), 0.0)
    };
    problems.extend(latency_problems);
    Ok(Identification {
        axes: results,
        problems,
        map_duration_s,
        presliding_duration_s,
        latency,
        latency_duration_s,
    })
}

/// The latency experiment alone (see [`latency`]): each axis' input delay estimate,
/// every reason an estimate is not to be trusted, and the experiment's card time, s.
pub fn measure_latency<C: MotionCard>(
    card: &mut C,
    rig: &Rig,
    settings: &Settings,
    interrupted: &dyn Fn() -> bool,
) -> Result<(Vec<LatencyEstimate>, Vec<String>, f64), IdentifyError> {
    if let Some(e) = settings.check().into_iter().next() {
        return Err(IdentifyError::Setting(e));
    }
    let g = Geometry::of(rig);
    let (axes, gear) = (g.axes, g.gear_ratio);
    let mut amp = [0.0; AXES];
    for (a, x) in amp.iter_mut().enumerate().take(axes) {
        *x = rig.limits.torque_limit_nm[a]
            * settings.torque_limit_fraction
            * settings.latency.dither_fraction;
    }
    let sched = Schedule::latency(settings, axes, gear, amp).map_err(IdentifyError::Setting)?;
    let duration_s = sched.duration_s();
    let plans = sched.latency.clone();
    let rows = run_schedule(card, rig, settings, sched, "latency", interrupted)?;
    let mut estimates = Vec::new();
    let mut problems = Vec::new();
    for p in &plans {
        match latency::estimate(&rows, p, &g, settings.latency.max_lag_ticks) {
            Some(l) => {
                problems.extend(l.issues());
                estimates.push(l);
            }
            None => problems.push(format!(
                "axis {}: too few contiguous ticks recorded in the latency windows",
                p.axis + 1
            )),
        }
    }
    Ok((estimates, problems, duration_s))
}
