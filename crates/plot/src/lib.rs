//! # servolab-plot
//!
//! SVG plots of experiment outputs: a small chart library that knows nothing of
//! experiments (series in, SVG out).
//!
//! Used by `servolab run` (one set of figures per run) and `servolab reproduce`
//! (report figures). Everything is drawn with the `plotters` SVG backend, which
//! writes text as `<text>` elements: no font file, font loader or system
//! library is involved, the viewer picks a `sans-serif` face.
//!
//! Properties the callers rely on:
//!
//! - **Robust to bad data.** Non-finite points (and non-positive x on a
//!   logarithmic axis) are skipped and break the line there; empty series and
//!   constant series render (a degenerate range is padded). Nothing here panics
//!   on any `f64` input.
//! - **Extrema kept when thinning.** A curve over a monotone x (time,
//!   frequency) is thinned per pixel column (of the displayed size): each
//!   column keeps its first and last sample and the samples where y is
//!   smallest and largest, so the drawn band in every column is the data's
//!   min..max there, a one-sample spike stays visible however long the run,
//!   and a periodic signal cannot alias against the thinning. Vertices are
//!   written with 0.1 canvas unit resolution (not snapped to whole pixels)
//!   and joined round, so every peak is drawn the same way. An x-y curve is
//!   thinned by index buckets ([`decimate_min_max`], at most
//!   [`MAX_DRAWN_POINTS`] points).
//! - **Every series visible.** Each series has a colour and a dash pattern
//!   ([`LineStyle`]; by default [`LineStyle::indexed`], the first solid),
//!   written as SVG `stroke`/`stroke-dasharray`, so a curve lying under
//!   another shows through its gaps. Callers fix a style per meaning with
//!   [`PlotSpec::styles`], and draw series in slice order (later on top).
//! - **Reference lines** ([`PlotSpec::ref_lines`]): dashed horizontals such
//!   as projection bounds, always inside the y range.
//! - **Deterministic.** Same input, byte-identical SVG (no timestamps, no hash
//!   ordering).
//! - **Equal aspect** on request, for x-y tool paths: the same metres per
//!   pixel on both axes, so a circle is drawn round. Micrometre deviations on a
//!   centimetre circle are invisible at any honest scale, so
//!   [`path_error_plot`] magnifies the radial deviation instead.
//!
//! ```
//! use servolab_plot::{render_svg, PlotSpec, Series};
//! let t: Vec<f64> = (0..1000).map(|i| i as f64 * 1e-3).collect();
//! let e: Vec<f64> = t.iter().map(|t| (40.0 * t).sin() * 1e-5).collect();
//! let spec = PlotSpec { title: "tracking error", x_label: "time (s)", y_label: "error (rad)", ..PlotSpec::default() };
//! let svg = render_svg(&spec, &[Series { label: "PI", x: &t, y: &e }]).unwrap();
//! assert!(svg.starts_with("<svg"));
//! ```

#![deny(missing_docs)]

use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Upper bound on the points drawn per x-y series (non-monotone x, e.g. a
/// tool path); longer ones are decimated with [`decimate_min_max`]. Curves
/// over a monotone x are thinned per pixel column instead (at most four
/// vertices per pixel column).
pub const MAX_DRAWN_POINTS: usize = 2000;

/// One named curve: `x[i]` against `y[i]`. Both slices must have the same length.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend text; an empty label leaves the series out of the legend.
    pub label: &'a str,
    /// Abscissae, in the unit named by [`PlotSpec::x_label`].
    pub x: &'a [f64],
    /// Ordinates, in the unit named by [`PlotSpec::y_label`].
    pub y: &'a [f64],
}

/// Dash pattern of a drawn line. Patterns are in canvas units (two per CSS
/// pixel) and written as the SVG `stroke-dasharray` attribute; [`Dash::Solid`]
/// writes none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dash {
    /// Continuous line.
    Solid,
    /// 7 px dash, 3 px gap.
    Dashed,
    /// 1.5 px dots, 2.5 px apart.
    Dotted,
    /// Dash, dot.
    DashDot,
    /// 13 px dash, 4 px gap.
    LongDash,
    /// Dash, dot, dot.
    DashDotDot,
    /// 3.5 px dash, 2.5 px gap.
    ShortDash,
    /// Long dash, short dash.
    LongDashShort,
}

impl Dash {
    /// Every pattern, in the order [`LineStyle::indexed`] uses them (solid first).
    pub const ALL: [Dash; 8] = [
        Dash::Solid,
        Dash::Dashed,
        Dash::Dotted,
        Dash::DashDot,
        Dash::LongDash,
        Dash::DashDotDot,
        Dash::ShortDash,
        Dash::LongDashShort,
    ];

    /// On/off lengths in canvas units; empty for [`Dash::Solid`].
    pub fn pattern(self) -> &'static [u32] {
        match self {
            Dash::Solid => &[],
            Dash::Dashed => &[14, 6],
            Dash::Dotted => &[3, 5],
            Dash::DashDot => &[14, 5, 3, 5],
            Dash::LongDash => &[26, 8],
            Dash::DashDotDot => &[14, 5, 3, 5, 3, 5],
            Dash::ShortDash => &[7, 5],
            Dash::LongDashShort => &[26, 6, 8, 6],
        }
    }

    /// The `stroke-dasharray` value written for this pattern (e.g. `"14 6"`);
    /// `None` for [`Dash::Solid`].
    pub fn svg_dasharray(self) -> Option<String> {
        let p = self.pattern();
        (!p.is_empty()).then(|| p.iter().map(u32::to_string).collect::<Vec<_>>().join(" "))
    }
}

/// How a series (or a reference line) is drawn: colour and dash pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct LineStyle {
    /// Stroke colour, `[red, green, blue]`.
    pub rgb: [u8; 3],
    /// Dash pattern.
    pub dash: Dash,
}

impl LineStyle {
    /// The default style of the `i`-th series: colour `i` of the Tableau-10
    /// palette and dash pattern `i` of [`Dash::ALL`] (the first solid), so
    /// the first 40 indices differ in colour or dash, and the first 8 in both.
    pub fn indexed(i: usize) -> Self {
        let [r, g, b] = PALETTE[i % PALETTE.len()];
        Self {
            rgb: [r, g, b],
            dash: Dash::ALL[i % Dash::ALL.len()],
        }
    }

    /// This style with another dash pattern.
    pub fn with_dash(self, dash: Dash) -> Self {
        Self { dash, ..self }
    }

    /// The `stroke` attribute value written for this colour, e.g. `"#1F77B4"`.
    pub fn svg_colour(&self) -> String {
        let [r, g, b] = self.rgb;
        format!("#{r:02X}{g:02X}{b:02X}")
    }
}

