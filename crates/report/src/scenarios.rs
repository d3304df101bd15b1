//! The bundled paper scenarios, parsed and ordered.

use servolab_control::scheme::{
    CascadeSpec, CompensatorSpec, DobSpec, EsoSpec, FeedbackSpec, FrictionSpec, ObserverSpec,
    VelocityPiSpec,
};
use servolab_plant::LuGreParams;
use servolab_reference::CirclePath;

use servolab::bundled;
use servolab::config::{Config, DisturbanceSection, RigSection, SimPlantSection};
use servolab_reference::ReferenceSpec;

use super::{CIRCLE_SCHEMES, MOTOR_SCHEMES, ReproduceError};

/// A bundled paper scenario, parsed.
pub(super) struct Scenario {
    pub(super) name: String,
    pub(super) label: String,
    pub(super) cfg: Config,
}

/// What the report reads of a motor scenario's config.
pub(super) struct MotorView<'a> {
    pub(super) scheme: String,
    pub(super) velocity_setpoint_rad_s: f64,
    pub(super) setpoint_ramp_s: f64,
    pub(super) plant_substeps: u32,
    pub(super) plant_inertia_kg_m2: f64,
    pub(super) plant_viscous_nm_s_per_rad: f64,
    pub(super) disturbance: &'a DisturbanceSection,
    pub(super) pi: &'a VelocityPiSpec,
    pub(super) dob: Option<&'a DobSpec>,
    pub(super) eso: Option<&'a EsoSpec>,
    pub(super) observer: Option<&'a ObserverSpec>,
}

/// What the report reads of a circle scenario's config.
pub(super) struct CircleView<'a> {
    pub(super) scheme: String,
    pub(super) path: &'a CirclePath,
    pub(super) gear_ratio: &'a [f64],
    pub(super) rotor_inertia_kg_m2: &'a [f64],
    pub(super) substeps: u32,
    /// The true friction (the simulated plant's).
    pub(super) friction: &'a [LuGreParams],
    pub(super) disturbance: &'a [DisturbanceSection],
    pub(super) cascade: &'a CascadeSpec,
    pub(super) friction_comp: Option<&'a FrictionSpec>,
    pub(super) observer: Option<&'a ObserverSpec>,
    pub(super) eso: Option<&'a EsoSpec>,
}

impl CircleView<'_> {
    /// True when the scheme compensates friction.
    pub(super) fn uses_friction_comp(&self) -> bool {
        self.friction_comp.is_some()
    }
}

/// The motor view of a config (a motor rig with a velocity set-point, a velocity PI
/// and a simulated motor).
pub(super) fn motor_view(cfg: &Config) -> Option<MotorView<'_>> {
    let (RigSection::Motor {}, ReferenceSpec::VelocitySetpoint(sp)) = (&cfg.rig, &cfg.reference)
    else {
        return None;
    };
    let (velocity_rad_s, ramp_s) = (&sp.velocity_rad_s, &sp.ramp_s);
    let SimPlantSection::Motor {
        substeps,
        disturbance,
        inertia_kg_m2,
        viscous_nm_s_per_rad,
    } = &cfg.card.sim.as_ref()?.plant
    else {
        return None;
    };
    let FeedbackSpec::VelocityPi(pi) = &cfg.controller.feedback else {
        return None;
    };
    let comp = cfg.controller.compensator.as_ref();
    Some(MotorView {
        scheme: cfg.controller.label(),
        velocity_setpoint_rad_s: *velocity_rad_s,
        setpoint_ramp_s: *ramp_s,
        plant_substeps: *substeps,
        plant_inertia_kg_m2: *inertia_kg_m2,
        plant_viscous_nm_s_per_rad: *viscous_nm_s_per_rad,
        disturbance,
        pi,
        dob: comp.and_then(|c| match c {
            CompensatorSpec::Dob(d) => Some(d),
            _ => None,
        }),
        eso: comp.and_then(|c| match c {
            CompensatorSpec::Eso(e) => Some(e),
            _ => None,
        }),
        observer: comp.and_then(|c| match c {
            CompensatorSpec::Observer(o) => Some(o),
            _ => None,
        }),
    })
}

