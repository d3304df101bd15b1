//! Beyond the paper: the other trajectories. Every bundled config that is not one of
//! the paper's scenarios (a square, point-to-point moves, waypoints, a G-code program,
//! a motor chirp and step) is run with its bundled scheme (the proposed observer's)
//! and, in memory, with the same config without its compensator (`pi+friction` for the
//! arm, `pi` for the motor): does the proposed observer's gain hold on corners,
//! reversals and point-to-point moves? The tables are computed from the runs' own
//! `summary.json` metrics, whole-run and per reference segment.

use std::fmt::Write as _;
use std::path::Path;

use servolab::config::Config;
use servolab::metrics::ContourMetrics;
use servolab::summary::SegmentJson;

use super::json::TrajectoryEntry;
use super::report::{pct, sig};
use super::scenarios::Scenario;
use super::studies::percent_change;

/// The runs of one bundled trajectory: `(scheme, config)` pairs, the baseline (the
/// bundled config without its compensator) first, then the bundled scheme. A config
/// without a compensator is run as bundled only.
pub(super) fn variants(s: &Scenario) -> Vec<(String, Config)> {
    let mut v = Vec::new();
    if s.cfg.controller.compensator.is_some() {
        let mut base = s.cfg.clone();
        base.controller.compensator = None;
        v.push((base.controller.label(), base));
    }
    v.push((s.cfg.controller.label(), s.cfg.clone()));
    v
}

/// The folder (under the reproduction's) and scenario name of one variant's run.
pub(super) fn run_name(scenario: &str, scheme: &str) -> String {
    format!("{scenario}-{}", scheme.replace('+', "-"))
}

/// The folder, relative to the reproduction's, of the trajectory runs.
pub(super) const DIR: &str = "trajectories";

/// The section "Beyond the paper: other trajectories" of the report.
pub(super) fn trajectories_section(
    s: &mut String,
    scenarios: &[Scenario],
    entries: &[TrajectoryEntry],
    prefix: &str,
) {
    let _ = writeln!(s, "### 3.4 Beyond the paper: other trajectories\n");
    if entries.is_empty() {
        let _ = writeln!(s, "No other trajectory is bundled.\n");
        return;
    }
    let _ = writeln!(
        s,
        "Each bundled trajectory beyond the paper (docs/trajectories.md) runs on the paper's \
         simulated rig with the proposed observer's scheme as bundled, and with the same \
         config without the observer (the baseline). The arm's figures are the contour error \
         from the encoders (as Table 3) and the lag along the path; the motor's the velocity \
         error from the encoder estimate. Each window is the config's \
         `[metrics_start_s, metrics_end_s]`. A negative change is an improvement by the \
         observer.\n"
    );
    // ---- overview: one row per trajectory ----
    let _ = writeln!(
        s,
        "| trajectory | reference | figure | baseline | with the observer | change |\n|---|---|---|---|---|---|"
    );
    for sc in scenarios {
        let runs: Vec<&TrajectoryEntry> =
            entries.iter().filter(|e| e.scenario == sc.name).collect();
        let (Some(base), Some(prop)) = (runs.first(), runs.last()) else {
            continue;
        };
        let rows: Vec<(&str, f64, f64, &str)> = match (
            base.metrics.contour_error_um,
            prop.metrics.contour_error_um,
            base.metrics.velocity_error_rad_s,
            prop.metrics.velocity_error_rad_s,
        ) {
            (Some(b), Some(p), _, _) => vec![
                ("contour RMS", b.rms, p.rms, "um"),
                ("contour MAX", b.max, p.max, "um"),
            ],
            (_, _, Some(b), Some(p)) => vec![
                ("velocity error RMS", b.rms, p.rms, "rad/s"),
                ("velocity error MAX", b.max, p.max, "rad/s"),
            ],
            _ => Vec::new(),
        };
        for (what, b, p, unit) in rows {
            let _ = writeln!(
                s,
                "| `{}` | `{}` | {what} | {} {unit} ({}) | {} {unit} ({}) | {} |",
                sc.name,
                prop.reference,
                sig(b, 3),
                base.scheme,
                sig(p, 3),
                prop.scheme,
                if runs.len() > 1 {
                    pct(percent_change(b, p))
                } else {
                    "n/a".into()
                }
            );
        }
    }
    let _ = writeln!(s);
    // ---- each trajectory: whole run, per segment, plots ----
    for sc in scenarios {
        let runs: Vec<&TrajectoryEntry> =
            entries.iter().filter(|e| e.scenario == sc.name).collect();
        let Some(last) = runs.last() else { continue };
        let _ = writeln!(
            s,
            "#### `{}`: {}\n\nFrom `configs/{}.toml` (reference `{}`).\n",
            sc.name, sc.cfg.scenario.description, sc.name, last.reference
        );
        let arm = last.metrics.contour_error_um.is_some();
        if arm {
            let _ = writeln!(
                s,
                "| scheme | status | contour AIAE (um) | contour RMS (um) | contour MAX (um) | lag RMS (um) | lag MAX (um) |\n|---|---|---|---|---|---|---|"
            );
            for r in &runs {
                let c = r.metrics.contour_error_um;
                let l = r.metrics.lag_um.flatten();
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    r.scheme,
                    r.status,
                    num(c.map(|c| c.aiae)),
                    num(c.map(|c| c.rms)),
                    num(c.map(|c| c.max)),
                    num(l.map(|l| l.rms)),
                    num(l.map(|l| l.max)),
                );
            }
        } else {
            let _ = writeln!(
                s,
                "| scheme | status | velocity error RMS (rad/s) | velocity error MAX (rad/s) | following error RMS (rad) |\n|---|---|---|---|---|"
            );
            for r in &runs {
                let v = r.metrics.velocity_error_rad_s;
                let f = r.metrics.following_error_rad.first().copied().flatten();
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} |",
                    r.scheme,
                    r.status,
                    num(v.map(|v| v.rms)),
                    num(v.map(|v| v.max)),
                    num(f.map(|f| f.rms)),
                );
            }
        }
        let _ = writeln!(s);
        segment_table(s, &runs, arm);
        for r in &runs {
            let files: Vec<String> = ["path.svg", "contour_error.svg", "velocity_error.svg"]
                .iter()
                .filter(|f| r.files.iter().any(|x| x == *f))
                .map(|f| format!("[{f}]({prefix}{}/{f})", r.dir))
                .collect();
            if !files.is_empty() {
                let _ = writeln!(s, "- {}: {}", r.scheme, files.join(", "));
            }
        }
        if let Some(r) = runs
            .last()
            .filter(|r| r.files.iter().any(|f| f == "path.svg"))
        {
            let _ = writeln!(
                s,
                "\n![Tool path of `{}` with {}]({prefix}{}/path.svg)",
                sc.name, r.scheme, r.dir
            );
        }
        let _ = writeln!(s);
    }
}

