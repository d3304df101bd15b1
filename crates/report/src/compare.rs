//! `servolab compare RUN_DIR...`: the metrics of several run folders side by side, with
//! each run's change against the first, warnings where the runs differ in ways that
//! make the comparison unfair (version, host, config keys), and overlay plots of chosen
//! time-series columns.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use servolab_plot::{self as plot, PlotSpec, Series};

/// One run folder, read.
#[derive(Debug, Clone)]
pub struct RunFolder {
    /// The folder.
    pub dir: PathBuf,
    /// Its summary.json.
    pub summary: Value,
    /// Its config.toml (the effective config), when the run wrote one.
    pub config: Option<toml::Table>,
}

/// What `compare` found.
#[derive(Debug, Clone, Default)]
pub struct Comparison {
    /// Run labels (scenario names, made unique), in the order given.
    pub labels: Vec<String>,
    /// `(metric path, value per run)`, every numeric leaf of `metrics` and the loop's
    /// counters; `None` where a run does not have it.
    pub rows: Vec<(String, Vec<Option<f64>>)>,
    /// Differences the user did not ask to compare: version, host, config keys.
    pub warnings: Vec<String>,
    /// Overlay plots written.
    pub plots: Vec<PathBuf>,
}

/// Read a run folder (its summary.json, and its config.toml if there is one).
pub fn read_run(dir: &Path) -> Result<RunFolder, String> {
    let p = dir.join("summary.json");
    let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    let summary: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: not a summary: {e}", p.display()))?;
    if !summary.get("metrics").is_some_and(Value::is_object) {
        return Err(format!(
            "{}: not a servolab summary (no metrics)",
            p.display()
        ));
    }
    let c = dir.join("config.toml");
    let config = match std::fs::read_to_string(&c) {
        Ok(t) => Some(
            t.parse::<toml::Table>()
                .map_err(|e| format!("{}: {e}", c.display()))?,
        ),
        Err(_) => None,
    };
    Ok(RunFolder {
        dir: dir.to_path_buf(),
        summary,
        config,
    })
}

