//! The `servolab` command-line tool.
//!
//! Two stages: clap parses raw flags, then the config is loaded and validated into a run
//! (errors name the file, the field and the problem, exit code 2). Exit codes: 0 run
//! completed, 2 bad usage or bad config (nothing run), 3 run stopped by a safety fault
//! (outputs written, `status: "faulted"`), 130 interrupted. `board-sim` serves a
//! simulated Mesa board until SIGINT/SIGTERM and exits 0 (2 for a bad config or bind
//! address).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use servolab::config::{Config, ConfigErrors};
use servolab::overrides::{self, Override};
use servolab::{bundled, config, run, validate};
use servolab_report as reproduce;

mod signal;

#[derive(Parser, Debug)]
#[command(
    name = "servolab",
    version,
    about = "Servo control with disturbance compensation: run experiments on the simulated card or a Mesa HostMot2 Ethernet board"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one experiment (no CONFIG: the embedded default, the circle with PI +
    /// friction compensation + the proposed observer).
    Run {
        /// A config file, or the name of a bundled scenario (see `servolab list`).
        config: Option<String>,
        /// Output folder (default: out/<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Pace the loop by the wall clock instead of simulated time.
        #[arg(long)]
        realtime: bool,
        /// Override the scenario's duration, s.
        #[arg(long)]
        duration: Option<f64>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// The card backend, overriding the config's `[card] backend`: `sim`, or a Mesa
        /// HostMot2 Ethernet board `hm2eth://HOST[:PORT][?pacing=lockstep|wallclock&...]`
        /// (e.g. `servolab board-sim`'s address). With `pacing=wallclock` the board paces
        /// the loop and `--realtime` is redundant.
        #[arg(long, value_name = "BACKEND")]
        card: Option<servolab::backend::Backend>,
        /// Set a config value before the run, by its path in the config (repeatable):
        /// `--set scenario.duration_s=2 --set card.sim.plant.arm.substeps=8`. The value
        /// is TOML (`[30.0, 30.0]`, `"text"`); a bare word is a string.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<Override>,
        /// Write every N-th tick to the time-series file (`output.record_every`): the
        /// ticks 0, N, 2N, ...; the metrics still count every tick.
        #[arg(long, value_name = "N")]
        record_every: Option<u64>,
        /// The time-series file's format (`output.format`): `csv` (default),
        /// `parquet` or `mcap`.
        #[arg(long, value_name = "FORMAT")]
        format: Option<servolab::config::OutputFormat>,
    },
    /// Serve a simulated Mesa 7I97 board (HostMot2 over LBP16/UDP) hosting the plant of
    /// CONFIG's `[card.sim]` section behind its encoders and 12-bit analog outputs, for
    /// `servolab run CONFIG --card hm2eth://ADDR` (with `card.dac_bits = 12`). Serves
    /// until SIGINT/SIGTERM, then prints its counters.
    BoardSim {
        /// A config file or a bundled scenario name.
        config: String,
        /// Address to listen on (port 0: any free port, printed).
        #[arg(long, default_value = "127.0.0.1:27181")]
        bind: std::net::SocketAddrV4,
        /// `lockstep`: one plant period per write transaction of the host
        /// (deterministic; host `pacing=lockstep`). `free`: the plant runs on the wall
        /// clock (host `pacing=wallclock`).
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: board_sim::ClockArg,
        /// Network interface whose MAC the board reports (default: the one carrying
        /// the bind address).
        #[arg(long)]
        interface: Option<String>,
    },
    /// Check a config and print derived quantities (P, sampled-loop margins).
    Validate {
        /// A config file or a bundled scenario name.
        config: String,
        /// Set a config value first, as `run --set` does (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<Override>,
    },
    /// Identify the LuGre friction of the arm CONFIG describes, on its card, through the
    /// card interface only: a friction-velocity map (constant-velocity plateaus in both
    /// directions), the static fit, and a pre-sliding experiment for sigma0 and sigma1.
    /// CONFIG's optional [identify] section sets the experiment. Writes
    /// friction_map.csv, friction_map.svg, identified.toml and summary.json. Exit 0
    /// identified, 2 bad config, 3 a run faulted or a fit failed its quality test
    /// (outputs written, the reason printed), 130 interrupted.
    Identify {
        /// A config file or a bundled scenario name (an arm experiment).
        config: String,
        /// Output folder (default: out/identify-<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The card backend, overriding the config's `[card] backend`.
        #[arg(long, value_name = "BACKEND")]
        card: Option<servolab::backend::Backend>,
        /// Set a config value first, as `run --set` does (repeatable), e.g.
        /// `--set identify.velocity_points=8`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<Override>,
    },
    /// List the bundled scenarios.
    List,
    /// Compare run folders: their metrics side by side with each run's change against
    /// the first, warnings where they differ in version, host or config, and overlay
    /// plots of chosen time-series columns.
    Compare {
        /// Two or more run folders (each with summary.json; config.toml is compared too).
        #[arg(required = true, num_args = 2..)]
        runs: Vec<PathBuf>,
        /// A time-series column to overlay (repeatable), e.g. `contour_err_meas_um`; read
        /// from whichever format the run wrote.
        #[arg(long = "signal", value_name = "COLUMN")]
        signals: Vec<String>,
        /// Folder for the overlay plots (default: out/compare).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a grid of configs: the Cartesian product of the values of every swept key,
    /// in parallel, one run folder per point, plus DIR/sweep.json and DIR/sweep.csv
    /// (one row per point: the swept values, the status, the main metrics) and
    /// DIR/sweep_<key>.svg per swept key. `--shard K/N` runs the points with 0-based
    /// index i % N == K-1 (K is 1-based, as a Slurm array index) and writes
    /// DIR/shard-K-of-N.json; `servolab sweep --merge DIR... [--out DIR]` joins the N
    /// shard tables into the table the unsharded sweep writes. Exit 0 every point ran
    /// (a faulted point is a row with its status), 2 bad sweep input (nothing run), 3 an
    /// output could not be written, 130 interrupted (no table written).
    Sweep {
        /// A config file or a bundled scenario name (not with --merge).
        #[arg(required_unless_present = "merge")]
        config: Option<String>,
        /// A swept key and its values (repeatable): `--set
        /// controller.feedback.velocity_pi.kp_nm_s_per_rad=1,2,4`. Values are TOML, as for `run --set`,
        /// separated by commas outside brackets and quotes (`--set 'k=[1, 2],[3, 4]'`
        /// sweeps two arrays). A single value sets the key for every point.
        #[arg(
            long = "set",
            value_name = "KEY=V1,V2,...",
            required_unless_present = "merge"
        )]
        set: Vec<reproduce::sweep::Axis>,
        /// Sweep folder (default: out/sweep-<scenario name>; with --merge, the first
        /// DIR).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run only shard K of N (1 <= K <= N): the points whose 0-based index i has
        /// i % N == K-1.
        #[arg(long, value_name = "K/N", conflicts_with = "merge")]
        shard: Option<reproduce::sweep::Shard>,
        /// Runs at the same time (default: the available parallelism).
        #[arg(long, value_name = "J", conflicts_with = "merge")]
        jobs: Option<std::num::NonZeroUsize>,
        /// Join the shard tables (shard-K-of-N.json) found in these folders.
        #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with_all = ["config", "set"])]
        merge: Vec<PathBuf>,
    },
    /// Print a bundled scenario's config (a starting point for your own).
    Show {
        /// A bundled scenario name (see `servolab list`).
        name: String,
    },
    /// Write a bundled scenario's config to FILE to start your own (an existing FILE is
    /// not overwritten).
    Init {
        /// A bundled scenario name (see `servolab list`).
        name: String,
        /// The file to write.
        file: PathBuf,
    },
    /// Print the JSON Schema of the config format.
    Schema,
    /// Run every paper scenario (bundled configs) and the studies beyond the paper, and
    /// write DIR/report.md with tables and figures beside the paper's numbers, plus
    /// DIR/results.json. A copy of the report with links relative to DIR's parent is
    /// written beside DIR as DIR.md (`--out docs/results` writes docs/results.md).
    /// Exit 0 done, 2 output folder not writable, 3 a paper run faulted (report still
    /// written), 130 interrupted.
    Reproduce {
        /// Output folder (default: out/reproduce).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The runs' time-series format: `csv` (default), `parquet` or `mcap` (the
        /// figures and the report are the same).
        #[arg(long, value_name = "FORMAT")]
        format: Option<servolab::config::OutputFormat>,
    },
}

