//! Output files: the output folder, `summary.json` and the SVG plots of a run.

use std::path::Path;

use crate::plot::{PlotSpec, Series, line_plot, path_error_plot};
use crate::record::{Layout, Series as Recorded};
use crate::servo_loop::ReferenceSource;
use crate::summary::Summary;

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

/// Write the plots of a run; returns the file names written.
pub fn write_plots(
    dir: &Path,
    layout: Layout,
    s: &Recorded,
    reference: &ReferenceSource,
    with_gains: bool,
) -> Result<Vec<String>, String> {
    let mut files = Vec::new();
    match layout {
        Layout::Motor => {
            line_plot(
                &dir.join("velocity.svg"),
                &spec("Motor velocity", "time (s)", "velocity (rad/s)"),
                &[
                    Series {
                        label: "reference",
                        x: &s.t_s,
                        y: &s.a,
                    },
                    Series {
                        label: "true",
                        x: &s.t_s,
                        y: &s.b,
                    },
                    Series {
                        label: "encoder estimate",
                        x: &s.t_s,
                        y: &s.c,
                    },
                ],
            )
            .map_err(plot_err)?;
            files.push("velocity.svg".to_string());
            line_plot(
                &dir.join("velocity_error.svg"),
                &spec("Velocity error (true)", "time (s)", "error (rad/s)"),
                &[Series {
                    label: "w_ref - w",
                    x: &s.t_s,
                    y: &s.f,
                }],
            )
            .map_err(plot_err)?;
            files.push("velocity_error.svg".to_string());
            line_plot(
                &dir.join("compensation.svg"),
                &spec("Disturbance and compensation", "time (s)", "torque (N m)"),
                &[
                    Series {
                        label: "disturbance d(t)",
                        x: &s.t_s,
                        y: &s.d,
                    },
                    Series {
                        label: "compensation c",
                        x: &s.t_s,
                        y: &s.e,
                    },
                ],
            )
            .map_err(plot_err)?;
            files.push("compensation.svg".to_string());
        }
        Layout::Circle => {
            if let ReferenceSource::Circle(c) = reference {
                let k = 100.0;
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
                        x: &s.c,
                        y: &s.d,
                    }],
                    k,
                )
                .map_err(plot_err)?;
                files.push("path.svg".to_string());
            }
            line_plot(
                &dir.join("contour_error.svg"),
                &spec("Contour error", "time (s)", "contour error (um)"),
                &[
                    Series {
                        label: "from encoders",
                        x: &s.t_s,
                        y: &s.e,
                    },
                    Series {
                        label: "true",
                        x: &s.t_s,
                        y: &s.f,
                    },
                ],
            )
            .map_err(plot_err)?;
            files.push("contour_error.svg".to_string());
        }
    }
    if with_gains {
        let names = [
            "Gamma_p1", "Gamma_i1", "Gamma_d1", "Gamma_p2", "Gamma_i2", "Gamma_d2",
        ];
        let n = match layout {
            Layout::Motor => 3,
            Layout::Circle => 6,
        };
        let series: Vec<Series> = (0..n)
            .map(|i| Series {
                label: names[i],
                x: &s.t_s,
                y: &s.gains[i],
            })
            .collect();
        line_plot(
            &dir.join("gains.svg"),
            &spec("Adaptive observer gains", "time (s)", "gain"),
            &series,
        )
        .map_err(plot_err)?;
        files.push("gains.svg".to_string());
    }
    Ok(files)
}
