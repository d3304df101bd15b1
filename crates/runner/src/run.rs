//! One experiment run, end to end: config -> [`Experiment`] -> a card from the backend
//! factory -> the servo loop -> `timeseries.csv`, `summary.json` and plots.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use servolab_control::AXES;
use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, Feedback, MAX_AXES, MotionCard, TickInfo,
};
use servolab_loop::eval::Evaluator;
use servolab_loop::pacer::WallPacer;
use servolab_loop::truth::{TrueState, TruthProbe};
use servolab_loop::{LoopEnd, LoopOutcome, LoopPlan};

use crate::backend::{self, Backend};
use crate::config::*;
use crate::experiment::Experiment;
use crate::metrics;
use crate::output;
use crate::record::{RecorderOptions, RunRecorder};
use crate::run_dir::RunDir;
use crate::summary::{FaultJson, JitterJson, LoopJson, MetricsJson, SegmentJson, Summary};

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
    /// Keep the plot columns ([`crate::record::PLOT_COLUMNS`], the gains included) in
    /// memory and hand them back in [`RunResult::series`], whether or not plots are
    /// drawn: `reproduce` takes its figures' columns from there instead of reading the
    /// time-series file back. Needs `write_files`.
    pub keep_series: bool,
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

/// What a card's ticks follow, which decides who paces the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TickSource {
    /// The card ticks as soon as it is asked (a simulator, a lock-step board): the loop
    /// runs in simulated time, or paced by the runner's wall-clock pacer with
    /// `--realtime`.
    #[default]
    Simulated,
    /// The card's `wait_tick` itself waits for the next period of the wall clock (a real
    /// board, an hm2eth board with `pacing=wallclock`): the runner never paces a second
    /// time, `--realtime` only gives the loop thread real-time priority, and the summary
    /// says `clock: "realtime"`.
    CardWallClock,
}

/// A finished (completed, faulted or interrupted) run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary as written.
    pub summary: Summary,
    /// Where the files are.
    pub out_dir: PathBuf,
    /// The plot columns kept in memory (empty unless plots were drawn or
    /// [`RunOptions::keep_series`] asked for them).
    pub series: crate::record::Series,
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
            keep_series: false,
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
    let exp = Experiment::for_run(&cfg, file)?;
    backend::run(exp, opts, interrupted)
}