/// A horizontal line across the whole plot at `y` (e.g. a projection bound
/// of an adaptive gain), drawn thinner than the series and beneath them. The
/// y axis range always includes it.
#[derive(Debug, Clone, Copy)]
pub struct RefLine<'a> {
    /// Legend text; empty leaves the line out of the legend.
    pub label: &'a str,
    /// Ordinate, in the unit named by [`PlotSpec::y_label`].
    pub y: f64,
    /// Colour and dash pattern (give it a dash: solid reads as data).
    pub style: LineStyle,
}

/// What a figure looks like: text, axis kinds and size.
#[derive(Debug, Clone, Copy)]
pub struct PlotSpec<'a> {
    /// Figure title, drawn bold above the plot; empty for none. Default: empty.
    pub title: &'a str,
    /// X-axis label including its unit, e.g. `"time (s)"`. Default: empty.
    pub x_label: &'a str,
    /// Y-axis label including its unit, e.g. `"error (rad)"`. Default: empty.
    pub y_label: &'a str,
    /// Logarithmic x axis (frequency sweeps); points with `x <= 0` are skipped.
    /// Default: `false`.
    pub log_x: bool,
    /// Same data units per pixel on both axes (x-y paths: a circle looks like
    /// a circle). Not combinable with `log_x`. Default: `false`.
    pub equal_aspect: bool,
    /// Figure width in pixels, 200..=10000. Default: 800.
    pub width_px: u32,
    /// Figure height in pixels, 150..=10000. Default: 500.
    pub height_px: u32,
    /// Style of series `i` for `i < styles.len()`; later series get
    /// [`LineStyle::indexed`]`(i)`. Fix a style per meaning (e.g. per control
    /// scheme) so a curve looks the same in every figure. Default: empty.
    pub styles: &'a [LineStyle],
    /// Horizontal reference lines (not drawn by [`render_path_error_svg`]).
    /// Default: none.
    pub ref_lines: &'a [RefLine<'a>],
}

impl Default for PlotSpec<'_> {
    fn default() -> Self {
        Self {
            title: "",
            x_label: "",
            y_label: "",
            log_x: false,
            equal_aspect: false,
            width_px: 800,
            height_px: 500,
            styles: &[],
            ref_lines: &[],
        }
    }
}

/// Why a plot could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// A [`PlotSpec`] field (or a plot argument) is out of its allowed range.
    #[error("plot spec field `{field}` {problem}")]
    InvalidSpec {
        /// The offending field or argument name.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A series has different numbers of x and y values.
    #[error("series {label:?} has {x_len} x values but {y_len} y values")]
    LengthMismatch {
        /// The series label.
        label: String,
        /// `x.len()`.
        x_len: usize,
        /// `y.len()`.
        y_len: usize,
    },
    /// The finite data span overflows `f64` (e.g. values near ±1e308), so no
    /// axis scale exists.
    #[error("{axis} data range {lo:e} .. {hi:e} is too wide to plot")]
    RangeTooWide {
        /// `"x"` or `"y"`.
        axis: &'static str,
        /// Smallest finite value.
        lo: f64,
        /// Largest finite value.
        hi: f64,
    },
    /// The drawing backend reported an error (not expected with the in-memory
    /// SVG backend; kept so nothing is unwrapped).
    #[error("drawing failed: {0}")]
    Backend(String),
    /// The SVG file could not be written.
    #[error("cannot write plot {}: {source}", path.display())]
    Write {
        /// Target file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Rendering the plot destined for `path` failed.
    #[error("plot {}: {source}", path.display())]
    InFile {
        /// Target file.
        path: PathBuf,
        /// What went wrong.
        source: Box<PlotError>,
    },
}

fn backend_err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError::Backend(e.to_string())
}

/// Renders `series` as a line plot and writes the SVG to `path` (the parent
/// directory must exist; an existing file is replaced).
pub fn line_plot(path: &Path, spec: &PlotSpec, series: &[Series]) -> Result<(), PlotError> {
    let svg = render_svg(spec, series).map_err(|e| in_file(path, e))?;
    write_file(path, &svg)
}

/// Renders `series` as a line plot into an SVG document string (what
/// [`line_plot`] writes).
pub fn render_svg(spec: &PlotSpec, series: &[Series]) -> Result<String, PlotError> {
    validate_spec(spec)?;
    let mut prepared = Vec::with_capacity(series.len());
    for (i, s) in series.iter().enumerate() {
        check_lengths(s)?;
        let valid = |x: f64, y: f64| x.is_finite() && y.is_finite() && (!spec.log_x || x > 0.0);
        // A curve over a monotone x (time, frequency) is thinned later, per
        // pixel column, where the pixel columns are known; anything else
        // (an x-y curve) is thinned here by index buckets.
        let max_points = if monotone_x(s.x, s.y, valid) {
            usize::MAX
        } else {
            MAX_DRAWN_POINTS
        };
        let segments = decimate_filtered(s.x, s.y, max_points, valid);
        prepared.push(Prepared {
            label: s.label.to_owned(),
            style: series_style(spec, i),
            stroke: 3,
            on_top: false,
            segments,
        });
    }
    render_prepared(spec, &prepared, spec.ref_lines)
}

/// Draws the desired circle (centre `centre_m`, radius `radius_m`) and each
/// actual x-y tool path of `series` (x and y in metres) with its radial
/// deviation magnified by `magnification` = k, then writes the SVG to `path`.
///
/// Each actual point at polar position (r, θ) about the centre is drawn at
/// radius `r_plot = R + k (r - R)` and the same angle θ, so a path that is
/// 10 µm outside the circle is drawn 10·k µm outside it, while the circle
/// itself keeps its true size. `r_plot` is clamped at 0 (a deviation larger
/// than R/k inwards is drawn at the centre). The axes are in metres of the
/// *drawing* (exact for the desired circle), always equal-aspect and linear;
/// both axis labels end in ", radial error ×k", and each legend entry says
/// "radial error ×k" and the largest |r - R| found. [`path_magnification`]
/// is the project's rule for choosing k.
///
/// `spec.equal_aspect` is implied; `spec.log_x` must be `false`.
pub fn path_error_plot(
    path: &Path,
    spec: &PlotSpec,
    centre_m: [f64; 2],
    radius_m: f64,
    series: &[Series],
    magnification: f64,
) -> Result<(), PlotError> {
    let svg = render_path_error_svg(spec, centre_m, radius_m, series, magnification)
        .map_err(|e| in_file(path, e))?;
    write_file(path, &svg)
}