/// `println!` that ignores a closed stdout (`servolab list | head` must not panic).
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `eprintln!` that ignores a closed or full stderr (`2>&1 | true`, `2>/dev/full`):
/// `eprintln!` panics when the write fails, which would turn a finished run into exit
/// code 101 with no summary.
macro_rules! err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

mod log;

mod progress;

mod board_sim;

/// Load a config given as a path or a bundled name, with `sets` applied.
fn load(arg: &str, sets: &[Override]) -> Result<(Config, String), ConfigErrors> {
    let path = Path::new(arg);
    if !path.exists() {
        if let Some(text) = bundled::text(arg) {
            let file = bundled::label(arg);
            // with the bundled data files (waypoints, G-code) attached
            return overrides::parse_with(text, &file, sets)
                .map(|c| (bundled::with_files(c), file));
        }
        return Err(not_found(arg));
    }
    let file = path.display().to_string();
    if sets.is_empty() {
        return config::load(path).map(|c| (c, file));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| one_error(&file, format!("cannot read the file: {e}")))?;
    overrides::parse_with(&text, &file, sets).map(|mut c| {
        // the reference's data files resolve against the config's folder
        c.origin.base_dir = Some(config::base_dir_of(path));
        (c, file)
    })
}

fn one_error(file: &str, problem: String) -> ConfigErrors {
    ConfigErrors(vec![config::ConfigError {
        file: file.to_string(),
        field: String::new(),
        problem,
        line_col: None,
    }])
}

