//! The validation pass over a built reference, before a run: the planned motion sampled
//! on the loop's own tick grid (`t = k T` up to the run's duration, or the end of the
//! motion), each sample checked against the workspace, the elbow singularity, the
//! joint position, velocity and torque limits (torque `M(q) q'' + C(q, q') q'` of the
//! nominal arm, or `J q''` of the nominal motor), and for finiteness.
//!
//! Since the loop evaluates the reference only at those ticks, a reference that passes
//! is one the loop can run: no tick will find it unreachable or past a limit it was
//! planned within. Each violation is reported once per segment, check and axis, with
//! the first time and the worst value, as a [`SpecError`] naming the segment's origin
//! (its spec field, and the line of a file).

use servolab_control::AXES;
use servolab_control::scheme::SpecError;
use servolab_loop::reference::{RefSample, Reference, ReferenceError};
use servolab_plant::ArmParams;

/// What the validation knows of the mechanism's dynamics.
// Built once per run and passed by reference: the size of the arm variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NominalModel {
    /// No model: torques are not checked.
    None,
    /// The nominal arm (rigid body: friction is not part of the planned torque).
    Arm(ArmParams),
    /// A motor of this inertia (joint side).
    Motor {
        /// Inertia, kg m^2.
        inertia_kg_m2: f64,
    },
}

/// The limits a planned reference is held to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidationLimits {
    /// Sample period of the loop, s.
    pub period_s: f64,
    /// Duration of the run, s.
    pub duration_s: f64,
    /// End of the metrics window, s (`None`: the end of the run). Only the warning about
    /// a long rest after the motion looks at it: the motion is validated over the whole
    /// run.
    pub metrics_end_s: Option<f64>,
    /// Largest joint speed per axis, rad/s (the supervisor's).
    pub velocity_limit_rad_s: [f64; AXES],
    /// Largest joint torque per axis, N m (the supervisor's saturation).
    pub torque_limit_nm: [f64; AXES],
    /// Joint position range per axis, rad (`None`: not checked).
    pub position_limit_rad: Option<[[f64; 2]; AXES]>,
    /// The nominal dynamics for the torque check.
    pub nominal: NominalModel,
    /// A pose with `|sin q2| < sin(margin)` is near the elbow singularity, rad.
    pub singularity_margin_rad: f64,
    /// The measured start assumed for references relative to it, rad.
    pub start_pos_rad: [f64; AXES],
}

impl ValidationLimits {
    /// Default singularity margin, rad (about 3 degrees).
    pub const SINGULARITY_MARGIN_RAD: f64 = 0.05;
}

/// The outcome of validation: errors (the run must not start) and warnings.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReferenceCheck {
    /// Violations, each naming the field and the segment / line.
    pub errors: Vec<SpecError>,
    /// Remarks worth showing (a run much longer or shorter than the motion).
    pub warnings: Vec<String>,
}

/// Most samples validated (2e7: 5.5 h at 1 kHz).
pub const MAX_SAMPLES: u64 = 20_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Unreachable,
    NonFinite,
    Singular,
    Position,
    Velocity,
    Torque,
}

#[derive(Debug, Clone)]
struct Finding {
    kind: Kind,
    segment: u32,
    axis: usize,
    first_t_s: f64,
    worst: f64,
    at_t_s: f64,
    limit: f64,
    detail: [f64; 2],
}

