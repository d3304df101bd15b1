//! One experiment run, end to end: config -> simulated card + controller -> the servo
//! loop -> `timeseries.csv`, `summary.json` and plots.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use servolab_hal::{CardConfig, DacSpec, MAX_AXES};
use servolab_hal_sim::{SimCard, SimCardConfig};
use servolab_plant::{Motor, Plant, TwoLinkArm};

use crate::build;
use crate::config::*;
use crate::controller::{AXES, ServoController};
use crate::metrics::ErrorStats;
use crate::output;
use crate::pacer::WallPacer;
use crate::record::{Layout, RunRecorder};
use crate::reference::{CircleTrajectory, VelocitySetpoint};
use crate::servo_loop::{
    LoopEnd, LoopOutcome, LoopPlan, ReferenceSource, TrueState, TruthProbe, run_loop,
};
use crate::summary::{FaultJson, JitterJson, LoopJson, MetricsJson, Summary};
use crate::supervisor::Supervisor;
use crate::validate::{Derived, validate};

/// Options from the command line that shape a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out_dir: PathBuf,
    /// Pace by the wall clock.
    pub realtime: bool,
    /// Override of `scenario.duration_s`.
    pub duration_s: Option<f64>,
    /// Override of `scenario.seed`.
    pub seed: Option<u64>,
    /// Write files (CSV, JSON, plots). `false` runs the loop only (benchmarks).
    pub write_files: bool,
}

/// Why a run could not start (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The config is invalid.
    #[error("{0}")]
    Config(#[from] ConfigErrors),
    /// The loop ran (the card is in its safe state, the CSV is flushed) but
    /// `summary.json` could not be written afterwards (exit code 3, not 2: something ran).
    #[error("the run executed, but its summary was lost: output folder {path}: {problem}")]
    SummaryLost {
        /// The folder.
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// The output folder cannot be written.
    #[error("output folder {path}: {problem}")]
    Output {
        /// The folder.
        path: String,
        /// What is wrong.
        problem: String,
    },
}

/// A finished (completed, faulted or interrupted) run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary as written.
    pub summary: Summary,
    /// Where the files are.
    pub out_dir: PathBuf,
}

/// The truth of a simulated card with the motor inside.
impl TruthProbe for SimCard<Motor> {
    fn true_state(&self, out: &mut TrueState) -> bool {
        fill_truth(self.plant(), 1, out);
        true
    }
}

/// The truth of a simulated card with the arm inside.
impl TruthProbe for SimCard<TwoLinkArm> {
    fn true_state(&self, out: &mut TrueState) -> bool {
        fill_truth(self.plant(), 2, out);
        true
    }
}

