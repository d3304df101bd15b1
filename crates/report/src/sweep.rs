//! `servolab sweep CONFIG --set key=v1,v2,... [--set ...]`: the Cartesian grid of the
//! swept keys, one run per point (in parallel with `rayon`), one run folder per point,
//! and the table of the points (`sweep.json`, `sweep.csv`) with one plot per swept key.
//!
//! * **Values.** A swept value is a TOML value, exactly as for `--set` (same key paths,
//!   same errors). Values are separated by commas *outside* brackets, braces and
//!   quotes, so `key=[1.0, 2.0],[3.0, 4.0]` sweeps two arrays and `key="a,b",c` two
//!   strings.
//! * **Order.** Points are numbered from 0 in nested-loop order: the first `--set` is the
//!   outermost loop, the last one changes fastest.
//! * **Sharding.** `--shard K/N` (K from 1 to N, as a Slurm array index or GNU
//!   parallel's `{#}`) runs the points whose 0-based index `i` has `i % N == K - 1`, and
//!   writes `shard-K-of-N.json` instead of the table; `servolab sweep --merge DIR...`
//!   joins the N shard files into the same `sweep.json` / `sweep.csv` an unsharded
//!   sweep writes (byte for byte: nothing in them depends on the shard or the host).
//! * **Faults.** A point whose run faults is a row with its status and fault kind, not a
//!   failed sweep.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use servolab::config::{Config, ConfigErrors};
use servolab::overrides::Override;
use servolab::run::{self, RunError, RunOptions};
use servolab::summary::Summary;
use servolab_plot::{self as plot, PlotSpec, Series};
use toml::Value;

/// The table of a whole sweep.
pub const TABLE_JSON: &str = "sweep.json";
/// The same table as CSV.
pub const TABLE_CSV: &str = "sweep.csv";

/// One swept key and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The config key path, as for `--set`.
    pub key: String,
    /// The values, in the order given.
    pub values: Vec<Value>,
}

impl std::str::FromStr for Axis {
    type Err = String;

    /// `key=v1,v2,...`: commas outside brackets, braces and quotes separate values; each
    /// value is parsed as `--set` parses one (a TOML value, or a bare word as a string).
    fn from_str(s: &str) -> Result<Axis, String> {
        let Some((key, rest)) = s.split_once('=') else {
            return Err(format!("`{s}`: expected KEY=VALUE[,VALUE...]"));
        };
        let mut values = Vec::new();
        for part in split_values(rest).map_err(|e| format!("`{s}`: {e}"))? {
            if part.trim().is_empty() {
                return Err(format!(
                    "`{s}`: an empty value (two commas in a row, or a trailing comma)"
                ));
            }
            let o: Override = format!("{key}={part}").parse()?;
            values.push(o.value);
        }
        let key = key.trim().to_string();
        let mut seen = Vec::new();
        for v in &values {
            if seen.contains(&v) {
                return Err(format!("`{s}`: the value {v} is given twice"));
            }
            seen.push(v);
        }
        Ok(Axis { key, values })
    }
}

