//! The sampled-loop analysis lines of `servolab validate`: per axis, the closed loop of
//! the configured scheme (feedback, observer at its upper bounds, velocity estimate,
//! command delay) in discrete time, its spectral radius, and the largest stable scale of
//! the observer's gain box with and without the default 6 dB gain margin
//! (`servolab_control::analysis`, docs/algorithm.md section 12).

use servolab_control::analysis::{BoxSearch, MarginTarget, check_box, largest_box_scale};
use servolab_control::scheme::Scheme;

/// What the analysis needs to know of one axis.
pub struct AxisPlant {
    /// The rig model's inertia of the axis (arm: `M_jj` at the tuning pose), kg m^2.
    pub nominal_inertia_kg_m2: f64,
    /// The plant's inertia the loop is closed around, kg m^2.
    pub plant_inertia_kg_m2: f64,
    /// The plant's viscous friction, N m s/rad.
    pub plant_viscous_nm_s_per_rad: f64,
}

/// The analysis of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisAnalysis {
    /// Delay analysed, ticks.
    pub delay_ticks: usize,
    /// Spectral radius with the observer at its upper bounds (or the feedback alone).
    pub spectral_radius: f64,
    /// Smallest damping ratio of the oscillatory poles, same gains.
    pub min_damping_ratio: f64,
    /// Largest stable scale of the gain box's upper corner (`None`: no observer, or not
    /// even the lower corner is stable).
    pub stable_scale: Option<f64>,
    /// The same with the default margin target (6 dB, damping 0.3).
    pub margin_scale: Option<f64>,
}

/// The analysis of each axis of `controller` (see [`analysis_lines`]); `None` for an axis
/// the scheme has no model of.
pub fn analyse(
    controller: &Scheme,
    period_s: f64,
    axes: &[AxisPlant],
    delay_ticks: Option<usize>,
) -> Vec<Option<AxisAnalysis>> {
    axes.iter()
        .enumerate()
        .map(|(a, ax)| {
            let known = controller
                .loop_model(a, ax.nominal_inertia_kg_m2, 1.0, 0.0, 0, period_s)
                .and_then(|(m, _)| m.observer)
                .map_or(0, |o| o.nominal_input_delay_ticks.max(o.predictor_ticks));
            let d = delay_ticks.unwrap_or(known);
            let (model, gain_box) = controller.loop_model(
                a,
                ax.nominal_inertia_kg_m2,
                ax.plant_inertia_kg_m2,
                ax.plant_viscous_nm_s_per_rad,
                d,
                period_s,
            )?;
            let (stable_scale, margin_scale) = match gain_box {
                None => (None, None),
                Some(b) => {
                    let search = BoxSearch {
                        gamma_min: b.min,
                        direction: b.max,
                        active: b.active,
                        max_scale: 100.0,
                    };
                    (
                        largest_box_scale(&model, &search, &MarginTarget::STABLE),
                        largest_box_scale(&model, &search, &MarginTarget::DEFAULT),
                    )
                }
            };
            Some(AxisAnalysis {
                delay_ticks: d,
                spectral_radius: model.spectral_radius(),
                min_damping_ratio: model.min_damping_ratio(),
                stable_scale,
                margin_scale,
            })
        })
        .collect()
}

/// Append the analysis of each axis to `lines` (and `warnings` when the configured box
/// is past the stable range or past the margin target). `delay_ticks`: the command
/// latency to analyse with (`None`: the delay the observer is told about).
pub fn analysis_lines(
    controller: &Scheme,
    period_s: f64,
    axes: &[AxisPlant],
    delay_ticks: Option<usize>,
    lines: &mut Vec<String>,
    warnings: &mut Vec<String>,
) {
    for (a, ax) in axes.iter().enumerate() {
        // The delay the observer knows about, for the analysis when the card's is unknown.
        let known = controller
            .loop_model(a, ax.nominal_inertia_kg_m2, 1.0, 0.0, 0, period_s)
            .and_then(|(m, _)| m.observer)
            .map_or(0, |o| o.nominal_input_delay_ticks.max(o.predictor_ticks));
        let d = delay_ticks.unwrap_or(known);
        let Some((model, gain_box)) = controller.loop_model(
            a,
            ax.nominal_inertia_kg_m2,
            ax.plant_inertia_kg_m2,
            ax.plant_viscous_nm_s_per_rad,
            d,
            period_s,
        ) else {
            lines.push(format!(
                "sampled-loop analysis, axis {number}: not available for this scheme",
                number = a + 1
            ));
            continue;
        };
        let rho = model.spectral_radius();
        let Some(b) = gain_box else {
            lines.push(format!(
                "sampled-loop analysis, axis {number} ({d} ticks delay): spectral radius {rho:.5} ({})",
                if rho < 1.0 { "stable" } else { "UNSTABLE" }, number = a + 1
            ));
            if rho >= 1.0 {
                warnings.push(format!(
                    "axis {number}: the sampled feedback loop is unstable with {d} ticks of delay (spectral radius {rho:.4})", number = a + 1
                ));
            }
            continue;
        };
        let verdict = check_box(&model, b.min, b.max, b.active, &MarginTarget::STABLE);
        let search = BoxSearch {
            gamma_min: b.min,
            direction: b.max,
            active: b.active,
            max_scale: 100.0,
        };
        let s_stable = largest_box_scale(&model, &search, &MarginTarget::STABLE);
        let s_margin = largest_box_scale(&model, &search, &MarginTarget::DEFAULT);
        let fmt = |s: Option<f64>| match s {
            None => "none (gamma_min or the feedback alone is past it)".to_string(),
            Some(s) if s >= search.max_scale => format!(">= {s:.0} x gamma_max"),
            Some(s) => {
                let g: Vec<String> = (0..3)
                    .filter(|&i| b.active[i])
                    .map(|i| format!("{:.4}", s * b.max[i]))
                    .collect();
                format!("{s:.3} x gamma_max = [{}]", g.join(", "))
            }
        };
        lines.push(format!(
            "sampled-loop analysis, axis {number} ({d} ticks delay): worst spectral radius over the box vertices {:.5} ({}), damping ratio {:.3} at gamma_max; stable up to {}; with 6 dB gain margin and damping 0.3 up to {}",
            verdict.worst_spectral_radius,
            if verdict.ok { "stable" } else { "UNSTABLE" },
            model.min_damping_ratio(),
            fmt(s_stable),
            fmt(s_margin), number = a + 1
        ));
        if !verdict.ok {
            warnings.push(format!(
                "axis {number}: the observer's gain box is past the sampled-loop stability limit with {d} ticks of delay (stable up to {}): lower gamma_max, or use gamma_max = \"auto\"",
                fmt(s_stable), number = a + 1
            ));
        } else if !check_box(&model, b.min, b.max, b.active, &MarginTarget::DEFAULT).ok {
            // (the verdict on the box itself: the scale search assumes the boxes that meet
            // the target form an interval from 0, which a weak feedback law can break,
            // e.g. when tiny observer gains leave the loop less damped than larger ones)
            warnings.push(format!(
                "axis {number}: the observer's gain box misses the margin target (6 dB gain margin, damping ratio 0.3) with {d} ticks of delay (met up to {})",
                fmt(s_margin), number = a + 1
            ));
        }
    }
}
