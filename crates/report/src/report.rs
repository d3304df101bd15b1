//! The Markdown report: formatting helpers and the report's main text.

use std::fmt::Write as _;

use servolab_control::observer::GammaType;
use servolab_plant::{LuGreParams, Stribeck};

use servolab::config::{Config, DisturbanceSection};
use servolab::metrics::ContourMetrics;

use super::assumptions::assumptions;
use super::claims::{circle_metrics, motor_rms};
use super::discussion::{
    circle_discussion, dob_beats_proposed, encoder_discussion, realism_discussion,
};
use super::figures::{Figures, pretty_scheme};
use super::json::{EncoderPoint, ResultEntry};
use super::scenarios::{CircleView, MotorView, motor_cases, scheme_rank};
use super::studies::{
    ENCODER_COUNTS, ENCODER_STUDY_HZ, SWEEP_MAX_HZ, SWEEP_MIN_HZ, SWEEP_POINTS, percent_change,
};
use super::{CIRCLE_SCHEMES, Ctx, MOTOR_SCHEMES, PAPER_TABLE3_UM, REPORT_MARKER, RunInfo};

/// `v` with `n` significant digits (no exponent for the magnitudes reported here).
pub(super) fn sig(v: f64, n: i32) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let dec = (n - 1 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{v:.dec$}")
}

/// A final gain, marked when it sits on a bound of the projection box.
pub(super) fn gain_text(v: f64, bounds: Option<(Option<f64>, Option<f64>)>) -> String {
    // Within 0.01 % of a bound counts as on it: the projected gain rides the bound with
    // sub-step dips from the forward-Euler update.
    let at = |b: Option<f64>| b.is_some_and(|b| (v - b).abs() <= 1e-4 * b.abs().max(1.0));
    match bounds {
        Some((_, hi)) if at(hi) => format!("{} (upper bound)", sig(v, 4)),
        Some((lo, _)) if at(lo) => format!("{} (lower bound)", sig(v, 4)),
        _ => sig(v, 4),
    }
}

pub(super) fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{v:+.1} %")
    } else {
        "n/a".into()
    }
}

pub(super) fn fmt_list(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    format!("[{}]", parts.join(", "))
}

/// Values that mean "this scenario has no such part" (a scheme without a DOB has no
/// DOB order): left out of [`common`] when another scenario has the part.
const ABSENT: [&str; 3] = ["–", "(none)", "(no compensation in this scheme)"];

/// The value common to all scenarios that have the part, or each one's own value when
/// they differ.
pub(super) fn common(values: Vec<(String, String)>) -> String {
    let present: Vec<(String, String)> = values
        .iter()
        .filter(|(_, v)| !ABSENT.contains(&v.as_str()))
        .cloned()
        .collect();
    let values = if present.is_empty() { values } else { present };
    let Some((_, first)) = values.first() else {
        return "(no scenario)".into();
    };
    if values.iter().all(|(_, v)| v == first) {
        first.clone()
    } else {
        let parts: Vec<String> = values.iter().map(|(n, v)| format!("{n}: {v}")).collect();
        format!("varies: {}", parts.join("; "))
    }
}

pub(super) fn motor_values(c: &Ctx, f: impl Fn(&Config, &MotorView) -> String) -> String {
    common(
        c.scenarios
            .iter()
            .filter_map(|s| s.motor().map(|m| (s.name.clone(), f(&s.cfg, &m))))
            .collect(),
    )
}

pub(super) fn circle_values(c: &Ctx, f: impl Fn(&Config, &CircleView) -> String) -> String {
    common(
        c.scenarios
            .iter()
            .filter_map(|s| s.circle().map(|ci| (s.name.clone(), f(&s.cfg, &ci))))
            .collect(),
    )
}

/// The Stribeck shape of the paper's form, `alpha` (NaN for another form).
fn alpha(l: &LuGreParams) -> f64 {
    match l.stribeck {
        Stribeck::Exponential { alpha_s_per_rad } => alpha_s_per_rad,
        _ => f64::NAN,
    }
}