impl Experiment {
    /// Run on `card` and write the outputs (`opts.out_dir`): the seam every backend,
    /// and a driver author's own card, goes through. The experiment was built from its
    /// config already: apply `opts`' overrides (duration, seed) with [`effective_config`]
    /// before [`Experiment::from_config`]; here only the output options are used. `truth` is the card's true plant
    /// state where it has one (a simulator); without it, only encoder-based metrics are
    /// reported and `summary.json` says `"truth": null`.
    ///
    /// The experiment is first fitted to the card ([`Experiment::fit_card`]): a config
    /// the card cannot run (another DAC resolution, a period it does not support, an
    /// axis speed its counters cannot follow) is refused here with the config field,
    /// before anything moves. The card ticks in simulated time ([`TickSource::Simulated`]);
    /// see [`Experiment::run_on_with`] for a card that follows the wall clock itself.
    pub fn run_on<C: MotionCard + Send>(
        self,
        card: C,
        truth: Option<&dyn TruthProbe<C>>,
        opts: &RunOptions,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<RunResult, RunError> {
        self.run_on_with(card, truth, opts, TickSource::Simulated, interrupted)
    }

    /// [`Experiment::run_on`] for a card whose ticks follow `source`.
    ///
    /// A card whose counters are narrower than 32 bits (a HostMot2 QCOUNT has 16) is
    /// run through [`ExtendedCounts`]: its first reading is placed at the run's start
    /// pose ([`Experiment::start_pos_rad`], where the rig stands when the run begins),
    /// to within half a counter range, and the count is extended to 32 bits by its
    /// change at every read, so the loop sees the absolute count a 32-bit card would
    /// report. [`Experiment::fit_card`] has checked that no speed the run allows moves
    /// half a range of the card's counter per tick.
    pub fn run_on_with<C: MotionCard + Send>(
        mut self,
        card: C,
        truth: Option<&dyn TruthProbe<C>>,
        opts: &RunOptions,
        source: TickSource,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<RunResult, RunError> {
        let wall = Instant::now();
        self.fit_card(&card.capabilities())?;
        if self.plan.counter_bits >= 32 {
            return self.run_fitted(card, truth, opts, source, interrupted, wall);
        }
        let mut start_counts = [0.0; MAX_AXES];
        for (a, c) in start_counts
            .iter_mut()
            .enumerate()
            .take(self.plan.axes.min(AXES))
        {
            *c = self.start_pos_rad[a] / self.plan.rad_per_count[a];
        }
        let card = ExtendedCounts::new(card, start_counts);
        self.plan.counter_bits = 32;
        let truth = truth.map(InnerTruth);
        self.run_fitted(
            card,
            truth
                .as_ref()
                .map(|t| t as &dyn TruthProbe<ExtendedCounts<C>>),
            opts,
            source,
            interrupted,
            wall,
        )
    }

    fn run_fitted<C: MotionCard + Send>(
        mut self,
        mut card: C,
        truth: Option<&dyn TruthProbe<C>>,
        opts: &RunOptions,
        source: TickSource,
        interrupted: &dyn Fn() -> bool,
        wall: Instant,
    ) -> Result<RunResult, RunError> {
        let card_paced = source == TickSource::CardWallClock;
        if card_paced && opts.realtime {
            tracing::warn!(
                "--realtime is redundant: the card ({}) paces the loop by the wall clock itself, so the runner does not pace it a second time (the loop thread still gets real-time priority where the system allows)",
                self.cfg.card.backend
            );
        }
        let out = &opts.out_dir;
        // The run folder: locked, written beside its place and renamed into it at the
        // end (crate::run_dir). Refused here, before anything runs, when busy or foreign.
        let mut run_dir = if opts.write_files {
            Some(RunDir::create(out).map_err(|problem| RunError::Output {
                path: out.display().to_string(),
                problem,
            })?)
        } else {
            None
        };
        let work = run_dir.as_ref().map(|d| d.work().to_path_buf());
        let layout = self.layout();
        if let Some(w) = &work {
            // The CSV's worst case must fit the file system (the cap was checked with
            // the config): refused before anything moves, not a full disk mid-run.
            let rows =
                crate::record::recorded_rows(self.plan.end_seq, self.cfg.output.record_every);
            let need = if self.cfg.output.csv {
                crate::timeseries::bytes_bound(layout, rows, self.cfg.output.format)
            } else {
                0
            };
            if let Ok(free) = fs4::available_space(w)
                && need > free
            {
                return Err(RunError::Output {
                    path: out.display().to_string(),
                    problem: format!(
                        "the run would write up to {:.3e} bytes of {}, but only {:.3e} bytes are free there: free space, shorten the run, record fewer ticks (output.record_every) or set output.csv = false",
                        need as f64,
                        self.cfg.output.format.file_name(),
                        free as f64
                    ),
                });
            }
        }
        let with_gains = self.with_gains();
        let cfg = self.cfg.clone();
        let cfg = &cfg;
        let plan = self.plan.clone();
        let tool_path = self.tool_path.clone();
        let segment_names = self.segment_names.clone();
        let experiment = self.experiment_name();
        for w in &self.reference_warnings {
            tracing::warn!("{}: {w}", self.file);
        }
        let series_file = cfg.output.format.file_name();
        let file = match &work {
            Some(w) if cfg.output.csv => Some(
                crate::timeseries::create(cfg.output.format, w, layout).map_err(|e| {
                    RunError::Output {
                        path: out.display().to_string(),
                        problem: format!("cannot create {series_file}: {e}"),
                    }
                })?,
            ),
            _ => None,
        };
        let keep_series = opts.write_files && (cfg.output.plots || opts.keep_series);
        let recorder = RunRecorder::new(
            layout,
            file,
            RecorderOptions {
                keep_series,
                keep_gains: with_gains || opts.keep_series,
                every: cfg.output.record_every,
                ..RecorderOptions::new(plan.end_seq)
            },
        )
        .map_err(|e| RunError::Output {
            path: out.display().to_string(),
            problem: format!("cannot start the time-series writer: {e}"),
        })?;
        let mut sink = Evaluator::with_options(self.eval_mode(), self.eval_options(), recorder);
        let rt = &cfg.scenario.realtime;
        let mut pacer = (opts.realtime && !card_paced).then(|| {
            WallPacer::new(
                plan.period_s,
                rt.spin_us,
                rt.overrun_policy.into(),
                rt.overrun_fault_after,
            )
        });
        // The set-up decisions, for `RUST_LOG=debug` (once, before the loop).
        if tracing::enabled!(tracing::Level::DEBUG) {
            for l in &self.derived.lines {
                tracing::debug!("set-up: {}", l.trim());
            }
            tracing::debug!(
                "set-up: backend {}, scheme {}, {} ticks at {} Hz",
                cfg.card.backend,
                self.scheme(),
                plan.end_seq,
                cfg.scenario.rate_hz
            );
            if card_paced {
                tracing::debug!(
                    "set-up: pacing by the card's own wall clock (the runner does not pace)"
                );
            } else if opts.realtime {
                tracing::debug!(
                    "set-up: pacing by the wall clock: period {:.3e} s, spin {} us, overrun policy {:?}, fault after {} overruns",
                    plan.period_s,
                    rt.spin_us,
                    rt.overrun_policy,
                    rt.overrun_fault_after
                );
            } else {
                tracing::debug!("set-up: simulated time, unpaced (as fast as the machine runs)");
            }
        }
        if let Some(d) = run_dir.as_mut() {
            d.keep_on_failure();
        }
        // Live progress for a display on another thread (crate::progress): the tick
        // count advances in the once-per-tick interrupt check, the pacer publishes its
        // overruns.
        let progress = crate::progress::current();
        if let Some(p) = &progress {
            p.start(plan.end_seq, plan.period_s, opts.realtime || card_paced);
            if let Some(pc) = pacer.as_mut() {
                pc.share_overruns(p.overrun_counter());
            }
        }
        let progress = progress.as_deref();
        let mut timed_loop = |interrupted: &dyn Fn() -> bool| {
            let counted = || {
                if let Some(p) = progress {
                    p.tick();
                }
                interrupted()
            };
            let loop_start = Instant::now();
            let outcome = self.run_loop(&mut card, truth, &mut sink, pacer.as_mut(), &counted);
            if let Some(p) = progress {
                p.finish();
            }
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
            experiment,
            &segment_names,
            with_gains,
            truth.is_some(),
            card_paced,
        );
        if summary.status == "completed"
            && let Some((tick, column)) = sink.inner().first_non_finite
        {
            // The loop ran to its end, but its log holds a value that is not a number:
            // a model or controller that overflowed is not a completed run.
            summary.status = "faulted".into();
            summary.fault = Some(FaultJson {
                kind: "non_finite".into(),
                tick,
                message: format!(
                    "{series_file} holds a non-finite value from tick {tick} on (column {column}): a model or controller setting overflowed; check the config's values"
                ),
            });
        }
        if let Err(e) = flush
            && summary.fault.is_none()
        {
            summary.status = "faulted".into();
            summary.fault = Some(FaultJson {
                kind: "output".into(),
                tick: outcome.ticks,
                message: format!("cannot write {series_file}: {e}"),
            });
        }
        if let Some(dir) = run_dir {
            let w = dir.work().to_path_buf();
            // Provenance: the config this run used, after every override (--set,
            // --duration, --seed), as TOML that `servolab run` accepts.
            match toml::to_string(cfg) {
                Ok(text) => match std::fs::write(w.join(CONFIG_COPY), text) {
                    Ok(()) => summary.files.push(CONFIG_COPY.into()),
                    Err(e) => tracing::warn!("{CONFIG_COPY} not written: {e}"),
                },
                Err(e) => tracing::warn!("{CONFIG_COPY} not written: {e}"),
            }
            if cfg.output.csv {
                summary.files.push(series_file.into());
            }
            if cfg.output.plots {
                let path_plot = match (&cfg.reference, tool_path.as_deref()) {
                    (servolab_reference::ReferenceSpec::Circle(c), _) => output::PathPlot::Circle {
                        centre_m: c.centre_m,
                        radius_m: c.radius_m,
                    },
                    (_, Some(p)) => output::PathPlot::Path(p),
                    (_, None) => output::PathPlot::None,
                };
                // A plot that cannot be drawn (or a plotting bug) costs the plot, not the
                // run's summary.
                let plots = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    output::write_plots(
                        &w,
                        layout,
                        &sink.inner().series,
                        path_plot,
                        with_gains,
                        cfg,
                    )
                }))
                .unwrap_or_else(|_| Err("the plot writer panicked".into()));
                match plots {
                    Ok(files) => summary.files.extend(files),
                    Err(e) => {
                        tracing::warn!("plots not written: {e}");
                        // Keep only the files the summary lists (no half-drawn plot).
                        if let Ok(entries) = std::fs::read_dir(&w) {
                            for e in entries.flatten() {
                                let name = e.file_name().to_string_lossy().into_owned();
                                if !summary.files.contains(&name) {
                                    let _ = std::fs::remove_file(e.path());
                                }
                            }
                        }
                    }
                }
            }
            summary.wall_s = wall.elapsed().as_secs_f64();
            let rows = cfg
                .output
                .csv
                .then_some((sink.inner().rows, cfg.output.record_every));
            dir.commit(&mut summary, rows)
                .map_err(|e| RunError::SummaryLost {
                    path: out.display().to_string(),
                    problem: format!(
                        "cannot finish the output folder (its files are in {}): {e}",
                        w.display()
                    ),
                })?;
        } else {
            summary.wall_s = wall.elapsed().as_secs_f64();
        }
        Ok(RunResult {
            summary,
            out_dir: out.clone(),
            series: std::mem::take(&mut sink.inner_mut().series),
        })
    }
}

