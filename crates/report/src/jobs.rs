//! Running jobs: one run per job on a small pool of threads, and reading the
//! recorded series back from the run's time-series file.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use servolab::config::Config;
use servolab::run::{self, RunError, RunOptions};
use servolab::summary::Summary;

use super::ReproduceError;

pub(super) const MOTOR_COLUMNS: &[&str] = &[
    "time_s",
    "vel_true_rad_s",
    "vel_err_true_rad_s",
    "gamma_p",
    "gamma_i",
];
pub(super) const CIRCLE_COLUMNS: &[&str] = &[
    "time_s",
    "x_true_m",
    "y_true_m",
    "contour_err_meas_um",
    "contour_err_true_um",
    "gamma_p1",
    "gamma_i1",
    "gamma_d1",
    "gamma_p2",
    "gamma_i2",
    "gamma_d2",
];

/// One run to execute.
pub(super) struct Job {
    /// Run name (folder name, error messages).
    pub(super) name: String,
    pub(super) cfg: Config,
    pub(super) label: String,
    /// Output folder; `None` runs without files.
    pub(super) out_dir: Option<PathBuf>,
    /// Columns to read back from the time-series file (empty: none).
    pub(super) columns: &'static [&'static str],
}

/// What a job returns.
#[derive(Clone)]
pub(super) struct Done {
    pub(super) summary: Summary,
    /// The requested columns, in the requested order.
    pub(super) columns: Vec<Vec<f64>>,
}