pub(super) fn lugre_mismatch(truth: &[LuGreParams], ident: &[LuGreParams]) -> String {
    type Get = fn(&LuGreParams) -> f64;
    let params: [(&str, Get); 6] = [
        ("Fc", |l| l.coulomb_nm),
        ("Fs", |l| l.stiction_nm),
        ("σ2", |l| l.sigma2_nm_s_per_rad),
        ("σ0", |l| l.sigma0_nm_per_rad),
        ("σ1", |l| l.sigma1_nm_s_per_rad),
        ("α", alpha),
    ];
    let mut changed = Vec::new();
    let mut same = Vec::new();
    for (n, g) in params {
        let d: Vec<f64> = (0..2)
            .map(|j| percent_change(g(&ident[j]), g(&truth[j])))
            .collect();
        if d.iter().all(|x| x.abs() < 1e-6) {
            same.push(n);
        } else if (d[0] - d[1]).abs() < 1e-6 {
            changed.push(format!("{n} {}", pct(d[0])));
        } else {
            changed.push(format!("{n} {} / {}", pct(d[0]), pct(d[1])));
        }
    }
    let mut s = if changed.is_empty() {
        "none".to_string()
    } else {
        changed.join(", ")
    };
    if !same.is_empty() {
        let _ = write!(s, "; {} as identified", same.join(", "));
    }
    s
}

pub(super) fn gamma_type(g: GammaType) -> &'static str {
    match g {
        GammaType::P => "P",
        GammaType::Pi => "PI",
        GammaType::Pid => "PID",
    }
}

pub(super) fn motor_row(r: Option<&ResultEntry>) -> [String; 4] {
    let t = r.and_then(|r| r.metrics.velocity_error_true_rad_s);
    let m = r.and_then(|r| r.metrics.velocity_error_rad_s);
    let f = |x: Option<f64>| x.map_or("–".into(), |v| sig(v, 3));
    [
        f(t.map(|x| x.rms)),
        f(t.map(|x| x.max)),
        f(m.map(|x| x.rms)),
        f(m.map(|x| x.max)),
    ]
}

/// An image line, when the figure was written.
fn img(s: &mut String, prefix: &str, alt: &str, f: &Option<String>) {
    if let Some(f) = f {
        let _ = writeln!(s, "![{alt}]({prefix}{f})\n");
    }
}

/// The report, section by section; each section reads what it needs from the context.
pub(super) fn report_markdown(c: &Ctx, figs: &Figures, prefix: &str, info: &RunInfo) -> String {
    let mut s = String::with_capacity(32 * 1024);
    header_section(&mut s, prefix, info);
    claims_section(&mut s, c);
    motor_section(&mut s, c, figs, prefix);
    circle_section(&mut s, c, figs, prefix);
    beyond_section(&mut s, c, figs, prefix);
    super::identification::section(&mut s, c.ident, prefix);
    assumptions(&mut s, c);
    files_section(&mut s, c, prefix);
    s
}

/// Title, provenance and what the machine-readable files hold.
fn header_section(s: &mut String, prefix: &str, info: &RunInfo) {
    let _ = writeln!(s, "{REPORT_MARKER}");
    let _ = writeln!(s, "# Reproduction of the paper's results\n");
    let _ = writeln!(
        s,
        "Generated by `servolab reproduce` (servolab {}) from the bundled configs in `configs/` \
         ({} runs, {} of them simulated: a run whose configuration repeats another's takes its results; \
         the text and figures are deterministic, so re-running changes nothing). Every number and figure below comes from those runs; \
         the only numbers typed in are the paper's Table 3. Machine-readable: \
         [`results.json`]({prefix}results.json) (one object per paper scenario, `metrics` as in its `summary.json`), \
         [`sweep.json`]({prefix}sweep.json), [`encoder_study.json`]({prefix}encoder_study.json), [`realism_study.json`]({prefix}realism_study.json), \
         [`trajectories.json`]({prefix}trajectories.json) (the other trajectories of Sec. 3.4, with per-segment metrics). \
         Each paper scenario has its own folder with `summary.json`, its SVG plots and `{}` \
         ({}: they are tens of MB; re-run the command to get them).\n",
        env!("CARGO_PKG_VERSION"),
        info.runs,
        info.simulations,
        info.series_file,
        if info.series_file == "timeseries.csv" {
            "the CSVs are not committed"
        } else {
            "the time-series files are not committed"
        },
    );
    let _ = writeln!(
        s,
        "The paper: \"Open-Loop Observer Structure for Disturbance Compensation using Adaptive Robust Design\" \
        (motor velocity control simulated in MATLAB, Sec. 4.1, Fig. 3; circle tracking on a two-link rig, Sec. 4.2, Fig. 6, Table 3).\n"
    );
}

