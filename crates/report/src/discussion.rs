//! The report's discussion paragraphs: sweep, encoder, circle and rig realism.

use std::fmt::Write as _;

use servolab::metrics::ContourMetrics;

use servolab::config::DisturbanceSection;

use super::claims::circle_metrics;
use super::figures::pretty_scheme;
use super::json::{EncoderPoint, RealismEntry, RealismRun, SweepPoint};
use super::report::{pct, sig};
use super::studies::{ENCODER_COUNTS, Realism, percent_change};
use super::{CIRCLE_SCHEMES, Ctx, PAPER_TABLE3_UM};

pub(super) fn dob_beats_proposed(sweep: &[SweepPoint]) -> Option<String> {
    let get = |sc: &str| -> Vec<&SweepPoint> {
        sweep
            .iter()
            .filter(|p| p.scheme == sc && p.status == "completed")
            .collect()
    };
    let (dob, prop) = (get("pi+dob"), get("pi+proposed"));
    if dob.is_empty() || prop.is_empty() {
        return None;
    }
    let wins: Vec<String> = dob
        .iter()
        .filter_map(|d| {
            prop.iter()
                .find(|p| p.disturbance_hz == d.disturbance_hz)
                .filter(|p| p.rms_true_rad_s >= d.rms_true_rad_s)
                .map(|_| sig(d.disturbance_hz, 3))
        })
        .collect();
    let ratio: Vec<f64> = dob
        .iter()
        .filter_map(|d| {
            prop.iter()
                .find(|p| p.disturbance_hz == d.disturbance_hz)
                .map(|p| d.rms_true_rad_s / p.rms_true_rad_s)
        })
        .collect();
    let lo = ratio.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ratio.iter().copied().fold(0.0, f64::max);
    Some(if wins.is_empty() {
        format!(
            "The proposed observer is below the DOB at every swept frequency (DOB / proposed RMS between x{} and x{}).",
            sig(lo, 3),
            sig(hi, 3)
        )
    } else {
        format!(
            "The DOB is at or below the proposed observer at {} Hz.",
            wins.join(", ")
        )
    })
}

pub(super) fn encoder_discussion(s: &mut String, enc: &[EncoderPoint]) {
    let rms = |sc: &str, cpr: u32| {
        enc.iter()
            .find(|p| p.scheme == sc && p.counts_per_rev == cpr)
            .filter(|p| p.status == "completed")
            .and_then(|p| p.metrics.velocity_error_true_rad_s)
            .map(|m| m.rms)
    };
    let (fine, coarse) = (ENCODER_COUNTS[0], ENCODER_COUNTS[ENCODER_COUNTS.len() - 1]);
    if let (Some(pf), Some(pc)) = (rms("pi+proposed", fine), rms("pi+proposed", coarse)) {
        let _ = write!(
            s,
            "With the {coarse}-count encoder the proposed scheme's true velocity-error RMS grows from {} to {} rad/s \
             (x{}): its velocity feedback and the observer's error state E both come from the differenced encoder, \
             and a one-count step per sample is far above the disturbance-induced error it is meant to remove.",
            sig(pf, 3),
            sig(pc, 3),
            sig(pc / pf, 3)
        );
        if let (Some(dc), Some(pic)) = (rms("pi+dob", coarse), rms("pi", coarse)) {
            let _ = write!(
                s,
                " The DOB reaches {} rad/s and PI alone {} rad/s with the same encoder{}",
                sig(dc, 3),
                sig(pic, 3),
                if pc < dc {
                    ", so the proposed observer stays the best of the compared schemes, by a smaller margin."
                } else {
                    "."
                }
            );
        }
        let _ = writeln!(
            s,
            " The paper's simulation assumed ideal sensing; on a rig with its 10000-count encoder the motor \
            case would need a lower loop rate or velocity filtering, which the paper's gains (stable only near 100 kHz) do not allow.\n"
        );
    }
}

