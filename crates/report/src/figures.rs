//! The report figures, drawn from the series the runs recorded.

use servolab_plot::{self as plot, PlotSpec, Series};

use super::jobs::Done;
use super::json::SweepPoint;
use super::scenarios::{Scenario, motor_cases, sine_hz};
use super::studies::ENCODER_STUDY_HZ;
use super::{Ctx, MOTOR_SCHEMES, ReproduceError};

/// Report figures, by role (file names relative to DIR).
#[derive(Default)]
pub(super) struct Figures {
    /// (disturbance Hz, velocity figure, velocity-error detail figure)
    pub(super) motor_velocity: Vec<(f64, String, String)>,
    pub(super) motor_gains: Option<String>,
    pub(super) circle_path: Option<String>,
    pub(super) circle_path_compensated: Option<String>,
    pub(super) circle_contour: Option<String>,
    pub(super) circle_contour_compensated: Option<String>,
    pub(super) circle_gains: Option<String>,
    pub(super) sweep: Option<String>,
    pub(super) encoder_velocity: Option<String>,
    /// Magnifications of the two path figures.
    pub(super) path_k: [f64; 2],
}

pub(super) fn pretty_scheme(s: &str) -> String {
    match s {
        "pi" => "PI".into(),
        "pi+dob" => "PI + DOB".into(),
        "pi+eso" => "PI + ESO".into(),
        "pi+proposed" => "PI + proposed".into(),
        "pi+friction" => "PI + friction".into(),
        "pi+friction+proposed" => "PI + friction + proposed".into(),
        "pi+friction+eso" => "PI + friction + ESO".into(),
        other => other.to_string(),
    }
}

pub(super) fn hz_tag(f: f64) -> String {
    if (f - f.round()).abs() < 1e-9 {
        format!("{}", f.round() as i64)
    } else {
        format!("{f:.2}").replace('.', "p")
    }
}

pub(super) fn plot_err(e: plot::PlotError) -> ReproduceError {
    ReproduceError::Output {
        path: String::new(),
        problem: e.to_string(),
    }
}

pub(super) fn spec<'a>(title: &'a str, x: &'a str, y: &'a str) -> PlotSpec<'a> {
    PlotSpec {
        title,
        x_label: x,
        y_label: y,
        width_px: 900,
        height_px: 500,
        ..PlotSpec::default()
    }
}

/// Indices of `t` with `t >= from`.
pub(super) fn tail_from(t: &[f64], from: f64) -> usize {
    t.iter().position(|x| *x >= from).unwrap_or(t.len())
}