/// The paper's claims and whether each holds here.
fn claims_section(s: &mut String, c: &Ctx) {
    // ---- claims ----
    let _ = writeln!(s, "## The paper's claims, checked\n");
    let _ = writeln!(s, "| claim | evidence here | holds |\n|---|---|---|");
    for cl in c.claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            cl.claim,
            cl.evidence,
            if cl.holds { "yes" } else { "**no**" }
        );
    }
    s.push('\n');
}

/// Section 1: the motor velocity loop (Fig. 3): tables, figures, final gains.
fn motor_section(s: &mut String, c: &Ctx, figs: &Figures, prefix: &str) {
    // ---- motor ----
    let cases = motor_cases(c.scenarios);
    let motor_cfg = c
        .scenarios
        .iter()
        .find_map(|s| s.motor().map(|m| (&s.cfg, m)));
    let _ = writeln!(s, "## 1. Motor velocity control (paper Sec. 4.1, Fig. 3)\n");
    if let Some((cfg, m)) = &motor_cfg {
        let amp = match *m.disturbance {
            DisturbanceSection::Sine { amplitude_nm, .. } => amplitude_nm,
            _ => f64::NAN,
        };
        let _ = writeln!(
            s,
            "Motor J = {} kg m², B = {} N m s/rad; velocity PI Kp = {}, Ki = {}; disturbance {} sin(2π f t) N m, \
             case 1 f = {} Hz, case 2 f = {} Hz; set-point {} rad/s reached by a {} s ramp; controller at {} Hz \
             (see assumptions). Metrics over t = {}..{} s (after the start-up transient): velocity error \
             w_ref − w from the **true** velocity (what the paper's MATLAB model shows) and from the controller's \
             **encoder** estimate.\n",
            m.plant_inertia_kg_m2,
            m.plant_viscous_nm_s_per_rad,
            m.pi.kp_nm_s_per_rad,
            m.pi.ki_nm_per_rad,
            amp,
            cases.first().copied().unwrap_or(f64::NAN),
            cases.get(1).copied().unwrap_or(f64::NAN),
            m.velocity_setpoint_rad_s,
            m.setpoint_ramp_s,
            cfg.scenario.rate_hz,
            cfg.scenario.metrics_start_s,
            cfg.scenario.duration_s,
        );
    }
    let _ = writeln!(
        s,
        "| scheme | disturbance | RMS true | MAX true | RMS encoder | MAX encoder |\n|---|---:|---:|---:|---:|---:|"
    );
    for hz in &cases {
        for scheme in MOTOR_SCHEMES {
            let Some(r) = c.results.iter().find(|r| {
                r.experiment == "motor"
                    && r.scheme == scheme
                    && r.disturbance_hz.is_some_and(|f| (f - hz).abs() < 1e-9)
            }) else {
                continue;
            };
            let v = motor_row(Some(r));
            let status = if r.status == "completed" {
                String::new()
            } else {
                format!(" ({})", r.status)
            };
            let _ = writeln!(
                s,
                "| {}{status} | {hz} Hz | {} | {} | {} | {} |",
                pretty_scheme(scheme),
                v[0],
                v[1],
                v[2],
                v[3]
            );
        }
    }
    let _ = writeln!(
        s,
        "\nAll velocity errors in rad/s. The paper gives Fig. 3 only (no numbers); \
        its claim is the ordering and the DOB's loss at 80 Hz. The ESO (LADRC-style extended-state observer) is \
        a baseline beyond the paper.\n"
    );
    if let (Some(lo), Some(hi)) = (cases.first(), cases.last())
        && cases.len() > 1
    {
        let _ = writeln!(
            s,
            "\nDegradation from case 1 to case 2, RMS (true) at {hi} Hz over RMS at {lo} Hz:\n\n| scheme | RMS {hi} Hz / RMS {lo} Hz |\n|---|---:|"
        );
        let mut worst: Option<(&str, f64)> = None;
        for scheme in MOTOR_SCHEMES {
            if let (Some(a), Some(b)) = (
                motor_rms(c.results, scheme, *hi),
                motor_rms(c.results, scheme, *lo),
            ) && b > 0.0
            {
                let _ = writeln!(s, "| {} | x{} |", pretty_scheme(scheme), sig(a / b, 3));
                if worst.is_none_or(|(_, w)| a / b > w) {
                    worst = Some((scheme, a / b));
                }
            }
        }
        if let Some((w, r)) = worst
            && w == "pi+eso"
        {
            let _ = writeln!(
                s,
                "\nAmong all four schemes the largest degradation is {}'s (x{}): beyond the paper, the ESO baseline \
                 (tuned at {} Hz bandwidth) loses even more than the DOB at high frequency; among the paper's schemes it is the DOB.",
                pretty_scheme(w),
                sig(r, 3),
                motor_values(c, |_, m| m
                    .eso
                    .as_ref()
                    .map_or("–".into(), |e| format!("{}", e.observer_bandwidth_hz)))
            );
        }
    }
    if !figs.motor_velocity.is_empty() {
        let _ = writeln!(
            s,
            "\nIn every figure a scheme has the same colour and dash pattern ({}), and the curves \
            are drawn largest RMS error first, so the best scheme is on top and a curve lying under \
            another shows through its dashes.\n",
            super::figures::style_table_text()
        );
    }
    for (hz, vel, err) in &figs.motor_velocity {
        let _ = writeln!(s, "![Motor velocity, {hz} Hz]({prefix}{vel})\n");
        let _ = writeln!(
            s,
            "![Motor velocity error detail, {hz} Hz]({prefix}{err})\n"
        );
    }
    let _ = writeln!(
        s,
        "Adaptive gains of the proposed observer (Γ = [Γp, Γi], projected onto the paper's box):\n"
    );
    img(s, prefix, "Motor adaptive gains", &figs.motor_gains);
    for r in c
        .results
        .iter()
        .filter(|r| r.experiment == "motor" && r.scheme == "pi+proposed")
    {
        if let Some(g) = r.gains_final.as_ref().and_then(|g| g.first()) {
            let obs = c
                .scenarios
                .iter()
                .find(|s| s.name == r.scenario)
                .and_then(|s| s.motor())
                .and_then(|m| m.observer.cloned());
            let b = |k: usize| {
                obs.as_ref().map(|o| {
                    let at = |g: &[Vec<f64>]| g.first().and_then(|v| v.get(k)).copied();
                    (at(&o.gamma_min), at(o.gamma_max.values()))
                })
            };
            let _ = writeln!(
                s,
                "- {}: final Γp = {}, Γi = {}",
                r.scenario,
                gain_text(g[0], b(0)),
                gain_text(g[1], b(1))
            );
        }
    }
    s.push('\n');
}

