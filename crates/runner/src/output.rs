//! Output files: the output folder, `summary.json` and the SVG plots of a run.

use std::path::Path;

use crate::config::Config;
use crate::record::{Layout, Series as Recorded};
use crate::summary::Summary;
use servolab_control::observer::MotorOutput;
use servolab_control::scheme::{CompensatorSpec, ObserverSpec};
use servolab_loop::reference::ToolPath;
use servolab_plot::{Dash, LineStyle, PlotSpec, RefLine, Series, line_plot, path_error_plot};

/// The commanded path a run's `path.svg` draws.
#[derive(Debug, Clone, Copy)]
pub enum PathPlot<'a> {
    /// The paper's circle: drawn exactly, the radial error magnified by
    /// [`path_magnification`] with the diameter as the extent.
    Circle {
        /// Centre, m.
        centre_m: [f64; 2],
        /// Radius, m.
        radius_m: f64,
    },
    /// Any other tool path: the commanded tool point as recorded, and the actual path
    /// with its contour error magnified ([`magnify_contour_error`]).
    Path(&'a dyn ToolPath),
    /// No tool path (the motor).
    None,
}

/// The tool points `(x[i], y[i])` with their contour error magnified `k` times, for a
/// drawing: each point is moved to `n + k (p - n)`, where `n` is its nearest point on
/// the commanded path (located from the segment active at the sample,
/// `segment[i]`), so the drawn distance to the path is `k` times the contour error
/// while the path keeps its true size. Non-finite points stay gaps. Also returns the
/// largest contour error found, m. Non-realtime.
pub fn magnify_contour_error(
    path: &dyn ToolPath,
    x: &[f64],
    y: &[f64],
    segment: &[f64],
    k: f64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let n = x.len().min(y.len());
    let (mut mx, mut my) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut max_m = 0.0f64;
    for i in 0..n {
        let p = [x[i], y[i]];
        let hint = segment.get(i).copied().unwrap_or(0.0);
        let hint = if hint.is_finite() && hint >= 0.0 {
            hint as u32
        } else {
            0
        };
        let loc = path.locate(p, hint);
        let q = path.point_m(loc.along_m);
        if !(p[0].is_finite() && p[1].is_finite() && q[0].is_finite() && q[1].is_finite()) {
            mx.push(f64::NAN);
            my.push(f64::NAN);
            continue;
        }
        max_m = max_m.max(loc.contour_m);
        mx.push(q[0] + k * (p[0] - q[0]));
        my.push(q[1] + k * (p[1] - q[1]));
    }
    (mx, my, max_m)
}

/// A magnification for a path drawing: the 1-2-5 value at or below the one that draws
/// the largest error `max_error_m` as 5 % of the path's extent `extent_m`, at least 1
/// (the one convention of every path figure: [`servolab_plot::path_magnification`]).
pub fn path_magnification(max_error_m: f64, extent_m: f64) -> f64 {
    servolab_plot::path_magnification(max_error_m, extent_m)
}

/// The larger side of the bounding box of the finite points, m.
pub fn extent_m(x: &[f64], y: &[f64]) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (&a, &b) in x.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            lo = [lo[0].min(a), lo[1].min(b)];
            hi = [hi[0].max(a), hi[1].max(b)];
        }
    }
    (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.0)
}

/// A recorded tool path to draw: `(label, x_m, y_m, segment)` columns.
pub type ActualPath<'a> = (&'a str, &'a [f64], &'a [f64], &'a [f64]);

