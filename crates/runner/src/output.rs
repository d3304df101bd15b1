//! Output files: the output folder, `summary.json` and the SVG plots of a run.

use std::path::Path;

use crate::config::Config;
use crate::record::{Layout, Series as Recorded};
use crate::summary::Summary;
use servolab_control::observer::MotorOutput;
use servolab_control::scheme::{CompensatorSpec, ObserverSpec};
use servolab_plot::{
    Dash, LineStyle, PlotSpec, RefLine, Series, line_plot, path_error_plot, path_magnification,
};
use servolab_reference::CircleToolPath;

/// What a gain plot needs to know of the adaptive observer: which of the
/// `[p, i, d]` gains it uses, their units, and the projection box.
#[derive(Debug, Clone, PartialEq)]
pub struct GainAxes {
    /// `[p, i, d]` entries in use (from the gain structure `gamma_type`).
    pub active: [bool; 3],
    /// SI unit of `Gamma_p`, `Gamma_i`, `Gamma_d` (they follow the error vector
    /// `E`: see `docs/algorithm.md`).
    pub units: [&'static str; 3],
    /// Lower projection bound per axis, active entries only, in order.
    pub gamma_min: Vec<Vec<f64>>,
    /// Upper projection bound per axis, active entries only, in order.
    pub gamma_max: Vec<Vec<f64>>,
}

impl GainAxes {
    /// From an observer's spec. `motor` picks the motor's error vector (its
    /// `output`, default velocity); the arm's is always `[e, int e, e']` on a
    /// joint angle.
    pub fn of(spec: &ObserverSpec, motor: bool) -> Self {
        let velocity =
            motor && spec.output.unwrap_or(MotorOutput::Velocity) == MotorOutput::Velocity;
        let units = if velocity {
            // E = [w - w_n, theta - theta_n, (w - w_n)']
            ["N m s/rad", "N m/rad", "N m s^2/rad"]
        } else {
            // E = [e, int e, e'] with e in rad
            ["N m/rad", "N m/(rad s)", "N m s/rad"]
        };
        Self {
            active: spec.law.gamma_type.active(),
            units,
            gamma_min: spec.gamma_min.clone(),
            gamma_max: spec.gamma_max.clone(),
        }
    }

    /// From a config whose compensator is the adaptive observer.
    pub fn of_config(cfg: &Config) -> Option<Self> {
        match cfg.controller.compensator.as_ref()? {
            CompensatorSpec::Observer(o) => Some(Self::of(
                o,
                matches!(cfg.rig, crate::config::RigSection::Motor { .. }),
            )),
            _ => None,
        }
    }

    /// The y-axis label: the unit of every gain drawn, e.g.
    /// `"gain: Γp (N m s/rad), Γi (N m/rad)"`.
    pub fn y_label(&self) -> String {
        let parts: Vec<String> = ["p", "i", "d"]
            .iter()
            .zip(self.units)
            .zip(self.active)
            .filter(|(_, a)| *a)
            .map(|((k, u), _)| format!("\u{393}{k} ({u})"))
            .collect();
        format!("gain: {}", parts.join(", "))
    }