/// A card whose narrow hardware counters are extended to 32 bits in software, as a
/// host driver of such a card does (LinuxCNC's hostmot2 encoder driver keeps its own
/// wide count of the 16-bit QCOUNT). The first reading after `configure` is resolved to
/// the count congruent to it, modulo the counter range, that is nearest the expected
/// start count (the start pose, in counts); every later reading adds the change since
/// the previous one, read as the shortest way round the counter. Correct while the
/// rig starts within half a counter range of the start pose and moves less than half a
/// range between reads. Reports `encoder_counter_bits = 32`; everything else is the
/// card's. Allocation-free.
#[derive(Debug)]
pub struct ExtendedCounts<C> {
    inner: C,
    bits: u8,
    start_counts: [f64; MAX_AXES],
    primed: bool,
    last_raw: [u32; MAX_AXES],
    count: [i64; MAX_AXES],
}

impl<C: MotionCard> ExtendedCounts<C> {
    /// Wraps `inner`; `start_counts[a]` is where axis `a` stands at the start, in counts.
    pub fn new(inner: C, start_counts: [f64; MAX_AXES]) -> Self {
        let bits = inner.capabilities().encoder_counter_bits.clamp(1, 32);
        ExtendedCounts {
            inner,
            bits,
            start_counts,
            primed: false,
            last_raw: [0; MAX_AXES],
            count: [0; MAX_AXES],
        }
    }

