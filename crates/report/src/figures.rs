//! The report figures, drawn from the series the runs recorded.

use servolab::output::{GainAxes, gain_bound_labels, gain_ref_lines, gain_style};
use servolab_plot::{self as plot, Dash, LineStyle, PlotSpec, RefLine, Series};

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
    /// Magnifications of the radial error in the two path figures, each by the
    /// one rule of every path figure ([`plot::path_magnification`]) over the
    /// schemes it shows.
    pub(super) path_k: [f64; 2],
}

/// Every scheme the report draws, in the order of the style table: scheme `i`
/// is drawn in [`LineStyle::indexed`]`(i)` (its own colour and dash) in every
/// figure, whichever other schemes share the figure.
pub const SCHEME_STYLE_ORDER: [&str; 7] = [
    "pi",
    "pi+dob",
    "pi+eso",
    "pi+proposed",
    "pi+friction",
    "pi+friction+proposed",
    "pi+friction+eso",
];

/// The fixed style of a scheme (the scheme → style table); a scheme outside
/// [`SCHEME_STYLE_ORDER`] gets the next style after it.
pub fn scheme_style(scheme: &str) -> LineStyle {
    let i = SCHEME_STYLE_ORDER
        .iter()
        .position(|s| *s == scheme)
        .unwrap_or(SCHEME_STYLE_ORDER.len());
    LineStyle::indexed(i)
}