/// Every numeric leaf under `v`, by dotted path (array entries as `[i]`).
fn leaves(v: &Value, path: &str, out: &mut BTreeMap<String, f64>) {
    match v {
        Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.insert(path.to_string(), x);
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                leaves(x, &p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                leaves(x, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// Config keys (dotted) whose values differ between `a` and `b`, or that one lacks.
fn config_diff(a: &toml::Table, b: &toml::Table, path: &str, out: &mut Vec<String>) {
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    for k in keys {
        let p = if path.is_empty() {
            k.clone()
        } else {
            format!("{path}.{k}")
        };
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                config_diff(x, y, &p, out)
            }
            (x, y) if x == y => {}
            _ => out.push(p),
        }
    }
}

/// Compare `runs` (at least two); plot the time-series `signals` of every run overlaid
/// into `plot_dir` (one SVG per signal) when given.
pub fn compare(
    runs: &[RunFolder],
    signals: &[String],
    plot_dir: Option<&Path>,
) -> Result<Comparison, String> {
    if runs.len() < 2 {
        return Err("compare needs at least two run folders".into());
    }
    let mut c = Comparison::default();
    for r in runs {
        let name = r.summary["scenario"].as_str().unwrap_or("run").to_string();
        let mut label = name.clone();
        let mut n = 2;
        while c.labels.contains(&label) {
            label = format!("{name} ({n})");
            n += 1;
        }
        c.labels.push(label);
    }
    // metrics and loop counters
    let per_run: Vec<BTreeMap<String, f64>> = runs
        .iter()
        .map(|r| {
            let mut m = BTreeMap::new();
            leaves(&r.summary["metrics"], "metrics", &mut m);
            for k in [
                "ticks",
                "missed_ticks",
                "timeouts",
                "saturated_ticks",
                "overruns",
            ] {
                if let Some(x) = r.summary["loop"][k].as_f64() {
                    m.insert(format!("loop.{k}"), x);
                }
            }
            m
        })
        .collect();
    let mut keys: Vec<&String> = per_run.iter().flat_map(|m| m.keys()).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        c.rows.push((
            k.clone(),
            per_run.iter().map(|m| m.get(k).copied()).collect(),
        ));
    }
    // what differs beyond what the user compares
    let first = &runs[0];
    for (r, label) in runs.iter().zip(&c.labels).skip(1) {
        for (key, what) in [("version", "servolab version"), ("backend", "backend")] {
            if first.summary[key] != r.summary[key] {
                c.warnings.push(format!(
                    "{label}: {what} {} differs from {}'s {}",
                    r.summary[key], c.labels[0], first.summary[key]
                ));
            }
        }
        if first.summary["host"] != r.summary["host"] {
            c.warnings.push(format!(
                "{label}: ran on another host ({}) than {} ({}): timings are not comparable",
                r.summary["host"], c.labels[0], first.summary["host"]
            ));
        }
        for s in [&first.summary, &r.summary] {
            if s["status"] != "completed" {
                let who = if std::ptr::eq(s, &first.summary) {
                    &c.labels[0]
                } else {
                    label
                };
                let w = format!(
                    "{who}: status {} (its metrics cover only part of the run)",
                    s["status"]
                );
                if !c.warnings.contains(&w) {
                    c.warnings.push(w);
                }
            }
        }
        match (&first.config, &r.config) {
            (Some(a), Some(b)) => {
                let mut d = Vec::new();
                config_diff(a, b, "", &mut d);
                d.retain(|k| k != "scenario.name" && k != "scenario.description");
                if !d.is_empty() {
                    c.warnings.push(format!(
                        "{label}: config differs from {} in {}",
                        c.labels[0],
                        d.join(", ")
                    ));
                }
            }
            _ => c.warnings.push(format!(
                "{label}: no config.toml beside one of the summaries: configs not compared"
            )),
        }
    }
    // overlays
    if let Some(dir) = plot_dir {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for sig in signals {
            let mut data = Vec::new();
            for r in runs {
                let cols = servolab::timeseries::read_columns(&r.dir, &["time_s", sig])?;
                data.push(cols);
            }
            let series: Vec<Series> = data
                .iter()
                .zip(&c.labels)
                .map(|(d, l)| Series {
                    label: l,
                    x: &d[0],
                    y: &d[1],
                })
                .collect();
            let file = dir.join(format!("compare_{sig}.svg"));
            let title = format!("{sig}: {}", c.labels.join(" vs "));
            plot::line_plot(
                &file,
                &PlotSpec {
                    title: &title,
                    x_label: "time (s)",
                    y_label: sig,
                    width_px: 900,
                    ..PlotSpec::default()
                },
                &series,
            )
            .map_err(|e| e.to_string())?;
            c.plots.push(file);
        }
    }
    Ok(c)
}

impl Comparison {
    /// The table as text: one row per metric, one column per run, then each later
    /// run's change against the first in percent.
    pub fn table(&self) -> String {
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), sig5);
        let mut head = vec!["metric".to_string()];
        head.extend(self.labels.iter().cloned());
        for l in &self.labels[1..] {
            head.push(format!("{l} vs first"));
        }
        let mut rows = vec![head];
        for (k, vals) in &self.rows {
            let mut r = vec![k.clone()];
            r.extend(vals.iter().map(|v| fmt(*v)));
            for v in &vals[1..] {
                r.push(match (vals[0], *v) {
                    (Some(a), Some(b)) if a != 0.0 => {
                        format!("{:+.1} %", 100.0 * (b - a) / a.abs())
                    }
                    (Some(a), Some(b)) if a == b => "+0.0 %".into(),
                    _ => "-".into(),
                });
            }
            rows.push(r);
        }
        let widths: Vec<usize> = (0..rows[0].len())
            .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
            .collect();
        let mut s = String::new();
        for r in &rows {
            let line: Vec<String> = r
                .iter()
                .zip(&widths)
                .enumerate()
                .map(|(i, (c, w))| {
                    if i == 0 {
                        format!("{c:<w$}")
                    } else {
                        format!("{c:>w$}")
                    }
                })
                .collect();
            s.push_str(line.join("  ").trim_end());
            s.push('\n');
        }
        s
    }
}

/// `x` with 5 significant digits (scientific outside 1e-3..1e6).
fn sig5(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() {
        format!("{x}")
    } else if (1e-3..1e6).contains(&a) {
        let dec = (4 - a.log10().floor() as i32).clamp(0, 9) as usize;
        format!("{x:.dec$}")
    } else {
        format!("{x:.4e}")
    }
}