/// [`path_error_plot`] into an SVG document string.
pub fn render_path_error_svg(
    spec: &PlotSpec,
    centre_m: [f64; 2],
    radius_m: f64,
    series: &[Series],
    magnification: f64,
) -> Result<String, PlotError> {
    validate_spec(spec)?;
    if spec.log_x {
        return Err(PlotError::InvalidSpec {
            field: "log_x",
            problem: "must be false for a path error plot (axes are metres)".into(),
        });
    }
    if !(centre_m[0].is_finite() && centre_m[1].is_finite()) {
        return Err(PlotError::InvalidSpec {
            field: "centre_m",
            problem: format!("must be finite, got {centre_m:?}"),
        });
    }
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(PlotError::InvalidSpec {
            field: "radius_m",
            problem: format!("must be finite and > 0, got {radius_m}"),
        });
    }
    if !(magnification.is_finite() && magnification > 0.0) {
        return Err(PlotError::InvalidSpec {
            field: "magnification",
            problem: format!("must be finite and > 0, got {magnification}"),
        });
    }
    let [cx, cy] = centre_m;

    // The desired circle: 720 chords keep the polygon error below R·4e-5,
    // i.e. sub-pixel on any sensible figure.
    const CIRCLE_CHORDS: usize = 720;
    let circle: Vec<(f64, f64)> = (0..=CIRCLE_CHORDS)
        .map(|i| {
            let th = std::f64::consts::TAU * i as f64 / CIRCLE_CHORDS as f64;
            (cx + radius_m * th.cos(), cy + radius_m * th.sin())
        })
        .collect();
    let mut prepared = vec![Prepared {
        label: format!("desired (R = {})", fmt_length_m(radius_m)),
        style: LineStyle {
            rgb: [40, 40, 40],
            dash: Dash::Solid,
        },
        stroke: 2,
        on_top: true,
        segments: vec![circle],
    }];

    let k_text = fmt_sig(magnification, 4);
    let mut mx = Vec::new();
    let mut my = Vec::new();
    for (i, s) in series.iter().enumerate() {
        check_lengths(s)?;
        mx.clear();
        my.clear();
        let mut max_dev_m = 0.0_f64;
        for (&x, &y) in s.x.iter().zip(s.y) {
            let (dx, dy) = (x - cx, y - cy);
            let r = dx.hypot(dy);
            if !r.is_finite() {
                // Gap marker: the decimator breaks the line here.
                mx.push(f64::NAN);
                my.push(f64::NAN);
                continue;
            }
            max_dev_m = max_dev_m.max((r - radius_m).abs());
            let r_plot = (radius_m + magnification * (r - radius_m)).max(0.0);
            let th = dy.atan2(dx);
            mx.push(cx + r_plot * th.cos());
            my.push(cy + r_plot * th.sin());
        }
        let segments = decimate_filtered(&mx, &my, MAX_DRAWN_POINTS, |x, y| {
            x.is_finite() && y.is_finite()
        });
        let name = if s.label.is_empty() {
            "actual"
        } else {
            s.label
        };
        prepared.push(Prepared {
            label: format!(
                "{name} (radial error \u{d7}{k_text}, max {})",
                fmt_length_m(max_dev_m)
            ),
            style: series_style(spec, i),
            stroke: 3,
            on_top: false,
            segments,
        });
    }
    // The magnification is part of what the axes mean: state it there.
    let axis = |l: &str| {
        if l.is_empty() {
            format!("radial error \u{d7}{k_text}")
        } else {
            format!("{l}, radial error \u{d7}{k_text}")
        }
    };
    let (x_label, y_label) = (axis(spec.x_label), axis(spec.y_label));
    let spec = PlotSpec {
        equal_aspect: true,
        x_label: &x_label,
        y_label: &y_label,
        ..*spec
    };
    render_prepared(&spec, &prepared, &[])
}

/// The magnification convention of every path figure: the largest
/// `k = 1, 2 or 5 x 10^n` (at least 1, at most 1e6) that draws the largest
/// error `max_error_m` (radial or contour deviation from the commanded path)
/// as at most 5 % of the path's extent `extent_m` (the larger side of its
/// bounding box; a circle's diameter). One rule for every path figure, so
/// figures of similar runs share a magnification; with no error, or an error
/// already that large, it is 1.
pub fn path_magnification(max_error_m: f64, extent_m: f64) -> f64 {
    let x = 0.05 * extent_m / max_error_m;
    if !(x.is_finite() && x > 1.0) {
        return 1.0;
    }
    nice_floor(x).min(1e6)
}

/// The largest of 1, 2, 5 x 10^k not above `x` (for a readable magnification); 1 for
/// a non-finite or non-positive `x`.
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

/// The largest radial deviation `|r - R|` of any finite point of `series`
/// from the circle (`centre_m`, `radius_m`), m; 0 for no points.
pub fn max_radial_deviation_m(centre_m: [f64; 2], radius_m: f64, series: &[Series]) -> f64 {
    series
        .iter()
        .flat_map(|s| s.x.iter().zip(s.y))
        .map(|(x, y)| ((x - centre_m[0]).hypot(y - centre_m[1]) - radius_m).abs())
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
}

/// Min/max-preserving decimation of the curve `(x[i], y[i])` for drawing.
///
/// Returns the polylines to draw: runs of finite points, split wherever a
/// non-finite point was skipped. If there are more than `max_points` points,
/// the index range is cut into equal buckets and each bucket keeps only its
/// first and last finite point and the points where y is smallest and largest
/// (and, when x is not monotone, e.g. an x-y path, also where x is smallest and
/// largest), in their original order. So every local extreme wider than a
/// bucket survives, and the global min and max of x and y always do, which
/// keeps a single-sample spike visible. At most `max(max_points, 6)` points
/// are returned in total. Extra values of the longer slice are ignored.
pub fn decimate_min_max(x: &[f64], y: &[f64], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    decimate_filtered(x, y, max_points, |x, y| x.is_finite() && y.is_finite())
}