pub(super) fn write_figures(c: &Ctx) -> Result<Figures, ReproduceError> {
    let mut figs = Figures::default();
    let dir = c.dir;

    // Motor, one figure per disturbance case (Fig. 3 style) and a detail of the error.
    for hz in motor_cases(c.scenarios) {
        let runs: Vec<(String, &Done)> = c
            .scenarios
            .iter()
            .zip(c.outs)
            .filter(|(s, _)| {
                s.motor()
                    .and_then(|m| sine_hz(m.disturbance))
                    .is_some_and(|f| (f - hz).abs() < 1e-9)
            })
            .map(|(s, d)| (pretty_scheme(&s.scheme()), d))
            .collect();
        if runs.is_empty() {
            continue;
        }
        let vel = format!("motor_velocity_{}hz.svg", hz_tag(hz));
        let title = format!("Motor velocity (true), disturbance at {hz} Hz");
        let series: Vec<Series> = runs
            .iter()
            .map(|(l, d)| Series {
                label: l,
                x: &d.columns[0],
                y: &d.columns[1],
            })
            .collect();
        plot::line_plot(
            &dir.join(&vel),
            &spec(&title, "time (s)", "velocity (rad/s)"),
            &series,
        )
        .map_err(plot_err)?;
        // Detail: the last 0.2 s of every run, velocity error from the true state.
        let t_end = runs
            .iter()
            .filter_map(|(_, d)| d.columns[0].last().copied())
            .fold(0.0, f64::max);
        let from = (t_end - 0.2).max(0.0);
        let err = format!("motor_velocity_error_{}hz.svg", hz_tag(hz));
        let title_e =
            format!("Velocity error w_ref - w (true), last 0.2 s, disturbance at {hz} Hz");
        let series: Vec<Series> = runs
            .iter()
            .map(|(l, d)| {
                let k = tail_from(&d.columns[0], from);
                Series {
                    label: l,
                    x: &d.columns[0][k..],
                    y: &d.columns[2][k..],
                }
            })
            .collect();
        plot::line_plot(
            &dir.join(&err),
            &spec(&title_e, "time (s)", "velocity error (rad/s)"),
            &series,
        )
        .map_err(plot_err)?;
        figs.motor_velocity.push((hz, vel, err));
    }

    // Motor adaptive gains.
    let labels: Vec<(String, String, &Done)> = c
        .scenarios
        .iter()
        .zip(c.outs)
        .filter(|(s, _)| s.motor().is_some_and(|m| m.scheme == "pi+proposed"))
        .map(|(s, d)| {
            let hz = s
                .motor()
                .and_then(|m| sine_hz(m.disturbance))
                .unwrap_or(f64::NAN);
            (format!("Γp ({hz} Hz)"), format!("Γi ({hz} Hz)"), d)
        })
        .collect();
    if !labels.is_empty() {
        let mut series = Vec::new();
        for (lp, li, d) in &labels {
            series.push(Series {
                label: lp,
                x: &d.columns[0],
                y: &d.columns[3],
            });
            series.push(Series {
                label: li,
                x: &d.columns[0],
                y: &d.columns[4],
            });
        }
        let f = "motor_gains.svg".to_string();
        plot::line_plot(
            &dir.join(&f),
            &spec(
                "Adaptive gains of the proposed observer, motor",
                "time (s)",
                "gain",
            ),
            &series,
        )
        .map_err(plot_err)?;
        figs.motor_gains = Some(f);
    }

    // Circle.
    let circle: Vec<(&Scenario, &Done)> = c
        .scenarios
        .iter()
        .zip(c.outs)
        .filter(|(s, _)| s.circle().is_some())
        .collect();
    if let Some((first, _)) = circle.first()
        && let Some(ci) = first.circle()
    {
        let (centre, r) = (ci.path.centre_m, ci.path.radius_m);
        let labels: Vec<String> = circle
            .iter()
            .map(|(s, _)| pretty_scheme(&s.scheme()))
            .collect();
        let max_dev = |sel: &dyn Fn(&Scenario) -> bool| {
            circle
                .iter()
                .filter(|(s, _)| sel(s))
                .flat_map(|(_, d)| d.columns[1].iter().zip(&d.columns[2]))
                .map(|(x, y)| ((x - centre[0]).hypot(y - centre[1]) - r).abs())
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max)
        };
        let all = |_: &Scenario| true;
        let comp = |s: &Scenario| s.circle().is_some_and(|c| c.uses_friction_comp());
        for (k_slot, sel, name, title) in [
            (
                0usize,
                &all as &dyn Fn(&Scenario) -> bool,
                "circle_path.svg",
                "Tool path, all schemes (true state)",
            ),
            (
                1,
                &comp,
                "circle_path_compensated.svg",
                "Tool path, schemes with friction compensation (true state)",
            ),
        ] {
            let dev = max_dev(sel);
            // Draw the largest deviation at about 30 % of the radius.
            let k = nice_floor(0.3 * r / dev.max(1e-12)).max(1.0);
            figs.path_k[k_slot] = k;
            let series: Vec<Series> = circle
                .iter()
                .zip(&labels)
                .filter(|((s, _), _)| sel(s))
                .map(|((_, d), l)| Series {
                    label: l,
                    x: &d.columns[1],
                    y: &d.columns[2],
                })
                .collect();
            let t = title.to_string();
            plot::path_error_plot(
                &dir.join(name),
                &PlotSpec {
                    equal_aspect: true,
                    width_px: 800,
                    height_px: 800,
                    ..spec(&t, "x (m)", "y (m)")
                },
                centre,
                r,
                &series,
                k,
            )
            .map_err(plot_err)?;
            if k_slot == 0 {
                figs.circle_path = Some(name.into());
            } else {
                figs.circle_path_compensated = Some(name.into());
            }
        }
        for (sel, name, title) in [
            (
                &all as &dyn Fn(&Scenario) -> bool,
                "circle_contour_error.svg",
                "Contour error (encoders), all schemes",
            ),
            (
                &comp,
                "circle_contour_error_compensated.svg",
                "Contour error (encoders), schemes with friction compensation",
            ),
        ] {
            let series: Vec<Series> = circle
                .iter()
                .zip(&labels)
                .filter(|((s, _), _)| sel(s))
                .map(|((_, d), l)| Series {
                    label: l,
                    x: &d.columns[0],
                    y: &d.columns[3],
                })
                .collect();
            plot::line_plot(
                &dir.join(name),
                &spec(title, "time (s)", "contour error (um)"),
                &series,
            )
            .map_err(plot_err)?;
            if name == "circle_contour_error.svg" {
                figs.circle_contour = Some(name.into());
            } else {
                figs.circle_contour_compensated = Some(name.into());
            }
        }
        if let Some((_, d)) = circle.iter().find(|(s, _)| {
            s.circle()
                .is_some_and(|c| c.scheme == "pi+friction+proposed")
        }) {
            let names = ["Γp1", "Γi1", "Γd1", "Γp2", "Γi2", "Γd2"];
            let series: Vec<Series> = names
                .iter()
                .enumerate()
                .map(|(i, l)| Series {
                    label: l,
                    x: &d.columns[0],
                    y: &d.columns[5 + i],
                })
                .collect();
            let f = "circle_gains.svg".to_string();
            plot::line_plot(
                &dir.join(&f),
                &spec(
                    "Adaptive gains of the proposed observer, circle (joint 1, joint 2)",
                    "time (s)",
                    "gain",
                ),
                &series,
            )
            .map_err(plot_err)?;
            figs.circle_gains = Some(f);
        }
    }

    // Sweep, in dB re 1 rad/s so the four schemes (three decades apart) share an axis.
    let mut xs: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for scheme in MOTOR_SCHEMES {
        let pts: Vec<&SweepPoint> = c.sweep.iter().filter(|p| p.scheme == scheme).collect();
        if pts.is_empty() {
            continue;
        }
        xs.push((
            pretty_scheme(scheme),
            pts.iter().map(|p| p.disturbance_hz).collect(),
            pts.iter()
                .map(|p| {
                    if p.status == "completed" {
                        20.0 * p.rms_true_rad_s.log10()
                    } else {
                        f64::NAN
                    }
                })
                .collect(),
        ));
    }
    if !xs.is_empty() {
        let series: Vec<Series> = xs
            .iter()
            .map(|(l, x, y)| Series { label: l, x, y })
            .collect();
        let f = "sweep.svg".to_string();
        plot::line_plot(
            &dir.join(&f),
            &PlotSpec {
                log_x: true,
                ..spec(
                    "Velocity-error RMS vs disturbance frequency (true state)",
                    "disturbance frequency (Hz)",
                    "RMS velocity error (dB re 1 rad/s)",
                )
            },
            &series,
        )
        .map_err(plot_err)?;
        figs.sweep = Some(f);
    }

    // Encoder study: the proposed scheme's true velocity at each resolution.
    // Coarsest first, so the finer (smaller) errors are drawn on top of it.
    let mut enc: Vec<(u32, String, &Done)> = c
        .encoder
        .iter()
        .zip(c.enc_outs)
        .filter(|(p, _)| p.scheme == "pi+proposed")
        .map(|(p, d)| {
            let status = if p.status == "completed" {
                String::new()
            } else {
                format!(" ({})", p.status)
            };
            (
                p.counts_per_rev,
                format!("{} counts/rev{status}", p.counts_per_rev),
                d,
            )
        })
        .collect();
    enc.sort_by_key(|(cpr, _, _)| *cpr);
    if !enc.is_empty() {
        let series: Vec<Series> = enc
            .iter()
            .map(|(_, l, d)| {
                let t_end = d.columns[0].last().copied().unwrap_or(0.0);
                let k = tail_from(&d.columns[0], t_end - 0.05);
                Series {
                    label: l,
                    x: &d.columns[0][k..],
                    y: &d.columns[2][k..],
                }
            })
            .collect();
        let f = "encoder_velocity_error.svg".to_string();
        let t = format!(
            "PI + proposed, velocity error (true) vs encoder resolution, last 0.05 s, {ENCODER_STUDY_HZ} Hz case"
        );
        plot::line_plot(
            &dir.join(&f),
            &spec(&t, "time (s)", "velocity error (rad/s)"),
            &series,
        )
        .map_err(plot_err)?;
        figs.encoder_velocity = Some(f);
    }
    Ok(figs)
}

/// The largest of 1, 2, 5 x 10^k not above `x` (for a readable magnification).
pub fn nice_floor(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let e = 10f64.powf(x.log10().floor());
    let m = x / e;
    let base = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    base * e
}