/// Neither a file nor a bundled name: say so, with the closest bundled name.
fn not_found(arg: &str) -> ConfigErrors {
    let hint = match bundled::suggest(arg) {
        Some(n) => format!("did you mean the bundled scenario `{n}`? (`servolab list` lists them)"),
        None => "`servolab list` lists the bundled scenarios".to_string(),
    };
    one_error(
        arg,
        format!("no such file, and no bundled scenario of that name; {hint}"),
    )
}

/// The text of bundled scenario `name`, or an error with a suggestion (exit 2).
fn bundled_text(name: &str) -> Result<&'static str, ExitCode> {
    bundled::text(name).ok_or_else(|| {
        let hint = match bundled::suggest(name) {
            Some(n) => format!("; did you mean `{n}`?"),
            None => String::new(),
        };
        eprintln!("error: no bundled scenario `{name}`{hint} (`servolab list` lists them)");
        ExitCode::from(2)
    })
}

fn report_config_errors(e: &ConfigErrors) -> ExitCode {
    err!("error: invalid configuration");
    for err in &e.0 {
        err!("  {err}");
    }
    ExitCode::from(2)
}

/// `servolab sweep` (see its help).
fn sweep_command(
    config: Option<String>,
    axes: Vec<reproduce::sweep::Axis>,
    out: Option<PathBuf>,
    shard: Option<reproduce::sweep::Shard>,
    jobs: Option<std::num::NonZeroUsize>,
    merge: Vec<PathBuf>,
) -> ExitCode {
    use reproduce::sweep::{self, SweepError};
    let result = if !merge.is_empty() {
        let dir = out.unwrap_or_else(|| merge[0].clone());
        sweep::merge(&merge, &dir).map(|r| (r, dir))
    } else {
        let Some(config) = config else {
            err!("error: sweep needs a CONFIG (or --merge DIR...)");
            return ExitCode::from(2);
        };
        let loader = |sets: &[Override]| load(&config, sets);
        let dir = match out {
            Some(d) => d,
            None => match load(&config, &[]) {
                Ok((c, _)) => PathBuf::from(format!("out/sweep-{}", c.scenario.name)),
                Err(e) => return report_config_errors(&e),
            },
        };
        let opts = sweep::SweepOptions {
            out_dir: dir.clone(),
            shard,
            jobs: jobs.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                |j| j.get(),
            ),
        };
        let interrupted = signal::interrupt_flag();
        let display = progress::RunsDisplay::new("sweep");
        sweep::sweep(
            &config,
            &loader,
            &axes,
            &opts,
            &interrupted,
            &|done, total| display.update(done, total),
        )
        .map(|r| (r, dir))
    };
    match result {
        Ok((r, dir)) => {
            let t = &r.table;
            let metric = t.metric_columns.first();
            for row in &t.rows {
                let m = metric
                    .and_then(|m| row.metrics.get(m).copied().flatten())
                    .map_or_else(String::new, |v| {
                        format!("  {}={v:.6}", metric.unwrap_or(&String::new()))
                    });
                let fault = if row.fault.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", row.fault)
                };
                out!("{:<40} {}{fault}{m}", row.run, row.status);
            }
            let what = match t.shard {
                Some(s) => format!("shard {}/{} of {} points", s.k, s.n, t.grid.points),
                None => format!("{} points", t.grid.points),
            };
            out!(
                "sweep: {what}, {} run here, {} not completed; outputs in {}",
                t.rows.len(),
                t.not_completed,
                dir.display()
            );
            for f in &r.files {
                out!("  {}", dir.join(f).display());
            }
            ExitCode::SUCCESS
        }
        Err(SweepError::Config {
            point,
            values,
            errors,
        }) => {
            err!("error: sweep point {point} ({values}) has an invalid configuration");
            for e in &errors.0 {
                err!("  {e}");
            }
            ExitCode::from(2)
        }
        Err(e @ SweepError::Input(_)) => {
            err!("error: {e}");
            ExitCode::from(2)
        }
        Err(e @ SweepError::Output { .. }) => {
            err!("error: {e}");
            ExitCode::from(3)
        }
        Err(SweepError::Interrupted) => {
            err!("error: interrupted; the sweep table was not written");
            ExitCode::from(130)
        }
    }
}