    /// The wrapped card.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// `delta` read as a signed step of a `bits`-wide counter.
    fn signed(&self, delta: u32) -> i64 {
        let shift = 32 - u32::from(self.bits);
        i64::from(((delta << shift) as i32) >> shift)
    }
}

impl<C: MotionCard> MotionCard for ExtendedCounts<C> {
    type Error = C::Error;

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            encoder_counter_bits: 32,
            ..self.inner.capabilities()
        }
    }
    fn state(&self) -> CardState {
        self.inner.state()
    }
    fn configure(&mut self, config: &CardConfig) -> Result<(), C::Error> {
        self.inner.configure(config)?;
        self.primed = false;
        Ok(())
    }
    fn enable(&mut self) -> Result<(), C::Error> {
        self.inner.enable()
    }
    fn start(&mut self) -> Result<(), C::Error> {
        self.inner.start()
    }
    fn wait_tick(&mut self) -> Result<TickInfo, C::Error> {
        self.inner.wait_tick()
    }
    fn read(&mut self, feedback: &mut Feedback) -> Result<(), C::Error> {
        self.inner.read(feedback)?;
        let axes = feedback.axes.min(MAX_AXES);
        for a in 0..axes {
            let raw = feedback.raw_counts[a];
            if self.primed {
                self.count[a] += self.signed(raw.wrapping_sub(self.last_raw[a]));
            } else {
                // The count congruent to `raw` nearest the start pose.
                let expect = self.start_counts[a];
                let base = if expect.is_finite() {
                    expect
                        .round()
                        .clamp(i64::MIN as f64 / 2.0, i64::MAX as f64 / 2.0)
                        as i64
                } else {
                    0
                };
                self.count[a] = base + self.signed(raw.wrapping_sub(base as u32));
            }
            self.last_raw[a] = raw;
            feedback.raw_counts[a] = self.count[a] as u32;
        }
        self.primed = true;
        Ok(())
    }
    fn write(&mut self, command: &Command) -> Result<(), C::Error> {
        self.inner.write(command)
    }
    fn disable(&mut self) -> Result<(), C::Error> {
        self.inner.disable()
    }
    fn safe_state(&mut self) -> Result<(), C::Error> {
        self.inner.safe_state()
    }
    fn reset_fault(&mut self) -> Result<(), C::Error> {
        self.inner.reset_fault()
    }
}

