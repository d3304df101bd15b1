//! The paper's claims, evaluated on the results.

use servolab::metrics::ContourMetrics;

use super::figures::pretty_scheme;
use super::json::{Claim, ResultEntry};
use super::report::{pct, sig};
use super::studies::percent_change;

pub(super) fn motor_rms(results: &[ResultEntry], scheme: &str, hz: f64) -> Option<f64> {
    results
        .iter()
        .find(|r| {
            r.experiment == "motor"
                && r.scheme == scheme
                && r.disturbance_hz.is_some_and(|f| (f - hz).abs() < 1e-9)
        })
        .and_then(|r| r.metrics.velocity_error_true_rad_s)
        .map(|m| m.rms)
}

pub(super) fn circle_metrics(
    results: &[ResultEntry],
    scheme: &str,
    true_state: bool,
) -> Option<ContourMetrics> {
    results
        .iter()
        .find(|r| r.experiment == "circle" && r.scheme == scheme)
        .and_then(|r| {
            if true_state {
                r.metrics.contour_error_true_um
            } else {
                r.metrics.contour_error_um
            }
        })
}

/// Least relative improvement per step that counts as "clear", percent.
pub(super) const CLEAR_STEP_PERCENT: f64 = 10.0;

/// The paper's claims, evaluated on the results (true-state velocity error for the
/// motor, encoder contour error for the circle, as in the paper's Table 3).
pub(super) fn evaluate_claims(results: &[ResultEntry]) -> Vec<Claim> {
    let mut claims = Vec::new();
    let (lo, hi) = (10.0, 80.0);
    for hz in [lo, hi] {
        if let (Some(p), Some(d)) = (
            motor_rms(results, "pi+proposed", hz),
            motor_rms(results, "pi+dob", hz),
        ) {
            claims.push(Claim {
                claim: format!("motor, {hz} Hz: PI + proposed below PI + DOB"),
                evidence: format!("velocity-error RMS {} vs {} rad/s", sig(p, 3), sig(d, 3)),
                holds: p < d,
            });
        }
    }
    let ratio = |s: &str| match (motor_rms(results, s, hi), motor_rms(results, s, lo)) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    let paper = ["pi", "pi+dob", "pi+proposed"];
    if let Some(rd) = ratio("pi+dob") {
        let others: Vec<(String, f64)> = paper
            .iter()
            .filter(|s| **s != "pi+dob")
            .filter_map(|s| ratio(s).map(|r| (s.to_string(), r)))
            .collect();
        let holds = others.iter().all(|(_, r)| rd > *r);
        let ev: Vec<String> = std::iter::once(format!("PI + DOB x{}", sig(rd, 3)))
            .chain(
                others
                    .iter()
                    .map(|(s, r)| format!("{} x{}", pretty_scheme(s), sig(*r, 3))),
            )
            .collect();
        claims.push(Claim {
            claim: "motor: the 80 Hz case is where the DOB degrades most (RMS 80 Hz / 10 Hz, among the paper's schemes)".into(),
            evidence: ev.join(", "),
            holds,
        });
    }
    let chain = ["pi", "pi+friction", "pi+friction+proposed"];
    let m: Vec<Option<ContourMetrics>> = chain
        .iter()
        .map(|s| circle_metrics(results, s, false))
        .collect();
    if let [Some(a), Some(b), Some(c)] = m[..] {
        let order = |f: fn(&ContourMetrics) -> f64| f(&a) > f(&b) && f(&b) > f(&c);
        let holds = order(|x| x.aiae) && order(|x| x.rms) && order(|x| x.max);
        claims.push(Claim {
            claim: "circle: PI > PI + friction > PI + friction + proposed in AIAE, RMS and MAX (encoders)".into(),
            evidence: format!(
                "AIAE {}/{}/{}, RMS {}/{}/{}, MAX {}/{}/{} um",
                sig(a.aiae, 3), sig(b.aiae, 3), sig(c.aiae, 3),
                sig(a.rms, 3), sig(b.rms, 3), sig(c.rms, 3),
                sig(a.max, 3), sig(b.max, 3), sig(c.max, 3)
            ),
            holds,
        });
        let steps = [
            percent_change(a.aiae, b.aiae),
            percent_change(a.rms, b.rms),
            percent_change(a.max, b.max),
            percent_change(b.aiae, c.aiae),
            percent_change(b.rms, c.rms),
            percent_change(b.max, c.max),
        ];
        claims.push(Claim {
            claim: format!("circle: each step is a clear improvement (every metric better by more than {CLEAR_STEP_PERCENT} %)"),
            evidence: format!(
                "friction: AIAE {}, RMS {}, MAX {}; proposed: AIAE {}, RMS {}, MAX {} (paper RMS -28 %, -23 %)",
                pct(steps[0]), pct(steps[1]), pct(steps[2]), pct(steps[3]), pct(steps[4]), pct(steps[5])
            ),
            holds: steps.iter().all(|s| *s < -CLEAR_STEP_PERCENT),
        });
        claims.push(Claim {
            claim: "circle: PI-alone RMS in the paper's range (tens to a few hundred um; tested 10..1000 um)".into(),
            evidence: format!("{} um (paper 103.63 um)", sig(a.rms, 3)),
            holds: a.rms > 10.0 && a.rms < 1000.0,
        });
    }
    claims
}
