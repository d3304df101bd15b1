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
        let sets: Vec<servolab::overrides::Override> = [
            "scenario.duration_s=0.6",
            "card.sim.plant.motor.disturbance.amplitude_nm=60.0",
        ]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
        let text = servolab::bundled::text("motor-pi-10hz").unwrap();
        let cfg = servolab::overrides::parse_with(text, "motor-pi-10hz", &sets).unwrap();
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