fn main() -> ExitCode {
    log::init();
    // The last line of defence: a panic anywhere outside the servo loop (which catches
    // its own, with the card made safe and the run's summary written as an `internal`
    // fault) is a bug; report it with an exit code of the contract, never Rust's 101.
    match std::panic::catch_unwind(real_main) {
        Ok(code) => code,
        Err(_) => {
            err!("error: internal error (a bug in servolab; the message is above)");
            ExitCode::from(3)
        }
    }
}

fn real_main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Run {
            config,
            out,
            realtime,
            duration,
            seed,
            card,
            mut set,
            record_every,
            format,
        } => {
            // The output flags are config overrides (`output.*`), so they are checked,
            // and written to config.toml, like any `--set`.
            if let Some(n) = record_every {
                set.extend(format!("output.record_every={n}").parse::<Override>());
            }
            if let Some(f) = format {
                set.extend(format!("output.format=\"{}\"", f.name()).parse::<Override>());
            }
            let loaded = match &config {
                Some(arg) => load(arg, &set),
                None => {
                    let file = bundled::label(bundled::DEFAULT);
                    let text = bundled::text(bundled::DEFAULT).unwrap_or_default();
                    overrides::parse_with(text, &file, &set).map(|c| (bundled::with_files(c), file))
                }
            };
            let (cfg, file) = match loaded {
                Ok(x) => x,
                Err(e) => return report_config_errors(&e),
            };
            if let Some(d) = duration
                && !(d.is_finite() && d > 0.0)
            {
                err!("error: --duration must be a positive number of seconds, got {d}");
                return ExitCode::from(2);
            }
            let opts = run::RunOptions {
                backend: card,
                out_dir: out.unwrap_or_else(|| run::default_out_dir(&cfg)),
                realtime,
                duration_s: duration,
                seed,
                write_files: true,
                keep_series: false,
            };
            let interrupted = signal::interrupt_flag();
            let display = progress::run_display();
            let result = match &display {
                Some((p, _)) => {
                    servolab::progress::observe(p, || run::run(&cfg, &file, &opts, &interrupted))
                }
                None => run::run(&cfg, &file, &opts, &interrupted),
            };
            drop(display);
            match result {
                Ok(r) => {
                    out!("{}", r.summary.human());
                    out!("  outputs in {}", r.out_dir.display());
                    match r.summary.status.as_str() {
                        "completed" => ExitCode::SUCCESS,
                        "interrupted" => ExitCode::from(130),
                        _ => ExitCode::from(3),
                    }
                }
                Err(run::RunError::Config(e)) => report_config_errors(&e),
                Err(e @ run::RunError::SummaryLost { .. }) => {
                    err!("error: {e}");
                    ExitCode::from(3)
                }
                Err(e) => {
                    err!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::BoardSim {
            config,
            bind,
            clock,
            interface,
        } => {
            let loaded = match load(&config, &[]) {
                Ok(x) => x,
                Err(e) => return report_config_errors(&e),
            };
            board_sim::run(board_sim::BoardSimArgs {
                config: loaded,
                bind,
                clock,
                interface,
            })
        }
        Command::Validate { config, set } => {
            let (cfg, file) = match load(&config, &set) {
                Ok(x) => x,
                Err(e) => return report_config_errors(&e),
            };
            match validate::validate(&cfg, &file) {
                Ok(d) => {
                    out!("{file}: ok ({})", cfg.scenario.name);
                    for l in &d.lines {
                        out!("{l}");
                    }
                    for w in &d.warnings {
                        out!("warning: {w}");
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => report_config_errors(&e),
            }
        }
        Command::Identify {
            config,
            out,
            card,
            set,
        } => {
            let (cfg, file) = match load(&config, &set) {
                Ok(x) => x,
                Err(e) => return report_config_errors(&e),
            };
            let opts = servolab::identify::IdentifyOptions {
                out_dir: out.unwrap_or_else(|| {
                    PathBuf::from(format!("out/identify-{}", cfg.scenario.name))
                }),
                backend: card,
            };
            let interrupted = signal::interrupt_flag();
            match servolab::identify::identify(&cfg, &file, &opts, &interrupted) {
                Ok(r) => {
                    out!("{}", r.human());
                    out!("  outputs in {}", r.out_dir.display());
                    if r.passed() {
                        ExitCode::SUCCESS
                    } else {
                        eprintln!("error: the identification failed its quality tests (see above)");
                        ExitCode::from(3)
                    }
                }
                Err(servolab::identify::IdentifyRunError::Config(e)) => report_config_errors(&e),
                Err(servolab::identify::IdentifyRunError::Run(
                    e @ servolab_identify::IdentifyError::Run { .. },
                )) => {
                    eprintln!("error: {e}");
                    match &e {
                        servolab_identify::IdentifyError::Run { kind, .. }
                            if kind == "interrupted" =>
                        {
                            ExitCode::from(130)
                        }
                        _ => ExitCode::from(3),
                    }
                }
                Err(e @ servolab::identify::IdentifyRunError::Output { .. }) => {
                    eprintln!("error: {e}");
                    ExitCode::from(3)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::List => {
            for (name, text) in bundled::BUNDLED {
                match config::parse(text, &bundled::label(name)) {
                    Ok(c) => out!("{name:<36} {}", c.scenario.description),
                    Err(e) => out!("{name:<36} (invalid: {e})"),
                }
            }
            ExitCode::SUCCESS
        }
        Command::Show { name } => match bundled_text(&name) {
            Ok(text) => {
                out!("{}", text.trim_end());
                ExitCode::SUCCESS
            }
            Err(code) => code,
        },
        Command::Init { name, file } => {
            if let Err(code) = bundled_text(&name) {
                return code;
            }
            let Some((text, data)) = servolab::bundled::standalone(&name) else {
                return ExitCode::from(2);
            };
            let create = |path: &Path, content: &str| {
                std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(path)
                    .and_then(|mut f| std::io::Write::write_all(&mut f, content.as_bytes()))
            };
            // the data files the config names go beside it; an identical one already
            // there is kept, a different one is never overwritten
            let dir = file.parent().unwrap_or(Path::new(""));
            let mut written = Vec::new();
            for (base, content) in &data {
                let path = dir.join(base);
                match std::fs::read(&path) {
                    Ok(old) if old == content.as_bytes() => continue,
                    Ok(_) => {
                        eprintln!(
                            "error: {} exists with other content; the config `{name}` needs \
                             its own copy there (move the file, or init into another folder)",
                            path.display()
                        );
                        return ExitCode::from(2);
                    }
                    Err(_) => {}
                }
                if let Err(e) = create(&path, content) {
                    eprintln!("error: cannot write {}: {e}", path.display());
                    return ExitCode::from(2);
                }
                written.push(path);
            }
            match create(&file, &text) {
                Ok(()) => {
                    out!("wrote {} (from the bundled `{name}`)", file.display());
                    for p in &written {
                        out!("wrote {} (a data file it names)", p.display());
                    }
                    out!("  check it with: servolab validate {}", file.display());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    for p in &written {
                        let _ = std::fs::remove_file(p);
                    }
                    eprintln!("error: cannot write {}: {e}", file.display());
                    ExitCode::from(2)
                }
            }
        }
        Command::Compare { runs, signals, out } => {
            let mut folders = Vec::new();
            for r in &runs {
                match reproduce::compare::read_run(r) {
                    Ok(f) => folders.push(f),
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                }
            }
            let dir = out.unwrap_or_else(|| PathBuf::from("out/compare"));
            let plot_dir = (!signals.is_empty()).then_some(dir.as_path());
            match reproduce::compare::compare(&folders, &signals, plot_dir) {
                Ok(c) => {
                    out!("{}", c.table().trim_end());
                    for w in &c.warnings {
                        out!("warning: {w}");
                    }
                    for p in &c.plots {
                        out!("  plot: {}", p.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Command::Sweep {
            config,
            set,
            out,
            shard,
            jobs,
            merge,
        } => sweep_command(config, set, out, shard, jobs, merge),
        Command::Schema => {
            out!("{}", config::json_schema().trim_end());
            ExitCode::SUCCESS
        }
        Command::Reproduce { out, format } => {
            let opts = reproduce::ReproduceOptions {
                out_dir: out.unwrap_or_else(|| PathBuf::from("out/reproduce")),
                threads: reproduce::default_threads(),
                format: format.unwrap_or_default(),
            };
            let interrupted = signal::interrupt_flag();
            let display = progress::RunsDisplay::new("reproduce");
            let result = reproduce::reproduce_with_progress(&opts, &interrupted, &|done, total| {
                display.update(done, total)
            });
            drop(display);
            match result {
                Ok(r) => {
                    out!("{}", r.human());
                    if r.incomplete.is_empty() {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(3)
                    }
                }
                Err(reproduce::ReproduceError::Interrupted) => {
                    err!("error: interrupted; the report was not written");
                    ExitCode::from(130)
                }
                Err(e) => {
                    err!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