/// Section 2: circle tracking (Table 3, Fig. 6), its discussion and the realism study.
fn circle_section(s: &mut String, c: &Ctx, figs: &Figures, prefix: &str) {
    // ---- circle ----
    let _ = writeln!(
        s,
        "## 2. Circle tracking with the two-link arm (paper Sec. 4.2, Fig. 6, Table 3)\n"
    );
    let circ = c
        .scenarios
        .iter()
        .find_map(|s| s.circle().map(|ci| (&s.cfg, ci)));
    if let Some((cfg, ci)) = &circ {
        let p = &ci.path;
        let _ = writeln!(
            s,
            "Circle centre ({}, {}) m, radius {} mm, {} s per revolution ({} mm/s at the tool), {} revolutions after \
             a {} s smooth ramp from rest (and back); simulated card at {} Hz with {} counts per motor revolution; \
             metrics over t = {}..{} s, contour error | |p − c| − R | of the tool point from the encoder-measured \
             joints (what the rig measures) and from the true state.\n",
            p.centre_m[0],
            p.centre_m[1],
            p.radius_m * 1e3,
            p.period_s,
            sig(std::f64::consts::TAU * p.radius_m / p.period_s * 1e3, 3),
            p.revolutions,
            p.ramp_s,
            cfg.scenario.rate_hz,
            cfg.card.counts_per_rev,
            cfg.scenario.metrics_start_s,
            cfg.scenario.duration_s,
        );
    }
    let table = |s: &mut String, true_state: bool| {
        let _ = writeln!(
            s,
            "| scheme | AIAE (um) | RMS (um) | MAX (um) | Δ AIAE | Δ RMS | Δ MAX |{}",
            if true_state {
                ""
            } else {
                " paper AIAE | paper RMS | paper MAX | paper Δ AIAE | paper Δ RMS | paper Δ MAX |"
            }
        );
        let _ = writeln!(
            s,
            "|---|---:|---:|---:|---:|---:|---:|{}",
            if true_state {
                ""
            } else {
                "---:|---:|---:|---:|---:|---:|"
            }
        );
        let mut prev: Option<ContourMetrics> = None;
        let mut prev_paper: Option<ContourMetrics> = None;
        for scheme in CIRCLE_SCHEMES {
            let Some(m) = circle_metrics(c.results, scheme, true_state) else {
                continue;
            };
            // Row-to-row along the paper's chain; the ESO row is compared to PI + friction.
            let base = if scheme == "pi+friction+eso" {
                circle_metrics(c.results, "pi+friction", true_state)
            } else {
                prev
            };
            let d = |f: fn(&ContourMetrics) -> f64| {
                base.map_or("–".into(), |b| pct(percent_change(f(&b), f(&m))))
            };
            let status = c
                .results
                .iter()
                .find(|r| r.experiment == "circle" && r.scheme == scheme)
                .filter(|r| r.status != "completed")
                .map(|r| format!(" ({})", r.status))
                .unwrap_or_default();
            let _ = write!(
                s,
                "| {}{status}{} | {} | {} | {} | {} | {} | {} |",
                pretty_scheme(scheme),
                if scheme == "pi+friction+eso" {
                    " (vs PI + friction)"
                } else {
                    ""
                },
                sig(m.aiae, 3),
                sig(m.rms, 3),
                sig(m.max, 3),
                d(|x| x.aiae),
                d(|x| x.rms),
                d(|x| x.max)
            );
            if !true_state {
                match PAPER_TABLE3_UM.iter().find(|(n, _)| *n == scheme) {
                    Some((_, p)) => {
                        let dp = |f: fn(&ContourMetrics) -> f64| {
                            prev_paper.map_or("–".into(), |b| pct(percent_change(f(&b), f(p))))
                        };
                        let _ = write!(
                            s,
                            " {} | {} | {} | {} | {} | {} |",
                            p.aiae,
                            p.rms,
                            p.max,
                            dp(|x| x.aiae),
                            dp(|x| x.rms),
                            dp(|x| x.max)
                        );
                        prev_paper = Some(*p);
                    }
                    None => s.push_str(" – | – | – | – | – | – |"),
                }
            }
            s.push('\n');
            if scheme != "pi+friction+eso" {
                prev = Some(m);
            }
        }
        s.push('\n');
    };
    let _ = writeln!(
        s,
        "### Contour error from the encoders, beside the paper's Table 3\n"
    );
    table(s, false);
    let _ = writeln!(
        s,
        "Δ is the change from the row above, in percent (negative = better).\n"
    );
    let _ = writeln!(
        s,
        "### Contour error from the true state (simulation only)\n"
    );
    table(s, true);
    let _ = writeln!(
        s,
        "The two tables differ by the encoder quantisation (one count is {}). MAX is one sample \
         of a loop closed through quantised encoders: a change of the simulation's rounding alone \
         moves it wherever a count flips at another tick, so read a MAX to about one count and \
         RMS and AIAE to a fraction of a percent (docs/performance.md, \"Levers\", measures how \
         far: the same holds for the per-segment and rig-condition maxima below).\n",
        tool_count_text(c)
    );
    if let Some(f) = &figs.circle_path {
        let _ = writeln!(s, "![Tool path, all schemes]({prefix}{f})\n");
        let _ = writeln!(
            s,
            "The radial deviation from the circle is magnified x{} (true state): micrometres on a {} mm \
            radius are invisible at any honest scale. One rule picks the magnification of every path \
            figure, stated on its axes: the largest 1-2-5 step that draws the largest deviation within \
            5 % of the path's extent (here the diameter). The same with the friction-compensated schemes \
            only, magnified x{} by that rule:\n",
            figs.path_k[0],
            circ.as_ref()
                .map_or(f64::NAN, |(_, ci)| ci.path.radius_m * 1e3),
            figs.path_k[1]
        );
    }
    img(
        s,
        prefix,
        "Tool path, compensated schemes",
        &figs.circle_path_compensated,
    );
    img(
        s,
        prefix,
        "Contour error vs time, all schemes",
        &figs.circle_contour,
    );
    img(
        s,
        prefix,
        "Contour error vs time, compensated schemes",
        &figs.circle_contour_compensated,
    );
    let _ = writeln!(
        s,
        "Adaptive gains of the proposed observer, joint 1 and joint 2 (Γ = [Γp, Γi, Γd] per joint):\n"
    );
    img(s, prefix, "Circle adaptive gains", &figs.circle_gains);
    if let Some(r) = c
        .results
        .iter()
        .find(|r| r.experiment == "circle" && r.scheme == "pi+friction+proposed")
        && let Some(g) = r.gains_final.clone()
    {
        let obs = c
            .scenarios
            .iter()
            .find(|s| s.name == r.scenario)
            .and_then(|s| s.circle())
            .and_then(|ci| ci.observer);
        for (j, a) in g.iter().enumerate() {
            let b = |k: usize| {
                obs.map(|o| {
                    (
                        o.gamma_min.get(j).and_then(|v| v.get(k).copied()),
                        o.gamma_max.values().get(j).and_then(|v| v.get(k).copied()),
                    )
                })
            };
            let _ = writeln!(
                s,
                "- joint {}: final Γp = {}, Γi = {}, Γd = {}",
                j + 1,
                gain_text(a[0], b(0)),
                gain_text(a[1], b(1)),
                gain_text(a[2], b(2))
            );
        }
        s.push('\n');
    }
    circle_discussion(s, c);
    realism_discussion(s, c, prefix);
}

