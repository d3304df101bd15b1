//! Properties of the SVG plots in `servolab_plot`: well-formed output that
//! names what it shows, robustness to bad data, min/max-preserving decimation,
//! determinism and the equal-aspect / magnified-radial-error geometry.

use servolab_plot::{
    Dash, LineStyle, MAX_DRAWN_POINTS, PlotError, PlotSpec, RefLine, Series, decimate_min_max,
    line_plot, max_radial_deviation_m, path_error_plot, path_magnification, render_path_error_svg,
    render_svg,
};

/// Colour of the first series (Tableau blue), as the SVG backend writes it.
const FIRST: &str = "#1F77B4";
/// Colour of the second series.
const SECOND: &str = "#FF7F0E";
/// Colour of the desired circle in a path error plot.
const DESIRED: &str = "#282828";

fn spec<'a>(title: &'a str) -> PlotSpec<'a> {
    PlotSpec {
        title,
        x_label: "time (s)",
        y_label: "error (rad)",
        ..PlotSpec::default()
    }
}

/// Checks that every element is closed, in order (a cheap XML well-formedness
/// check sufficient for the flat SVG plotters writes).
fn assert_balanced(svg: &str) {
    let mut stack: Vec<String> = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').expect("unterminated tag");
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().expect("closing tag without opening");
            assert_eq!(open, name.trim(), "mismatched closing tag");
        } else if !tag.ends_with('/') {
            let name = tag.split_whitespace().next().unwrap().to_owned();
            stack.push(name);
        }
    }
    assert!(stack.is_empty(), "unclosed elements: {stack:?}");
}

/// Point lists of every `<polyline>` stroked in `colour`.
fn polylines(svg: &str, colour: &str) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for chunk in svg.split("<polyline").skip(1) {
        let tag = &chunk[..chunk.find("/>").unwrap()];
        if !tag.contains(&format!("stroke=\"{colour}\"")) {
            continue;
        }
        let pts = tag.split("points=\"").nth(1).unwrap();
        let pts = &pts[..pts.find('"').unwrap()];
        out.push(
            pts.split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect(),
        );
    }
    out
}

/// Trimmed contents of every `<text>` element.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .map(|c| {
            let body = &c[c.find('>').unwrap() + 1..c.find("</text>").unwrap()];
            body.trim().to_owned()
        })
        .collect()
}

/// Pixel extents (width, height) of all polylines in `colour`.
fn extent_px(svg: &str, colour: &str) -> (f64, f64) {
    let pts: Vec<(f64, f64)> = polylines(svg, colour).into_iter().flatten().collect();
    assert!(!pts.is_empty(), "no polyline in {colour}");
    let fold = |f: fn(&(f64, f64)) -> f64| {
        pts.iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (x0, x1) = fold(|p| p.0);
    let (y0, y1) = fold(|p| p.1);
    (x1 - x0, y1 - y0)
}

fn ramp(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 * dt).collect()
}

fn circle(n: usize, c: [f64; 2], r: f64) -> (Vec<f64>, Vec<f64>) {
    (0..n)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / n as f64;
            (c[0] + r * th.cos(), c[1] + r * th.sin())
        })
        .unzip()
}

