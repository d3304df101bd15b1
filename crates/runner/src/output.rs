//! Output files: the output folder, `summary.json` and the SVG plots of a run.

use std::path::Path;

use crate::record::{Layout, Series as Recorded};
use crate::summary::Summary;
use servolab_loop::reference::ToolPath;
use servolab_plot::{PlotSpec, Series, line_plot, path_error_plot};

/// The commanded path a run's `path.svg` draws.
#[derive(Debug, Clone, Copy)]
pub enum PathPlot<'a> {
    /// The paper's circle: drawn exactly, the radial error magnified x100 (as every
    /// servolab release has drawn it).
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
/// the largest error `max_error_m` as 5 % of the path's extent `extent_m`, at least 1.
pub fn path_magnification(max_error_m: f64, extent_m: f64) -> f64 {
    let k = 0.05 * extent_m / max_error_m;
    if !(k.is_finite() && k > 1.0) {
        return 1.0;
    }
    let p = 10f64.powf(k.log10().floor());
    let m = k / p;
    let f = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    f * p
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
            ..spec(title, "x (m)", "y (m)")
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
fn time_plot(
    dir: &Path,
    files: &mut Vec<String>,
    name: &str,
    title: &str,
    y_label: &str,
    t_s: &[f64],
    ys: &[(&str, &[f64])],
) -> Result<(), String> {
    let series: Vec<Series> = ys
        .iter()
        .map(|&(label, y)| Series { label, x: t_s, y })
        .collect();
    line_plot(&dir.join(name), &spec(title, "time (s)", y_label), &series).map_err(plot_err)?;
    files.push(name.to_string());
    Ok(())
}

/// Write the plots of a run; returns the file names written.
pub fn write_plots(
    dir: &Path,
    layout: Layout,
    s: &Recorded,
    path_plot: PathPlot<'_>,
    with_gains: bool,
) -> Result<Vec<String>, String> {
    let mut files = Vec::new();
    let t = s.get("time_s");
    match layout {
        Layout::Motor => {
            time_plot(
                dir,
                &mut files,
                "velocity.svg",
                "Motor velocity",
                "velocity (rad/s)",
                t,
                &[
                    ("reference", s.get("vel_ref_rad_s")),
                    ("true", s.get("vel_true_rad_s")),
                    ("encoder estimate", s.get("vel_meas_rad_s")),
                ],
            )?;
            time_plot(
                dir,
                &mut files,
                "velocity_error.svg",
                "Velocity error (true)",
                "error (rad/s)",
                t,
                &[("w_ref - w", s.get("vel_err_true_rad_s"))],
            )?;
            time_plot(
                dir,
                &mut files,
                "compensation.svg",
                "Disturbance and compensation",
                "torque (N m)",
                t,
                &[
                    ("disturbance d(t)", s.get("disturbance_true_nm")),
                    ("compensation c", s.get("comp_nm")),
                ],
            )?;
        }
        Layout::Arm => {
            match path_plot {
                PathPlot::Circle { centre_m, radius_m } => {
                    path_error_plot(
                        &dir.join("path.svg"),
                        &PlotSpec {
                            equal_aspect: true,
                            ..spec("Tool path (radial error x100)", "x (m)", "y (m)")
                        },
                        centre_m,
                        radius_m,
                        &[Series {
                            label: "actual (true state)",
                            x: s.get("x_true_m"),
                            y: s.get("y_true_m"),
                        }],
                        100.0,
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
                        &format!("Tool path (contour error x{})", fmt_k(k)),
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
                "Contour error",
                "contour error (um)",
                t,
                &[
                    ("from encoders", s.get("contour_err_meas_um")),
                    ("true", s.get("contour_err_true_um")),
                ],
            )?;
        }
    }
    if with_gains {
        let labels = [
            "Gamma_p1", "Gamma_i1", "Gamma_d1", "Gamma_p2", "Gamma_i2", "Gamma_d2",
        ];
        let columns: &[&str] = match layout {
            Layout::Motor => &["gamma_p", "gamma_i", "gamma_d"],
            Layout::Arm => &[
                "gamma_p1", "gamma_i1", "gamma_d1", "gamma_p2", "gamma_i2", "gamma_d2",
            ],
        };
        let ys: Vec<(&str, &[f64])> = labels
            .iter()
            .zip(columns)
            .map(|(label, c)| (*label, s.get(c)))
            .collect();
        time_plot(
            dir,
            &mut files,
            "gains.svg",
            "Adaptive observer gains",
            "gain",
            t,
            &ys,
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