    /// Projection bounds `[min, max]` of gain `kind` (0 = p, 1 = i, 2 = d) on
    /// `axis`, if that gain is active and the bounds are given.
    pub fn bounds(&self, axis: usize, kind: usize) -> Option<[f64; 2]> {
        if !self.active.get(kind).copied().unwrap_or(false) {
            return None;
        }
        // Index among the active entries.
        let k = self.active[..kind].iter().filter(|a| **a).count();
        let lo = *self.gamma_min.get(axis)?.get(k)?;
        let hi = *self.gamma_max.get(axis)?.get(k)?;
        Some([lo, hi])
    }
}

/// Style of gain series `i` (solid, one colour each) and of its bounds (the
/// same colour, dashed).
pub fn gain_style(i: usize) -> (LineStyle, LineStyle) {
    let s = LineStyle::indexed(i).with_dash(Dash::Solid);
    (s, s.with_dash(Dash::Dashed))
}

/// Legend labels of the projection bounds of the gain series `labels`
/// (`"Γp1 ∈ [10, 60]"`), paired with the bounds, for [`gain_ref_lines`].
pub fn gain_bound_labels(labels: &[String], bounds: &[Option<[f64; 2]>]) -> Vec<String> {
    labels
        .iter()
        .zip(bounds)
        .map(|(l, b)| match b {
            Some([lo, hi]) => format!("{l} \u{2208} [{lo}, {hi}]"),
            None => String::new(),
        })
        .collect()
}

/// Dashed reference lines at the projection bounds of each gain series, in
/// the series' colour ([`gain_style`]); the lower bound carries the legend
/// label (from [`gain_bound_labels`]).
pub fn gain_ref_lines<'a>(
    bound_labels: &'a [String],
    bounds: &[Option<[f64; 2]>],
) -> Vec<RefLine<'a>> {
    let mut out = Vec::new();
    for (i, (label, b)) in bound_labels.iter().zip(bounds).enumerate() {
        if let Some([lo, hi]) = b {
            let (_, dashed) = gain_style(i);
            out.push(RefLine {
                label,
                y: *lo,
                style: dashed,
            });
            out.push(RefLine {
                label: "",
                y: *hi,
                style: dashed,
            });
        }
    }
    out
}

/// Create the folder if needed and prove it is writable, before anything runs.
pub fn prepare_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create it: {e}"))?;
    let probe = dir.join(".servolab-write-test");
    std::fs::write(&probe, b"ok").map_err(|e| format!("not writable: {e}"))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Write `summary.json` (pretty, stable key order).
pub fn write_summary(dir: &Path, s: &Summary) -> std::io::Result<()> {
    let mut text = serde_json::to_string_pretty(s).map_err(std::io::Error::other)?;
    text.push('\n');
    std::fs::write(dir.join("summary.json"), text)
}

fn spec<'a>(title: &'a str, x_label: &'a str, y_label: &'a str) -> PlotSpec<'a> {
    PlotSpec {
        title,
        x_label,
        y_label,
        ..PlotSpec::default()
    }
}

fn plot_err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// One plot of `(label, y)` series against time into `dir/name`; records `name`.
#[allow(clippy::too_many_arguments)]
fn time_plot(
    dir: &Path,
    files: &mut Vec<String>,
    name: &str,
    title: &str,
    y_label: &str,
    t_s: &[f64],
    ys: &[(&str, &[f64])],
    extra: PlotSpec,
) -> Result<(), String> {
    let series: Vec<Series> = ys
        .iter()
        .map(|&(label, y)| Series { label, x: t_s, y })
        .collect();
    line_plot(
        &dir.join(name),
        &PlotSpec {
            title,
            x_label: "time (s)",
            y_label,
            ..extra
        },
        &series,
    )
    .map_err(plot_err)?;
    files.push(name.to_string());
    Ok(())
}

/// A per-run figure title: what it shows, then the scenario's name.
fn titled(what: &str, scenario: &str) -> String {
    if scenario.is_empty() {
        what.to_string()
    } else {
        format!("{what} \u{2014} {scenario}")
    }
}