/// The output is a balanced SVG document that carries the title, the axis
/// labels and every legend label, with one distinct colour per series.
#[test]
fn svg_is_well_formed_and_names_title_axes_and_legend() {
    let t = ramp(500, 1e-3);
    let a: Vec<f64> = t.iter().map(|t| (30.0 * t).sin()).collect();
    let b: Vec<f64> = t.iter().map(|t| (30.0 * t).cos()).collect();
    let svg = render_svg(
        &spec("Tracking error"),
        &[
            Series {
                label: "with DOB",
                x: &t,
                y: &a,
            },
            Series {
                label: "without DOB",
                x: &t,
                y: &b,
            },
        ],
    )
    .unwrap();
    // Displayed at the requested size; drawn on a 2x canvas (the viewBox).
    assert!(
        svg.starts_with(r#"<svg width="800" height="500" viewBox="0 0 1600 1000""#),
        "{}",
        &svg[..80]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_balanced(&svg);
    let texts = texts(&svg);
    for text in [
        "Tracking error",
        "time (s)",
        "error (rad)",
        "with DOB",
        "without DOB",
    ] {
        assert!(
            texts.iter().any(|t| t == text),
            "missing {text} in {texts:?}"
        );
    }
    assert!(!polylines(&svg, FIRST).is_empty());
    assert!(!polylines(&svg, SECOND).is_empty());
}

/// Legend text is XML-escaped, so a label with `<` or `&` cannot break the file.
#[test]
fn labels_are_escaped() {
    let x = [0.0, 1.0];
    let svg = render_svg(
        &spec("a < b & c"),
        &[Series {
            label: "<e>",
            x: &x,
            y: &x,
        }],
    )
    .unwrap();
    assert_balanced(&svg);
    assert!(svg.contains("a &lt; b &amp; c"));
}

/// NaN and infinite samples are skipped without panicking and break the line:
/// one polyline before the gap, one after.
#[test]
fn non_finite_points_are_skipped_and_break_the_line() {
    let x = ramp(10, 1.0);
    let mut y: Vec<f64> = x.iter().map(|v| v * v).collect();
    y[4] = f64::NAN;
    y[5] = f64::INFINITY;
    let mut x2 = x.clone();
    x2[7] = f64::NEG_INFINITY;
    let svg = render_svg(
        &spec("gaps"),
        &[
            Series {
                label: "y gaps",
                x: &x,
                y: &y,
            },
            Series {
                label: "x gap",
                x: &x2,
                y: &x,
            },
        ],
    )
    .unwrap();
    assert_balanced(&svg);
    let first = polylines(&svg, FIRST);
    assert_eq!(first.len(), 2, "expected a break at the NaN/inf run");
    assert_eq!(first[0].len() + first[1].len(), 8);
    assert_eq!(polylines(&svg, SECOND).len(), 2);
}

/// Series that are entirely non-finite, empty, or absent still give a plot.
#[test]
fn empty_and_all_nan_series_render() {
    let nan = [f64::NAN; 5];
    let none: [f64; 0] = [];
    for series in [
        vec![],
        vec![Series {
            label: "empty",
            x: &none,
            y: &none,
        }],
        vec![Series {
            label: "all nan",
            x: &nan,
            y: &nan,
        }],
    ] {
        let svg = render_svg(&spec("nothing"), &series).unwrap();
        assert!(svg.starts_with("<svg"));
        assert_balanced(&svg);
        assert!(polylines(&svg, FIRST).is_empty());
    }
    let log = PlotSpec {
        log_x: true,
        ..spec("log, nothing")
    };
    render_svg(
        &log,
        &[Series {
            label: "empty",
            x: &none,
            y: &none,
        }],
    )
    .unwrap();
}

/// A constant series (zero y range) gets a padded axis: the line is drawn
/// flat in the middle, and the tick labels straddle the value.
#[test]
fn constant_series_is_padded_not_degenerate() {
    let x = ramp(100, 0.01);
    for c in [0.0, 3.5, -2e-7] {
        let y = vec![c; x.len()];
        let svg = render_svg(
            &spec("constant"),
            &[Series {
                label: "c",
                x: &x,
                y: &y,
            }],
        )
        .unwrap();
        assert_balanced(&svg);
        let lines = polylines(&svg, FIRST);
        assert_eq!(lines.len(), 1);
        let (w, h) = extent_px(&svg, FIRST);
        assert!(w > 300.0 && h == 0.0, "w {w} h {h}");
    }
    // Single point, both axes degenerate: drawn as a dot, no panic.
    let svg = render_svg(
        &spec("one"),
        &[Series {
            label: "p",
            x: &[1.0],
            y: &[2.0],
        }],
    )
    .unwrap();
    assert!(svg.contains("<circle"));
}

/// Values whose span overflows f64 are reported as an error, not a panic.
#[test]
fn overflowing_range_is_an_error() {
    let x = [0.0, 1.0];
    let y = [-1e308, 1e308];
    let err = render_svg(
        &spec("huge"),
        &[Series {
            label: "y",
            x: &x,
            y: &y,
        }],
    )
    .unwrap_err();
    assert!(
        matches!(err, PlotError::RangeTooWide { axis: "y", .. }),
        "{err}"
    );
}

/// Extreme but finite ranges never hang or panic: a log axis over 300
/// decades renders, one whose ratio overflows (or has a subnormal end) is refused, and an equal-aspect
/// range that would overflow when widened is refused.
#[test]
fn extreme_ranges_are_handled() {
    let y = [0.0, 1.0];
    let log = PlotSpec {
        log_x: true,
        ..spec("log")
    };
    render_svg(
        &log,
        &[Series {
            label: "wide",
            x: &[1e-150, 1e150],
            y: &y,
        }],
    )
    .unwrap();
    for x in [[1e-300, 1e300], [1e-320, 1.0]] {
        let err = render_svg(
            &log,
            &[Series {
                label: "x",
                x: &x,
                y: &y,
            }],
        )
        .unwrap_err();
        assert!(
            matches!(err, PlotError::RangeTooWide { axis: "x", .. }),
            "{err}"
        );
    }
    let eq = PlotSpec {
        equal_aspect: true,
        ..spec("eq")
    };
    let res = render_svg(
        &eq,
        &[Series {
            label: "x",
            x: &[0.0, 1.0],
            y: &[-1.5e308, 1.5e308],
        }],
    );
    assert!(res.is_err());
    let big = render_svg(
        &spec("big"),
        &[Series {
            label: "x",
            x: &y,
            y: &[1e300, 3e300],
        }],
    )
    .unwrap();
    assert!(
        texts(&big).iter().any(|t| t.contains("\u{d7}1e300")),
        "{:?}",
        texts(&big)
    );
}

/// On 100 000 samples with a one-sample spike up and one down, the decimated
/// polyline has at most MAX_DRAWN_POINTS points and still contains both
/// extremes exactly (at their own x), and the rendered SVG stays small.
#[test]
fn decimation_keeps_spikes_and_bounds_point_count() {
    let n = 100_000;
    let t = ramp(n, 1e-4);
    let mut y: Vec<f64> = t.iter().map(|t| 1e-6 * (50.0 * t).sin()).collect();
    y[31_337] = 4e-5;
    y[77_777] = -3e-5;
    let segs = decimate_min_max(&t, &y, MAX_DRAWN_POINTS);
    assert_eq!(segs.len(), 1);
    let pts = &segs[0];
    assert!(pts.len() <= MAX_DRAWN_POINTS, "{} points", pts.len());
    assert!(pts.len() > MAX_DRAWN_POINTS / 2, "{} points", pts.len());
    assert!(pts.contains(&(t[31_337], 4e-5)));
    assert!(pts.contains(&(t[77_777], -3e-5)));
    assert_eq!(pts.first(), Some(&(t[0], y[0])));
    assert_eq!(pts.last(), Some(&(t[n - 1], y[n - 1])));
    assert!(pts.windows(2).all(|w| w[0].0 < w[1].0), "order lost");

    let svg = render_svg(
        &spec("spike"),
        &[Series {
            label: "e",
            x: &t,
            y: &y,
        }],
    )
    .unwrap();
    let lines = polylines(&svg, FIRST);
    let drawn: usize = lines.iter().map(Vec::len).sum();
    // At most four vertices (first, min, max, last) per pixel column.
    assert!(drawn <= 4 * 800, "{drawn} vertices");
    // The spike reaches (nearly) the top of the plotting area: its pixel y is
    // the smallest of all, 5 % padding above it.
    let (_, h) = extent_px(&svg, FIRST);
    assert!(h > 300.0, "spike flattened: extent {h} px");
    assert!(svg.len() < 200_000, "{} bytes", svg.len());
}

/// For a non-monotone x (an x-y path), decimation also keeps the x extremes.
#[test]
fn decimation_of_path_keeps_x_and_y_extremes() {
    let (mut x, mut y) = circle(50_000, [0.0, 0.0], 1.0);
    x[12_345] = 1.5;
    y[40_000] = -1.7;
    let pts: Vec<(f64, f64)> = decimate_min_max(&x, &y, 2000).concat();
    assert!(pts.len() <= 2000);
    assert!(pts.iter().any(|p| p.0 == 1.5));
    assert!(pts.iter().any(|p| p.1 == -1.7));
    let xmin = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    assert_eq!(xmin, x.iter().copied().fold(f64::INFINITY, f64::min));
}

/// Decimation breaks the line at gaps even when they fall inside a bucket.
#[test]
fn decimation_respects_gaps() {
    let t = ramp(10_000, 1.0);
    let mut y = t.clone();
    for v in &mut y[5_000..5_003] {
        *v = f64::NAN;
    }
    let segs = decimate_min_max(&t, &y, 100);
    assert_eq!(segs.len(), 2);
    assert!(segs[0].iter().all(|p| p.0 < 5_000.0));
    assert!(segs[1].iter().all(|p| p.0 > 5_002.0));
}

/// Same input, byte-identical output (no timestamps or unordered state).
#[test]
fn output_is_deterministic() {
    let t = ramp(3000, 1e-3);
    let y: Vec<f64> = t.iter().map(|t| (7.0 * t).sin() * 1e-4).collect();
    let s = [Series {
        label: "e",
        x: &t,
        y: &y,
    }];
    let a = render_svg(&spec("det"), &s).unwrap();
    let b = render_svg(&spec("det"), &s).unwrap();
    assert_eq!(a, b);
    let (cx, cy) = circle(3000, [0.0, 0.0], 0.025);
    let p = [Series {
        label: "tool",
        x: &cx,
        y: &cy,
    }];
    let a = render_path_error_svg(&PlotSpec::default(), [0.0, 0.0], 0.025, &p, 100.0).unwrap();
    let b = render_path_error_svg(&PlotSpec::default(), [0.0, 0.0], 0.025, &p, 100.0).unwrap();
    assert_eq!(a, b);
}

/// With equal_aspect a circle is drawn as wide as it is tall (within pixel
/// rounding) on a 4:2.5 canvas; without it, it is stretched.
#[test]
fn equal_aspect_draws_a_round_circle() {
    let (x, y) = circle(2000, [0.01, -0.02], 0.025);
    let s = [Series {
        label: "path",
        x: &x,
        y: &y,
    }];
    let base = PlotSpec {
        x_label: "x (m)",
        y_label: "y (m)",
        ..PlotSpec::default()
    };
    let eq = render_svg(
        &PlotSpec {
            equal_aspect: true,
            ..base
        },
        &s,
    )
    .unwrap();
    let (w, h) = extent_px(&eq, FIRST);
    assert!((w - h).abs() <= 2.0, "equal aspect: {w} x {h} px");
    assert!(w > 250.0, "circle too small: {w} px");
    let free = render_svg(&base, &s).unwrap();
    let (w, h) = extent_px(&free, FIRST);
    assert!(
        (w - h).abs() > 50.0,
        "free aspect should stretch: {w} x {h} px"
    );
    // Also on a tall canvas, where x is the constraining axis.
    let tall = PlotSpec {
        equal_aspect: true,
        width_px: 400,
        height_px: 900,
        ..base
    };
    let (w, h) = extent_px(&render_svg(&tall, &s).unwrap(), FIRST);
    assert!((w - h).abs() <= 2.0, "tall: {w} x {h} px");
}

/// A path 10 um outside a 25 mm circle is drawn, at magnification 1000, on a
/// circle of 25 + 10 mm: r_plot = R + k (r - R). The desired circle keeps its
/// true size, and the legend names the magnification and the max error.
#[test]
fn path_error_plot_magnifies_radial_deviation() {
    let (r_m, dev_m, k) = (0.025, 10e-6, 1000.0);
    let (x, y) = circle(4000, [0.1, 0.2], r_m + dev_m);
    let s = [Series {
        label: "actual",
        x: &x,
        y: &y,
    }];
    let svg = render_path_error_svg(&PlotSpec::default(), [0.1, 0.2], r_m, &s, k).unwrap();
    assert_balanced(&svg);
    assert!(svg.contains("radial error \u{d7}1000"), "label");
    assert!(svg.contains("10 \u{b5}m"), "max error in legend");
    let (dw, dh) = extent_px(&svg, DESIRED);
    let (aw, ah) = extent_px(&svg, FIRST);
    assert!((dw - dh).abs() <= 2.0 && (aw - ah).abs() <= 2.0);
    let expected = (r_m + k * dev_m) / r_m;
    assert!(
        (aw / dw - expected).abs() < 0.02,
        "ratio {} vs {expected}",
        aw / dw
    );
}

/// log_x skips non-positive x and labels decades.
#[test]
fn log_x_skips_non_positive_and_labels_decades() {
    let f: Vec<f64> = (-2..=200).map(|i| i as f64 * 5.0).collect();
    let g: Vec<f64> = f
        .iter()
        .map(|f| -20.0 * (1.0 + f / 100.0).log10())
        .collect();
    let sp = PlotSpec {
        log_x: true,
        x_label: "frequency (Hz)",
        y_label: "gain (dB)",
        ..spec("Bode")
    };
    let svg = render_svg(
        &sp,
        &[Series {
            label: "|G|",
            x: &f,
            y: &g,
        }],
    )
    .unwrap();
    assert_balanced(&svg);
    let pts: usize = polylines(&svg, FIRST).iter().map(Vec::len).sum();
    assert_eq!(pts, 200, "x <= 0 must be skipped");
    let texts = texts(&svg);
    assert!(
        texts.iter().any(|t| t == "10") && texts.iter().any(|t| t == "100"),
        "{texts:?}"
    );
}

/// Invalid arguments give errors that name the field; file errors name the path.
#[test]
fn errors_name_the_problem_and_path() {
    let x = [0.0, 1.0];
    let err = render_svg(
        &spec("m"),
        &[Series {
            label: "bad",
            x: &x,
            y: &x[..1],
        }],
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .contains("\"bad\" has 2 x values but 1 y values"),
        "{err}"
    );
    let err = render_svg(
        &PlotSpec {
            width_px: 10,
            ..spec("w")
        },
        &[],
    )
    .unwrap_err();
    assert!(err.to_string().contains("width_px"), "{err}");
    let s = [Series {
        label: "p",
        x: &x,
        y: &x,
    }];
    let err = render_path_error_svg(&PlotSpec::default(), [0.0, 0.0], 0.0, &s, 10.0).unwrap_err();
    assert!(err.to_string().contains("radius_m"), "{err}");
    let err =
        render_path_error_svg(&PlotSpec::default(), [0.0, 0.0], 1.0, &s, f64::NAN).unwrap_err();
    assert!(err.to_string().contains("magnification"), "{err}");

    let missing = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("no/such/dir/p.svg");
    let err = line_plot(&missing, &spec("x"), &s).unwrap_err();
    assert!(matches!(err, PlotError::Write { .. }));
    assert!(err.to_string().contains("no/such/dir/p.svg"), "{err}");
    let err = line_plot(
        &missing,
        &PlotSpec {
            height_px: 0,
            ..spec("x")
        },
        &s,
    )
    .unwrap_err();
    assert!(err.to_string().contains("no/such/dir/p.svg") && err.to_string().contains("height_px"));
}

/// line_plot and path_error_plot write exactly what the render functions
/// return. The files (left in the cargo test temp dir) are a visual sample.
#[test]
fn files_match_rendered_strings() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("plot_svg");
    std::fs::create_dir_all(&dir).unwrap();

    let n = 10_000;
    let t = ramp(n, 1e-3);
    let with: Vec<f64> = t
        .iter()
        .map(|t| 2e-6 * (6.0 * t).sin() + if (t % 2.5) < 0.01 { 8e-6 } else { 0.0 })
        .collect();
    let without: Vec<f64> = t.iter().map(|t| 1.5e-5 * (6.0 * t).sin()).collect();
    let s = [
        Series {
            label: "with DOB",
            x: &t,
            y: &with,
        },
        Series {
            label: "without DOB",
            x: &t,
            y: &without,
        },
    ];
    let sp = PlotSpec {
        y_label: "contour error (m)",
        ..spec("Contour error, 5 cm circle")
    };
    let p = dir.join("line.svg");
    line_plot(&p, &sp, &s).unwrap();
    assert_eq!(
        std::fs::read_to_string(&p).unwrap(),
        render_svg(&sp, &s).unwrap()
    );

    let (mut x, mut y) = circle(n, [0.0, 0.0], 0.025);
    for i in 0..n {
        // A 20 um bump at each quadrant reversal.
        let th = std::f64::consts::TAU * i as f64 / n as f64;
        let bump = 20e-6 * (-(((4.0 * th).sin()) / 0.05).powi(2)).exp();
        x[i] *= 1.0 + bump / 0.025;
        y[i] *= 1.0 + bump / 0.025;
    }
    let s = [Series {
        label: "actual",
        x: &x,
        y: &y,
    }];
    let sp = PlotSpec {
        title: "Tool path",
        x_label: "x (m)",
        y_label: "y (m)",
        ..PlotSpec::default()
    };
    let p = dir.join("path.svg");
    path_error_plot(&p, &sp, [0.0, 0.0], 0.025, &s, 500.0).unwrap();
    assert_eq!(
        std::fs::read_to_string(&p).unwrap(),
        render_path_error_svg(&sp, [0.0, 0.0], 0.025, &s, 500.0).unwrap()
    );

    let f: Vec<f64> = (0..400).map(|i| 10f64.powf(i as f64 / 100.0)).collect();
    let g: Vec<f64> = f
        .iter()
        .map(|f| -10.0 * (1.0 + (f / 50.0).powi(2)).log10())
        .collect();
    let g2: Vec<f64> = f
        .iter()
        .map(|f| -10.0 * (1.0 + (f / 200.0).powi(4)).log10())
        .collect();
    let sp = PlotSpec {
        log_x: true,
        title: "Disturbance rejection",
        x_label: "frequency (Hz)",
        y_label: "gain (dB)",
        ..PlotSpec::default()
    };
    line_plot(
        &dir.join("bode.svg"),
        &sp,
        &[
            Series {
                label: "PI",
                x: &f,
                y: &g,
            },
            Series {
                label: "PI + DOB",
                x: &f,
                y: &g2,
            },
        ],
    )
    .unwrap();
}

/// `stroke-dasharray` of every `<polyline>` stroked in `colour` (`None` = solid).
fn dasharrays(svg: &str, colour: &str) -> Vec<Option<String>> {
    svg.split("<polyline")
        .skip(1)
        .map(|c| &c[..c.find("/>").unwrap()])
        .filter(|t| t.contains(&format!("stroke=\"{colour}\"")))
        .map(|t| {
            t.split("stroke-dasharray=\"")
                .nth(1)
                .map(|d| d[..d.find('"').unwrap()].to_owned())
        })
        .collect()
}

/// Default styles: every series of a plot gets its own colour and its own
/// dash pattern, the first one solid, so a curve hidden under another still
/// shows through the gaps of the dashes.
#[test]
fn default_styles_differ_in_colour_and_dash() {
    let t = ramp(200, 1e-3);
    let ys: Vec<Vec<f64>> = (0..8)
        .map(|k| t.iter().map(|v| v * k as f64).collect())
        .collect();
    let labels: Vec<String> = (0..8).map(|k| format!("s{k}")).collect();
    let series: Vec<Series> = ys
        .iter()
        .zip(&labels)
        .map(|(y, l)| Series { label: l, x: &t, y })
        .collect();
    let svg = render_svg(&spec("eight"), &series).unwrap();
    let mut seen_colours = Vec::new();
    let mut seen_dashes = Vec::new();
    for k in 0..8 {
        let st = LineStyle::indexed(k);
        let colour = st.svg_colour();
        let d = dasharrays(&svg, &colour);
        assert_eq!(d.len(), 1, "series {k}: one polyline in {colour}");
        assert_eq!(d[0], st.dash.svg_dasharray(), "series {k}");
        assert!(!seen_colours.contains(&colour), "colour {colour} reused");
        assert!(!seen_dashes.contains(&d[0]), "dash {:?} reused", d[0]);
        seen_colours.push(colour);
        seen_dashes.push(d[0].clone());
    }
    assert_eq!(seen_dashes[0], None, "the first series is solid");
    assert_eq!(seen_colours[0], FIRST);
}

/// A style fixed by the caller is used whatever the series' position, so the
/// same curve looks the same in two figures that list it at different places.
#[test]
fn caller_styles_follow_the_series_not_the_index() {
    let t = ramp(100, 1e-3);
    let a = vec![1.0; 100];
    let b = vec![2.0; 100];
    let sa = LineStyle {
        rgb: [10, 20, 30],
        dash: Dash::DashDot,
    };
    let sb = LineStyle {
        rgb: [200, 100, 0],
        dash: Dash::Solid,
    };
    let one = render_svg(
        &PlotSpec {
            styles: &[sa, sb],
            ..spec("a, b")
        },
        &[
            Series {
                label: "a",
                x: &t,
                y: &a,
            },
            Series {
                label: "b",
                x: &t,
                y: &b,
            },
        ],
    )
    .unwrap();
    let two = render_svg(
        &PlotSpec {
            styles: &[sb, sa],
            ..spec("b, a")
        },
        &[
            Series {
                label: "b",
                x: &t,
                y: &b,
            },
            Series {
                label: "a",
                x: &t,
                y: &a,
            },
        ],
    )
    .unwrap();
    for svg in [&one, &two] {
        assert_eq!(
            dasharrays(svg, "#0A141E"),
            vec![Some("14 5 3 5".to_owned())]
        );
        assert_eq!(dasharrays(svg, "#C86400"), vec![None]);
    }
}

/// Reference lines are drawn as dashed `<line>`s across the plotting area at
/// their y (inside the axis range even when the data stay far from them), and
/// listed in the legend.
#[test]
fn reference_lines_are_dashed_and_inside_the_range() {
    let t = ramp(100, 1e-2);
    let y: Vec<f64> = t.iter().map(|v| 20.0 + v).collect();
    let bound = LineStyle::indexed(0).with_dash(Dash::Dashed);
    let svg = render_svg(
        &PlotSpec {
            ref_lines: &[
                RefLine {
                    label: "bounds",
                    y: 10.0,
                    style: bound,
                },
                RefLine {
                    label: "",
                    y: 60.0,
                    style: bound,
                },
            ],
            ..spec("bounded")
        },
        &[Series {
            label: "gain",
            x: &t,
            y: &y,
        }],
    )
    .unwrap();
    assert_balanced(&svg);
    let lines: Vec<&str> = svg
        .split("<line ")
        .skip(1)
        .map(|c| &c[..c.find("/>").unwrap()])
        .filter(|t| t.contains("stroke-dasharray=\"14 6\"") && t.contains(FIRST))
        .collect();
    // Two reference lines plus one legend swatch.
    assert_eq!(lines.len(), 3, "{lines:?}");
    let attr = |t: &str, a: &str| -> f64 {
        let t = format!(" {t}");
        let v = t.split(&format!(" {a}=\"")).nth(1).unwrap();
        v[..v.find('"').unwrap()].parse().unwrap()
    };
    let (_, data_h) = extent_px(&svg, FIRST);
    let span: Vec<(f64, f64)> = lines
        .iter()
        .map(|t| (attr(t, "x1"), attr(t, "x2")))
        .collect();
    let widest = span.iter().map(|(a, b)| b - a).fold(0.0, f64::max);
    assert!(widest > 1000.0, "reference lines span the plot: {span:?}");
    let ys: Vec<f64> = lines
        .iter()
        .filter(|t| attr(t, "x2") - attr(t, "x1") > 1000.0)
        .map(|t| attr(t, "y1"))
        .collect();
    assert_eq!(ys.len(), 2);
    // 10 .. 60 around data 20 .. 21: the data band is a small part of the span.
    assert!(
        (ys[0] - ys[1]).abs() > 20.0 * data_h,
        "{ys:?} vs data {data_h}"
    );
    assert!(texts(&svg).iter().any(|t| t == "bounds"));
}

/// Thinning keeps the extrema per pixel column: on an 80 Hz sine with a fast
/// ripple, sampled at 100 kHz for 1.5 s (the motor-pi-proposed-80hz record),
/// the drawn vertices in every pixel column (two canvas units) reach exactly the data's
/// smallest and largest value in that column, and no drawn vertex leaves it.
#[test]
fn thinning_keeps_min_and_max_of_every_pixel_column() {
    let n = 150_000;
    let t = ramp(n, 1e-5);
    let y: Vec<f64> = t
        .iter()
        .map(|t| {
            15.0 * (std::f64::consts::TAU * 80.0 * t).sin()
                + 0.4 * (std::f64::consts::TAU * 7_300.0 * t).sin()
        })
        .collect();
    let svg = render_svg(
        &spec("80 Hz"),
        &[Series {
            label: "c",
            x: &t,
            y: &y,
        }],
    )
    .unwrap();
    let lines = polylines(&svg, FIRST);
    assert_eq!(lines.len(), 1);
    let pts = &lines[0];
    // Recover the data-to-canvas map from the points that are always kept:
    // the first and last sample (x), and the global extremes (y).
    let (px0, px1) = (pts[0].0, pts[pts.len() - 1].0);
    let (ylo, yhi) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let py_lo = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let py_hi = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let map_x = |x: f64| px0 + (x - t[0]) / (t[n - 1] - t[0]) * (px1 - px0);
    let map_y = |v: f64| py_lo + (v - ylo) / (yhi - ylo) * (py_hi - py_lo);
    // Data extremes per column (canvas y grows downwards). The column of a
    // sample is taken from its x as written (0.1 canvas unit), as a viewer
    // sees it.
    let written = |v: f64| (v * 10.0).round() / 10.0;
    let mut data: std::collections::BTreeMap<i64, (f64, f64)> = Default::default();
    for (&x, &v) in t.iter().zip(&y) {
        let e = data
            .entry((written(map_x(x)) / 2.0).floor() as i64)
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        let py = map_y(v);
        *e = (e.0.min(py), e.1.max(py));
    }
    let mut drawn: std::collections::BTreeMap<i64, (f64, f64)> = Default::default();
    for &(x, py) in pts {
        let e = drawn
            .entry((x / 2.0).floor() as i64)
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        *e = (e.0.min(py), e.1.max(py));
    }
    assert!(data.len() > 600, "{} columns", data.len());
    assert_eq!(
        data.keys().collect::<Vec<_>>(),
        drawn.keys().collect::<Vec<_>>(),
        "every column with data has vertices, and only those"
    );
    // y is written to 0.1 canvas unit, and the y map comes from written values.
    let tol = 0.11;
    for (c, &(top, bottom)) in &data {
        let (dtop, dbottom) = drawn[c];
        assert!(
            (dtop - top).abs() <= tol && (dbottom - bottom).abs() <= tol,
            "column {c}: drawn {dtop}..{dbottom}, data {top}..{bottom}"
        );
    }
}

/// The path magnification rule: the largest 1-2-5 step drawing the largest
/// error within 5 % of the extent (at least 1, at most 1e6); the circle's
/// largest radial deviation over all series; the chosen k is stated on both
/// axes of the path plot.
#[test]
fn path_magnification_rule_and_axis_labels() {
    let c = [0.1, -0.2];
    let r = 0.05;
    let ring = |dev: f64| circle(720, c, r + dev);
    let (x1, y1) = ring(8e-6);
    let (x2, y2) = ring(-40e-6);
    let s1 = Series {
        label: "a",
        x: &x1,
        y: &y1,
    };
    let s2 = Series {
        label: "b",
        x: &x2,
        y: &y2,
    };
    let d1 = max_radial_deviation_m(c, r, &[s1]);
    let d12 = max_radial_deviation_m(c, r, &[s1, s2]);
    assert!(
        (d1 - 8e-6).abs() < 1e-12 && (d12 - 40e-6).abs() < 1e-12,
        "{d1} {d12}"
    );
    // 0.05 * 0.1 / 8e-6 = 625 -> 500; with 40 µm: 125 -> 100.
    assert_eq!(path_magnification(d1, 2.0 * r), 500.0);
    assert_eq!(path_magnification(d12, 2.0 * r), 100.0);
    assert_eq!(path_magnification(0.04, 2.0 * r), 1.0);
    assert_eq!(path_magnification(0.0, 2.0 * r), 1.0);
    assert_eq!(path_magnification(1e-17, 2.0 * r), 1e6, "capped");
    assert_eq!(max_radial_deviation_m(c, r, &[]), 0.0);

    let svg = render_path_error_svg(
        &PlotSpec {
            x_label: "x (m)",
            y_label: "y (m)",
            ..spec("path")
        },
        c,
        r,
        &[s1, s2],
        200.0,
    )
    .unwrap();
    let t = texts(&svg);
    for want in [
        "x (m), radial error \u{d7}200",
        "y (m), radial error \u{d7}200",
    ] {
        assert!(t.iter().any(|s| s == want), "{want} missing from {t:?}");
    }
}
