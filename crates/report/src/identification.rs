//! The friction-identification section: the paper's Fig. 5 equivalent, identified on
//! the simulated card of `circle-pi-friction` (whose true friction is the mismatched
//! Table 2), identified against true parameters, and the circle re-run with the
//! identified parameters in place of the published Table 2.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use servolab::config::Config;
use servolab::identify::{IdentifyOptions, IdentifyRunError, identify, with_friction_params};
use servolab::metrics::ContourMetrics;
use servolab::run::{self, RunError, RunOptions};
use servolab_plant::{LuGreParams, Stribeck};

use super::ReproduceError;
use super::report::sig;
use super::scenarios::Scenario;

/// The scenario whose card is identified and whose circle is re-run.
const BASE: &str = "circle-pi-friction";
/// The same circle with the proposed observer.
const PROPOSED: &str = "circle-pi-friction-proposed";

/// One identified parameter against the truth and the published value.
#[derive(Debug, Clone, Serialize)]
pub(super) struct ParamRow {
    pub(super) joint: usize,
    pub(super) name: &'static str,
    pub(super) unit: &'static str,
    pub(super) truth: f64,
    pub(super) identified: f64,
    pub(super) se: f64,
    pub(super) published: f64,
}

/// One circle run.
#[derive(Debug, Clone, Serialize)]
pub(super) struct CircleRow {
    pub(super) scheme: String,
    pub(super) friction_params: &'static str,
    pub(super) status: String,
    pub(super) contour_true_um: Option<ContourMetrics>,
}

/// One latency measurement: the card's configured delay and what each joint measured.
#[derive(Debug, Clone, Serialize)]
pub(super) struct LatencyRow {
    pub(super) configured_ticks: u32,
    pub(super) status: String,
    /// Per joint (1-based): measured delay, ticks, and the precursor.
    pub(super) joints: Vec<(usize, usize, f64)>,
}

/// What the section shows (also written as `identification.json`).
#[derive(Debug, Clone, Serialize)]
pub(super) struct IdentStudy {
    pub(super) config: String,
    pub(super) passed: bool,
    pub(super) problems: Vec<String>,
    pub(super) map_duration_s: f64,
    pub(super) presliding_duration_s: f64,
    pub(super) params: Vec<ParamRow>,
    pub(super) circle: Vec<CircleRow>,
    pub(super) latency: Vec<LatencyRow>,
    /// The figure and the outputs, relative to the report folder.
    pub(super) dir: String,
}

fn alpha(p: &LuGreParams) -> f64 {
    match p.stribeck {
        Stribeck::Exponential { alpha_s_per_rad } => alpha_s_per_rad,
        Stribeck::Gaussian { .. } => f64::NAN,
    }
}

fn circle_run(
    cfg: &Config,
    label: &str,
    interrupted: &(dyn Fn() -> bool + Sync),
) -> Result<(String, Option<ContourMetrics>), ReproduceError> {
    let opts = RunOptions {
        backend: None,
        out_dir: Default::default(),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files: false,
        keep_series: false,
    };
    let span = tracing::error_span!("run", run = %label);
    let _in = span.enter();
    let r = run::run(cfg, label, &opts, interrupted).map_err(|e| match e {
        RunError::Config(c) => ReproduceError::Config {
            name: label.to_string(),
            source: c,
        },
        e => ReproduceError::Run {
            name: label.to_string(),
            problem: e.to_string(),
        },
    })?;
    if r.summary.status == "interrupted" {
        return Err(ReproduceError::Interrupted);
    }
    Ok((
        r.summary.status.clone(),
        r.summary.metrics.contour_error_true_um,
    ))
}