/// Write `path.svg` for a tool path that is not the circle: the commanded path and the
/// actual one (`label`, true state) with its contour error magnified.
pub fn write_path_plot(
    file: &Path,
    title: &str,
    path: &dyn ToolPath,
    commanded: (&[f64], &[f64]),
    actual: &[ActualPath<'_>],
    k: f64,
) -> Result<(), String> {
    let mut owned = Vec::with_capacity(actual.len());
    for (label, x, y, seg) in actual {
        let (mx, my, max_m) = magnify_contour_error(path, x, y, seg, k);
        owned.push((
            format!(
                "{label} (contour error \u{d7}{}, max {:.1} um)",
                fmt_k(k),
                1e6 * max_m
            ),
            mx,
            my,
        ));
    }
    let mut series = vec![Series {
        label: "commanded",
        x: commanded.0,
        y: commanded.1,
    }];
    for (label, mx, my) in &owned {
        series.push(Series {
            label,
            x: mx,
            y: my,
        });
    }
    line_plot(
        file,
        &PlotSpec {
            equal_aspect: true,
            x_label: &format!("x (m), contour error \u{d7}{}", fmt_k(k)),
            y_label: &format!("y (m), contour error \u{d7}{}", fmt_k(k)),
            ..spec(title, "", "")
        },
        &series,
    )
    .map_err(plot_err)
}

fn fmt_k(k: f64) -> String {
    if k >= 1.0 && k.fract() == 0.0 {
        format!("{k:.0}")
    } else {
        format!("{k}")
    }
}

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
            // An unresolved `"auto"` gives no upper bounds (none are drawn).
            gamma_max: spec.gamma_max.values().to_vec(),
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
    path_plot: PathPlot<'_>,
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
        Layout::Arm => {
            match path_plot {
                PathPlot::Circle { centre_m, radius_m } => {
                    let series = [Series {
                        label: "actual (true state)",
                        x: s.get("x_true_m"),
                        y: s.get("y_true_m"),
                    }];
                    // The one convention: the path's extent is the diameter.
                    let dev = servolab_plot::max_radial_deviation_m(centre_m, radius_m, &series);
                    let k = path_magnification(dev, 2.0 * radius_m);
                    let title = titled("Tool path", scenario);
                    path_error_plot(
                        &dir.join("path.svg"),
                        &PlotSpec {
                            equal_aspect: true,
                            ..spec(&title, "x (m)", "y (m)")
                        },
                        centre_m,
                        radius_m,
                        &series,
                        k,
                    )
                    .map_err(plot_err)?;
                    files.push("path.svg".to_string());
                }
                PathPlot::Path(path) => {
                    let (x, y, seg) = (s.get("x_true_m"), s.get("y_true_m"), s.get("segment"));
                    let (_, _, max_m) = magnify_contour_error(path, x, y, seg, 1.0);
                    let (xr, yr) = (s.get("x_ref_m"), s.get("y_ref_m"));
                    let k = path_magnification(max_m, extent_m(xr, yr));
                    write_path_plot(
                        &dir.join("path.svg"),
                        &titled("Tool path", scenario),
                        path,
                        (xr, yr),
                        &[("actual (true state)", x, y, seg)],
                        k,
                    )?;
                    files.push("path.svg".to_string());
                }
                PathPlot::None => {}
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
            Layout::Arm => (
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

#[cfg(test)]
mod tests {
    use super::*;
    use servolab_plant::{ArmParams, Elbow};
    use servolab_reference::{ReferenceContext, ReferenceRig, ReferenceSpec};

    /// A straight line from (0.2, 0) to (0.3, 0) m as a commanded tool path.
    fn line_path() -> std::sync::Arc<dyn ToolPath> {
        let spec: ReferenceSpec = toml::from_str(
            "[path]\nstart_m = [0.2, 0.0]\nvelocity_m_s = 0.05\nacceleration_m_s2 = 0.5\n\
             segments = [{ line = { to_m = [0.3, 0.0] } }]\n",
        )
        .unwrap();
        let ctx = ReferenceContext {
            rig: ReferenceRig::Arm {
                arm: ArmParams::paper(),
                elbow: Elbow::Down,
            },
            period_s: 1e-3,
            base_dir: Default::default(),
            files: Vec::new(),
        };
        spec.build(&ctx).unwrap().tool_path().unwrap()
    }

    /// Magnifying moves each point k times its contour error away from its nearest
    /// path point, along the same direction: on a line, (x, e) becomes (x, k e); the
    /// largest error is returned unmagnified; a non-finite point stays a gap.
    #[test]
    fn magnified_distance_is_k_times_the_contour_error() {
        let path = line_path();
        let x = [0.21, 0.25, 0.29, f64::NAN];
        let y = [1e-5, -2e-5, 0.0, 0.0];
        let seg = [0.0; 4];
        let (mx, my, max_m) = magnify_contour_error(path.as_ref(), &x, &y, &seg, 100.0);
        for i in 0..3 {
            assert!((mx[i] - x[i]).abs() < 1e-12, "{i}: {}", mx[i]);
            assert!((my[i] - 100.0 * y[i]).abs() < 1e-12, "{i}: {}", my[i]);
        }
        assert!(mx[3].is_nan() && my[3].is_nan());
        assert!((max_m - 2e-5).abs() < 1e-15, "{max_m}");
    }

    /// The magnification is the 1-2-5 value at or below the one that draws the largest
    /// error as 5 % of the extent, and 1 when the error is already that large or zero.
    #[test]
    fn magnification_is_a_1_2_5_value_drawing_the_error_within_5_percent() {
        assert_eq!(path_magnification(1e-5, 0.1), 500.0);
        assert_eq!(path_magnification(3e-5, 0.1), 100.0);
        assert_eq!(path_magnification(2e-5, 0.1), 200.0);
        assert_eq!(path_magnification(0.01, 0.1), 1.0);
        assert_eq!(path_magnification(0.0, 0.1), 1.0);
        for e in [1.7e-6, 4.2e-5, 9.9e-4] {
            let k = path_magnification(e, 0.1);
            assert!(k * e <= 0.05 * 0.1 * (1.0 + 1e-12), "{e}: {k}");
            assert!(k * e > 0.05 * 0.1 / 2.5, "{e}: {k}");
        }
        let ext = extent_m(&[0.2, 0.3, f64::NAN], &[0.0, 0.05, 1.0]);
        assert!((ext - 0.1).abs() < 1e-15, "{ext}");
    }
}