/// Split `text` at the commas that are outside `[...]`, `{...}` and quotes.
fn split_values(text: &str) -> Result<Vec<&str>, String> {
    let mut parts = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut escaped = false;
    let mut start = 0;
    for (i, c) in text.char_indices() {
        if let Some(q) = quote {
            if escaped {
                escaped = false;
            } else if c == '\\' && q == '"' {
                escaped = true;
            } else if c == q {
                quote = None;
            }
            continue;
        }
        match c {
            '"' | '\'' => quote = Some(c),
            '[' | '{' => depth += 1,
            ']' | '}' => {
                depth -= 1;
                if depth < 0 {
                    return Err(format!("unbalanced `{c}`"));
                }
            }
            ',' if depth == 0 => {
                parts.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if quote.is_some() {
        return Err("unclosed quote".into());
    }
    if depth != 0 {
        return Err("unclosed `[` or `{`".into());
    }
    parts.push(&text[start..]);
    Ok(parts)
}

/// `--shard K/N`: this process runs the points `i` (0-based) with `i % N == K - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number, 1..=N.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("`{s}`: expected K/N with 1 <= K <= N (e.g. 2/8; K is 1-based)");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if n == 0 || k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

impl Shard {
    /// Whether this shard runs point `i` (0-based).
    pub fn has(&self, i: usize) -> bool {
        i % self.n == self.k - 1
    }

    /// The shard's table file name.
    pub fn file_name(&self) -> String {
        format!("shard-{}-of-{}.json", self.k, self.n)
    }
}

/// One point of the grid.
#[derive(Debug, Clone)]
pub struct Point {
    /// 0-based index in nested-loop order.
    pub index: usize,
    /// One value per axis.
    pub values: Vec<Value>,
    /// The run folder's name (deterministic, file-system safe, unique in the sweep).
    pub name: String,
}

/// Every point of the grid of `axes`, first axis outermost.
pub fn grid(axes: &[Axis]) -> Vec<Point> {
    let total: usize = axes.iter().map(|a| a.values.len()).product();
    let width = total.saturating_sub(1).to_string().len();
    (0..total)
        .map(|index| {
            let mut rest = index;
            let mut values = vec![Value::Boolean(false); axes.len()];
            for (a, axis) in axes.iter().enumerate().rev() {
                values[a] = axis.values[rest % axis.values.len()].clone();
                rest /= axis.values.len();
            }
            let mut name = format!("p{index:0width$}");
            for (axis, v) in axes.iter().zip(&values) {
                let leaf = axis.key.rsplit('.').next().unwrap_or(&axis.key);
                name.push('_');
                name.push_str(&safe(leaf));
                name.push('-');
                name.push_str(&safe(&value_text(v)));
            }
            // long names are cut (the index keeps them unique)
            let name: String = name.chars().take(120).collect();
            Point {
                index,
                values,
                name,
            }
        })
        .collect()
}

/// The text of a swept value as the table writes it: TOML, a string without quotes.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// `text` with every run of characters other than letters, digits, `.` and `-`
/// replaced by one `_`, without leading or trailing `_`.
fn safe(text: &str) -> String {
    let mut out = String::new();
    let mut gap = false;
    for c in text.chars() {
        if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
            if gap && !out.is_empty() {
                out.push('_');
            }
            gap = false;
            out.push(c);
        } else {
            gap = true;
        }
    }
    if out.is_empty() { "_".into() } else { out }
}

/// One row of the table: a point and what its run gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// 0-based point index.
    pub point: usize,
    /// The run folder's name (relative to the sweep folder).
    pub run: String,
    /// The swept values (as [`value_text`] writes them), one per key.
    pub values: Vec<String>,
    /// The run's status: `completed`, `faulted` or `interrupted`.
    pub status: String,
    /// The fault kind of a faulted run (empty otherwise).
    pub fault: String,
    /// The main metrics of the run's summary, by column name (see [`metric_columns`]).
    pub metrics: BTreeMap<String, Option<f64>>,
}

/// What a grid is: compared by `--merge`, so that shards of different grids are not
/// joined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridId {
    /// The config as given (a file or a bundled name).
    pub config: String,
    /// FNV-1a hash (hex) of the base config as the runs read it, before the sweep's
    /// values are set.
    pub config_hash: String,
    /// The swept keys, in order.
    pub keys: Vec<String>,
    /// The values of each key (TOML text).
    pub values: Vec<Vec<String>>,
    /// Number of points.
    pub points: usize,
}

/// A sweep's table (`sweep.json`), or one shard's part of it (`shard-K-of-N.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// The grid.
    pub grid: GridId,
    /// The shard this table is (absent in a whole sweep's table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The metric columns, in table order.
    pub metric_columns: Vec<String>,
    /// One row per point run, in point order.
    pub rows: Vec<Row>,
    /// How many rows are not `completed`.
    pub not_completed: usize,
}