/// The per-segment table of a trajectory with more than one segment: the main figure
/// of each run per segment, and the change from the first run to the last.
fn segment_table(s: &mut String, runs: &[&TrajectoryEntry], arm: bool) {
    let Some(last) = runs.last() else { return };
    if last.metrics.segments.len() < 2 {
        return;
    }
    let figure = |seg: &SegmentJson| -> Option<ContourMetrics> {
        if arm {
            seg.contour_error_um.flatten()
        } else {
            seg.velocity_error_rad_s.flatten()
        }
    };
    let unit = if arm { "um" } else { "rad/s" };
    let what = if arm { "contour" } else { "velocity error" };
    let mut head = String::from("| segment | from |");
    let mut rule = String::from("|---|---|");
    for r in runs {
        let _ = write!(head, " {} {what} RMS / MAX ({unit}) |", r.scheme);
        rule += "---|";
    }
    if runs.len() > 1 {
        head += " change of RMS |";
        rule += "---|";
    }
    let _ = writeln!(s, "Per segment:\n\n{head}\n{rule}");
    for (i, seg) in last.metrics.segments.iter().enumerate() {
        let _ = write!(s, "| {} | {} |", seg.segment, seg.origin.replace('|', "/"));
        let mut rms = Vec::new();
        for r in runs {
            let m = r.metrics.segments.get(i).and_then(figure);
            rms.push(m.map(|m| m.rms));
            let _ = write!(
                s,
                " {} / {} |",
                num(m.map(|m| m.rms)),
                num(m.map(|m| m.max))
            );
        }
        if runs.len() > 1 {
            let change = match (
                rms.first().copied().flatten(),
                rms.last().copied().flatten(),
            ) {
                (Some(a), Some(b)) => pct(percent_change(a, b)),
                _ => "n/a".into(),
            };
            let _ = write!(s, " {change} |");
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s);
}

/// A figure with 3 significant digits, `n/a` where the run has none (never 0).
fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".into(), |v| sig(v, 3))
}

/// The entry of `trajectories.json` of one run.
pub(super) fn entry(
    sc: &Scenario,
    scheme: &str,
    summary: &servolab::summary::Summary,
) -> TrajectoryEntry {
    let name = run_name(&sc.name, scheme);
    TrajectoryEntry {
        scenario: sc.name.clone(),
        reference: sc.cfg.reference.kind().to_string(),
        experiment: summary.experiment.clone(),
        scheme: scheme.to_string(),
        status: summary.status.clone(),
        dir: Path::new(DIR).join(&name).display().to_string(),
        config: sc.label.clone(),
        files: summary.files.clone(),
        metrics: summary.metrics.clone(),
    }
}

/// The bundled configs beyond the paper (neither a paper motor nor a paper circle
/// scenario), in bundled order.
pub(super) fn trajectory_scenarios(all: Vec<Scenario>) -> Vec<Scenario> {
    all.into_iter()
        .filter(|s| s.motor().is_none() && s.circle().is_none())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bundled trajectories beyond the paper are the six of docs/trajectories.md,
    /// each with a baseline without the compensator and the bundled scheme.
    #[test]
    fn six_trajectories_each_with_a_baseline() {
        let all = super::super::scenarios::all_scenarios().unwrap();
        let t = trajectory_scenarios(all);
        let names: Vec<&str> = t.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "square",
                "point-to-point",
                "waypoints",
                "gcode",
                "chirp",
                "step"
            ]
        );
        for s in &t {
            let v = variants(s);
            assert_eq!(v.len(), 2, "{}", s.name);
            assert!(v[0].1.controller.compensator.is_none());
            assert_eq!(v[1].1, s.cfg);
            assert_ne!(v[0].0, v[1].0);
        }
    }
}
