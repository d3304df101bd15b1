//! From config sections to library objects: the rig's nominal arm, the true arm of the
//! simulated plant, disturbances. Every rule lives in the constructor or the `validate`
//! of the library type; errors are mapped here onto config field paths.

use servolab_plant::{ArmParams, Disturbance, DriveParams, LinkParams, LuGreParams, PlantError};

use crate::config::DisturbanceSection;

/// A problem found while building, naming the config field.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildError {
    /// Dotted config path.
    pub field: String,
    /// Problem.
    pub problem: String,
}

impl BuildError {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        BuildError {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// A plant error as a config error: `rename` maps the plant's field path (e.g.
/// `links[1].mass_kg`) onto the config's (`rig.link2.mass_kg`).
pub fn plant_error(e: PlantError, rename: impl Fn(&str) -> String) -> BuildError {
    match e {
        PlantError::InvalidParameter { field, problem } => BuildError::new(rename(&field), problem),
        other => BuildError::new(rename(""), other.to_string()),
    }
}

/// The config path of an `ArmParams` field path: links and drives live in `rig.arm`,
/// friction in the simulated plant.
pub fn arm_field(plant_field: &str) -> String {
    for (j, link) in ["link1", "link2"].iter().enumerate() {
        if let Some(rest) = plant_field.strip_prefix(&format!("links[{j}]")) {
            return format!("rig.arm.{link}{rest}");
        }
    }
    for j in 0..2 {
        if let Some(rest) = plant_field.strip_prefix(&format!("drives[{j}].")) {
            return match rest.split_once('.') {
                Some(("friction", f)) => format!("card.sim.plant.arm.friction[{j}].{f}"),
                _ if rest == "friction" => format!("card.sim.plant.arm.friction[{j}]"),
                _ => format!("rig.arm.{rest}[{j}]"),
            };
        }
    }
    match plant_field {
        "" | "links" => "rig.arm".to_string(),
        f => format!("card.sim.plant.arm.{f}"),
    }
}

/// One value per joint from a config list: exactly two entries.
pub fn per_joint(field: &str, v: &[f64]) -> Result<[f64; 2], BuildError> {
    match v {
        [a, b] => Ok([*a, *b]),
        _ => Err(BuildError::new(
            field,
            format!("needs 2 entries (one per joint), got {}", v.len()),
        )),
    }
}

/// The rig's nominal arm (no friction: the controller's rigid-body model), validated.
pub fn nominal_arm(
    link1: &LinkParams,
    link2: &LinkParams,
    gear_ratio: &[f64],
    rotor_inertia_kg_m2: &[f64],
) -> Result<ArmParams, BuildError> {
    let gear = per_joint("rig.arm.gear_ratio", gear_ratio)?;
    let rotor = per_joint("rig.arm.rotor_inertia_kg_m2", rotor_inertia_kg_m2)?;
    let arm = ArmParams {
        links: [*link1, *link2],
        drives: [0, 1].map(|j| DriveParams {
            gear_ratio: gear[j],
            rotor_inertia_kg_m2: rotor[j],
            friction: None,
        }),
    };
    arm.validate().map_err(|e| plant_error(e, arm_field))?;
    Ok(arm)
}

/// The true arm of the simulated plant: the rig's arm with the true friction on each
/// motor shaft.
pub fn true_arm(nominal: &ArmParams, friction: &[LuGreParams]) -> Result<ArmParams, BuildError> {
    if friction.len() != 2 {
        return Err(BuildError::new(
            "card.sim.plant.arm.friction",
            format!(
                "needs 2 LuGre parameter sets (one per joint), got {}",
                friction.len()
            ),
        ));
    }
    let mut arm = *nominal;
    for (d, f) in arm.drives.iter_mut().zip(friction) {
        d.friction = Some(*f);
    }
    arm.validate().map_err(|e| plant_error(e, arm_field))?;
    Ok(arm)
}

/// The plant-side disturbance of a config section; `seed` feeds the random kind.
pub fn disturbance(d: &DisturbanceSection, seed: u64) -> Disturbance {
    match *d {
        DisturbanceSection::None => Disturbance::None,
        DisturbanceSection::Sine {
            amplitude_nm,
            frequency_hz,
            phase_rad,
        } => Disturbance::Sine {
            amplitude_nm,
            frequency_hz,
            phase_rad,
        },
        DisturbanceSection::Step {
            amplitude_nm,
            start_s,
        } => Disturbance::Step {
            amplitude_nm,
            start_s,
        },
        DisturbanceSection::Random {
            std_nm,
            bandwidth_hz,
        } => Disturbance::Random {
            std_nm,
            bandwidth_hz,
            seed,
        },
    }
}

/// Diagonal joint inertia the cascade is tuned against, kg m^2: `M_jj` of the nominal
/// arm at the start pose.
pub fn tuning_inertia(nominal: &ArmParams, q_start_rad: [f64; 2]) -> [f64; 2] {
    let m = nominal.mass_matrix(q_start_rad);
    [m[0][0], m[1][1]]
}