/// The truth of a card, for the same card behind [`ExtendedCounts`].
struct InnerTruth<'a, C>(&'a dyn TruthProbe<C>);

impl<C: MotionCard> TruthProbe<ExtendedCounts<C>> for InnerTruth<'_, C> {
    fn true_state(&self, card: &ExtendedCounts<C>, out: &mut TrueState) -> bool {
        self.0.true_state(&card.inner, out)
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
    segment_names: &[String],
    with_gains: bool,
    has_truth: bool,
    card_paced: bool,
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
    let window_end_s = cfg
        .scenario
        .metrics_end_s
        .map_or(o.sim_time_s, |end| end.min(o.sim_time_s));
    let arm = experiment != "motor";
    let axes = plan.axes.min(AXES);
    let mut metrics = MetricsJson {
        window_s: [cfg.scenario.metrics_start_s, window_end_s],
        samples: eval.whole.from_encoders.count(),
        following_error_rad: eval.following_encoders[..axes]
            .iter()
            .map(|s| metrics::aiae_rms_max(s, 1.0))
            .collect(),
        following_error_true_rad: eval.following_truth[..axes]
            .iter()
            .map(|s| metrics::aiae_rms_max(s, 1.0))
            .collect(),
        ..MetricsJson::default()
    };
    if arm {
        metrics.contour_error_um = metrics::contour(&eval.whole.from_encoders, 1e6);
        metrics.contour_error_true_um = metrics::contour(&eval.whole.from_truth, 1e6);
        metrics.lag_um = Some(metrics::aiae_rms_max(&eval.whole.lag_encoders, 1e6));
        metrics.lag_true_um = Some(metrics::aiae_rms_max(&eval.whole.lag_truth, 1e6));
    } else {
        metrics.velocity_error_rad_s = metrics::rms_max(&eval.whole.from_encoders);
        metrics.velocity_error_true_rad_s = metrics::rms_max(&eval.whole.from_truth);
    }
    metrics.segments = eval
        .segments()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut j = SegmentJson {
                segment: i as u32,
                origin: segment_names.get(i).cloned().unwrap_or_default(),
                window_s: (s.first_s.is_finite() && s.last_s.is_finite())
                    .then_some([s.first_s, s.last_s]),
                samples: s.from_encoders.count(),
                ..SegmentJson::default()
            };
            if arm {
                j.contour_error_um = Some(metrics::aiae_rms_max(&s.from_encoders, 1e6));
                j.contour_error_true_um = Some(metrics::aiae_rms_max(&s.from_truth, 1e6));
                j.lag_um = Some(metrics::aiae_rms_max(&s.lag_encoders, 1e6));
                j.lag_true_um = Some(metrics::aiae_rms_max(&s.lag_truth, 1e6));
            } else {
                j.velocity_error_rad_s = Some(metrics::aiae_rms_max(&s.from_encoders, 1.0));
                j.velocity_error_true_rad_s = Some(metrics::aiae_rms_max(&s.from_truth, 1.0));
            }
            j
        })
        .collect();
    let jitter_us = pacer.map(|p| JitterJson {
        p50: p.jitter.quantile_us(0.5),
        p99: p.jitter.quantile_us(0.99),
        p999: p.jitter.quantile_us(0.999),
        max: p.jitter.max_us(),
    });
    Summary {
        scenario: cfg.scenario.name.clone(),
        experiment: experiment.to_string(),
        reference: cfg.reference.kind().to_string(),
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
            missed_periods: pacer.map(|p| p.missed_periods),
            timeouts: o.timeouts,
            saturated_ticks: o.saturated_ticks,
            clock: if pacer.is_some() || card_paced {
                "realtime"
            } else {
                "simulated"
            }
            .into(),
            jitter_us,
            record_ring: (pacer.is_some() || card_paced).then(|| {
                let r = eval.inner().ring_stats();
                crate::summary::RingJson {
                    capacity_rows: r.capacity_rows,
                    high_water_rows: r.high_water_rows,
                    stalls: r.stalls,
                }
            }),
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
        manifest: Vec::new(),
        version: env!("CARGO_PKG_VERSION").to_string(),
        host: crate::summary::HostJson::this(),
    }
}