/// Write the plots of a run; returns the file names written. Titles name the
/// scenario (`cfg.scenario.name`); with `with_gains` the gain plot draws the
/// observer's projection bounds from `cfg` and names the gains' units.
pub fn write_plots(
    dir: &Path,
    layout: Layout,
    s: &Recorded,
    circle: Option<&CircleToolPath>,
    with_gains: bool,
    cfg: &Config,
) -> Result<Vec<String>, String> {
    let mut files = Vec::new();
    let t = s.get("time_s");
    let scenario = cfg.scenario.name.as_str();
    let d = PlotSpec::default();
    match layout {
        Layout::Motor => {
            time_plot(
                dir,
                &mut files,
                "velocity.svg",
                &titled("Motor velocity", scenario),
                "velocity (rad/s)",
                t,
                &[
                    ("reference", s.get("vel_ref_rad_s")),
                    ("true", s.get("vel_true_rad_s")),
                    ("encoder estimate", s.get("vel_meas_rad_s")),
                ],
                d,
            )?;
            time_plot(
                dir,
                &mut files,
                "velocity_error.svg",
                &titled("Velocity error (true)", scenario),
                "error (rad/s)",
                t,
                &[("w_ref - w", s.get("vel_err_true_rad_s"))],
                d,
            )?;
            time_plot(
                dir,
                &mut files,
                "compensation.svg",
                &titled("Disturbance and compensation", scenario),
                "torque (N m)",
                t,
                &[
                    ("disturbance d(t)", s.get("disturbance_true_nm")),
                    ("compensation c", s.get("comp_nm")),
                ],
                d,
            )?;
        }
        Layout::Circle => {
            if let Some(c) = circle {
                let series = [Series {
                    label: "actual (true state)",
                    x: s.get("x_true_m"),
                    y: s.get("y_true_m"),
                }];
                let k = path_magnification(c.centre_m, c.radius_m, &series);
                let title = titled("Tool path", scenario);
                path_error_plot(
                    &dir.join("path.svg"),
                    &PlotSpec {
                        equal_aspect: true,
                        ..spec(&title, "x (m)", "y (m)")
                    },
                    c.centre_m,
                    c.radius_m,
                    &series,
                    k,
                )
                .map_err(plot_err)?;
                files.push("path.svg".to_string());
            }
            time_plot(
                dir,
                &mut files,
                "contour_error.svg",
                &titled("Contour error", scenario),
                "contour error (um)",
                t,
                &[
                    ("from encoders", s.get("contour_err_meas_um")),
                    ("true", s.get("contour_err_true_um")),
                ],
                d,
            )?;
        }
    }
    if with_gains {
        let (axes, columns): (usize, &[&str]) = match layout {
            Layout::Motor => (1, &["gamma_p", "gamma_i", "gamma_d"]),
            Layout::Circle => (
                2,
                &[
                    "gamma_p1", "gamma_i1", "gamma_d1", "gamma_p2", "gamma_i2", "gamma_d2",
                ],
            ),
        };
        let info = GainAxes::of_config(cfg);
        let mut labels = Vec::new();
        let mut ys: Vec<&[f64]> = Vec::new();
        let mut bounds = Vec::new();
        for (i, col) in columns.iter().enumerate() {
            let (axis, kind) = (i / 3, i % 3);
            // Inactive gains (e.g. Γd of a PI structure) are left out.
            if info.as_ref().is_some_and(|g| !g.active[kind]) {
                continue;
            }
            let joint = if axes > 1 {
                format!("{}", axis + 1)
            } else {
                String::new()
            };
            labels.push(format!("\u{393}{}{joint}", ["p", "i", "d"][kind]));
            ys.push(s.get(col));
            bounds.push(info.as_ref().and_then(|g| g.bounds(axis, kind)));
        }
        let bound_labels = gain_bound_labels(&labels, &bounds);
        let ref_lines = gain_ref_lines(&bound_labels, &bounds);
        let styles: Vec<LineStyle> = (0..labels.len()).map(|i| gain_style(i).0).collect();
        let y_label = info
            .as_ref()
            .map(GainAxes::y_label)
            .unwrap_or_else(|| "gain (SI, see docs/algorithm.md)".into());
        let named: Vec<(&str, &[f64])> = labels.iter().map(String::as_str).zip(ys).collect();
        time_plot(
            dir,
            &mut files,
            "gains.svg",
            &titled("Adaptive observer gains", scenario),
            &y_label,
            t,
            &named,
            PlotSpec {
                styles: &styles,
                ref_lines: &ref_lines,
                ..d
            },
        )?;
    }
    Ok(files)
}