/// The metrics a row takes from a summary, in column order: the first of them a
/// summary has is the metric the plots show.
pub fn metric_values(s: &Summary) -> Vec<(String, Option<f64>)> {
    let m = &s.metrics;
    let mut out: Vec<(String, Option<f64>)> = Vec::new();
    let mut put = |name: &str, v: Option<f64>| out.push((name.to_string(), v));
    if let Some(c) = &m.contour_error_um {
        put("contour_rms_um", Some(c.rms));
        put("contour_aiae_um", Some(c.aiae));
        put("contour_max_um", Some(c.max));
    }
    if let Some(c) = &m.contour_error_true_um {
        put("contour_true_rms_um", Some(c.rms));
        put("contour_true_max_um", Some(c.max));
    }
    if let Some(v) = &m.velocity_error_rad_s {
        put("velocity_rms_rad_s", Some(v.rms));
        put("velocity_max_rad_s", Some(v.max));
    }
    if let Some(v) = &m.velocity_error_true_rad_s {
        put("velocity_true_rms_rad_s", Some(v.rms));
        put("velocity_true_max_rad_s", Some(v.max));
    }
    if let Some(l) = &m.lag_um {
        put("lag_rms_um", l.map(|l| l.rms));
    }
    for (j, f) in m.following_error_rad.iter().enumerate() {
        put(&format!("following_q{}_rms_rad", j + 1), f.map(|f| f.rms));
        put(&format!("following_q{}_max_rad", j + 1), f.map(|f| f.max));
    }
    put("ticks", Some(s.loop_stats.ticks as f64));
    put("saturated_ticks", Some(s.loop_stats.saturated_ticks as f64));
    for (_, v) in &mut out {
        if v.is_some_and(|x| !x.is_finite()) {
            *v = None;
        }
    }
    out
}

/// The metric columns in table order (`*` is the joint number, 1..n).
const METRIC_ORDER: &[&str] = &[
    "contour_rms_um",
    "contour_aiae_um",
    "contour_max_um",
    "contour_true_rms_um",
    "contour_true_max_um",
    "velocity_rms_rad_s",
    "velocity_max_rad_s",
    "velocity_true_rms_rad_s",
    "velocity_true_max_rad_s",
    "lag_rms_um",
    "following_q*_rms_rad",
    "following_q*_max_rad",
    "ticks",
    "saturated_ticks",
];

/// Where column `name` goes in the table: `(place in METRIC_ORDER, joint)`.
fn metric_rank(name: &str) -> (usize, usize) {
    for (i, pattern) in METRIC_ORDER.iter().enumerate() {
        match pattern.split_once('*') {
            None if *pattern == name => return (i, 0),
            Some((head, tail)) => {
                if let Some(j) = name
                    .strip_prefix(head)
                    .and_then(|r| r.strip_suffix(tail))
                    .and_then(|j| j.parse::<usize>().ok())
                {
                    return (i, j);
                }
            }
            None => {}
        }
    }
    (METRIC_ORDER.len(), 0)
}

/// The metric columns of `rows`: every metric any row has, in [`METRIC_ORDER`] (so the
/// same whichever shard ran which row).
pub fn metric_columns(rows: &[Row]) -> Vec<String> {
    let mut cols: Vec<String> = rows
        .iter()
        .flat_map(|r| r.metrics.keys().cloned())
        .collect::<BTreeSet<String>>()
        .into_iter()
        .collect();
    cols.sort_by(|a, b| metric_rank(a).cmp(&metric_rank(b)).then_with(|| a.cmp(b)));
    cols
}

/// What a sweep is asked to do.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The sweep folder: one run folder per point, and the tables.
    pub out_dir: PathBuf,
    /// Run one shard only.
    pub shard: Option<Shard>,
    /// Runs at the same time (at least 1).
    pub jobs: usize,
}

/// Why a sweep did not produce its table.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Bad sweep input: an axis, a value, a config, an output folder that cannot be
    /// made (exit 2; nothing ran).
    #[error("{0}")]
    Input(String),
    /// A point's config is invalid (exit 2; nothing ran).
    #[error("point {point} ({values}): {errors}")]
    Config {
        /// 0-based index.
        point: usize,
        /// `key=value, ...`.
        values: String,
        /// The errors.
        errors: ConfigErrors,
    },
    /// A folder or file cannot be written (exit 3 once points ran).
    #[error("output {path}: {problem}")]
    Output {
        /// The folder or file.
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// Interrupted (exit 130); no table written.
    #[error("interrupted; the sweep table was not written")]
    Interrupted,
}