fn decimate_filtered(
    x: &[f64],
    y: &[f64],
    max_points: usize,
    valid: impl Fn(f64, f64) -> bool,
) -> Vec<Vec<(f64, f64)>> {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    // `run` numbers the maximal runs of valid points; a change of run between
    // two kept points means a gap was skipped, so the line is broken there.
    let push = |out: &mut Vec<Vec<(f64, f64)>>, last_run: &mut Option<usize>, run, p| {
        if *last_run != Some(run) || out.is_empty() {
            out.push(Vec::new());
            *last_run = Some(run);
        }
        if let Some(seg) = out.last_mut() {
            seg.push(p);
        }
    };
    let mut last_run = None;

    if n <= max_points {
        let mut run = 0;
        for i in 0..n {
            if valid(x[i], y[i]) {
                push(&mut out, &mut last_run, run, (x[i], y[i]));
            } else {
                run += 1;
            }
        }
        return out;
    }

    let monotone_x = monotone_x(x, y, &valid);
    let per_bucket = if monotone_x { 4 } else { 6 };
    let buckets = (max_points / per_bucket).max(1);
    let bucket_len = n.div_ceil(buckets);

    let mut run = 0;
    let mut start = 0;
    while start < n {
        let end = (start + bucket_len).min(n);
        // (index, run) of: first, last, min y, max y, min x, max x.
        let mut keep: [Option<(usize, usize)>; 6] = [None; 6];
        for i in start..end {
            let (xi, yi) = (x[i], y[i]);
            if !valid(xi, yi) {
                run += 1;
                continue;
            }
            let cand = Some((i, run));
            if keep[0].is_none() {
                keep = [cand; 6];
                continue;
            }
            keep[1] = cand;
            let better = |slot: Option<(usize, usize)>, v: &[f64], less: bool| match slot {
                Some((j, _)) => {
                    if less {
                        v[i] < v[j]
                    } else {
                        v[i] > v[j]
                    }
                }
                None => true,
            };
            if better(keep[2], y, true) {
                keep[2] = cand;
            }
            if better(keep[3], y, false) {
                keep[3] = cand;
            }
            if !monotone_x {
                if better(keep[4], x, true) {
                    keep[4] = cand;
                }
                if better(keep[5], x, false) {
                    keep[5] = cand;
                }
            }
        }
        let mut picked: Vec<(usize, usize)> = keep.iter().flatten().copied().collect();
        picked.sort_unstable();
        picked.dedup();
        for (i, r) in picked {
            push(&mut out, &mut last_run, r, (x[i], y[i]));
        }
        start = end;
    }
    out
}

/// True when the valid points of `(x, y)` have non-decreasing x.
fn monotone_x(x: &[f64], y: &[f64], valid: impl Fn(f64, f64) -> bool) -> bool {
    let mut prev = f64::NEG_INFINITY;
    for (&xi, &yi) in x.iter().zip(y) {
        if valid(xi, yi) {
            if xi < prev {
                return false;
            }
            prev = xi;
        }
    }
    true
}

fn series_style(spec: &PlotSpec, i: usize) -> LineStyle {
    spec.styles
        .get(i)
        .copied()
        .unwrap_or_else(|| LineStyle::indexed(i))
}

/// A series ready to draw.
struct Prepared {
    label: String,
    style: LineStyle,
    /// Line width in canvas units (`SS` per CSS px).
    stroke: u32,
    /// Drawn after all other series (a reference that must stay visible
    /// where the actual path coincides with it).
    on_top: bool,
    segments: Vec<Vec<(f64, f64)>>,
}

/// Thins a polyline in canvas coordinates whose x never decreases to at most
/// four vertices per CSS pixel column (column = `floor(x / SS)`): the first and
/// last point of the column and the points where y is smallest and largest,
/// in their original order. Every column then has the data's own extremes
/// among its vertices, so the drawn band per column is exactly the data's
/// min..max there (plus the joins to the neighbouring columns, which run
/// between adjacent samples). A polyline whose x decreases somewhere is
/// returned unchanged (it was thinned by index beforehand).
fn thin_per_column(px: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if px.windows(2).any(|w| w[1].0 < w[0].0) {
        return px.to_vec();
    }
    let mut out = Vec::with_capacity(px.len().min(8192));
    let mut start = 0;
    while start < px.len() {
        let col = (px[start].0 / SSF).floor();
        let mut end = start + 1;
        let (mut lo, mut hi) = (start, start);
        while end < px.len() && (px[end].0 / SSF).floor() == col {
            if px[end].1 < px[lo].1 {
                lo = end;
            }
            if px[end].1 > px[hi].1 {
                hi = end;
            }
            end += 1;
        }
        let mut keep = [start, lo, hi, end - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(px[k]);
                last = k;
            }
        }
        start = end;
    }
    out
}

fn stroke_attrs(out: &mut String, style: LineStyle, stroke: u32) {
    let _ = write!(
        out,
        "fill=\"none\" stroke=\"{}\" stroke-width=\"{stroke}\" stroke-linejoin=\"round\"",
        style.svg_colour()
    );
    if let Some(d) = style.dash.svg_dasharray() {
        let _ = write!(out, " stroke-dasharray=\"{d}\"");
    }
}

/// A `<polyline>` through `pts` (canvas units, 0.1 resolution).
fn raw_polyline(out: &mut String, pts: &[(f64, f64)], style: LineStyle, stroke: u32) {
    out.push_str("<polyline ");
    stroke_attrs(out, style, stroke);
    out.push_str(" points=\"");
    for &(x, y) in pts {
        push_one_decimal(out, x);
        out.push(',');
        push_one_decimal(out, y);
        out.push(' ');
    }
    out.push_str("\"/>\n");
}