/// Identify on the base scenario's card (outputs in `dir/identification/`), then run
/// the circle with each set of friction parameters. `None` when the bundled scenarios
/// do not include the base.
pub(super) fn run_study(
    dir: &Path,
    scenarios: &[Scenario],
    interrupted: &(dyn Fn() -> bool + Sync),
) -> Result<Option<IdentStudy>, ReproduceError> {
    if interrupted() {
        return Err(ReproduceError::Interrupted);
    }
    let Some(base) = scenarios.iter().find(|s| s.name == BASE) else {
        return Ok(None);
    };
    let out = dir.join("identification");
    let span = tracing::error_span!("run", run = %format!("identify {}", base.name));
    let in_span = span.enter();
    let r = identify(
        &base.cfg,
        &base.label,
        &IdentifyOptions {
            out_dir: out.clone(),
            backend: None,
        },
        interrupted,
    )
    .map_err(|e| match e {
        // Stopped by the interrupt (as a run job would be): the reproduction was interrupted.
        _ if interrupted() => ReproduceError::Interrupted,
        IdentifyRunError::Config(c) => ReproduceError::Config {
            name: base.name.clone(),
            source: c,
        },
        IdentifyRunError::Output { path, problem } => ReproduceError::Output { path, problem },
        IdentifyRunError::Run(e) => ReproduceError::Run {
            name: format!("identify {}", base.name),
            problem: e.to_string(),
        },
    })?;
    drop(in_span);
    let id = &r.identification;
    let published: Vec<LuGreParams> = base
        .cfg
        .controller
        .friction
        .as_ref()
        .map(|f| f.identified.clone())
        .unwrap_or_default();
    let mut params = Vec::new();
    if let Some(truth) = &r.truth {
        for ax in &id.axes {
            let (Some(t), Some(p)) = (truth.get(ax.axis), published.get(ax.axis)) else {
                continue;
            };
            let j = ax.axis + 1;
            if let Some(f) = &ax.static_fit {
                for (name, unit, tv, (iv, se), pv) in [
                    ("Fc", "N m", t.coulomb_nm, f.coulomb_nm, p.coulomb_nm),
                    ("Fs", "N m", t.stiction_nm, f.stiction_nm, p.stiction_nm),
                    ("alpha", "s/rad", alpha(t), f.alpha_s_per_rad, alpha(p)),
                    (
                        "sigma2",
                        "N m s/rad",
                        t.sigma2_nm_s_per_rad,
                        f.sigma2_nm_s_per_rad,
                        p.sigma2_nm_s_per_rad,
                    ),
                ] {
                    params.push(ParamRow {
                        joint: j,
                        name,
                        unit,
                        truth: tv,
                        identified: iv,
                        se,
                        published: pv,
                    });
                }
            }
            if let Some(d) = &ax.dynamic_fit {
                for (name, unit, tv, (iv, se), pv) in [
                    (
                        "sigma0",
                        "N m/rad",
                        t.sigma0_nm_per_rad,
                        d.sigma0_nm_per_rad,
                        p.sigma0_nm_per_rad,
                    ),
                    (
                        "sigma1",
                        "N m s/rad",
                        t.sigma1_nm_s_per_rad,
                        d.sigma1_nm_s_per_rad,
                        p.sigma1_nm_s_per_rad,
                    ),
                ] {
                    params.push(ParamRow {
                        joint: j,
                        name,
                        unit,
                        truth: tv,
                        identified: iv,
                        se,
                        published: pv,
                    });
                }
            }
        }
    }
    // The circle: as bundled (Table 2), with the identified and with the true friction.
    let mut circle = Vec::new();
    let mut sets: Vec<(&'static str, Option<Vec<LuGreParams>>)> =
        vec![("Table 2 (published)", None)];
    if let Some(p) = id.lugre() {
        sets.push(("identified", Some(p)));
    }
    if let Some(t) = &r.truth {
        sets.push(("true", Some(t.clone())));
    }
    let proposed = scenarios.iter().find(|s| s.name == PROPOSED);
    for sc in std::iter::once(base).chain(proposed) {
        for (which, p) in &sets {
            if sc.name == PROPOSED && *which == "true" {
                continue;
            }
            let cfg = match p {
                Some(p) => with_friction_params(&sc.cfg, p),
                None => sc.cfg.clone(),
            };
            let (status, m) = circle_run(&cfg, &format!("{} ({which})", sc.label), interrupted)?;
            circle.push(CircleRow {
                scheme: sc.name.clone(),
                friction_params: which,
                status,
                contour_true_um: m,
            });
        }
    }
    // The latency experiment alone on the same card with 1 to 3 ticks of transport
    // delay (the main identification above measured the card as configured).
    let mut latency = vec![LatencyRow {
        configured_ticks: base
            .cfg
            .card
            .sim
            .as_ref()
            .map_or(0, |s| s.transport_delay_ticks),
        status: if id.latency.is_empty() {
            "not run".into()
        } else {
            "measured".into()
        },
        joints: id
            .latency
            .iter()
            .map(|l| (l.axis + 1, l.delay_ticks, l.precursor))
            .collect(),
    }];
    for d in 1..=3u32 {
        let mut cfg = base.cfg.clone();
        if let Some(sim) = cfg.card.sim.as_mut() {
            sim.transport_delay_ticks = d;
        }
        let mut ids = cfg.identify.clone().unwrap_or_default();
        ids.friction = false;
        ids.latency = true;
        cfg.identify = Some(ids);
        let row = match identify(
            &cfg,
            &format!("{} (transport_delay_ticks = {d})", base.label),
            &IdentifyOptions {
                out_dir: dir.join(format!("identification/latency-d{d}")),
                backend: None,
            },
            interrupted,
        ) {
            Ok(r) => LatencyRow {
                configured_ticks: d,
                status: if r.passed() {
                    "measured".into()
                } else {
                    format!("failed: {}", r.identification.problems.join("; "))
                },
                joints: r
                    .identification
                    .latency
                    .iter()
                    .map(|l| (l.axis + 1, l.delay_ticks, l.precursor))
                    .collect(),
            },
            Err(IdentifyRunError::Run(e)) => LatencyRow {
                configured_ticks: d,
                status: format!("stopped: {e}"),
                joints: Vec::new(),
            },
            Err(IdentifyRunError::Config(c)) => {
                return Err(ReproduceError::Config {
                    name: base.name.clone(),
                    source: c,
                });
            }
            Err(IdentifyRunError::Output { path, problem }) => {
                return Err(ReproduceError::Output { path, problem });
            }
        };
        latency.push(row);
    }
    Ok(Some(IdentStudy {
        config: base.label.clone(),
        passed: r.passed(),
        problems: id.problems.clone(),
        map_duration_s: id.map_duration_s,
        presliding_duration_s: id.presliding_duration_s,
        params,
        circle,
        latency,
        dir: "identification".into(),
    }))
}

fn pct(a: f64, b: f64) -> String {
    format!("{:+.2} %", 100.0 * (a / b - 1.0))
}

fn rms_of(st: &IdentStudy, scheme: &str, which: &str) -> Option<f64> {
    st.circle
        .iter()
        .find(|c| c.scheme == scheme && c.friction_params == which)
        .and_then(|c| c.contour_true_um.map(|m| m.rms))
}

/// The section's markdown.
pub(super) fn section(s: &mut String, st: Option<&IdentStudy>, prefix: &str) {
    let _ = writeln!(s, "## Friction identification (the paper's Fig. 5)\n");
    let Some(st) = st else {
        let _ = writeln!(s, "Not run: the bundled scenarios have no `{BASE}`.\n");
        return;
    };
    let _ = writeln!(
        s,
        "`servolab identify` run on the simulated card of `{}` through the card interface only \
         (encoder counts and commanded torque; method and limits in `docs/identification.md`): \
         a friction-velocity map of {} s of card time (constant-velocity plateaus in both \
         directions, per joint), the static LuGre fit, and {} s of pre-sliding torque steps for \
         sigma0 and sigma1. The card's true friction is the configs' mismatched Table 2 (Fc and \
         Fs +25 %, sigma2 +50 %). Quality tests: {}. Outputs in [`{}/`]({prefix}{}/).\n",
        BASE,
        sig(st.map_duration_s, 4),
        sig(st.presliding_duration_s, 3),
        if st.passed {
            "all passed".to_string()
        } else {
            format!("failed: {}", st.problems.join("; "))
        },
        st.dir,
        st.dir
    );
    let _ = writeln!(
        s,
        "![Friction-velocity map: measured points with +-1 sd of the torque, fitted and true static curves]({prefix}{}/friction_map.svg)\n",
        st.dir
    );
    let _ = writeln!(
        s,
        "Identified against true parameters (motor shaft; standard errors from the fit's Jacobian and residual, \
         the pre-sliding ones corrected for the residual's autocorrelation):\n"
    );
    let _ = writeln!(
        s,
        "| joint | parameter | true | identified ± se | error | Table 2 (published) | its error |\n|---|---|---|---|---|---|---|"
    );
    for p in &st.params {
        let _ = writeln!(
            s,
            "| {} | {} ({}) | {} | {} ± {} | {} | {} | {} |",
            p.joint,
            p.name,
            p.unit,
            sig(p.truth, 5),
            sig(p.identified, 5),
            sig(p.se, 2),
            pct(p.identified, p.truth),
            sig(p.published, 5),
            pct(p.published, p.truth)
        );
    }
    let _ = writeln!(
        s,
        "\nThe circle re-run with each set of friction parameters in the compensation (true contour error, µm, whole run):\n"
    );
    let _ = writeln!(
        s,
        "| scenario | friction parameters | status | AIAE | RMS | MAX |\n|---|---|---|---|---|---|"
    );
    for c in &st.circle {
        let m = c.contour_true_um;
        let f = |x: Option<f64>| x.map_or("n/a".into(), |v| sig(v, 4));
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} |",
            c.scheme,
            c.friction_params,
            c.status,
            f(m.map(|m| m.aiae)),
            f(m.map(|m| m.rms)),
            f(m.map(|m| m.max))
        );
    }
    let (pub_f, id_f, true_f) = (
        rms_of(st, BASE, "Table 2 (published)"),
        rms_of(st, BASE, "identified"),
        rms_of(st, BASE, "true"),
    );
    let (pub_p, id_p) = (
        rms_of(st, PROPOSED, "Table 2 (published)"),
        rms_of(st, PROPOSED, "identified"),
    );
    if let (Some(a), Some(b), Some(t)) = (pub_f, id_f, true_f) {
        let _ = writeln!(
            s,
            "\nFriction compensation from the identified parameters {} compensation from the published Table 2: \
             RMS {} µm against {} µm ({}); it is within {} of the true-parameter compensation ({} µm).",
            if b < a { "beats" } else { "does not beat" },
            sig(b, 4),
            sig(a, 4),
            pct(b, a),
            pct(b, t),
            sig(t, 4)
        );
    }
    if let (Some(a), Some(b), Some(pa), Some(pb)) = (pub_f, id_f, pub_p, id_p) {
        let gain_pub = a - pa;
        let gain_id = b - pb;
        let _ = writeln!(
            s,
            "The proposed observer's gain on top of friction compensation: {} µm RMS with Table 2 \
             ({} → {}), {} µm with the identified parameters ({} → {}): {} % of it remains once the \
             friction is identified.\n",
            sig(gain_pub, 3),
            sig(a, 4),
            sig(pa, 4),
            sig(gain_id, 3),
            sig(b, 4),
            sig(pb, 4),
            sig(100.0 * gain_id / gain_pub, 2)
        );
    } else {
        let _ = writeln!(s);
    }
    if !st.latency.is_empty() {
        let _ = writeln!(
            s,
            "The card's input delay, measured by the latency experiment (each joint slides at a \
             constant velocity with a binary torque dither added to its loop; the delay is the \
             first lag of the encoder's response, fitted with the dither as instrument; method in \
             `docs/identification.md`), on this card as configured and with 1 to 3 ticks of \
             transport delay set:\n"
        );
        let _ = writeln!(
            s,
            "| configured delay (ticks) | status | measured per joint (ticks; response before it, % of peak) |\n|---|---|---|"
        );
        for r in &st.latency {
            let j: Vec<String> = r
                .joints
                .iter()
                .map(|(j, d, p)| format!("joint {j}: {d} ({:.0} %)", 100.0 * p))
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                r.configured_ticks,
                r.status.replace('|', "/"),
                if j.is_empty() {
                    "-".into()
                } else {
                    j.join(", ")
                }
            );
        }
        let _ = writeln!(s);
    }
}