/// Validate `reference` against `limits` (see the module doc). The reference is started
/// at `limits.start_pos_rad`; its results do not depend on this pass (a reference's
/// sample depends on `t` alone), so it can be started again for the run.
pub fn validate_reference(
    reference: &mut dyn Reference,
    limits: &ValidationLimits,
) -> ReferenceCheck {
    let mut check = ReferenceCheck::default();
    let t_period = limits.period_s;
    if !(t_period.is_finite() && t_period > 0.0)
        || limits.duration_s.is_nan()
        || limits.duration_s < 0.0
    {
        check.errors.push(SpecError::new(
            "",
            format!(
                "cannot validate with period {} s and duration {} s",
                t_period, limits.duration_s
            ),
        ));
        return check;
    }
    if let Err(e) = reference.start(&limits.start_pos_rad) {
        check
            .errors
            .push(SpecError::new("", format!("cannot start: {e}")));
        return check;
    }
    let end = reference.motion_end_s();
    let horizon = if end.is_finite() {
        limits.duration_s.min(end + 2.0 * t_period)
    } else {
        limits.duration_s
    };
    let mut n = (horizon / t_period).ceil() as u64;
    if n > MAX_SAMPLES {
        check.warnings.push(format!(
            "validated the first {MAX_SAMPLES} ticks ({:.1} s) of the reference only",
            MAX_SAMPLES as f64 * t_period
        ));
        n = MAX_SAMPLES;
    }
    let axes = reference.axes().min(AXES);
    let mut found: Vec<Finding> = Vec::new();
    let mut note = |kind: Kind,
                    segment: u32,
                    axis: usize,
                    t: f64,
                    value: f64,
                    limit: f64,
                    detail: [f64; 2]| {
        match found
            .iter_mut()
            .find(|f| f.kind == kind && f.segment == segment && f.axis == axis)
        {
            Some(f) => {
                if value > f.worst {
                    f.worst = value;
                    f.at_t_s = t;
                    f.detail = detail;
                }
            }
            None => found.push(Finding {
                kind,
                segment,
                axis,
                first_t_s: t,
                worst: value,
                at_t_s: t,
                limit,
                detail,
            }),
        }
    };
    let sin_margin = limits
        .singularity_margin_rad
        .clamp(0.0, std::f64::consts::FRAC_PI_2)
        .sin();
    let mut out = RefSample::default();
    for k in 0..=n {
        let t = k as f64 * t_period;
        out = RefSample {
            segment: out.segment,
            ..RefSample::default()
        };
        match reference.sample(t, &mut out) {
            Ok(()) => {}
            Err(ReferenceError::Unreachable {
                distance_m,
                min_reach_m,
                max_reach_m,
                ..
            }) => {
                let over = (distance_m - max_reach_m).max(min_reach_m - distance_m);
                note(
                    Kind::Unreachable,
                    out.segment,
                    0,
                    t,
                    over,
                    max_reach_m,
                    [distance_m, min_reach_m],
                );
                continue;
            }
            Err(_) => {
                note(Kind::NonFinite, out.segment, 0, t, 1.0, 0.0, [0.0; 2]);
                continue;
            }
        }
        let sp = out.setpoint;
        let seg = out.segment;
        let finite = sp.pos_rad[..axes]
            .iter()
            .chain(&sp.vel_rad_s[..axes])
            .chain(&sp.acc_rad_s2[..axes])
            .all(|v| v.is_finite());
        if !finite {
            note(Kind::NonFinite, seg, 0, t, 1.0, 0.0, [0.0; 2]);
            continue;
        }
        if axes == 2 {
            let s2 = sp.pos_rad[1].sin().abs();
            if s2 < sin_margin {
                note(
                    Kind::Singular,
                    seg,
                    1,
                    t,
                    sin_margin - s2,
                    limits.singularity_margin_rad,
                    [sp.pos_rad[1], 0.0],
                );
            }
        }
        for a in 0..axes {
            if let Some(pl) = limits.position_limit_rad {
                let p = sp.pos_rad[a];
                if p < pl[a][0] || p > pl[a][1] {
                    let over = (pl[a][0] - p).max(p - pl[a][1]);
                    note(Kind::Position, seg, a, t, over, 0.0, [p, 0.0]);
                }
            }
            let v = sp.vel_rad_s[a].abs();
            if v > limits.velocity_limit_rad_s[a] {
                note(
                    Kind::Velocity,
                    seg,
                    a,
                    t,
                    v,
                    limits.velocity_limit_rad_s[a],
                    [0.0; 2],
                );
            }
        }
        let tau: Option<[f64; AXES]> = match limits.nominal {
            NominalModel::None => None,
            NominalModel::Arm(arm) if axes == 2 => {
                let q = [sp.pos_rad[0], sp.pos_rad[1]];
                let qd = [sp.vel_rad_s[0], sp.vel_rad_s[1]];
                let m = arm.mass_matrix(q);
                let c = arm.coriolis_matrix(q, qd);
                let mut tau = [0.0; AXES];
                for i in 0..2 {
                    tau[i] = m[i][0] * sp.acc_rad_s2[0]
                        + m[i][1] * sp.acc_rad_s2[1]
                        + c[i][0] * qd[0]
                        + c[i][1] * qd[1];
                }
                Some(tau)
            }
            NominalModel::Motor { inertia_kg_m2 } => {
                let mut tau = [0.0; AXES];
                tau[0] = inertia_kg_m2 * sp.acc_rad_s2[0];
                Some(tau)
            }
            NominalModel::Arm(_) => None,
        };
        if let Some(tau) = tau {
            for a in 0..axes {
                if tau[a].abs() > limits.torque_limit_nm[a] {
                    note(
                        Kind::Torque,
                        seg,
                        a,
                        t,
                        tau[a].abs(),
                        limits.torque_limit_nm[a],
                        [0.0; 2],
                    );
                }
            }
        }
    }
    for f in found {
        let origin = reference.segment_origin(f.segment);
        let field = origin.as_ref().map_or(String::new(), |o| o.field.clone());
        let place = match &origin {
            Some(o) => {
                let mut s = String::new();
                if let Some(l) = o.line {
                    s.push_str(&format!("line {l}: "));
                }
                if !o.what.is_empty() {
                    s.push_str(&format!("{}: ", o.what));
                }
                s
            }
            None if reference.segments() > 1 => format!("segment {}: ", f.segment),
            None => String::new(),
        };
        let when = if f.first_t_s == f.at_t_s {
            format!("at t = {:.4} s", f.first_t_s)
        } else {
            format!(
                "from t = {:.4} s, worst at t = {:.4} s",
                f.first_t_s, f.at_t_s
            )
        };
        let what = match f.kind {
            Kind::Unreachable => format!(
                "leaves the reachable workspace {when}: the tool point is {:.6} m from the base, the arm reaches {:.6}..{:.6} m",
                f.detail[0], f.detail[1], f.limit
            ),
            Kind::NonFinite => format!("is not finite {when}"),
            Kind::Singular => format!(
                "passes within {} rad of the elbow singularity {when} (q2 = {:.6} rad; the Jacobian is singular at q2 = 0 and pi)",
                f.limit, f.detail[0]
            ),
            Kind::Position => format!(
                "takes joint {} outside its position limits {when} (q = {:.6} rad, {:.6} rad beyond)",
                f.axis + 1,
                f.detail[0],
                f.worst
            ),
            Kind::Velocity => format!(
                "needs {:.4} rad/s on joint {} {when}, above the velocity limit {} rad/s",
                f.worst,
                f.axis + 1,
                f.limit
            ),
            Kind::Torque => format!(
                "needs {:.4} N m on joint {} {when} (M(q) q'' + C q' of the nominal model), above the torque limit {} N m",
                f.worst,
                f.axis + 1,
                f.limit
            ),
        };
        check
            .errors
            .push(SpecError::new(field, format!("{place}{what}")));
    }
    if end.is_finite() {
        // The metrics cover the run up to `metrics_end_s` (if it is earlier): a long
        // rest inside that window dilutes them.
        let window_end = limits
            .metrics_end_s
            .map_or(limits.duration_s, |m| m.min(limits.duration_s));
        if limits.duration_s < end {
            check.warnings.push(format!(
                "the run ({} s) ends before the motion ({end:.3} s): the end of the reference is never reached",
                limits.duration_s
            ));
        } else if window_end > end + (0.5 * end).max(1.0) {
            check.warnings.push(match limits.metrics_end_s {
                None => format!(
                    "the run goes on {:.3} s past the end of the motion at {end:.3} s: the rest dilutes the metrics unless metrics_end_s ends the window",
                    limits.duration_s - end
                ),
                Some(m) => format!(
                    "the metrics window (to metrics_end_s = {m} s) goes on {:.3} s past the end of the motion at {end:.3} s: the rest dilutes the metrics",
                    window_end - end
                ),
            });
        }
    }
    check
}