/// Append `v` exactly as `write!(out, "{v:.1}")` does (the binary value rounded to one
/// decimal, ties to even, the sign of any negative value kept), by integer arithmetic for
/// the finite normal values below 2^52 (every canvas coordinate); others through
/// `core::fmt`. A polyline has two per point, and `core::fmt`'s exact path was a third
/// of a run's plot rendering.
fn push_one_decimal(out: &mut String, v: f64) {
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    if !v.is_finite() || v.abs() >= 4_503_599_627_370_496.0 || (biased == 0 && fraction != 0) {
        let _ = write!(out, "{v:.1}");
        return;
    }
    // |v| = m 2^-s exactly, s >= 1 (|v| < 2^52); tenths = round_half_even(10 m / 2^s).
    let tenths: u64 = if biased == 0 {
        0
    } else {
        let m = u128::from(fraction | (1u64 << 52));
        let s = (1075 - biased) as u32;
        if s >= 64 {
            // 10 m < 2^57: 10 |v| < 2^-7, far below one half.
            0
        } else {
            let p = m * 10;
            let q = p >> s;
            let r = p & ((1u128 << s) - 1);
            let half = 1u128 << (s - 1);
            (q + u128::from(r > half || (r == half && q & 1 == 1))) as u64
        }
    };
    if bits >> 63 == 1 {
        out.push('-');
    }
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut n = tenths / 10;
    loop {
        i -= 1;
        digits[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for &d in &digits[i..] {
        out.push(char::from(d));
    }
    out.push('.');
    out.push(char::from(b'0' + (tenths % 10) as u8));
}

/// A straight `<line>` (legend swatches, reference lines).
fn raw_line(out: &mut String, a: (f64, f64), b: (f64, f64), style: LineStyle, stroke: u32) {
    let _ = write!(
        out,
        "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" ",
        a.0, a.1, b.0, b.1
    );
    stroke_attrs(out, style, stroke);
    out.push_str("/>\n");
}

fn in_file(path: &Path, e: PlotError) -> PlotError {
    PlotError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    }
}

fn write_file(path: &Path, svg: &str) -> Result<(), PlotError> {
    std::fs::write(path, svg).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn validate_spec(spec: &PlotSpec) -> Result<(), PlotError> {
    if !(200..=10_000).contains(&spec.width_px) {
        return Err(PlotError::InvalidSpec {
            field: "width_px",
            problem: format!("must be in 200..=10000, got {}", spec.width_px),
        });
    }
    if !(150..=10_000).contains(&spec.height_px) {
        return Err(PlotError::InvalidSpec {
            field: "height_px",
            problem: format!("must be in 150..=10000, got {}", spec.height_px),
        });
    }
    if spec.log_x && spec.equal_aspect {
        return Err(PlotError::InvalidSpec {
            field: "equal_aspect",
            problem: "cannot be combined with log_x".into(),
        });
    }
    Ok(())
}

fn check_lengths(s: &Series) -> Result<(), PlotError> {
    if s.x.len() != s.y.len() {
        return Err(PlotError::LengthMismatch {
            label: s.label.to_owned(),
            x_len: s.x.len(),
            y_len: s.y.len(),
        });
    }
    Ok(())
}

/// Tableau-10: distinct hues that stay distinguishable in print.
const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

// ---------------------------------------------------------------- layout ---

/// Supersampling: plotters snaps every coordinate to an integer, so the
/// document is drawn on a canvas `SS` times the requested size and the root
/// `<svg>` element is given the requested `width`/`height` with the canvas as
/// its `viewBox`. Lines then land on half-pixel positions, which keeps
/// steep sinusoids and spikes from looking stair-stepped. All layout
/// constants below are in canvas units (`SS` per CSS pixel).
const SS: i32 = 2;
const SSF: f64 = SS as f64;

/// plotters' SVG backend writes `font-size = size / 1.24`; these are the
/// sizes as they appear in the file, chosen so that `px * 1.24 / 1.24`
/// prints exactly (12, 12.5, 14 and 18 CSS px).
const FONT: &str = "sans-serif";
const TITLE_PX: f64 = 18.0 * SSF;
const LEGEND_PX: f64 = 12.5 * SSF;
const TICK_PX: f64 = 12.0 * SSF;
const AXIS_DESC_PX: f64 = 14.0 * SSF;
const FONT_SCALE: f64 = 1.24;
/// Rough mean advance of a sans-serif glyph, in em (for layout only; SVG
/// text is placed with anchors, so an overestimate only costs whitespace).
const GLYPH_EM: f64 = 0.58;

const OUTER_MARGIN: i32 = 10 * SS;
const TITLE_BAND: i32 = 32 * SS;
const LEGEND_ROW: i32 = 20 * SS;
const CHART_MARGIN_TOP: u32 = 6 * SS as u32;
const CHART_MARGIN_RIGHT: u32 = 24 * SS as u32;
const CHART_MARGIN_LEFT: u32 = 4 * SS as u32;
const CHART_MARGIN_BOTTOM: u32 = 4 * SS as u32;
const X_LABEL_AREA: u32 = 46 * SS as u32;
/// Grid, axis and frame line width (1 CSS px).
const HAIRLINE: u32 = SS as u32;
/// Reference line width (1 CSS px): thinner than the data (1.5 CSS px).
const REF_STROKE: u32 = SS as u32;
/// Length of a legend swatch (long enough to show two periods of the longest dash).
const SWATCH_LEN: i32 = 34 * SS;

fn font(px: f64) -> FontDesc<'static> {
    (FONT, px * FONT_SCALE).into_font()
}

fn text_width_px(text: &str, px: f64) -> i32 {
    (text.chars().count() as f64 * px * GLYPH_EM).ceil() as i32
}

/// Legend entries laid out left to right, wrapping; returns `(x, row)` per
/// entry and the number of rows.
fn legend_layout(labels: &[&str], avail_px: i32) -> (Vec<(i32, i32)>, i32) {
    const SWATCH: i32 = SWATCH_LEN + 6 * SS;
    const GAP: i32 = 22 * SS;
    let mut pos = Vec::with_capacity(labels.len());
    let (mut x, mut row) = (0, 0);
    for l in labels {
        let w = SWATCH + text_width_px(l, LEGEND_PX);
        if x > 0 && x + w > avail_px {
            x = 0;
            row += 1;
        }
        pos.push((x, row));
        x += w + GAP;
    }
    let rows = if labels.is_empty() { 0 } else { row + 1 };
    (pos, rows)
}

/// How tick values on one linear axis are printed: `value / 10^exponent` with
/// `decimals` digits; a non-zero exponent is appended to the axis label.
#[derive(Debug, Clone, Copy)]
struct TickFormat {
    exponent: i32,
    decimals: usize,
}

impl TickFormat {
    fn for_ticks(ticks: &[f64], lo: f64, hi: f64) -> Self {
        let max_abs = lo.abs().max(hi.abs());
        // Engineering exponent outside [1e-3, 1e6): "12 ×1e-6" reads better
        // than "0.000012".
        let exponent = if max_abs > 0.0 && !(1e-3..1e6).contains(&max_abs) {
            (max_abs.log10().floor() / 3.0).floor() as i32 * 3
        } else {
            0
        };
        let scale = 10f64.powi(-exponent);
        let step = match ticks {
            [a, b, ..] => ((b - a) * scale).abs(),
            _ => (hi - lo).abs() * scale,
        };
        let decimals = if step > 0.0 && step.is_finite() {
            // Enough digits to tell neighbouring ticks apart; plotters' steps
            // are 1, 2 or 5 times a power of ten, so this is exact.
            (-(step.log10() - 1e-9).floor()).clamp(0.0, 12.0) as usize
        } else {
            0
        };
        Self { exponent, decimals }
    }

    fn format(&self, v: f64) -> String {
        let s = v * 10f64.powi(-self.exponent);
        let mut out = format!("{:.*}", self.decimals, s);
        if out.starts_with('-') && out[1..].chars().all(|c| c == '0' || c == '.') {
            out.remove(0); // no "-0.0"
        }
        out
    }

    fn axis_label(&self, label: &str) -> String {
        if self.exponent == 0 {
            label.to_owned()
        } else if label.is_empty() {
            format!("\u{d7}1e{}", self.exponent)
        } else {
            format!("{label}  \u{d7}1e{}", self.exponent)
        }
    }
}

/// Tick label on a logarithmic axis: 4 significant digits, scientific outside
/// [1e-3, 1e5).
fn fmt_log_tick(v: f64) -> String {
    let a = v.abs();
    if a > 0.0 && !(1e-3..1e5).contains(&a) {
        let e = a.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        let ms = fmt_sig(m, 3);
        if ms == "1" {
            format!("1e{e}")
        } else {
            format!("{ms}e{e}")
        }
    } else {
        fmt_sig(v, 4)
    }
}

/// `v` with at most `sig` significant digits, trailing zeros removed.
fn fmt_sig(v: f64, sig: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let dec = (sig - 1 - v.abs().log10().floor() as i32).clamp(0, 15) as usize;
    let mut s = format!("{v:.dec$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    s
}

/// A length in metres with a readable unit and 3 significant digits.
fn fmt_length_m(v: f64) -> String {
    let a = v.abs();
    let (scale, unit) = if a == 0.0 || a >= 1.0 {
        (1.0, "m")
    } else if a >= 1e-3 {
        (1e3, "mm")
    } else if a >= 1e-6 {
        (1e6, "\u{b5}m")
    } else {
        (1e9, "nm")
    };
    format!("{} {unit}", fmt_sig(v * scale, 3))
}

// ---------------------------------------------------------------- ranges ---

fn data_bounds(prepared: &[Prepared]) -> Option<([f64; 2], [f64; 2])> {
    let mut b: Option<([f64; 2], [f64; 2])> = None;
    for p in prepared {
        for &(x, y) in p.segments.iter().flatten() {
            b = Some(match b {
                None => ([x, x], [y, y]),
                Some((bx, by)) => ([bx[0].min(x), bx[1].max(x)], [by[0].min(y), by[1].max(y)]),
            });
        }
    }
    b
}

/// A linear axis range around `[lo, hi]` with `pad` fraction added on each
/// side; a zero-width range is widened so the axis still has a scale.
fn linear_range(axis: &'static str, lo: f64, hi: f64, pad: f64) -> Result<[f64; 2], PlotError> {
    let span = hi - lo;
    if !span.is_finite() {
        return Err(PlotError::RangeTooWide { axis, lo, hi });
    }
    let mag = lo.abs().max(hi.abs());
    if span <= mag * 1e-12 {
        let c = 0.5 * (lo + hi);
        let half = if c.abs() * 0.05 >= f64::MIN_POSITIVE * 1e3 {
            c.abs() * 0.05
        } else {
            1.0
        };
        return Ok([c - half, c + half]);
    }
    let r = [lo - pad * span, hi + pad * span];
    if r[0].is_finite() && r[1].is_finite() {
        Ok(r)
    } else {
        Ok([lo, hi])
    }
}

/// A logarithmic x range over positive `[lo, hi]`; a single value gets a
/// decade around it. plotters' log key points iterate per decade, so a ratio
/// that overflows `f64` (or a subnormal bound) is refused rather than looped on.
fn log_range(lo: f64, hi: f64) -> Result<[f64; 2], PlotError> {
    let ratio = hi / lo;
    if !ratio.is_finite() || !lo.is_normal() {
        return Err(PlotError::RangeTooWide { axis: "x", lo, hi });
    }
    if ratio < 1.0 + 1e-9 {
        let r = [lo / 10f64.sqrt(), hi * 10f64.sqrt()];
        if r[0].is_normal() && r[1].is_finite() {
            return Ok(r);
        }
        return Err(PlotError::RangeTooWide { axis: "x", lo, hi });
    }
    Ok([lo, hi])
}

// ---------------------------------------------------------------- render ---

fn render_prepared(
    spec: &PlotSpec,
    prepared: &[Prepared],
    ref_lines: &[RefLine],
) -> Result<String, PlotError> {
    let (w, h) = (spec.width_px as i32 * SS, spec.height_px as i32 * SS);
    let ref_lines: Vec<&RefLine> = ref_lines.iter().filter(|r| r.y.is_finite()).collect();

    // Data ranges (before the equal-aspect adjustment); reference lines
    // widen the y range so they are always inside the plot.
    let mut bounds = data_bounds(prepared);
    for r in &ref_lines {
        bounds = Some(match bounds {
            None if spec.log_x => ([1.0, 10.0], [r.y, r.y]),
            None => ([0.0, 1.0], [r.y, r.y]),
            Some((bx, by)) => (bx, [by[0].min(r.y), by[1].max(r.y)]),
        });
    }
    let (mut xr, mut yr) = match bounds {
        Some((bx, by)) => {
            let xr = if spec.log_x {
                log_range(bx[0], bx[1])?
            } else {
                // Time and frequency axes are drawn tight; x-y paths get
                // the same margin as y.
                let pad = if spec.equal_aspect { 0.05 } else { 0.0 };
                linear_range("x", bx[0], bx[1], pad)?
            };
            (xr, linear_range("y", by[0], by[1], 0.05)?)
        }
        None if spec.log_x => ([1.0, 10.0], [0.0, 1.0]),
        None => ([0.0, 1.0], [0.0, 1.0]),
    };

    // Bands above the chart: title, then legend rows.
    // Legend entries: the series, then the reference lines.
    let entries: Vec<(&str, LineStyle, u32)> = prepared
        .iter()
        .map(|p| (p.label.as_str(), p.style, p.stroke))
        .chain(ref_lines.iter().map(|r| (r.label, r.style, REF_STROKE)))
        .filter(|(l, _, _)| !l.is_empty())
        .collect();
    let labels: Vec<&str> = entries.iter().map(|e| e.0).collect();
    let title_band = if spec.title.is_empty() { 0 } else { TITLE_BAND };
    let (legend_pos, legend_rows) = legend_layout(&labels, w - 2 * OUTER_MARGIN - 60 * SS);
    let legend_band = legend_rows * LEGEND_ROW + if legend_rows > 0 { 4 * SS } else { 0 };
    let top = OUTER_MARGIN + title_band + legend_band;

    // Tick counts from the plotting-area size (roughly one label per 90 px
    // horizontally, per 45 px vertically).
    let chart_w = (w - 2 * OUTER_MARGIN).max(50 * SS);
    let chart_h = (h - top - OUTER_MARGIN).max(50 * SS);
    let n_x = ((chart_w - 80 * SS) / (90 * SS)).clamp(2, 12) as usize;
    let n_y = ((chart_h - X_LABEL_AREA as i32) / (45 * SS)).clamp(2, 12) as usize;

    let y_fmt_pre = tick_format(yr, n_y);
    let y_label_area = y_label_area_px(yr, n_y, y_fmt_pre);

    let mut buf = String::with_capacity(64 * 1024);
    // Elements plotters cannot write (dashed lines, fractional coordinates),
    // appended to the document after plotters has finished it.
    let mut raw = String::with_capacity(64 * 1024);
    {
        let root = SVGBackend::with_string(&mut buf, (w as u32, h as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(backend_err)?;
        let chart_area = root.margin(top, OUTER_MARGIN, OUTER_MARGIN, OUTER_MARGIN);

        if spec.equal_aspect {
            // Equal metres per pixel: grow the range of the axis that would be
            // drawn at the finer scale until both scales match.
            let (px_w, px_h) = plotting_pixels(&chart_area, y_label_area)?;
            let sx = (xr[1] - xr[0]) / px_w;
            let sy = (yr[1] - yr[0]) / px_h;
            let s = sx.max(sy);
            let (cx, cy) = (0.5 * (xr[0] + xr[1]), 0.5 * (yr[0] + yr[1]));
            xr = [cx - 0.5 * s * px_w, cx + 0.5 * s * px_w];
            yr = [cy - 0.5 * s * px_h, cy + 0.5 * s * px_h];
            let finite = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite();
            if !finite(xr) {
                return Err(PlotError::RangeTooWide {
                    axis: "x",
                    lo: xr[0],
                    hi: xr[1],
                });
            }
            if !finite(yr) {
                return Err(PlotError::RangeTooWide {
                    axis: "y",
                    lo: yr[0],
                    hi: yr[1],
                });
            }
        }

        if !spec.title.is_empty() {
            root.draw(&Text::new(
                spec.title.to_owned(),
                (w / 2, OUTER_MARGIN + title_band / 2),
                font(TITLE_PX)
                    .style(FontStyle::Bold)
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(backend_err)?;
        }
        let legend_x0 = OUTER_MARGIN + y_label_area as i32;
        let legend_y0 = OUTER_MARGIN + title_band + LEGEND_ROW / 2;
        for (&(label, style, stroke), &(lx, row)) in entries.iter().zip(&legend_pos) {
            let (x, y) = (legend_x0 + lx, legend_y0 + row * LEGEND_ROW);
            // Swatch as a `<line>` in the entry's colour and dash (not a
            // polyline, so only data are polylines).
            raw_line(
                &mut raw,
                (f64::from(x), f64::from(y)),
                (f64::from(x + SWATCH_LEN), f64::from(y)),
                style,
                stroke + SS as u32,
            );
            root.draw(&Text::new(
                label.to_owned(),
                (x + SWATCH_LEN + 6 * SS, y),
                font(LEGEND_PX)
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(backend_err)?;
        }

        let y_fmt = tick_format(yr, n_y);
        let y_desc = y_fmt.axis_label(spec.y_label);
        let yrange = yr[0]..yr[1];
        if spec.log_x {
            let x_fmt = |v: &f64| fmt_log_tick(*v);
            let xrange = (xr[0]..xr[1]).log_scale();
            draw_chart(
                &chart_area,
                xrange,
                yrange,
                ChartText {
                    x_desc: spec.x_label.to_owned(),
                    y_desc,
                    n_x,
                    n_y,
                    y_label_area,
                },
                &x_fmt,
                &|v: &f64| y_fmt.format(*v),
                prepared,
                &ref_lines,
                &mut raw,
                spec.log_x,
            )?;
        } else {
            let x_tf = tick_format(xr, n_x);
            let x_fmt = |v: &f64| x_tf.format(*v);
            draw_chart(
                &chart_area,
                xr[0]..xr[1],
                yrange,
                ChartText {
                    x_desc: x_tf.axis_label(spec.x_label),
                    y_desc,
                    n_x,
                    n_y,
                    y_label_area,
                },
                &x_fmt,
                &|v: &f64| y_fmt.format(*v),
                prepared,
                &ref_lines,
                &mut raw,
                spec.log_x,
            )?;
        }
        root.present().map_err(backend_err)?;
    }
    match buf.rfind("</svg>") {
        Some(end) => buf.insert_str(end, &raw),
        None => return Err(PlotError::Backend("SVG document without </svg>".into())),
    }
    // Display size = requested size; the canvas stays the viewBox.
    let canvas = format!("<svg width=\"{w}\" height=\"{h}\" ");
    let display = format!(
        "<svg width=\"{}\" height=\"{}\" ",
        spec.width_px, spec.height_px
    );
    if buf.starts_with(&canvas) {
        buf.replace_range(..canvas.len(), &display);
    } else {
        return Err(PlotError::Backend(format!(
            "unexpected SVG header {:?}",
            buf.get(..80).unwrap_or(&buf)
        )));
    }
    Ok(buf)
}

fn tick_format(r: [f64; 2], n: usize) -> TickFormat {
    let ticks = RangedCoordf64::from(r[0]..r[1]).key_points(n);
    TickFormat::for_ticks(&ticks, r[0], r[1])
}

/// Width of the y tick labels plus room for the rotated axis label.
fn y_label_area_px(r: [f64; 2], n: usize, f: TickFormat) -> u32 {
    let ticks = RangedCoordf64::from(r[0]..r[1]).key_points(n);
    let widest = ticks
        .iter()
        .map(|&t| text_width_px(&f.format(t), TICK_PX))
        .max()
        .unwrap_or(0);
    // +1 glyph of slack: an equal-aspect range grows after this is sized.
    let area = widest + (TICK_PX * GLYPH_EM) as i32 + 12 * SS + AXIS_DESC_PX as i32 + 10 * SS;
    area.clamp(40 * SS, 200 * SS) as u32
}

/// Size (px) of the plotting area that [`draw_chart`] will produce on `area`.
fn plotting_pixels(
    area: &DrawingArea<SVGBackend, Shift>,
    y_label_area: u32,
) -> Result<(f64, f64), PlotError> {
    let chart = chart_builder(area, y_label_area)
        .build_cartesian_2d(0f64..1f64, 0f64..1f64)
        .map_err(backend_err)?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    Ok((
        f64::from((px.end - px.start).max(1)),
        f64::from((py.end - py.start).max(1)),
    ))
}

fn chart_builder<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    y_label_area: u32,
) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.margin_top(CHART_MARGIN_TOP)
        .margin_right(CHART_MARGIN_RIGHT)
        .margin_left(CHART_MARGIN_LEFT)
        .margin_bottom(CHART_MARGIN_BOTTOM)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(y_label_area);
    b
}

struct ChartText {
    x_desc: String,
    y_desc: String,
    n_x: usize,
    n_y: usize,
    y_label_area: u32,
}

#[allow(clippy::too_many_arguments)]
fn draw_chart<XS>(
    area: &DrawingArea<SVGBackend, Shift>,
    x_spec: XS,
    y_range: Range<f64>,
    text: ChartText,
    x_fmt: &dyn Fn(&f64) -> String,
    y_fmt: &dyn Fn(&f64) -> String,
    prepared: &[Prepared],
    ref_lines: &[&RefLine],
    raw: &mut String,
    log_x_minor_grid: bool,
) -> Result<(), PlotError>
where
    XS: AsRangedCoord<Value = f64>,
    XS::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = chart_builder(area, text.y_label_area)
        .build_cartesian_2d(x_spec, y_range)
        .map_err(backend_err)?;
    let grid_major = RGBColor(205, 205, 205);
    let grid_minor = RGBColor(236, 236, 236);
    chart
        .configure_mesh()
        .x_labels(text.n_x)
        .y_labels(text.n_y)
        .max_light_lines(2)
        .x_label_formatter(x_fmt)
        .y_label_formatter(y_fmt)
        .x_desc(text.x_desc)
        .y_desc(text.y_desc)
        .label_style(font(TICK_PX).color(&RGBColor(30, 30, 30)))
        .axis_desc_style(font(AXIS_DESC_PX).color(&BLACK))
        .bold_line_style(grid_major.stroke_width(HAIRLINE))
        .light_line_style(grid_minor.stroke_width(HAIRLINE))
        .axis_style(RGBColor(60, 60, 60).stroke_width(HAIRLINE))
        .set_all_tick_mark_size(4 * SS)
        .draw()
        .map_err(backend_err)?;

    if log_x_minor_grid {
        // plotters draws log-axis grid lines only at decades; add the
        // 2..9 multiples so readings between decades are possible.
        let r = chart.x_range();
        let (lo, hi) = (r.start.min(r.end), r.start.max(r.end));
        let ys = chart.y_range();
        let mut decade = 10f64.powf(lo.log10().floor());
        // Beyond a dozen decades minor lines would merge into a grey wash.
        let decades = (hi / lo).log10();
        while decade.is_normal() && decade <= hi && decades <= 12.0 {
            for m in 2..=9 {
                let xv = decade * f64::from(m);
                if xv > lo && xv < hi {
                    chart
                        .plotting_area()
                        .draw(&PathElement::new(
                            vec![(xv, ys.start), (xv, ys.end)],
                            grid_minor.stroke_width(HAIRLINE),
                        ))
                        .map_err(backend_err)?;
                }
            }
            decade *= 10.0;
        }
    }

    // Data to canvas coordinates, in floating point: plotters' own mapping
    // rounds to whole canvas units, which would put every sample of a pixel
    // column on one vertical. The corners come from plotters, so the data
    // line up exactly with its grid and ticks.
    let (xs, ys) = (chart.x_range(), chart.y_range());
    let (c0, c1) = (
        chart.backend_coord(&(xs.start, ys.start)),
        chart.backend_coord(&(xs.end, ys.end)),
    );
    let u = |v: f64| if log_x_minor_grid { v.ln() } else { v };
    let (u0, u1) = (u(xs.start), u(xs.end));
    // Quantised to the 0.1 canvas unit that is written, so a vertex is
    // thinned in the same pixel column a viewer draws it in.
    let q = |v: f64| (v * 10.0).round() / 10.0;
    let to_px = |(x, y): (f64, f64)| {
        (
            q(f64::from(c0.0) + (u(x) - u0) / (u1 - u0) * f64::from(c1.0 - c0.0)),
            q(f64::from(c0.1) + (y - ys.start) / (ys.end - ys.start) * f64::from(c1.1 - c0.1)),
        )
    };

    for r in ref_lines {
        let y = to_px((xs.start, r.y)).1;
        raw_line(
            raw,
            (f64::from(c0.0), y),
            (f64::from(c1.0), y),
            r.style,
            REF_STROKE,
        );
    }

    let order = prepared
        .iter()
        .filter(|p| !p.on_top)
        .chain(prepared.iter().filter(|p| p.on_top));
    let mut px: Vec<(f64, f64)> = Vec::new();
    for p in order {
        for seg in &p.segments {
            px.clear();
            px.extend(seg.iter().map(|&q| to_px(q)));
            if px.len() == 1 {
                // An isolated valid sample between gaps: show it as a dot.
                let (x, y) = px[0];
                let _ = writeln!(
                    raw,
                    "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"{}\" fill=\"{}\"/>",
                    2 * SS,
                    p.style.svg_colour()
                );
            } else {
                let thinned = thin_per_column(&px);
                raw_polyline(raw, &thinned, p.style, p.stroke);
            }
        }
    }

    // Close the frame (plotters draws only the left and bottom axes).
    let (px, py) = chart.plotting_area().get_pixel_range();
    let (bx, by) = area.get_base_pixel();
    let frame = RGBColor(60, 60, 60).stroke_width(HAIRLINE);
    area.draw(&PathElement::new(
        vec![
            (px.start - bx, py.start - by),
            (px.end - bx, py.start - by),
            (px.end - bx, py.end - by),
        ],
        frame,
    ))
    .map_err(backend_err)?;
    Ok(())
}

#[cfg(test)]
mod one_decimal_tests {
    use super::push_one_decimal;
    use std::fmt::Write as _;

    fn check(v: f64) {
        let mut fast = String::new();
        push_one_decimal(&mut fast, v);
        let mut reference = String::new();
        let _ = write!(reference, "{v:.1}");
        assert_eq!(fast, reference, "{v:e} (bits {:#x})", v.to_bits());
    }

    /// `push_one_decimal` writes what `{:.1}` writes: ties (x.x5 is never exact in binary
    /// but 0.25, 0.75, 1.25 are), both zeros, small negatives that round to -0.0, values
    /// near 2^52 and past it, subnormals, non-finite values, and 200 000 bit patterns
    /// and canvas-range values from a fixed-seed generator.
    #[test]
    fn one_decimal_matches_core_fmt() {
        for v in [
            0.0,
            -0.0,
            0.05,
            -0.05,
            0.25,
            -0.25,
            0.75,
            1.25,
            2.5,
            0.95,
            9.95,
            99.95,
            0.04999,
            -0.01,
            1e-300,
            -1e-300,
            5e-324,
            -5e-324,
            2.2e-308,
            123.456,
            799.95,
            4.5e15,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            1e300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            check(v);
        }
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            check(f64::from_bits(x));
            // canvas coordinates: 0..2000 with a few decimals' worth of noise
            let c = (x >> 11) as f64 / (1u64 << 53) as f64 * 2400.0 - 200.0;
            check(c);
            check((c * 20.0).round() / 20.0);
        }
    }
}