/// Section 3: beyond the paper (the frequency sweep, the encoder study, the ESO).
fn beyond_section(s: &mut String, c: &Ctx, figs: &Figures, prefix: &str) {
    let motor_cfg = c
        .scenarios
        .iter()
        .find_map(|s| s.motor().map(|m| (&s.cfg, m)));
    // ---- beyond ----
    let _ = writeln!(s, "## 3. Beyond the paper\n");
    let _ = writeln!(s, "### 3.1 Disturbance-frequency sweep (motor)\n");
    if let Some((cfg, m)) = &motor_cfg {
        let amp = match *m.disturbance {
            DisturbanceSection::Sine { amplitude_nm, .. } => amplitude_nm,
            _ => f64::NAN,
        };
        let _ = writeln!(
            s,
            "Each bundled motor scheme with its disturbance frequency replaced (in memory) by {} log-spaced values \
             from {} to {} Hz plus the paper's cases; amplitude {} N m, everything else as bundled: {} s runs, \
             metrics over t = {}..{} s (so the 10 Hz and 80 Hz points are exactly the table's runs). \
             RMS of the true velocity error in dB re 1 rad/s (0 dB = 1 rad/s, −40 dB = 0.01 rad/s).\n",
            SWEEP_POINTS,
            SWEEP_MIN_HZ,
            SWEEP_MAX_HZ,
            amp,
            cfg.scenario.duration_s,
            cfg.scenario.metrics_start_s,
            cfg.scenario.duration_s
        );
    }
    img(
        s,
        prefix,
        "Velocity-error RMS vs disturbance frequency",
        &figs.sweep,
    );
    let schemes: Vec<&str> = MOTOR_SCHEMES
        .iter()
        .copied()
        .filter(|sc| c.sweep.iter().any(|p| p.scheme == *sc))
        .collect();
    if !schemes.is_empty() {
        let _ = write!(s, "| f (Hz) |");
        for sc in &schemes {
            let _ = write!(s, " {} |", pretty_scheme(sc));
        }
        s.push_str("\n|---:|");
        for _ in &schemes {
            s.push_str("---:|");
        }
        s.push('\n');
        for f in c.sweep_freqs {
            let _ = write!(s, "| {} |", sig(*f, 3));
            for sc in &schemes {
                let v = c
                    .sweep
                    .iter()
                    .find(|p| p.scheme == *sc && p.disturbance_hz == *f);
                let _ = write!(
                    s,
                    " {} |",
                    v.map_or("–".into(), |p| if p.status == "completed" {
                        sig(p.rms_true_rad_s, 3)
                    } else {
                        p.status.clone()
                    })
                );
            }
            s.push('\n');
        }
        let _ = writeln!(s, "\nVelocity-error RMS from the true velocity, rad/s.\n");
        if let Some(cross) = dob_beats_proposed(c.sweep) {
            let _ = writeln!(s, "{cross}\n");
        }
    }

    let _ = writeln!(
        s,
        "### 3.2 Encoder resolution (motor, {ENCODER_STUDY_HZ} Hz case)\n"
    );
    if let Some((cfg, m)) = &motor_cfg {
        let _ = writeln!(
            s,
            "The bundled motor scenarios give the controller a {}-count encoder so that sensing is near-ideal, as in \
             the paper's MATLAB model. Here every scheme of the {ENCODER_STUDY_HZ} Hz case is re-run with \
             {}: at {} Hz one count per sample is a velocity step of 2π / counts × rate. \
             The velocity filter is left at the bundled {} Hz, so the coarse encoder's quantisation reaches the \
             loops almost unfiltered (a real drive would filter harder and lose phase).\n",
            cfg.card.counts_per_rev,
            ENCODER_COUNTS
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", ")
                + " counts per revolution",
            cfg.scenario.rate_hz,
            m.pi.velocity_filter_hz
        );
    }
    if !c.encoder.is_empty() {
        let _ = writeln!(
            s,
            "| counts/rev | velocity quantum (rad/s) | scheme | status | RMS true | MAX true | RMS enc. | MAX enc. |\n|---:|---:|---|---|---:|---:|---:|---:|"
        );
        let mut rows: Vec<&EncoderPoint> = c.encoder.iter().collect();
        rows.sort_by_key(|p| {
            (
                std::cmp::Reverse(p.counts_per_rev),
                scheme_rank(&MOTOR_SCHEMES, &p.scheme),
            )
        });
        for p in rows {
            let t = p.metrics.velocity_error_true_rad_s;
            let e = p.metrics.velocity_error_rad_s;
            let f = |x: Option<f64>| x.map_or("–".into(), |v| sig(v, 3));
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                p.counts_per_rev,
                sig(p.velocity_quantum_rad_s, 3),
                pretty_scheme(&p.scheme),
                p.status,
                f(t.map(|x| x.rms)),
                f(t.map(|x| x.max)),
                f(e.map(|x| x.rms)),
                f(e.map(|x| x.max))
            );
        }
        s.push('\n');
        // Rows at the bundled resolution repeat the paper runs' configurations and are
        // those runs: their folders are the paper scenarios'.
        let shared: Vec<u32> = {
            let mut v: Vec<u32> = c
                .encoder
                .iter()
                .filter(|p| !p.dir.starts_with("studies/"))
                .map(|p| p.counts_per_rev)
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let _ = writeln!(
            s,
            "Velocity errors in rad/s. Run folders: `studies/encoder/` (CSV and summary only){}.\n",
            if shared.is_empty() {
                String::new()
            } else {
                format!(
                    "; the rows at {} counts are the paper runs themselves (the same configuration), \
                     in the paper scenarios' folders",
                    shared
                        .iter()
                        .map(|c| c.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        );
        img(
            s,
            prefix,
            "Velocity error of PI + proposed at each encoder resolution",
            &figs.encoder_velocity,
        );
        encoder_discussion(s, c.encoder);
    }
    let _ = writeln!(s, "### 3.3 ESO / LADRC baseline\n");
    let _ = writeln!(
        s,
        "A linear extended-state observer (three poles at −2π f_o, b0 from the nominal inertia) is in both \
        tables above (`pi+eso`, `pi+friction+eso`); its bandwidths are in the assumptions table.\n"
    );
    super::trajectories::trajectories_section(s, c.trajectory_scenarios, c.trajectories, prefix);
}

/// Section 5: the files of every run.
fn files_section(s: &mut String, c: &Ctx, prefix: &str) {
    // ---- files ----
    let _ = writeln!(s, "## 5. Files\n");
    for r in c.results {
        let _ = writeln!(
            s,
            "- [`{}/`]({prefix}{}/): {} / {}, {} (from `configs/{}.toml`)",
            r.dir, r.dir, r.experiment, r.scheme, r.status, r.scenario
        );
    }
    let _ = writeln!(
        s,
        "\nRe-run: `cargo run --release -- reproduce --out docs/results` (writes this file as \
        `docs/results.md` and `docs/results/report.md`)."
    );
}

pub(super) fn tool_count_text(c: &Ctx) -> String {
    let Some((cfg, ci)) = c
        .scenarios
        .iter()
        .find_map(|s| s.circle().map(|ci| (&s.cfg, ci)))
    else {
        return "n/a".into();
    };
    let n = ci.gear_ratio[0];
    let q = std::f64::consts::TAU / (f64::from(cfg.card.counts_per_rev) * n);
    let reach = ci.path.centre_m[0].hypot(ci.path.centre_m[1]) + ci.path.radius_m;
    format!(
        "{} µrad at joint 1, up to {} µm at the tool (at {} m from the base)",
        sig(q * 1e6, 3),
        sig(q * reach * 1e6, 2),
        sig(reach, 3)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use servolab_plot::nice_floor;

    /// Percent change and the 1-2-5 floor used for the path magnification.
    #[test]
    fn helpers() {
        assert!((percent_change(100.0, 72.0) + 28.0).abs() < 1e-12);
        assert_eq!(percent_change(80.0, 100.0), 25.0);
        assert!(percent_change(0.0, 1.0).is_nan());
        assert_eq!(nice_floor(44.1), 20.0);
        assert_eq!(nice_floor(230.0), 200.0);
        assert_eq!(nice_floor(7.0), 5.0);
        assert_eq!(nice_floor(f64::NAN), 1.0);
        assert_eq!(sig(0.008534, 3), "0.00853");
        assert_eq!(sig(59.05, 3), "59.0");
        assert_eq!(
            common(vec![("a".into(), "1".into()), ("b".into(), "1".into())]),
            "1"
        );
        assert!(
            common(vec![("a".into(), "1".into()), ("b".into(), "2".into())]).starts_with("varies")
        );
    }
}
