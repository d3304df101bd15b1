//! Output files: the output folder, `summary.json` and the SVG plots of a run.

use std::path::Path;

use crate::record::{Layout, Series as Recorded};
use crate::summary::Summary;
use servolab_plot::{PlotSpec, Series, line_plot, path_error_plot};
use servolab_reference::CircleToolPath;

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
    circle: Option<&CircleToolPath>,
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
        Layout::Circle => {
            if let Some(c) = circle {
                path_error_plot(
                    &dir.join("path.svg"),
                    &PlotSpec {
                        equal_aspect: true,
                        ..spec("Tool path (radial error x100)", "x (m)", "y (m)")
                    },
                    c.centre_m,
                    c.radius_m,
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
            Layout::Circle => &[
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