pub(super) fn run_job(
    job: &Job,
    interrupted: &(dyn Fn() -> bool + Sync),
) -> Result<Done, ReproduceError> {
    if interrupted() {
        return Err(ReproduceError::Interrupted);
    }
    let opts = RunOptions {
        backend: None,
        out_dir: job.out_dir.clone().unwrap_or_default(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: job.out_dir.is_some(),
        keep_series: !job.columns.is_empty(),
    };
    // Every log line of the run names it (the span is shown by the log's formatter;
    // an error-level span is enabled whatever the filter lets through).
    let span = tracing::error_span!("run", run = %job.name);
    let _in = span.enter();
    tracing::info!("reproduce: running");
    let r = run::run(&job.cfg, &job.label, &opts, interrupted).map_err(|e| match e {
        RunError::Output { path, problem } | RunError::SummaryLost { path, problem } => {
            ReproduceError::Output { path, problem }
        }
        RunError::Config(c) => ReproduceError::Config {
            name: job.name.clone(),
            source: c,
        },
    })?;
    if r.summary.status == "interrupted" {
        return Err(ReproduceError::Interrupted);
    }
    // The columns as the run kept them in memory: the same numbers the time-series
    // file holds (it writes each value in its shortest round-trip form, so reading it
    // back gives these bits), without parsing a file of up to 50 MB again. The file is
    // read only if the run thinned its series or did not keep a column.
    let kept: Option<Vec<Vec<f64>>> = job
        .columns
        .iter()
        .map(|c| r.series.every_row(c).map(<[f64]>::to_vec))
        .collect();
    let columns =
        match (&job.out_dir, job.columns.is_empty(), kept) {
            (_, false, Some(kept)) => kept,
            (Some(dir), false, None) => servolab::timeseries::read_columns(dir, job.columns)
                .map_err(|problem| ReproduceError::Run {
                    name: job.name.clone(),
                    problem,
                })?,
            _ => Vec::new(),
        };
    Ok(Done {
        summary: r.summary,
        columns,
    })
}

/// The part of a configuration a run's results depend on: all of it but the scenario's
/// name and description and what is written (`output`, except `record_every`, which
/// thins the kept series). A run is deterministic in that part (test
/// `results_do_not_depend_on_name_or_outputs`): two configurations equal in it give the
/// same status, metrics, gains and kept series.
fn simulation_of(c: &Config) -> Config {
    let mut c = c.clone();
    c.scenario.name.clear();
    c.scenario.description.clear();
    c.output = servolab::config::OutputSection {
        record_every: c.output.record_every,
        ..Default::default()
    };
    c
}

/// For each job, the earlier job whose results it takes instead of running: the first
/// one that runs the same simulation ([`simulation_of`]) and keeps at least the columns
/// it asks for. A job with a folder of its own takes another's results only if
/// `may_share_folder(i)` (its results then live in the other's folder) and the other
/// has a folder. `None`: the job runs.
pub(super) fn same_runs(
    jobs: &[Job],
    may_share_folder: impl Fn(usize) -> bool,
) -> Vec<Option<usize>> {
    let sims: Vec<Config> = jobs.iter().map(|j| simulation_of(&j.cfg)).collect();
    let mut same: Vec<Option<usize>> = Vec::with_capacity(jobs.len());
    for (i, job) in jobs.iter().enumerate() {
        let found = (0..i).find(|&k| {
            let src = &jobs[k];
            same[k].is_none()
                && (job.columns.is_empty() || job.columns == src.columns)
                && (job.out_dir.is_none() || (src.out_dir.is_some() && may_share_folder(i)))
                && sims[k] == sims[i]
        });
        same.push(found);
    }
    same
}

/// Map `f` over `items` on up to `threads` scoped threads; results in item order.
pub(super) fn par_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    let workers = threads.clamp(1, items.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
                }
            });
        }
    });
    slots
        .into_iter()
        .filter_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every WARN/ERROR line a reproduce job logs names its run: a faulting job's
    /// safe-stop line carries `run{run=<job name>}` under the default formatter.
    #[test]
    fn job_log_lines_name_the_run() {
        use std::sync::{Arc, Mutex};
        #[derive(Clone, Default)]
        struct Buf(Arc<Mutex<Vec<u8>>>);
        impl std::io::Write for Buf {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Buf {
            type Writer = Buf;
            fn make_writer(&'a self) -> Buf {
                self.clone()
            }
        }
        let cfg = bundled_short(
            "motor-pi-10hz",
            &[
                "scenario.duration_s=0.6",
                "card.sim.plant.motor.disturbance.amplitude_nm=60.0",
            ],
        );
        let job = Job {
            name: "realism too-strong motor-pi-10hz".into(),
            cfg,
            label: "motor-pi-10hz".into(),
            out_dir: None,
            columns: &[],
        };
        let buf = Buf::default();
        let sub = tracing_subscriber::fmt()
            .with_writer(buf.clone())
            .with_ansi(false)
            .with_max_level(tracing::Level::WARN)
            .finish();
        let done = tracing::subscriber::with_default(sub, || run_job(&job, &|| false));
        assert_eq!(done.ok().unwrap().summary.status, "faulted");
        let log = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        let flagged: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("WARN") || l.contains("ERROR"))
            .collect();
        assert!(!flagged.is_empty(), "the fault was not logged: {log}");
        for l in flagged {
            assert!(
                l.contains("run{run=realism too-strong motor-pi-10hz}"),
                "a line without its run: {l}"
            );
        }
    }

    fn bundled_short(name: &str, sets: &[&str]) -> Config {
        let sets: Vec<servolab::overrides::Override> =
            sets.iter().map(|s| s.parse().unwrap()).collect();
        let text = servolab::bundled::text(name).unwrap();
        servolab::overrides::parse_with(text, name, &sets).unwrap()
    }

    /// What `same_runs` relies on: a run's status, metrics, gains and kept series are
    /// the same bits whatever its name and description and whether it writes files
    /// (CSV and plots into a folder, or nothing), for the motor (100 kHz, adaptive
    /// observer) and the circle (arm, LuGre, adaptive observer).
    #[test]
    fn results_do_not_depend_on_name_or_outputs() {
        let base = std::env::temp_dir()
            .join("servolab-report-tests")
            .join(format!("same-results-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        for (name, sets, columns) in [
            (
                "motor-pi-proposed-80hz",
                &["scenario.duration_s=0.03", "scenario.metrics_start_s=0.01"][..],
                MOTOR_COLUMNS,
            ),
            (
                "circle-pi-friction-proposed",
                &["scenario.duration_s=1.5"][..],
                CIRCLE_COLUMNS,
            ),
        ] {
            let files = Job {
                name: format!("{name} with files"),
                cfg: bundled_short(name, sets),
                label: name.into(),
                out_dir: Some(base.join(name)),
                columns,
            };
            let mut cfg = bundled_short(name, sets);
            cfg.scenario.name = "another-name".into();
            cfg.scenario.description = "another description".into();
            cfg.output.csv = false;
            cfg.output.plots = false;
            let bare = Job {
                name: format!("{name} without files"),
                cfg,
                label: "another label".into(),
                out_dir: None,
                columns,
            };
            assert!(
                simulation_of(&files.cfg) == simulation_of(&bare.cfg),
                "{name}: the two are one simulation"
            );
            let a = run_job(&files, &|| false).ok().unwrap();
            let b = run_job(&bare, &|| false).ok().unwrap();
            assert!(base.join(name).join("timeseries.csv").exists(), "{name}");
            assert_eq!(a.summary.status, "completed", "{name}");
            assert_eq!(a.summary.status, b.summary.status, "{name}");
            // Bit for bit: serialised, every float is its shortest round-trip form.
            let json = |v: &Summary| serde_json::to_string(&(&v.metrics, &v.gains_final)).unwrap();
            assert_eq!(json(&a.summary), json(&b.summary), "{name}");
            assert!(
                a.summary.gains_final.is_some(),
                "{name}: an adaptive run has gains"
            );
            assert_eq!(
                a.summary.loop_stats.saturated_ticks,
                b.summary.loop_stats.saturated_ticks
            );
            assert_eq!(a.columns.len(), columns.len(), "{name}");
            for (x, y) in a.columns.iter().zip(&b.columns) {
                assert!(!x.is_empty(), "{name}");
                assert_eq!(
                    x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "{name}"
                );
            }
        }
        let _ = std::fs::remove_dir_all(&base);
    }

    /// `same_runs` takes the first earlier job of the same simulation, and only when it
    /// keeps the columns asked for and the folders allow it; a changed seed or record
    /// decimation is another simulation.
    #[test]
    fn same_runs_folds_only_equal_simulations() {
        let cfg = bundled_short("motor-pi-10hz", &[]);
        let job = |name: &str, cfg: &Config, dir: bool, columns: &'static [&'static str]| Job {
            name: name.into(),
            cfg: cfg.clone(),
            label: String::new(),
            out_dir: dir.then(|| PathBuf::from(format!("/nonexistent/{name}"))),
            columns,
        };
        let mut renamed = cfg.clone();
        renamed.scenario.name = "other".into();
        renamed.output.csv = false;
        let mut seed = cfg.clone();
        seed.scenario.seed += 1;
        let mut every = cfg.clone();
        every.output.record_every = 2;
        let jobs = vec![
            job("paper", &cfg, true, MOTOR_COLUMNS),      // 0: runs
            job("sweep", &renamed, false, &[]),           // 1: takes 0's
            job("seed", &seed, false, &[]),               // 2: another simulation
            job("study", &cfg, true, MOTOR_COLUMNS), // 3: its own folder; shares 0's if allowed
            job("cols", &renamed, false, CIRCLE_COLUMNS), // 4: 0 keeps other columns
            job("every", &every, false, &[]),        // 5: another decimation
            job("again", &seed, false, &[]),         // 6: takes 2's (the first equal one)
        ];
        assert_eq!(
            same_runs(&jobs, |_| false),
            vec![None, Some(0), None, None, None, None, Some(2)]
        );
        assert_eq!(
            same_runs(&jobs, |i| i == 3),
            vec![None, Some(0), None, Some(0), None, None, Some(2)]
        );
    }

    /// Results come back in item order whatever the thread count.
    #[test]
    fn par_map_keeps_order() {
        let items: Vec<u64> = (0..50).collect();
        for t in [1, 2, 7] {
            assert_eq!(
                par_map(&items, t, |x| x * x),
                items.iter().map(|x| x * x).collect::<Vec<_>>()
            );
        }
    }
}