/// A finished sweep (or shard).
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// The table as written.
    pub table: Table,
    /// Files written (the table, the plots), relative to the sweep folder.
    pub files: Vec<String>,
}

/// Loads the config with a list of overrides: `(config, file label)`.
pub type Loader<'a> = dyn Fn(&[Override]) -> Result<(Config, String), ConfigErrors> + Sync + 'a;

/// 64-bit FNV-1a of `bytes`, as 16 hex digits.
fn fnv1a(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Run the sweep of `axes` over the config `load` gives (`config` names it), into
/// `opts.out_dir`. Every point's config is built and validated before anything runs.
/// `on_done(done, total)` is called after each run (progress).
pub fn sweep(
    config: &str,
    load: &Loader<'_>,
    axes: &[Axis],
    opts: &SweepOptions,
    interrupted: &(dyn Fn() -> bool + Sync),
    on_done: &(dyn Fn(usize, usize) + Sync),
) -> Result<SweepResult, SweepError> {
    if axes.is_empty() {
        return Err(SweepError::Input(
            "nothing to sweep: give at least one --set KEY=V1,V2,...".into(),
        ));
    }
    let mut keys = BTreeSet::new();
    for a in axes {
        if !keys.insert(a.key.as_str()) {
            return Err(SweepError::Input(format!(
                "--set {}: the key is swept twice (give all its values in one --set)",
                a.key
            )));
        }
    }
    let (base, _) = load(&[]).map_err(|e| SweepError::Input(e.to_string()))?;
    let base_text = toml::to_string(&base)
        .map_err(|e| SweepError::Input(format!("cannot write the base config: {e}")))?;
    let points = grid(axes);
    let grid_id = GridId {
        config: config.to_string(),
        config_hash: fnv1a(base_text.as_bytes()),
        keys: axes.iter().map(|a| a.key.clone()).collect(),
        values: axes
            .iter()
            .map(|a| a.values.iter().map(Value::to_string).collect())
            .collect(),
        points: points.len(),
    };
    // Every point's config, built and validated first: a bad key or value is refused
    // before anything runs (the first point of each axis value meets every value).
    let mine: Vec<&Point> = points
        .iter()
        .filter(|p| opts.shard.is_none_or(|s| s.has(p.index)))
        .collect();
    let mut built = Vec::with_capacity(mine.len());
    for p in &mine {
        let sets: Vec<Override> = axes
            .iter()
            .zip(&p.values)
            .map(|(a, v)| Override {
                key: a.key.clone(),
                value: v.clone(),
            })
            .collect();
        let describe = || {
            sets.iter()
                .map(Override::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (cfg, file) = load(&sets).map_err(|errors| SweepError::Config {
            point: p.index,
            values: describe(),
            errors,
        })?;
        servolab::validate::validate(&cfg, &file).map_err(|errors| SweepError::Config {
            point: p.index,
            values: describe(),
            errors,
        })?;
        built.push((*p, cfg, file));
    }

    let dir = &opts.out_dir;
    servolab::output::prepare_dir(dir).map_err(|problem| {
        SweepError::Input(format!("output folder {}: {problem}", dir.display()))
    })?;
    // Tables of an earlier sweep into this folder would describe runs this one replaces.
    remove_tables(dir, opts.shard.is_none());

    let total = built.len();
    let done = AtomicUsize::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .thread_name(|i| format!("servolab-sweep-{i}"))
        .build()
        .map_err(|e| SweepError::Output {
            path: dir.display().to_string(),
            problem: format!("cannot start the worker threads: {e}"),
        })?;
    let results: Vec<Result<Summary, SweepError>> = pool.install(|| {
        built
            .par_iter()
            .map(|(p, cfg, file)| {
                if interrupted() {
                    return Err(SweepError::Interrupted);
                }
                let span = tracing::error_span!("run", run = %p.name);
                let _in = span.enter();
                let out = dir.join(&p.name);
                let r = run::run(cfg, file, &RunOptions::new(&out), interrupted);
                on_done(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                match r {
                    Ok(r) if r.summary.status == "interrupted" => Err(SweepError::Interrupted),
                    Ok(r) => Ok(r.summary),
                    Err(RunError::Config(errors)) => Err(SweepError::Config {
                        point: p.index,
                        values: p.name.clone(),
                        errors,
                    }),
                    Err(RunError::Output { path, problem })
                    | Err(RunError::SummaryLost { path, problem }) => {
                        Err(SweepError::Output { path, problem })
                    }
                }
            })
            .collect()
    });
    let mut summaries = Vec::with_capacity(results.len());
    for r in results {
        match r {
            Err(SweepError::Interrupted) => return Err(SweepError::Interrupted),
            other => summaries.push(other),
        }
    }
    let mut rows = Vec::with_capacity(total);
    for ((p, _, _), s) in built.iter().zip(summaries) {
        let s = s?;
        rows.push(row(p, &s));
    }
    let table = make_table(grid_id, opts.shard, rows);
    let files = match opts.shard {
        Some(s) => {
            write_json(&dir.join(s.file_name()), &table)?;
            vec![s.file_name()]
        }
        None => write_table(dir, &table)?,
    };
    Ok(SweepResult { table, files })
}

fn row(p: &Point, s: &Summary) -> Row {
    Row {
        point: p.index,
        run: p.name.clone(),
        values: p.values.iter().map(value_text).collect(),
        status: s.status.clone(),
        fault: s.fault.as_ref().map(|f| f.kind.clone()).unwrap_or_default(),
        metrics: metric_values(s).into_iter().collect(),
    }
}

fn make_table(grid: GridId, shard: Option<Shard>, rows: Vec<Row>) -> Table {
    Table {
        grid,
        shard,
        metric_columns: metric_columns(&rows),
        not_completed: rows.iter().filter(|r| r.status != "completed").count(),
        rows,
    }
}

/// Remove the tables and plots of an earlier sweep into `dir` (shard tables only when
/// `shards` is true: a shard leaves the others' files alone).
fn remove_tables(dir: &Path, shards: bool) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let stale = name == TABLE_JSON
            || name == TABLE_CSV
            || (name.starts_with("sweep_") && name.ends_with(".svg"))
            || (shards && name.starts_with("shard-") && name.ends_with(".json"));
        if stale {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn write_json(path: &Path, table: &Table) -> Result<(), SweepError> {
    let mut text = serde_json::to_string_pretty(table).map_err(|e| SweepError::Output {
        path: path.display().to_string(),
        problem: e.to_string(),
    })?;
    text.push('\n');
    write_file(path, text.as_bytes())
}

/// Write `bytes` to `path` through a temporary sibling and a rename (never half a file).
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    let tmp = path.with_extension("tmp~");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| SweepError::Output {
            path: path.display().to_string(),
            problem: e.to_string(),
        })
}

/// The table as CSV: `point,run,<keys...>,status,fault,<metrics...>`; an empty cell
/// where a run has no such metric.
pub fn csv(table: &Table) -> String {
    let mut s = String::from("point,run");
    for k in &table.grid.keys {
        s.push(',');
        s.push_str(&csv_cell(k));
    }
    s.push_str(",status,fault");
    for m in &table.metric_columns {
        s.push(',');
        s.push_str(m);
    }
    s.push('\n');
    for r in &table.rows {
        s.push_str(&format!("{},{}", r.point, csv_cell(&r.run)));
        for v in &r.values {
            s.push(',');
            s.push_str(&csv_cell(v));
        }
        s.push_str(&format!(",{},{}", r.status, csv_cell(&r.fault)));
        for m in &table.metric_columns {
            s.push(',');
            if let Some(Some(x)) = r.metrics.get(m) {
                s.push_str(&x.to_string());
            }
        }
        s.push('\n');
    }
    s
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break.
fn csv_cell(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// Write a whole sweep's `sweep.json`, `sweep.csv` and one plot per swept key with more
/// than one value; the files written, by name.
fn write_table(dir: &Path, table: &Table) -> Result<Vec<String>, SweepError> {
    write_json(&dir.join(TABLE_JSON), table)?;
    write_file(&dir.join(TABLE_CSV), csv(table).as_bytes())?;
    let mut files = vec![TABLE_JSON.to_string(), TABLE_CSV.to_string()];
    for (a, key) in table.grid.keys.iter().enumerate() {
        if table.grid.values[a].len() < 2 {
            continue;
        }
        if let Some(f) = plot_key(dir, table, a).map_err(|problem| SweepError::Output {
            path: dir.display().to_string(),
            problem: format!("plot of {key}: {problem}"),
        })? {
            files.push(f);
        }
    }
    Ok(files)
}

/// The plot file of swept key `key`.
pub fn plot_file(key: &str) -> String {
    format!("sweep_{}.svg", safe(key))
}

/// Plot the main metric (the first metric column) of the completed points against
/// swept key `a`: one line per combination of the other keys' values. The x axis is the
/// value where every value of the key is a number, else the value's position.
fn plot_key(dir: &Path, table: &Table, a: usize) -> Result<Option<String>, String> {
    let Some(metric) = table.metric_columns.first() else {
        return Ok(None);
    };
    let key = &table.grid.keys[a];
    let values = &table.grid.values[a];
    let numeric: Option<Vec<f64>> = values.iter().map(|v| v.parse::<f64>().ok()).collect();
    // rows grouped by the other keys' values
    let mut groups: BTreeMap<Vec<String>, Vec<(f64, f64)>> = BTreeMap::new();
    for r in table.rows.iter().filter(|r| r.status == "completed") {
        let Some(Some(y)) = r.metrics.get(metric) else {
            continue;
        };
        let pos = table.grid.values[a]
            .iter()
            .position(|v| value_text_of_toml(v) == r.values[a])
            .unwrap_or(0);
        let x = match &numeric {
            Some(xs) => xs[pos],
            None => pos as f64,
        };
        let mut others = r.values.clone();
        others.remove(a);
        groups.entry(others).or_default().push((x, *y));
    }
    if groups.is_empty() {
        return Ok(None);
    }
    let other_keys: Vec<&String> = table
        .grid
        .keys
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != a)
        .map(|(_, k)| k)
        .collect();
    let mut data: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for (others, mut pts) in groups {
        pts.sort_by(|p, q| p.0.total_cmp(&q.0));
        let label = other_keys
            .iter()
            .zip(&others)
            .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
            .collect::<Vec<_>>()
            .join(", ");
        data.push((
            label,
            pts.iter().map(|p| p.0).collect(),
            pts.iter().map(|p| p.1).collect(),
        ));
    }
    let series: Vec<Series> = data
        .iter()
        .map(|(l, x, y)| Series { label: l, x, y })
        .collect();
    let x_label = if numeric.is_some() {
        key.clone()
    } else {
        format!(
            "{key} (value number: {})",
            values
                .iter()
                .enumerate()
                .map(|(i, v)| format!("{i} = {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let title = format!("{}: {metric} against {key}", table.grid.config);
    let file = plot_file(key);
    plot::line_plot(
        &dir.join(&file),
        &PlotSpec {
            title: &title,
            x_label: &x_label,
            y_label: metric,
            width_px: 900,
            ..PlotSpec::default()
        },
        &series,
    )
    .map_err(|e| e.to_string())?;
    Ok(Some(file))
}

/// [`value_text`] of a value stored as TOML text in [`GridId::values`].
fn value_text_of_toml(text: &str) -> String {
    match format!("v = {text}").parse::<toml::Table>() {
        Ok(t) => t.get("v").map_or_else(|| text.to_string(), value_text),
        Err(_) => text.to_string(),
    }
}

/// Join the shard tables (`shard-K-of-N.json`) found in `dirs` into one sweep table in
/// `out` (`sweep.json`, `sweep.csv`, the plots), the same as the unsharded sweep's.
/// Point folders in another folder than `out` are moved into `out` (copied where a move
/// is not possible). Shards of different grids, a shard missing or given twice are
/// refused (exit 2).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SweepResult, SweepError> {
    let mut shards: Vec<(PathBuf, Table)> = Vec::new();
    for d in dirs {
        let entries = std::fs::read_dir(d).map_err(|e| {
            SweepError::Input(format!("{}: cannot read the folder: {e}", d.display()))
        })?;
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("shard-") && n.ends_with(".json"))
            .collect();
        names.sort();
        for n in names {
            let p = d.join(&n);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| SweepError::Input(format!("{}: {e}", p.display())))?;
            let t: Table = serde_json::from_str(&text).map_err(|e| {
                SweepError::Input(format!("{}: not a sweep shard table: {e}", p.display()))
            })?;
            if t.shard.is_none() {
                return Err(SweepError::Input(format!(
                    "{}: not a shard table (no shard)",
                    p.display()
                )));
            }
            shards.push((d.clone(), t));
        }
    }
    let Some((first_dir, first)) = shards.first() else {
        return Err(SweepError::Input(format!(
            "no shard tables (shard-K-of-N.json) in {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    let n = first.shard.map_or(1, |s| s.n);
    let mut seen: BTreeMap<usize, PathBuf> = BTreeMap::new();
    for (d, t) in &shards {
        let s = t.shard.unwrap_or(Shard { k: 1, n: 1 });
        if t.grid != first.grid || s.n != n {
            return Err(SweepError::Input(format!(
                "{} (shard {}/{}) is of another sweep than {} (shard {}/{n}): {}",
                d.join(s.file_name()).display(),
                s.k,
                s.n,
                first_dir
                    .join(first.shard.map_or_else(String::new, |s| s.file_name()))
                    .display(),
                first.shard.map_or(1, |s| s.k),
                grid_difference(&first.grid, &t.grid, n, s.n)
            )));
        }
        if let Some(other) = seen.insert(s.k, d.clone()) {
            return Err(SweepError::Input(format!(
                "shard {}/{n} is given twice: in {} and {}",
                s.k,
                other.display(),
                d.display()
            )));
        }
    }
    let missing: Vec<String> = (1..=n)
        .filter(|k| !seen.contains_key(k))
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(SweepError::Input(format!(
            "shard{} {} missing (run them, or give the folders that hold them)",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", ")
        )));
    }
    let grid = first.grid.clone();
    let mut rows: Vec<(PathBuf, Row)> = shards
        .iter()
        .flat_map(|(d, t)| t.rows.iter().map(|r| (d.clone(), r.clone())))
        .collect();
    rows.sort_by_key(|(_, r)| r.point);
    if rows.len() != grid.points || rows.iter().enumerate().any(|(i, (_, r))| r.point != i) {
        return Err(SweepError::Input(format!(
            "the shards hold {} rows for a grid of {} points",
            rows.len(),
            grid.points
        )));
    }
    servolab::output::prepare_dir(out).map_err(|problem| {
        SweepError::Input(format!("output folder {}: {problem}", out.display()))
    })?;
    for (d, r) in &rows {
        move_run(&d.join(&r.run), &out.join(&r.run))?;
    }
    let rows: Vec<Row> = rows.into_iter().map(|(_, r)| r).collect();
    let table = make_table(grid, None, rows);
    remove_tables(out, false);
    let files = write_table(out, &table)?;
    Ok(SweepResult { table, files })
}

/// How grid `b` differs from grid `a`, in words.
fn grid_difference(a: &GridId, b: &GridId, na: usize, nb: usize) -> String {
    if na != nb {
        return format!("split into {na} and {nb} shards");
    }
    if a.config != b.config {
        return format!("config `{}` against `{}`", a.config, b.config);
    }
    if a.config_hash != b.config_hash {
        return "the base configs differ".into();
    }
    if a.keys != b.keys {
        return format!(
            "swept keys {} against {}",
            a.keys.join(", "),
            b.keys.join(", ")
        );
    }
    "the swept values differ".into()
}

/// Move the run folder `from` to `to` (nothing when they are the same folder); where a
/// rename is not possible (another file system) the folder is copied.
fn move_run(from: &Path, to: &Path) -> Result<(), SweepError> {
    let same = match (from.canonicalize(), to.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Ok(());
    }
    let err = |e: std::io::Error| SweepError::Output {
        path: to.display().to_string(),
        problem: format!("cannot move the run folder {} here: {e}", from.display()),
    };
    if !from.is_dir() {
        if to.join("summary.json").is_file() {
            // moved here by an earlier merge
            return Ok(());
        }
        return Err(SweepError::Input(format!(
            "the run folder {} listed by its shard table is missing",
            from.display()
        )));
    }
    if to.exists() {
        std::fs::remove_dir_all(to).map_err(err)?;
    }
    if std::fs::rename(from, to).is_ok() {
        return Ok(());
    }
    std::fs::create_dir_all(to).map_err(err)?;
    for e in std::fs::read_dir(from).map_err(err)? {
        let e = e.map_err(err)?;
        std::fs::copy(e.path(), to.join(e.file_name())).map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(s: &str) -> Axis {
        s.parse().unwrap()
    }

    /// Commas split values only outside brackets, braces and quotes; every value is a
    /// TOML value as `--set` reads it; empty and repeated values are refused.
    #[test]
    fn values_split_at_top_level_commas() {
        let a = axis("k=1,2.5,sim");
        assert_eq!(
            a.values,
            vec![
                Value::Integer(1),
                Value::Float(2.5),
                Value::String("sim".into())
            ]
        );
        let a = axis("k=[1.0, 2.0],[3.0,4.0]");
        assert_eq!(a.values.len(), 2);
        assert_eq!(
            a.values[1],
            Value::Array(vec![Value::Float(3.0), Value::Float(4.0)])
        );
        let a = axis("k=\"a,b\",c");
        assert_eq!(
            a.values,
            vec![Value::String("a,b".into()), Value::String("c".into())]
        );
        for bad in [
            "k=1,,2", "k=1,", "k=[1,2", "k=1]", "k=\"a", "k=1,1", "novalue", "a..b=1",
        ] {
            assert!(bad.parse::<Axis>().is_err(), "{bad} was accepted");
        }
    }

    /// The grid is the Cartesian product in nested-loop order (last key fastest), and
    /// point names are unique, file-system safe and carry the index.
    #[test]
    fn grid_is_the_cartesian_product_in_order() {
        let g = grid(&[axis("a.x=1,2,3"), axis("b.y=[1, 2],\"s/t\"")]);
        assert_eq!(g.len(), 6);
        assert_eq!(
            g[1].values,
            vec![Value::Integer(1), axis("k=\"s/t\"").values[0].clone()]
        );
        assert_eq!(g[2].values[0], Value::Integer(2));
        assert_eq!(g[0].name, "p0_x-1_y-1_2");
        assert_eq!(g[1].name, "p1_x-1_y-s_t");
        let names: BTreeSet<&str> = g.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names.len(), 6);
        for p in &g {
            assert!(
                p.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
            );
        }
    }

    /// `K/N` is 1-based; the shards partition the points.
    #[test]
    fn shards_partition_the_points() {
        for bad in ["0/3", "4/3", "1/0", "3", "a/b", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let shards: Vec<Shard> = (1..=3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.has(i)).count(), 1, "point {i}");
        }
        assert!(shards[0].has(0) && shards[1].has(1) && shards[0].has(3));
    }

    /// CSV cells with commas or quotes are quoted; missing metrics are empty cells.
    #[test]
    fn csv_quotes_and_leaves_missing_cells_empty() {
        let t = Table {
            grid: GridId {
                config: "c".into(),
                config_hash: "0".into(),
                keys: vec!["k".into()],
                values: vec![vec!["[1, 2]".into()]],
                points: 1,
            },
            shard: None,
            metric_columns: vec!["m1".into(), "m2".into()],
            rows: vec![Row {
                point: 0,
                run: "p0".into(),
                values: vec!["[1, 2]".into()],
                status: "completed".into(),
                fault: String::new(),
                metrics: [("m1".to_string(), Some(0.5))].into_iter().collect(),
            }],
            not_completed: 0,
        };
        assert_eq!(
            csv(&t),
            "point,run,k,status,fault,m1,m2\n0,p0,\"[1, 2]\",completed,,0.5,\n"
        );
    }
}