fn fill_truth<P: Plant>(p: &P, axes: usize, out: &mut TrueState) {
    for a in 0..axes.min(AXES) {
        out.q_rad[a] = p.joint_position_rad(a);
        out.qd_rad_s[a] = p.joint_velocity_rad_s(a);
        out.friction_nm[a] = p.friction_torque_nm(a);
        out.disturbance_nm[a] = p.disturbance_torque_nm(a);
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

fn card_sections(
    c: &CardSection,
    axes: usize,
    rate_hz: f64,
    seed: u64,
) -> (SimCardConfig, CardConfig) {
    let mut kt = [1.0; MAX_AXES];
    for (k, v) in c.torque_constant_nm_per_v.iter().enumerate().take(MAX_AXES) {
        kt[k] = *v;
    }
    let sim = crate::faults::sim_card_config(c, kt, seed);
    let mut cpr = [0u32; MAX_AXES];
    for v in cpr.iter_mut().take(axes) {
        *v = c.counts_per_rev;
    }
    let card = CardConfig {
        axes,
        period_ns: (1e9 / rate_hz).round() as u64,
        counts_per_rev: cpr,
        dac: DacSpec {
            bits: c.dac_bits,
            range_v: c.dac_range_v,
        },
        watchdog_ticks: c.watchdog_ticks,
    };
    (sim, card)
}

/// Check a config and the output folder, then run it. Bad input returns `Err` before
/// anything runs; a run that faults returns `Ok` with `status: "faulted"` and complete
/// files.
pub fn run(
    cfg: &Config,
    file: &str,
    opts: &RunOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<RunResult, RunError> {
    let wall = Instant::now();
    let mut cfg = cfg.clone();
    if let Some(d) = opts.duration_s {
        cfg.scenario.duration_s = d;
    }
    if let Some(s) = opts.seed {
        cfg.scenario.seed = s;
    }
    let derived = validate(&cfg, file)?;
    if opts.write_files {
        output::prepare_dir(&opts.out_dir).map_err(|problem| RunError::Output {
            path: opts.out_dir.display().to_string(),
            problem,
        })?;
    }
    let period_s = derived.period_s;
    let seed = cfg.scenario.seed;

    if let Some(m) = &cfg.motor {
        let plant = Motor::new(
            build::motor_params(&m.plant),
            build::disturbance(&m.disturbance, seed),
            m.plant.substeps,
        )
        .map_err(|e| config_err(file, "motor.plant", e.to_string()))?;
        let ctrl = build::motor_controller(m, cfg.supervisor.torque_limit_nm[0], period_s)
            .map_err(|e| config_err(file, &e.field, e.problem))?;
        let (sim, card_cfg) = card_sections(&cfg.card, 1, cfg.scenario.rate_hz, seed);
        let card = SimCard::new(plant, sim).map_err(|e| config_err(file, "card", e.to_string()))?;
        let reference = ReferenceSource::Velocity(VelocitySetpoint {
            velocity_rad_s: m.velocity_setpoint_rad_s,
            ramp_s: m.setpoint_ramp_s,
        });
        let plan = plan(&cfg, &derived, card_cfg, 1, [1.0; 2], false);
        let layout = Layout::Motor;
        let with_gains = m.scheme == MotorScheme::PiProposed;
        return execute(
            &cfg,
            file,
            opts,
            wall,
            card,
            ctrl,
            reference,
            plan,
            layout,
            with_gains,
            interrupted,
            m.scheme.as_str(),
            "motor",
        );
    }
    let Some(ci) = &cfg.circle else {
        return Err(config_err(file, "motor", "no experiment section").into());
    };
    let arm = build::true_arm(&ci.arm);
    let traj = CircleTrajectory::new(arm, &ci.path);
    let start = traj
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
    let torque_limit = [
        cfg.supervisor.torque_limit_nm[0],
        cfg.supervisor.torque_limit_nm[1],
    ];
    let ctrl = build::arm_controller(ci, start.q_rad, torque_limit, period_s)
        .map_err(|e| config_err(file, &e.field, e.problem))?;
    let (sim, card_cfg) = card_sections(&cfg.card, 2, cfg.scenario.rate_hz, seed);
    let card = SimCard::new(plant, sim).map_err(|e| config_err(file, "card", e.to_string()))?;
    let plan = plan(&cfg, &derived, card_cfg, 2, ci.arm.gear_ratio, true);
    let with_gains = ci.scheme == CircleScheme::PiFrictionProposed;
    execute(
        &cfg,
        file,
        opts,
        wall,
        card,
        ctrl,
        ReferenceSource::Circle(Box::new(traj)),
        plan,
        Layout::Circle,
        with_gains,
        interrupted,
        ci.scheme.as_str(),
        "circle",
    )
}

fn plan(
    cfg: &Config,
    derived: &Derived,
    card: CardConfig,
    axes: usize,
    gear: [f64; 2],
    check_following: bool,
) -> LoopPlan {
    let cpr = f64::from(cfg.card.counts_per_rev);
    let mut rad_per_count = [0.0; AXES];
    let mut volts_per_nm = [0.0; AXES];
    for a in 0..axes {
        rad_per_count[a] = 2.0 * std::f64::consts::PI / (cpr * gear[a]);
        volts_per_nm[a] = 1.0 / (gear[a] * cfg.card.torque_constant_nm_per_v[a]);
    }
    LoopPlan {
        card,
        counter_bits: cfg.card.encoder_counter_bits,
        ticks: derived.ticks,
        period_s: derived.period_s,
        axes,
        rad_per_count,
        volts_per_nm,
        check_following,
        metrics_start_s: cfg.scenario.metrics_start_s,
        stop_writing_at_tick: cfg.card.faults.stop_writing_at_tick,
        max_missed_ticks: cfg.supervisor.max_missed_ticks,
    }
}

#[allow(clippy::too_many_arguments)]
fn execute<C, K>(
    cfg: &Config,
    file: &str,
    opts: &RunOptions,
    wall: Instant,
    mut card: C,
    mut ctrl: K,
    reference: ReferenceSource,
    plan: LoopPlan,
    layout: Layout,
    with_gains: bool,
    interrupted: &dyn Fn() -> bool,
    scheme: &str,
    experiment: &str,
) -> Result<RunResult, RunError>
where
    C: servolab_hal::MotionCard + TruthProbe + Send,
    K: ServoController + Send,
{
    let out = &opts.out_dir;
    let csv = if opts.write_files && cfg.output.csv {
        Some(
            File::create(out.join("timeseries.csv")).map_err(|e| RunError::Output {
                path: out.display().to_string(),
                problem: format!("cannot create timeseries.csv: {e}"),
            })?,
        )
    } else {
        None
    };
    let keep_series = opts.write_files && cfg.output.plots;
    let mut recorder =
        RunRecorder::new(layout, csv, plan.ticks, keep_series, with_gains).map_err(|e| {
            RunError::Output {
                path: out.display().to_string(),
                problem: format!("cannot write timeseries.csv: {e}"),
            }
        })?;
    let mut supervisor = Supervisor::new(&cfg.supervisor, plan.axes);
    let rt = &cfg.scenario.realtime;
    let mut pacer = opts.realtime.then(|| {
        WallPacer::new(
            plan.period_s,
            rt.spin_us,
            rt.overrun_policy,
            rt.overrun_fault_after,
        )
    });
    let mut timed_loop = |interrupted: &dyn Fn() -> bool| {
        let loop_start = Instant::now();
        let outcome = run_loop(
            &mut card,
            &mut ctrl,
            &reference,
            &mut supervisor,
            &plan,
            &mut recorder,
            pacer.as_mut(),
            interrupted,
        );
        (outcome, loop_start.elapsed().as_secs_f64())
    };
    let (outcome, loop_wall_s) = if opts.realtime {
        // A dedicated loop thread: memory lock, SCHED_FIFO and 1 ns timer slack apply
        // to it alone and end with it (the guard also restores them), so the outputs
        // are written at normal priority. The caller's thread polls the caller's
        // interrupt check every 5 ms and relays it through an atomic flag, which the
        // loop reads once per tick.
        let stop = AtomicBool::new(false);
        let loop_stop = || stop.load(Ordering::Relaxed);
        let spawned = std::thread::scope(|s| {
            let h = std::thread::Builder::new()
                .name("servolab-loop".into())
                .spawn_scoped(s, || {
                    let _rt = crate::rt::prepare_realtime();
                    timed_loop(&loop_stop)
                })?;
            while !h.is_finished() {
                if interrupted() {
                    stop.store(true, Ordering::Relaxed);
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            Ok::<_, std::io::Error>(h.join())
        });
        match spawned {
            Ok(Ok(done)) => done,
            Ok(Err(panic)) => std::panic::resume_unwind(panic),
            Err(e) => {
                tracing::warn!("realtime: cannot start the loop thread ({e}); running it here");
                let _rt = crate::rt::prepare_realtime();
                timed_loop(interrupted)
            }
        }
    } else {
        timed_loop(interrupted)
    };
    let flush = recorder.finish();

    let mut summary = make_summary(
        cfg,
        file,
        &outcome,
        &plan,
        pacer.as_ref(),
        loop_wall_s,
        scheme,
        experiment,
        with_gains,
    );
    if let Err(e) = flush
        && summary.fault.is_none()
    {
        summary.status = "faulted".into();
        summary.fault = Some(FaultJson {
            kind: "output".into(),
            tick: outcome.ticks,
            message: format!("cannot write timeseries.csv: {e}"),
        });
    }
    if opts.write_files {
        if cfg.output.csv {
            summary.files.push("timeseries.csv".into());
        }
        if cfg.output.plots {
            match output::write_plots(out, layout, &recorder.series, &reference, with_gains) {
                Ok(files) => summary.files.extend(files),
                Err(e) => tracing::warn!("plots not written: {e}"),
            }
        }
        summary.files.push("summary.json".into());
        summary.wall_s = wall.elapsed().as_secs_f64();
        output::write_summary(out, &summary).map_err(|e| RunError::SummaryLost {
            path: out.display().to_string(),
            problem: format!("cannot write summary.json: {e}"),
        })?;
    } else {
        summary.wall_s = wall.elapsed().as_secs_f64();
    }
    Ok(RunResult {
        summary,
        out_dir: out.clone(),
    })
}

#[allow(clippy::too_many_arguments)]
fn make_summary(
    cfg: &Config,
    file: &str,
    o: &LoopOutcome,
    plan: &LoopPlan,
    pacer: Option<&WallPacer>,
    loop_wall_s: f64,
    scheme: &str,
    experiment: &str,
    with_gains: bool,
) -> Summary {
    let (status, fault) = match &o.end {
        LoopEnd::Completed => ("completed", None),
        LoopEnd::Interrupted => ("interrupted", None),
        LoopEnd::Faulted(f) => (
            "faulted",
            Some(FaultJson {
                kind: f.kind.clone(),
                tick: f.tick,
                message: f.message.clone(),
            }),
        ),
    };
    let finite = |s: &ErrorStats| s.count() > 0;
    let mut metrics = MetricsJson {
        window_s: [cfg.scenario.metrics_start_s, o.sim_time_s],
        ..MetricsJson::default()
    };
    if experiment == "circle" {
        metrics.contour_error_um = Some(o.contour_meas.contour(1e6));
        metrics.contour_error_true_um =
            finite(&o.contour_true).then(|| o.contour_true.contour(1e6));
        metrics.samples = o.contour_meas.count();
    } else {
        metrics.velocity_error_rad_s = Some(o.vel_err_meas.rms_max());
        metrics.velocity_error_true_rad_s =
            finite(&o.vel_err_true).then(|| o.vel_err_true.rms_max());
        metrics.samples = o.vel_err_meas.count();
    }
    let jitter_us = pacer.map(|p| JitterJson {
        p50: p.jitter.quantile_us(0.5),
        p99: p.jitter.quantile_us(0.99),
        p999: p.jitter.quantile_us(0.999),
        max: p.jitter.max_us(),
    });
    Summary {
        scenario: cfg.scenario.name.clone(),
        experiment: experiment.to_string(),
        controller: scheme.to_string(),
        status: status.to_string(),
        fault,
        metrics,
        gains_final: with_gains.then(|| o.gains_final[..plan.axes].to_vec()),
        loop_stats: LoopJson {
            rate_hz: cfg.scenario.rate_hz,
            ticks: o.ticks,
            ticks_planned: plan.ticks,
            overruns: pacer.map_or(0, |p| p.overruns),
            missed_ticks: o.missed_ticks,
            saturated_ticks: o.saturated_ticks,
            clock: if pacer.is_some() {
                "realtime"
            } else {
                "simulated"
            }
            .into(),
            jitter_us,
            loop_wall_s,
            ns_per_tick: if o.ticks > 0 {
                loop_wall_s * 1e9 / o.ticks as f64
            } else {
                0.0
            },
        },
        wall_s: 0.0,
        realtime_factor: if loop_wall_s > 0.0 {
            o.sim_time_s / loop_wall_s
        } else {
            0.0
        },
        seed: cfg.scenario.seed,
        config: file.to_string(),
        max_following_error_rad: o.max_following_error_rad[..plan.axes].to_vec(),
        files: Vec::new(),
    }
}

/// Default output folder of a scenario: `out/<name>`.
pub fn default_out_dir(cfg: &Config) -> PathBuf {
    Path::new("out").join(&cfg.scenario.name)
}