/// The effective config a run writes beside its outputs.
pub const CONFIG_COPY: &str = "config.toml";

/// Default output folder of a scenario: `out/<name>`.
pub fn default_out_dir(cfg: &Config) -> PathBuf {
    Path::new("out").join(&cfg.scenario.name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A card with `bits`-wide counters that reports a scripted absolute count, modulo
    /// `2^bits`, one step per `wait_tick`.
    struct Narrow {
        bits: u8,
        counts: Vec<i64>,
        at: usize,
        state: CardState,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("never")]
    struct Never;
    impl servolab_hal::Error for Never {
        fn kind(&self) -> servolab_hal::ErrorKind {
            servolab_hal::ErrorKind::Other
        }
    }

    impl MotionCard for Narrow {
        type Error = Never;
        fn capabilities(&self) -> Capabilities {
            Capabilities {
                axes: 1,
                counts_per_rev: [1000; MAX_AXES],
                encoder_counter_bits: self.bits,
                dac: servolab_hal::DacSpec {
                    bits: 12,
                    range_v: 10.0,
                },
                min_period_ns: 1,
                max_period_ns: u64::MAX,
                max_watchdog_ticks: 100,
            }
        }
        fn state(&self) -> CardState {
            self.state
        }
        fn configure(&mut self, _: &CardConfig) -> Result<(), Never> {
            self.at = 0;
            Ok(())
        }
        fn enable(&mut self) -> Result<(), Never> {
            Ok(())
        }
        fn start(&mut self) -> Result<(), Never> {
            Ok(())
        }
        fn wait_tick(&mut self) -> Result<TickInfo, Never> {
            self.at += 1;
            Ok(TickInfo::default())
        }
        fn read(&mut self, f: &mut Feedback) -> Result<(), Never> {
            f.axes = 1;
            f.raw_counts[0] = servolab_hal::wrap_count(self.counts[self.at], self.bits);
            Ok(())
        }
        fn write(&mut self, _: &Command) -> Result<(), Never> {
            Ok(())
        }
        fn disable(&mut self) -> Result<(), Never> {
            Ok(())
        }
        fn safe_state(&mut self) -> Result<(), Never> {
            Ok(())
        }
        fn reset_fault(&mut self) -> Result<(), Never> {
            Ok(())
        }
    }

    /// The extended count is the absolute count: the first reading is placed at the
    /// start pose even many counter ranges from zero (either sign, a fraction of a count
    /// away), later readings follow through many wraps both ways, a second read of the
    /// same tick changes nothing, and `configure` re-primes at the start pose.
    #[test]
    fn extended_counts_are_absolute_from_the_start_pose() {
        for (start, bits) in [
            (95_493.7f64, 16u8),
            (-1_000_000.2, 16),
            (5_000.0, 8),
            (0.4, 12),
        ] {
            let first = start.floor() as i64;
            let mut counts = vec![first];
            let mut c = first;
            for k in 0..4_000i64 {
                // up to 0.45 of a counter range per tick, changing direction
                let step = ((k % 37) - 18) * (1i64 << bits) / 40;
                c += step;
                counts.push(c);
            }
            let inner = Narrow {
                bits,
                counts: counts.clone(),
                at: 0,
                state: CardState::Unconfigured,
            };
            let mut start_counts = [0.0; MAX_AXES];
            start_counts[0] = start;
            let mut card = ExtendedCounts::new(inner, start_counts);
            assert_eq!(card.capabilities().encoder_counter_bits, 32);
            let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
            let mut fb = Feedback::default();
            for round in 0..2 {
                card.configure(&cfg).unwrap();
                card.read(&mut fb).unwrap();
                assert_eq!(
                    fb.raw_counts[0] as i32 as i64, first,
                    "{start} round {round}"
                );
                for want in &counts[1..] {
                    card.wait_tick().unwrap();
                    card.read(&mut fb).unwrap();
                    card.read(&mut fb).unwrap();
                    assert_eq!(fb.raw_counts[0] as i32 as i64, *want, "{start}/{bits}");
                }
            }
        }
    }
}
