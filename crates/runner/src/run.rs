//! One experiment run, end to end: config -> [`Experiment`] -> a card from the backend
//! factory -> the servo loop -> `timeseries.csv`, `summary.json` and plots.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use servolab_hal::MotionCard;
use servolab_loop::eval::Evaluator;
use servolab_loop::pacer::WallPacer;
use servolab_loop::truth::TruthProbe;
use servolab_loop::{LoopEnd, LoopOutcome, LoopPlan};

use crate::backend::{self, Backend};
use crate::config::*;
use crate::experiment::Experiment;
use crate::metrics;
use crate::output;
use crate::record::RunRecorder;
use crate::summary::{FaultJson, JitterJson, LoopJson, MetricsJson, Summary};

/// Options from the command line that shape a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The card backend, overriding the config's `[card] backend` (`--card`).
    pub backend: Option<Backend>,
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

impl RunOptions {
    /// Options for a run into `out_dir` with the config as it is (no overrides,
    /// simulated time, files written).
    pub fn new(out_dir: impl Into<PathBuf>) -> Self {
        RunOptions {
            backend: None,
            out_dir: out_dir.into(),
            realtime: false,
            duration_s: None,
            seed: None,
            write_files: true,
        }
    }
}

/// `cfg` with the command line's overrides applied.
pub fn effective_config(cfg: &Config, opts: &RunOptions) -> Config {
    let mut cfg = cfg.clone();
    if let Some(d) = opts.duration_s {
        cfg.scenario.duration_s = d;
    }
    if let Some(s) = opts.seed {
        cfg.scenario.seed = s;
    }
    if let Some(b) = &opts.backend {
        cfg.card.backend = b.clone();
    }
    cfg
}

/// Check a config and the output folder, then run it on the backend the config (or
/// `opts.backend`) names. Bad input returns `Err` before anything runs; a run that
/// faults returns `Ok` with `status: "faulted"` and complete files.
pub fn run(
    cfg: &Config,
    file: &str,
    opts: &RunOptions,
    interrupted: &dyn Fn() -> bool,
) -> Result<RunResult, RunError> {
    let cfg = effective_config(cfg, opts);
    let exp = Experiment::from_config(&cfg, file)?;
    backend::run(exp, opts, interrupted)
}

impl Experiment {
    /// Run on `card` and write the outputs (`opts.out_dir`): the seam every backend,
    /// and a driver author's own card, goes through. The experiment was built from its
    /// config already: apply `opts`' overrides (duration, seed) with [`effective_config`]
    /// before [`Experiment::from_config`]; here only the output options are used. `truth` is the card's true plant
    /// state where it has one (a simulator); without it, only encoder-based metrics are
    /// reported and `summary.json` says `"truth": null`.
    pub fn run_on<C: MotionCard + Send>(
        mut self,
        mut card: C,
        truth: Option<&dyn TruthProbe<C>>,
        opts: &RunOptions,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<RunResult, RunError> {
        let wall = Instant::now();
        if opts.write_files {
            output::prepare_dir(&opts.out_dir).map_err(|problem| RunError::Output {
                path: opts.out_dir.display().to_string(),
                problem,
            })?;
        }
        let layout = self.layout();
        let with_gains = self.with_gains();
        let cfg = self.cfg.clone();
        let cfg = &cfg;
        let plan = self.plan.clone();
        let circle = self.circle;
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
        let recorder = RunRecorder::new(layout, csv, plan.end_seq, keep_series, with_gains)
            .map_err(|e| RunError::Output {
                path: out.display().to_string(),
                problem: format!("cannot write timeseries.csv: {e}"),
            })?;
        let mut sink = Evaluator::new(self.eval_mode(), cfg.scenario.metrics_start_s, recorder);
        let rt = &cfg.scenario.realtime;
        let mut pacer = opts.realtime.then(|| {
            WallPacer::new(
                plan.period_s,
                rt.spin_us,
                rt.overrun_policy.into(),
                rt.overrun_fault_after,
            )
        });
        let mut timed_loop = |interrupted: &dyn Fn() -> bool| {
            let loop_start = Instant::now();
            let outcome = self.run_loop(&mut card, truth, &mut sink, pacer.as_mut(), interrupted);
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
                        let _rt = servolab_loop::rt::prepare_realtime();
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
                    let _rt = servolab_loop::rt::prepare_realtime();
                    timed_loop(interrupted)
                }
            }
        } else {
            timed_loop(interrupted)
        };
        let flush = sink.inner_mut().finish();

        let mut summary = make_summary(
            cfg,
            &self.file,
            &outcome,
            &sink,
            &plan,
            pacer.as_ref(),
            loop_wall_s,
            self.scheme(),
            self.kind.as_str(),
            with_gains,
            truth.is_some(),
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
                match output::write_plots(
                    out,
                    layout,
                    &sink.inner().series,
                    circle.as_ref(),
                    with_gains,
                ) {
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
}

#[allow(clippy::too_many_arguments)]
fn make_summary(
    cfg: &Config,
    file: &str,
    o: &LoopOutcome,
    eval: &Evaluator<RunRecorder>,
    plan: &LoopPlan,
    pacer: Option<&WallPacer>,
    loop_wall_s: f64,
    scheme: &str,
    experiment: &str,
    with_gains: bool,
    has_truth: bool,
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
    let mut metrics = MetricsJson {
        window_s: [cfg.scenario.metrics_start_s, o.sim_time_s],
        samples: eval.from_encoders.count(),
        ..MetricsJson::default()
    };
    if experiment == "circle" {
        metrics.contour_error_um = metrics::contour(&eval.from_encoders, 1e6);
        metrics.contour_error_true_um = metrics::contour(&eval.from_truth, 1e6);
    } else {
        metrics.velocity_error_rad_s = metrics::rms_max(&eval.from_encoders);
        metrics.velocity_error_true_rad_s = metrics::rms_max(&eval.from_truth);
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
            ticks_planned: plan.end_seq,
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
        backend: cfg.card.backend.to_string(),
        truth: has_truth.then(|| cfg.card.backend.to_string()),
        max_following_error_rad: o.max_following_error_rad[..plan.axes].to_vec(),
        files: Vec::new(),
    }
}

/// Default output folder of a scenario: `out/<name>`.
pub fn default_out_dir(cfg: &Config) -> PathBuf {
    Path::new("out").join(&cfg.scenario.name)
}