pub(super) fn circle_discussion(s: &mut String, c: &Ctx) {
    let m: Vec<Option<ContourMetrics>> = ["pi", "pi+friction", "pi+friction+proposed"]
        .iter()
        .map(|sc| circle_metrics(c.results, sc, false))
        .collect();
    let [Some(a), Some(b), Some(cc)] = m[..] else {
        return;
    };
    let p = &PAPER_TABLE3_UM;
    let step1 = percent_change(a.rms, b.rms);
    let step2 = percent_change(b.rms, cc.rms);
    let p1 = percent_change(p[0].1.rms, p[1].1.rms);
    let p2 = percent_change(p[1].1.rms, p[2].1.rms);
    let _ = writeln!(s, "### What reproduces and what does not\n");
    let ord = |f: fn(&ContourMetrics) -> f64| f(&a) > f(&b) && f(&b) > f(&cc);
    let ordering = if ord(|x| x.aiae) && ord(|x| x.rms) && ord(|x| x.max) {
        "**The ordering reproduces**: PI > PI + friction > PI + friction + proposed in AIAE, RMS and MAX"
    } else {
        "**The ordering does not fully reproduce**: PI > PI + friction > PI + friction + proposed fails in at least one metric"
    };
    let _ = writeln!(
        s,
        "- {ordering} (see the claims table).\n\
         - **The sizes do not.** PI alone gives RMS {} um against the paper's {} um; friction compensation changes the RMS by {} \
         here against {} on the rig, and the proposed observer by a further {} against {}. After both steps the simulated RMS is \
         {} of the PI baseline; on the rig it is {}.{}\n\
         - The closeness of the PI MAX ({} vs {} um) is not evidence of fidelity: the circle's size and speed are this project's \
         choices, and AIAE and RMS of the same run differ from the paper's by x{} and x{}.",
        sig(a.rms, 3),
        p[0].1.rms,
        pct(step1),
        pct(p1),
        pct(step2),
        pct(p2),
        sig(cc.rms / a.rms * 100.0, 2) + " %",
        sig(p[2].1.rms / p[0].1.rms * 100.0, 2) + " %",
        if step1.abs() > 1.5 * p1.abs() {
            " The friction-compensation step in particular is much larger in simulation."
        } else {
            ""
        },
        sig(a.max, 4),
        p[0].1.max,
        sig(p[0].1.aiae / a.aiae, 2),
        sig(p[0].1.rms / a.rms, 2),
    );
    let _ = writeln!(
        s,
        "\nWhy: in the simulation the controller's rigid-body model is exact (its nominal arm is the true arm without friction: \
         same links, same reflected rotor inertias), no external disturbance acts{dist}, and the one error the compensation does \
         not know is the friction-parameter mismatch between the true plant and Table 2 (see assumptions), which is exactly \
         what the observer is designed to remove. Besides it, only the encoder quantisation and the cascade's finite bandwidth \
         limit the contour error. The rig's contour error also contains effects this model does not have, which neither the LuGre compensation nor a \
         joint-level observer of this kind removes well, and which put a floor under each step's gain:\n\n\
         - torque ripple and cogging of the AC servomotors, and the current-loop dynamics of the drives (modelled as an ideal torque source);\n\
         - the transmission: backlash, compliance and kinematic error of a harmonic-drive-like gear (the model is a rigid, \
           lossless ratio N, itself an assumption: the paper names no transmission);\n\
         - encoder noise, line-count interpolation error and mounting eccentricity (the simulated encoder is an ideal quantiser; \
           noise is tried in the rig-realism study below);\n\
         - identification error beyond the friction: link masses and inertias, rotor inertias (assumed from the motor class) and \
           friction that varies with temperature, position and load (the model's friction is a fixed LuGre per motor);\n\
         - cable and hose forces, base vibration, and kinematic calibration error (link lengths, encoder zero offsets), which \
           appear directly as contour error;\n\
         - card I/O latency beyond one sample (the simulated card applies each command at the next tick; extra latency and a \
           random joint torque are tried in the rig-realism study below).\n\n\
         No parameter was tuned to match the paper's numbers; the configs hold physically plausible choices for everything the \
         paper leaves open (listed below).\n",
        dist = if c.scenarios.iter().filter_map(|s| s.circle()).all(|ci| ci
            .disturbance
            .iter()
            .all(|d| matches!(d, DisturbanceSection::None)))
        {
            " (`card.sim.plant.arm.disturbance` is none in every circle config)"
        } else {
            " beyond the configured `card.sim.plant.arm.disturbance`"
        }
    );
}

/// The realism condition in words (report text).
pub(super) fn realism_words(name: &str) -> String {
    match Realism::all().into_iter().find(|c| c.name() == name) {
        Some(Realism::Ideal) => "idealised (bundled)".into(),
        Some(Realism::Latency(1)) => "1 tick of command latency".into(),
        Some(Realism::Latency(n)) => format!("{n} ticks of command latency"),
        Some(Realism::LatencyAware(1)) => {
            "1 tick of command latency, latency-aware nominal model".into()
        }
        Some(Realism::LatencyAware(n)) => {
            format!("{n} ticks of command latency, latency-aware nominal model")
        }
        Some(Realism::EncoderNoise(c)) => format!("encoder noise {c} count RMS"),
        Some(Realism::RandomTorque {
            std_nm,
            bandwidth_hz,
        }) => format!("random joint torque {std_nm} N m RMS, {bandwidth_hz} Hz"),
        None => name.to_string(),
    }
}