/// The scheme → style table in words, for the report: `"PI: blue, solid; ..."`.
pub(super) fn style_table_text() -> String {
    const COLOURS: [&str; 10] = [
        "blue", "orange", "green", "red", "purple", "brown", "pink", "grey", "olive", "cyan",
    ];
    let dash = |d: Dash| match d {
        Dash::Solid => "solid",
        Dash::Dashed => "dashed",
        Dash::Dotted => "dotted",
        Dash::DashDot => "dash-dot",
        Dash::LongDash => "long dash",
        Dash::DashDotDot => "dash-dot-dot",
        Dash::ShortDash => "short dash",
        Dash::LongDashShort => "long-short dash",
    };
    SCHEME_STYLE_ORDER
        .iter()
        .enumerate()
        .map(|(i, s)| {
            format!(
                "{}: {}, {}",
                pretty_scheme(s),
                COLOURS[i % COLOURS.len()],
                dash(scheme_style(s).dash)
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Indices of `rms` from the largest to the smallest (non-finite first: nothing
/// says such a run is good; ties in their given order): the draw order, so the
/// best scheme is on top.
pub fn largest_rms_first(rms: &[f64]) -> Vec<usize> {
    let key = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
    let mut idx: Vec<usize> = (0..rms.len()).collect();
    idx.sort_by(|&a, &b| key(rms[b]).total_cmp(&key(rms[a])));
    idx
}

fn rms_velocity(d: &Done) -> f64 {
    d.summary
        .metrics
        .velocity_error_true_rad_s
        .as_ref()
        .map_or(f64::NAN, |m| m.rms)
}

fn rms_contour(d: &Done) -> f64 {
    d.summary
        .metrics
        .contour_error_um
        .as_ref()
        .map_or(f64::NAN, |m| m.rms)
}

/// `series` and their scheme styles reordered largest RMS first.
fn by_rms<'a>(series: Vec<(Series<'a>, &str, f64)>) -> (Vec<Series<'a>>, Vec<LineStyle>) {
    let rms: Vec<f64> = series.iter().map(|s| s.2).collect();
    largest_rms_first(&rms)
        .into_iter()
        .map(|i| (series[i].0, scheme_style(series[i].1)))
        .unzip()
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
        let runs: Vec<(String, String, &Done)> = c
            .scenarios
            .iter()
            .zip(c.outs)
            .filter(|(s, _)| {
                s.motor()
                    .and_then(|m| sine_hz(m.disturbance))
                    .is_some_and(|f| (f - hz).abs() < 1e-9)
            })
            .map(|(s, d)| (pretty_scheme(&s.scheme()), s.scheme(), d))
            .collect();
        if runs.is_empty() {
            continue;
        }
        let vel = format!("motor_velocity_{}hz.svg", hz_tag(hz));
        let title = format!("Motor velocity (true), disturbance at {hz} Hz");
        let (series, styles) = by_rms(
            runs.iter()
                .map(|(l, k, d)| {
                    (
                        Series {
                            label: l,
                            x: &d.columns[0],
                            y: &d.columns[1],
                        },
                        k.as_str(),
                        rms_velocity(d),
                    )
                })
                .collect(),
        );
        plot::line_plot(
            &dir.join(&vel),
            &PlotSpec {
                styles: &styles,
                ..spec(&title, "time (s)", "velocity (rad/s)")
            },
            &series,
        )
        .map_err(plot_err)?;
        // Detail: the last 0.2 s of every run, velocity error from the true state.
        let t_end = runs
            .iter()
            .filter_map(|(_, _, d)| d.columns[0].last().copied())
            .fold(0.0, f64::max);
        let from = (t_end - 0.2).max(0.0);
        let err = format!("motor_velocity_error_{}hz.svg", hz_tag(hz));
        let title_e =
            format!("Velocity error w_ref - w (true), last 0.2 s, disturbance at {hz} Hz");
        let (series, styles) = by_rms(
            runs.iter()
                .map(|(l, scheme, d)| {
                    let k = tail_from(&d.columns[0], from);
                    (
                        Series {
                            label: l,
                            x: &d.columns[0][k..],
                            y: &d.columns[2][k..],
                        },
                        scheme.as_str(),
                        rms_velocity(d),
                    )
                })
                .collect(),
        );
        plot::line_plot(
            &dir.join(&err),
            &PlotSpec {
                styles: &styles,
                ..spec(&title_e, "time (s)", "velocity error (rad/s)")
            },
            &series,
        )
        .map_err(plot_err)?;
        figs.motor_velocity.push((hz, vel, err));
    }

    // Motor adaptive gains: Γp and Γi of every disturbance case, the projection
    // box of the (shared) observer config as dashed lines.
    let labels: Vec<(String, String, &Done, GainAxes)> = c
        .scenarios
        .iter()
        .zip(c.outs)
        .filter_map(|(s, d)| {
            let m = s.motor()?;
            if m.scheme != "pi+proposed" {
                return None;
            }
            let axes = GainAxes::of(m.observer?, true);
            let hz = sine_hz(m.disturbance).unwrap_or(f64::NAN);
            Some((format!("Γp ({hz} Hz)"), format!("Γi ({hz} Hz)"), d, axes))
        })
        .collect();
    if let Some((_, _, _, axes)) = labels.first() {
        let mut series = Vec::new();
        for (lp, li, d, _) in &labels {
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
        // Γp solid, Γi dash-dot, one colour per disturbance case.
        let styles: Vec<LineStyle> = (0..series.len())
            .map(|i| {
                let base = LineStyle::indexed(i / 2);
                base.with_dash(if i % 2 == 0 {
                    Dash::Solid
                } else {
                    Dash::DashDot
                })
            })
            .collect();
        // The bounds, in grey: the same box for every case.
        let grey = LineStyle {
            rgb: [90, 90, 90],
            dash: Dash::Dashed,
        };
        let bound_text: Vec<String> = [(0, "Γp"), (1, "Γi")]
            .iter()
            .filter_map(|&(k, n)| {
                axes.bounds(0, k)
                    .map(|[lo, hi]| format!("{n} \u{2208} [{lo}, {hi}] (projection bounds)"))
            })
            .collect();
        let mut ref_lines = Vec::new();
        for (k, (text, dash)) in bound_text
            .iter()
            .zip([Dash::Dashed, Dash::Dotted])
            .enumerate()
        {
            if let Some([lo, hi]) = axes.bounds(0, k) {
                let style = grey.with_dash(dash);
                ref_lines.push(RefLine {
                    label: text,
                    y: lo,
                    style,
                });
                ref_lines.push(RefLine {
                    label: "",
                    y: hi,
                    style,
                });
            }
        }
        let y_label = axes.y_label();
        let f = "motor_gains.svg".to_string();
        plot::line_plot(
            &dir.join(&f),
            &PlotSpec {
                styles: &styles,
                ref_lines: &ref_lines,
                ..spec(
                    "Adaptive gains of the proposed observer, motor",
                    "time (s)",
                    &y_label,
                )
            },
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
        let schemes: Vec<String> = circle.iter().map(|(s, _)| s.scheme()).collect();
        let all = |_: &Scenario| true;
        let comp = |s: &Scenario| s.circle().is_some_and(|c| c.uses_friction_comp());
        // The selected schemes' series of two read-back columns (x, y), with their styles,
        // drawn largest contour RMS first.
        let selected = |sel: &dyn Fn(&Scenario) -> bool, xi: usize, yi: usize| {
            by_rms(
                circle
                    .iter()
                    .zip(&labels)
                    .zip(&schemes)
                    .filter(|(((s, _), _), _)| sel(s))
                    .map(|(((_, d), l), k)| {
                        (
                            Series {
                                label: l,
                                x: &d.columns[xi],
                                y: &d.columns[yi],
                            },
                            k.as_str(),
                            rms_contour(d),
                        )
                    })
                    .collect(),
            )
        };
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
            let (series, styles) = selected(sel, 1, 2);
            // The one rule of every path figure (extent = the diameter).
            let k =
                plot::path_magnification(plot::max_radial_deviation_m(centre, r, &series), 2.0 * r);
            figs.path_k[k_slot] = k;
            let t = title.to_string();
            plot::path_error_plot(
                &dir.join(name),
                &PlotSpec {
                    equal_aspect: true,
                    width_px: 800,
                    height_px: 800,
                    styles: &styles,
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
            let (series, styles) = selected(sel, 0, 3);
            plot::line_plot(
                &dir.join(name),
                &PlotSpec {
                    styles: &styles,
                    ..spec(title, "time (s)", "contour error (\u{b5}m)")
                },
                &series,
            )
            .map_err(plot_err)?;
            if name == "circle_contour_error.svg" {
                figs.circle_contour = Some(name.into());
            } else {
                figs.circle_contour_compensated = Some(name.into());
            }
        }
        if let Some((s, d)) = circle.iter().find(|(s, _)| {
            s.circle()
                .is_some_and(|c| c.scheme == "pi+friction+proposed")
        }) {
            let axes = s
                .circle()
                .and_then(|c| c.observer)
                .map(|o| GainAxes::of(o, false));
            let names: Vec<String> = ["Γp1", "Γi1", "Γd1", "Γp2", "Γi2", "Γd2"]
                .iter()
                .map(|n| n.to_string())
                .collect();
            let bounds: Vec<Option<[f64; 2]>> = (0..names.len())
                .map(|i| axes.as_ref().and_then(|a| a.bounds(i / 3, i % 3)))
                .collect();
            let bound_labels = gain_bound_labels(&names, &bounds);
            let ref_lines = gain_ref_lines(&bound_labels, &bounds);
            let styles: Vec<LineStyle> = (0..names.len()).map(|i| gain_style(i).0).collect();
            let series: Vec<Series> = names
                .iter()
                .enumerate()
                .map(|(i, l)| Series {
                    label: l,
                    x: &d.columns[0],
                    y: &d.columns[5 + i],
                })
                .collect();
            let y_label = axes
                .as_ref()
                .map_or_else(|| "gain (SI)".to_string(), GainAxes::y_label);
            let f = "circle_gains.svg".to_string();
            plot::line_plot(
                &dir.join(&f),
                &PlotSpec {
                    styles: &styles,
                    ref_lines: &ref_lines,
                    ..spec(
                        "Adaptive gains of the proposed observer, circle (joint 1, joint 2)",
                        "time (s)",
                        &y_label,
                    )
                },
                &series,
            )
            .map_err(plot_err)?;
            figs.circle_gains = Some(f);
        }
    }

    // Sweep, in dB re 1 rad/s so the four schemes (three decades apart) share an axis.
    let mut xs: Vec<(String, &str, Vec<f64>, Vec<f64>)> = Vec::new();
    for scheme in MOTOR_SCHEMES {
        let pts: Vec<&SweepPoint> = c.sweep.iter().filter(|p| p.scheme == scheme).collect();
        if pts.is_empty() {
            continue;
        }
        xs.push((
            pretty_scheme(scheme),
            scheme,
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
        // Largest mean level first, so the best scheme is drawn on top.
        let (series, styles) = by_rms(
            xs.iter()
                .map(|(l, k, x, y)| {
                    let fin: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
                    let mean = fin.iter().sum::<f64>() / fin.len() as f64;
                    (Series { label: l, x, y }, *k, mean)
                })
                .collect(),
        );
        let f = "sweep.svg".to_string();
        plot::line_plot(
            &dir.join(&f),
            &PlotSpec {
                log_x: true,
                styles: &styles,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `(stroke colour, stroke-dasharray)` of each data `<polyline>` (those
    /// with a round join: the series, not plotters' grid), in document order.
    fn drawn(svg: &str) -> Vec<(String, Option<String>)> {
        let attr = |t: &str, a: &str| {
            t.split(&format!(" {a}=\""))
                .nth(1)
                .map(|v| v[..v.find('"').unwrap()].to_owned())
        };
        svg.split("<polyline")
            .skip(1)
            .map(|c| &c[..c.find("/>").unwrap()])
            .filter(|t| t.contains("stroke-linejoin=\"round\""))
            .map(|t| (attr(t, "stroke").unwrap(), attr(t, "stroke-dasharray")))
            .collect()
    }

    /// The scheme → style table gives every scheme of the report its own colour
    /// and its own dash pattern (PI solid).
    #[test]
    fn every_scheme_has_its_own_colour_and_dash() {
        let styles: Vec<LineStyle> = SCHEME_STYLE_ORDER.iter().map(|s| scheme_style(s)).collect();
        for (i, a) in styles.iter().enumerate() {
            for b in &styles[i + 1..] {
                assert_ne!(a.rgb, b.rgb);
                assert_ne!(a.dash, b.dash);
            }
        }
        assert_eq!(scheme_style("pi").dash, Dash::Solid);
        for s in crate::MOTOR_SCHEMES.iter().chain(&crate::CIRCLE_SCHEMES) {
            assert!(SCHEME_STYLE_ORDER.contains(s), "{s} has no fixed style");
        }
    }

    /// Two figures as the report draws them (the all-schemes contour figure and
    /// its compensated twin, which leaves schemes out and so shifts the others'
    /// positions): each scheme is drawn in the same colour and dash in both,
    /// the dash patterns within a figure differ, and the series are drawn
    /// largest RMS first, so the best scheme (and PI + DOB under an equal-RMS
    /// ESO) is not hidden.
    #[test]
    fn a_scheme_looks_the_same_in_every_figure_and_best_is_on_top() {
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<Vec<f64>> = (0..4).map(|k| vec![k as f64; t.len()]).collect();
        let all = [
            ("pi", 9.0),
            ("pi+friction", 4.0),
            ("pi+friction+proposed", 1.0),
            ("pi+friction+eso", 2.0),
        ];
        let figure = |keep: &dyn Fn(&str) -> bool| {
            let entries: Vec<(Series, &str, f64)> = all
                .iter()
                .zip(&y)
                .filter(|((s, _), _)| keep(s))
                .map(|(&(s, rms), y)| (Series { label: s, x: &t, y }, s, rms))
                .collect();
            let (series, styles) = by_rms(entries);
            plot::render_svg(
                &PlotSpec {
                    styles: &styles,
                    ..spec("contour", "time (s)", "contour error (µm)")
                },
                &series,
            )
            .unwrap()
        };
        let one = drawn(&figure(&|_| true));
        let two = drawn(&figure(&|s| s.starts_with("pi+friction")));
        let want = |s: &str| {
            let st = scheme_style(s);
            (st.svg_colour(), st.dash.svg_dasharray())
        };
        // Draw order: largest RMS first.
        let order_one = [
            "pi",
            "pi+friction",
            "pi+friction+eso",
            "pi+friction+proposed",
        ];
        assert_eq!(one, order_one.map(want).to_vec());
        let order_two = ["pi+friction", "pi+friction+eso", "pi+friction+proposed"];
        assert_eq!(two, order_two.map(want).to_vec());
        let mut dashes: Vec<_> = one.iter().map(|d| d.1.clone()).collect();
        dashes.sort();
        dashes.dedup();
        assert_eq!(dashes.len(), one.len(), "one dash pattern per scheme");
    }

    /// Ties and missing RMS: equal values keep their order, NaN goes first
    /// (drawn beneath, since nothing says it is good).
    #[test]
    fn draw_order_is_largest_rms_first() {
        assert_eq!(largest_rms_first(&[1.0, 3.0, 2.0]), vec![1, 2, 0]);
        assert_eq!(largest_rms_first(&[2.0, 2.0, 5.0]), vec![2, 0, 1]);
        assert_eq!(largest_rms_first(&[1.0, f64::NAN]), vec![1, 0]);
    }
}