/// The circle view of a config (an arm rig tracking a circle, a cascade and a
/// simulated arm).
pub(super) fn circle_view(cfg: &Config) -> Option<CircleView<'_>> {
    let (
        RigSection::Arm {
            gear_ratio,
            rotor_inertia_kg_m2,
            ..
        },
        ReferenceSpec::Circle(path),
    ) = (&cfg.rig, &cfg.reference)
    else {
        return None;
    };
    let SimPlantSection::Arm {
        substeps,
        friction,
        disturbance,
    } = &cfg.card.sim.as_ref()?.plant
    else {
        return None;
    };
    let FeedbackSpec::Cascade(cascade) = &cfg.controller.feedback else {
        return None;
    };
    let comp = cfg.controller.compensator.as_ref();
    Some(CircleView {
        scheme: cfg.controller.label(),
        path,
        gear_ratio,
        rotor_inertia_kg_m2,
        substeps: *substeps,
        friction,
        disturbance,
        cascade,
        friction_comp: cfg.controller.friction.as_ref(),
        observer: comp.and_then(|c| match c {
            CompensatorSpec::Observer(o) => Some(o),
            _ => None,
        }),
        eso: comp.and_then(|c| match c {
            CompensatorSpec::Eso(e) => Some(e),
            _ => None,
        }),
    })
}

/// The motor's disturbance in a config, to edit (the studies change its frequency).
pub(super) fn motor_disturbance_mut(cfg: &mut Config) -> Option<&mut DisturbanceSection> {
    match &mut cfg.card.sim.as_mut()?.plant {
        SimPlantSection::Motor { disturbance, .. } => Some(disturbance),
        SimPlantSection::Arm { .. } => None,
    }
}

impl Scenario {
    pub(super) fn motor(&self) -> Option<MotorView<'_>> {
        motor_view(&self.cfg)
    }
    pub(super) fn circle(&self) -> Option<CircleView<'_>> {
        circle_view(&self.cfg)
    }
    pub(super) fn scheme(&self) -> String {
        self.cfg.controller.label()
    }
}

pub(super) fn sine_hz(d: &DisturbanceSection) -> Option<f64> {
    match d {
        DisturbanceSection::Sine { frequency_hz, .. } => Some(*frequency_hz),
        _ => None,
    }
}

pub(super) fn scheme_rank(list: &[&str], s: &str) -> usize {
    list.iter().position(|x| *x == s).unwrap_or(list.len())
}

/// The bundled paper scenarios (a motor or a circle view), parsed, motor first (by
/// disturbance frequency, then scheme), then the circle (by scheme).
pub(super) fn paper_scenarios() -> Result<Vec<Scenario>, ReproduceError> {
    let mut v: Vec<Scenario> = all_scenarios()?
        .into_iter()
        .filter(|s| s.motor().is_some() || s.circle().is_some())
        .collect();
    let key = |s: &Scenario| -> (u8, i64, usize, String) {
        match (s.motor(), s.circle()) {
            (Some(m), _) => (
                0,
                (sine_hz(m.disturbance).unwrap_or(f64::INFINITY) * 1e3) as i64,
                scheme_rank(&MOTOR_SCHEMES, &m.scheme),
                s.name.clone(),
            ),
            (None, Some(c)) => (
                1,
                0,
                scheme_rank(&CIRCLE_SCHEMES, &c.scheme),
                s.name.clone(),
            ),
            (None, None) => (2, 0, 0, s.name.clone()),
        }
    };
    v.sort_by_key(key);
    Ok(v)
}

/// Every bundled config, parsed, in bundled order.
pub(super) fn all_scenarios() -> Result<Vec<Scenario>, ReproduceError> {
    let mut v = Vec::new();
    for (name, _) in bundled::BUNDLED {
        let cfg = match bundled::load(name) {
            Some(Ok(c)) => c,
            Some(Err(e)) => {
                return Err(ReproduceError::Config {
                    name: name.to_string(),
                    source: e,
                });
            }
            None => continue,
        };
        v.push(Scenario {
            name: name.to_string(),
            label: bundled::label(name),
            cfg,
        });
    }
    Ok(v)
}

/// The distinct sine-disturbance frequencies of the motor scenarios, sorted.
pub(super) fn motor_cases(scenarios: &[Scenario]) -> Vec<f64> {
    let mut f: Vec<f64> = scenarios
        .iter()
        .filter_map(|s| s.motor().and_then(|m| sine_hz(m.disturbance)))
        .collect();
    f.sort_by(f64::total_cmp);
    f.dedup();
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every bundled paper config is found (the rest are the other trajectories) and
    /// ordered motor (by frequency, scheme) then circle.
    #[test]
    fn scenario_order() {
        let s = paper_scenarios().unwrap();
        let others = all_scenarios()
            .unwrap()
            .into_iter()
            .filter(|x| x.motor().is_none() && x.circle().is_none())
            .count();
        assert_eq!(s.len() + others, bundled::BUNDLED.len());
        assert_eq!(s.len(), 12, "the paper's 8 motor and 4 circle scenarios");
        let first_circle = s.iter().position(|x| x.circle().is_some()).unwrap();
        assert!(s[..first_circle].iter().all(|x| x.motor().is_some()));
        assert_eq!(s[first_circle].scheme(), "pi");
    }
}