/// How a step (percent change of the RMS) moved from the idealised value, judged
/// against the paper's step: a step that stays an improvement and comes closer to the
/// paper's by more than `EPS_PP` percentage points moves "toward" it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum StepMove {
    Toward,
    Away,
    Unchanged,
    Reversed,
}

/// Percentage points below which a step counts as unchanged.
pub(super) const STEP_EPS_PP: f64 = 2.0;

pub(super) fn step_move(ideal: f64, now: f64, paper: f64) -> StepMove {
    if now >= 0.0 {
        StepMove::Reversed
    } else if (now - ideal).abs() < STEP_EPS_PP {
        StepMove::Unchanged
    } else if (now - paper).abs() < (ideal - paper).abs() {
        StepMove::Toward
    } else {
        StepMove::Away
    }
}

pub(super) fn realism_discussion(s: &mut String, c: &Ctx, prefix: &str) {
    let st = c.realism;
    let Some(ideal) = st.conditions.first() else {
        return;
    };
    let (p1, p2) = (
        st.paper_friction_rms_change_percent,
        st.paper_proposed_rms_change_percent,
    );
    let rate_hz = c
        .scenarios
        .iter()
        .find(|s| s.circle().is_some())
        .map_or(f64::NAN, |s| s.cfg.scenario.rate_hz);
    let _ = writeln!(
        s,
        "### Rig realism: which idealisations the improvements rest on\n"
    );
    let _ = writeln!(
        s,
        "Each circle scenario re-run with one idealisation of the simulation removed at a time, on in-memory copies of \
         the bundled configs (same seed, gains and friction mismatch; nothing re-tuned): {}. Contour-error RMS from the \
         encoders, um; Δ friction is PI → PI + friction, Δ proposed is PI + friction → PI + friction + proposed, \
         Δ ESO is PI + friction → PI + friction + ESO (percent, negative = better). Per-run metrics, true-state \
         contour error and following errors: [`realism_study.json`]({}realism_study.json).\n",
        st.conditions
            .iter()
            .skip(1)
            .map(|e| format!("`{}`", e.change))
            .collect::<Vec<_>>()
            .join("; "),
        prefix,
    );
    let _ = writeln!(
        s,
        "| condition | {} | Δ friction | Δ proposed | Δ ESO |\n|---|{}---:|---:|---:|",
        CIRCLE_SCHEMES
            .iter()
            .map(|x| pretty_scheme(x))
            .collect::<Vec<_>>()
            .join(" | "),
        "---:|".repeat(CIRCLE_SCHEMES.len())
    );
    let opt_pct = |v: Option<f64>| v.map_or("–".into(), pct);
    for e in &st.conditions {
        let cells: Vec<String> = CIRCLE_SCHEMES
            .iter()
            .map(|sc| match e.runs.iter().find(|r| r.scheme == *sc) {
                None => "–".into(),
                Some(r) if r.status == "completed" => {
                    r.contour_error_um.map_or("–".into(), |m| sig(m.rms, 3))
                }
                Some(r) => match &r.fault {
                    Some(f) => format!(
                        "**{}** ({} at t = {} s)",
                        r.status,
                        f.kind,
                        sig(f.tick as f64 / rate_hz, 3)
                    ),
                    None => format!("**{}**", r.status),
                },
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            realism_words(&e.condition),
            cells.join(" | "),
            opt_pct(e.friction_rms_change_percent),
            opt_pct(e.proposed_rms_change_percent),
            opt_pct(e.eso_rms_change_percent)
        );
    }
    let paper_cells: Vec<String> = CIRCLE_SCHEMES
        .iter()
        .map(|sc| {
            PAPER_TABLE3_UM
                .iter()
                .find(|(n, _)| n == sc)
                .map_or("–".into(), |(_, m)| format!("{}", m.rms))
        })
        .collect();
    let _ = writeln!(
        s,
        "| the paper's rig (Table 3) | {} | {} | {} | – |\n",
        paper_cells.join(" | "),
        pct(p1),
        pct(p2)
    );

    // Supervisor: trips, or the margin to them.
    let runs: Vec<(&RealismEntry, &RealismRun)> = st
        .conditions
        .iter()
        .flat_map(|e| e.runs.iter().map(move |r| (e, r)))
        .collect();
    let trips: Vec<String> = runs
        .iter()
        .filter(|(_, r)| r.status != "completed")
        .map(|(e, r)| {
            format!(
                "{} under {} ({})",
                pretty_scheme(&r.scheme),
                realism_words(&e.condition),
                r.fault
                    .as_ref()
                    .map_or(r.status.clone(), |f| f.message.clone())
            )
        })
        .collect();
    let worst = runs
        .iter()
        .flat_map(|(e, r)| {
            r.max_following_error_rad
                .iter()
                .enumerate()
                .map(move |(j, v)| (*v, j, *e, *r))
        })
        .filter(|(v, ..)| v.is_finite())
        .max_by(|a, b| a.0.total_cmp(&b.0));
    let sup = c
        .scenarios
        .iter()
        .find(|s| s.circle().is_some())
        .map(|s| &s.cfg.supervisor);
    if trips.is_empty() {
        let _ = write!(s, "No run tripped the supervisor");
    } else {
        let _ = write!(
            s,
            "**{} run(s) tripped the supervisor**: {}",
            trips.len(),
            trips.join("; ")
        );
    }
    if let (Some((v, j, e, r)), Some(sup)) = (worst, sup) {
        let _ = write!(
            s,
            "; the largest following error of any study run is {} mrad ({}, joint {}, {}), against the supervisor's \
             limit of {} mrad at standstill growing to {} mrad at {} rad/s",
            sig(v * 1e3, 3),
            pretty_scheme(&r.scheme),
            j + 1,
            realism_words(&e.condition),
            sig(sup.following_error_min_rad * 1e3, 3),
            sig(sup.following_error_max_rad * 1e3, 3),
            sup.following_error_speed_rad_s
        );
    }
    let saturated: usize = runs.iter().filter(|(_, r)| r.saturated_ticks > 0).count();
    let _ = writeln!(
        s,
        ". {}\n",
        if saturated == 0 {
            "No run saturated a torque command.".to_string()
        } else {
            format!("{saturated} run(s) saturated the torque command on some ticks.")
        }
    );

    // Which conditions move the two steps toward the paper's.
    let (Some(f0), Some(q0)) = (
        ideal.friction_rms_change_percent,
        ideal.proposed_rms_change_percent,
    ) else {
        return;
    };
    let mut clauses = Vec::new();
    let mut both = Vec::new();
    let mut friction_only = Vec::new();
    let mut proposed_only = Vec::new();
    let mut neither = Vec::new();
    for e in st.conditions.iter().skip(1) {
        let w = realism_words(&e.condition);
        let (Some(f), Some(q)) = (e.friction_rms_change_percent, e.proposed_rms_change_percent)
        else {
            clauses.push(format!(
                "{w}: a step cannot be computed (a run did not complete)"
            ));
            neither.push(w);
            continue;
        };
        let (mf, mq) = (step_move(f0, f, p1), step_move(q0, q, p2));
        let words = |m: StepMove| match m {
            StepMove::Toward => "toward the paper's",
            StepMove::Away => "away from the paper's",
            StepMove::Unchanged => "about unchanged",
            StepMove::Reversed => "no longer an improvement",
        };
        clauses.push(format!(
            "{w}: friction {} ({}), proposed {} ({})",
            pct(f),
            words(mf),
            pct(q),
            words(mq)
        ));
        match (mf == StepMove::Toward, mq == StepMove::Toward) {
            (true, true) => both.push(w),
            (true, false) => friction_only.push(w),
            (false, true) => proposed_only.push(w),
            (false, false) => neither.push(w),
        }
    }
    let list = |v: &[String]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let _ = writeln!(
        s,
        "Against the idealised steps (friction {}, proposed {}) and the paper's ({}, {}): {}. Moving both steps toward \
         the paper's: {}; the friction step only: {}; the proposed step only: {}; neither: {}. (\"Toward\" means the step \
         stays an improvement and comes more than {STEP_EPS_PP} percentage points closer to the paper's; these are \
         single conditions at one setting each, read from the numbers, not fitted to the paper.) With encoder noise the \
         encoder-measured contour error also contains the noise itself, as a rig's measurement does.\n",
        pct(f0),
        pct(q0),
        pct(p1),
        pct(p2),
        clauses.join("; "),
        list(&both),
        list(&friction_only),
        list(&proposed_only),
        list(&neither)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step moves "toward" the paper's only if it stays an improvement and gets
    /// closer by more than the tolerance.
    #[test]
    fn step_classification() {
        assert_eq!(step_move(-80.0, -50.0, -28.0), StepMove::Toward);
        assert_eq!(step_move(-80.0, -79.0, -28.0), StepMove::Unchanged);
        assert_eq!(step_move(-60.0, -80.0, -28.0), StepMove::Away);
        assert_eq!(step_move(-60.0, 5.0, -28.0), StepMove::Reversed);
        // Overshooting past the paper's value is only "toward" if it ends up closer.
        assert_eq!(step_move(-40.0, -10.0, -28.0), StepMove::Away);
    }
}
