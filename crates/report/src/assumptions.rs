//! The report section on the assumptions the paper leaves open.

use std::fmt::Write as _;

use servolab_control::dob::QOrder;
use servolab_control::friction::FrictionCompMode;

use servolab::config::{Config, DisturbanceSection};

use super::scenarios::{CircleView, MotorView};

use super::Ctx;
use super::report::{
    circle_values, fmt_list, gamma_type, lugre_mismatch, motor_values, tool_count_text,
};

pub(super) fn assumptions(s: &mut String, c: &Ctx) {
    let _ = writeln!(
        s,
        "## 4. Assumptions the paper leaves open, and where they live\n"
    );
    let _ = writeln!(
        s,
        "Values are read from the loaded configs; \"varies\" lists them per scenario. Keys are TOML paths inside the files named.\n"
    );
    let _ = writeln!(s, "### Motor (`configs/motor-*.toml`)\n");
    let _ = writeln!(s, "| what | value | key | paper |\n|---|---|---|---|");
    let mrow = |s: &mut String,
                what: &str,
                key: &str,
                paper: &str,
                f: &dyn Fn(&Config, &MotorView) -> String| {
        let _ = writeln!(s, "| {what} | {} | `{key}` | {paper} |", motor_values(c, f));
    };
    mrow(
        s,
        "velocity set-point (rad/s)",
        "reference.velocity_setpoint.velocity_rad_s",
        "not given",
        &|_, m| format!("{}", m.velocity_setpoint_rad_s),
    );
    mrow(
        s,
        "set-point ramp from rest (s)",
        "reference.velocity_setpoint.ramp_s",
        "not given",
        &|_, m| format!("{}", m.setpoint_ramp_s),
    );
    mrow(
        s,
        "controller rate (Hz)",
        "scenario.rate_hz",
        "continuous-time MATLAB model; its gains need ≳ 91 kHz sampled",
        &|cfg, _| format!("{}", cfg.scenario.rate_hz),
    );
    mrow(
        s,
        "duration (s)",
        "scenario.duration_s",
        "not given",
        &|cfg, _| format!("{}", cfg.scenario.duration_s),
    );
    mrow(
        s,
        "metrics window start (s)",
        "scenario.metrics_start_s",
        "no metrics given",
        &|cfg, _| format!("{}", cfg.scenario.metrics_start_s),
    );
    mrow(
        s,
        "encoder (counts/rev)",
        "card.counts_per_rev",
        "ideal sensing",
        &|cfg, _| format!("{}", cfg.card.counts_per_rev),
    );
    mrow(
        s,
        "DAC and torque range",
        "card.dac_bits, card.dac_range_v, card.torque_constant_nm_per_v",
        "not given",
        &|cfg, _| {
            format!(
                "{} bit, ±{} V, {} N m/V",
                cfg.card.dac_bits,
                cfg.card.dac_range_v,
                fmt_list(&cfg.card.torque_constant_nm_per_v)
            )
        },
    );
    mrow(
        s,
        "torque limit (N m)",
        "supervisor.torque_limit_nm",
        "not given",
        &|cfg, _| fmt_list(&cfg.supervisor.torque_limit_nm),
    );
    mrow(
        s,
        "velocity filter (Hz)",
        "controller.feedback.velocity_pi.velocity_filter_hz",
        "not given (ideal velocity)",
        &|_, m| format!("{}", m.pi.velocity_filter_hz),
    );
    mrow(
        s,
        "DOB Q-filter order",
        "controller.compensator.dob.order",
        "not given (bandwidth 100 Hz given)",
        &|_, m| {
            m.dob.map_or("–".into(), |d| match d.order {
                QOrder::First => format!("first, {} Hz", d.bandwidth_hz),
                QOrder::Second => format!("second, {} Hz", d.bandwidth_hz),
            })
        },
    );
    mrow(
        s,
        "DOB nominal viscous friction",
        "controller.compensator.dob.nominal_viscous_nm_s_per_rad",
        "not given",
        &|_, m| {
            m.dob
                .map_or("–".into(), |d| fmt_list(&d.nominal_viscous_nm_s_per_rad))
        },
    );
    mrow(
        s,
        "ESO bandwidth (Hz), nominal J",
        "controller.compensator.eso.*",
        "beyond the paper",
        &|_, m| {
            m.eso.map_or("–".into(), |e| {
                format!(
                    "{} Hz, {} kg m²",
                    e.observer_bandwidth_hz,
                    e.nominal_inertia_kg_m2
                        .as_deref()
                        .map_or("(rig)".into(), fmt_list)
                )
            })
        },
    );
    mrow(
        s,
        "observer: initial gains",
        "controller.compensator.observer.gamma_init",
        "not given",
        &|_, m| {
            m.observer
                .map_or("–".into(), |o| fmt_list(&o.gamma_init[0]))
        },
    );
    mrow(
        s,
        "observer: gain type, adaptation sign, output",
        "controller.compensator.observer.{law.gamma_type, law.adaptation_sign, output}",
        "PI; printed sign −η (a slip, see seed notes); output ambiguous",
        &|_, m| {
            m.observer.map_or("–".into(), |o| {
                format!(
                    "{}, {:?}, {:?}",
                    gamma_type(o.law.gamma_type),
                    o.law.adaptation_sign,
                    o.output
                        .unwrap_or(servolab_control::observer::MotorOutput::Velocity)
                )
                .to_lowercase()
            })
        },
    );
    mrow(
        s,
        "plant integration",
        "card.sim.plant.motor.substeps",
        "–",
        &|_, m| format!("RK4, {} substep(s) per tick", m.plant_substeps),
    );

    let _ = writeln!(s, "\n### Circle (`configs/circle-*.toml`)\n");
    let _ = writeln!(s, "| what | value | key | paper |\n|---|---|---|---|");
    let crow = |s: &mut String,
                what: &str,
                key: &str,
                paper: &str,
                f: &dyn Fn(&Config, &CircleView) -> String| {
        let _ = writeln!(
            s,
            "| {what} | {} | `{key}` | {paper} |",
            circle_values(c, f)
        );
    };
    crow(
        s,
        "circle centre (m)",
        "reference.circle.centre_m",
        "not given",
        &|_, ci| fmt_list(&ci.path.centre_m),
    );
    crow(
        s,
        "circle radius (m)",
        "reference.circle.radius_m",
        "not given",
        &|_, ci| format!("{}", ci.path.radius_m),
    );
    crow(
        s,
        "period per revolution (s)",
        "reference.circle.period_s",
        "not given",
        &|_, ci| format!("{}", ci.path.period_s),
    );
    crow(
        s,
        "revolutions at full speed",
        "reference.circle.revolutions",
        "not given",
        &|_, ci| format!("{}", ci.path.revolutions),
    );
    crow(
        s,
        "speed ramps from and to rest (s)",
        "reference.circle.ramp_s",
        "not given",
        &|_, ci| format!("{}", ci.path.ramp_s),
    );
    crow(
        s,
        "start angle (rad), elbow",
        "reference.circle.{start_angle_rad, elbow}",
        "not given",
        &|_, ci| {
            format!(
                "{}, {}",
                ci.path.start_angle_rad,
                match ci.path.elbow {
                    servolab_plant::Elbow::Up => "up",
                    servolab_plant::Elbow::Down => "down",
                }
            )
        },
    );
    crow(
        s,
        "loop rate (Hz)",
        "scenario.rate_hz",
        "EPCIO-6000 card (rate not given)",
        &|cfg, _| format!("{}", cfg.scenario.rate_hz),
    );
    crow(
        s,
        "duration (s), metrics from (s)",
        "scenario.{duration_s, metrics_start_s}",
        "not given",
        &|cfg, _| {
            format!(
                "{}, {}",
                cfg.scenario.duration_s, cfg.scenario.metrics_start_s
            )
        },
    );
    crow(
        s,
        "encoder (counts per motor rev)",
        "card.counts_per_rev",
        "2500 × 4",
        &|cfg, _| format!("{}", cfg.card.counts_per_rev),
    );
    crow(
        s,
        "transmission ratio N",
        "rig.arm.gear_ratio",
        "not given (a sampled loop at 1 kHz needs one)",
        &|_, ci| fmt_list(ci.gear_ratio),
    );
    crow(
        s,
        "rotor inertias (kg m²)",
        "rig.arm.rotor_inertia_kg_m2",
        "not given (motor models named)",
        &|_, ci| fmt_list(ci.rotor_inertia_kg_m2),
    );
    crow(
        s,
        "where the friction acts",
        "card.sim.plant.arm.friction",
        "Table 2, drive side",
        &|_, _| "motor shaft, reflected through N".into(),
    );
    crow(
        s,
        "true friction vs identified (Table 2)",
        "card.sim.plant.arm.friction vs controller.friction.identified",
        "not given (rig)",
        &|_, ci| match ci.friction_comp {
            Some(fc) => lugre_mismatch(ci.friction, &fc.identified),
            None => "(no compensation in this scheme)".into(),
        },
    );
    crow(
        s,
        "friction compensation drive",
        "controller.friction.mode",
        "not given",
        &|_, ci| {
            ci.friction_comp.map_or("(none)".into(), |f| match f.mode {
                FrictionCompMode::FeedForward => "feed-forward (desired velocity)".into(),
                FrictionCompMode::Observer => "observer (measured velocity)".into(),
            })
        },
    );
    crow(
        s,
        "\"PI\": cascade position / velocity bandwidth (Hz)",
        "controller.feedback.cascade.{position_bandwidth_hz, velocity_bandwidth_hz}",
        "PI gains not given",
        &|_, ci| {
            format!(
                "{} / {}",
                fmt_list(&ci.cascade.position_bandwidth_hz),
                fmt_list(&ci.cascade.velocity_bandwidth_hz)
            )
        },
    );
    crow(
        s,
        "position-loop integral gain (1/s²)",
        "controller.feedback.cascade.ki_pos_per_s2",
        "not given",
        &|_, ci| fmt_list(&ci.cascade.ki_pos_per_s2),
    );
    crow(
        s,
        "velocity filter (Hz)",
        "controller.feedback.cascade.velocity_filter_hz",
        "not given",
        &|_, ci| format!("{}", ci.cascade.velocity_filter_hz),
    );
    crow(
        s,
        "external disturbance",
        "card.sim.plant.arm.disturbance",
        "none mentioned",
        &|_, ci| {
            if ci
                .disturbance
                .iter()
                .all(|d| matches!(d, DisturbanceSection::None))
            {
                "none".into()
            } else {
                "present (see file)".into()
            }
        },
    );
    crow(
        s,
        "DAC, torque constants",
        "card.{dac_bits, dac_range_v, torque_constant_nm_per_v}",
        "not given",
        &|cfg, _| {
            format!(
                "{} bit, ±{} V, {} N m/V",
                cfg.card.dac_bits,
                cfg.card.dac_range_v,
                fmt_list(&cfg.card.torque_constant_nm_per_v)
            )
        },
    );
    crow(
        s,
        "observer: initial gains",
        "controller.compensator.observer.gamma_init",
        "not given",
        &|_, ci| {
            ci.observer.map_or("(none)".into(), |o| {
                format!(
                    "{} / {}",
                    fmt_list(&o.gamma_init[0]),
                    fmt_list(&o.gamma_init[1])
                )
            })
        },
    );
    crow(
        s,
        "ESO bandwidth (Hz)",
        "controller.compensator.eso.observer_bandwidth_hz",
        "beyond the paper",
        &|_, ci| {
            ci.eso
                .map_or("(none)".into(), |e| format!("{}", e.observer_bandwidth_hz))
        },
    );
    crow(
        s,
        "arm integration",
        "card.sim.plant.arm.substeps",
        "–",
        &|_, ci| format!("RK4, {} substeps per tick", ci.substeps),
    );
    let _ = writeln!(s, "\nOne encoder count is {}.\n", tool_count_text(c));
}
