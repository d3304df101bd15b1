//! From a config to the objects of a run: plant parameters, controllers, loop plan.
//!
//! Pure translation: every range check lives in [`crate::validate`], which runs first;
//! errors here (from the constructors of the plant and control crates) are mapped to
//! config errors naming the field, as a second line of defence.

use servolab_control::dob::QOrder;
use servolab_control::friction::FrictionCompMode;
use servolab_control::observer::{
    AdaptationSign, AdaptiveLawConfig, ArmObserverConfig, GammaType, MotorObserverConfig,
    MotorOutput,
};
use servolab_control::scheme::{
    BuildContext, CascadeSpec, CompensatorSpec, DobSpec, EsoSpec, FeedbackSpec, FrictionSpec,
    ObserverSpec, RigModel, Scheme, SchemeSpec, SpecError, VelocityPiSpec,
};
use servolab_plant::{
    ArmParams, Disturbance, DriveParams, LinkParams, LuGreParams, MotorParams, Stribeck,
};

use crate::config::*;

/// An error while building, naming the config field.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildError {
    /// Dotted config path.
    pub field: String,
    /// Problem.
    pub problem: String,
}

/// LuGre parameters of a config section (paper's exponential Stribeck curve).
pub fn lugre(s: &LuGreSection) -> LuGreParams {
    LuGreParams {
        sigma0_nm_per_rad: s.sigma0_nm_per_rad,
        sigma1_nm_s_per_rad: s.sigma1_nm_s_per_rad,
        sigma2_nm_s_per_rad: s.sigma2_nm_s_per_rad,
        coulomb_nm: s.coulomb_nm,
        stiction_nm: s.stiction_nm,
        stribeck: Stribeck::Exponential {
            alpha_s_per_rad: s.stribeck_alpha_s_per_rad,
        },
    }
}

fn link(s: &LinkSection) -> LinkParams {
    LinkParams {
        length_m: s.length_m,
        mass_kg: s.mass_kg,
        com_m: s.com_m,
        inertia_kg_m2: s.inertia_kg_m2,
    }
}

/// The true arm (with its true friction) of a circle experiment.
pub fn true_arm(a: &ArmSection) -> ArmParams {
    ArmParams {
        links: [link(&a.link1), link(&a.link2)],
        drives: [0, 1].map(|j| DriveParams {
            gear_ratio: a.gear_ratio[j],
            rotor_inertia_kg_m2: a.rotor_inertia_kg_m2[j],
            friction: Some(lugre(&a.friction[j])),
        }),
    }
}

/// The controller's nominal rigid-body arm: Table 1 links and the drives' reflected
/// inertia, no friction (friction is handled by the compensation, if any).
pub fn nominal_arm(a: &ArmSection) -> ArmParams {
    true_arm(a).without_friction()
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

/// True motor parameters.
pub fn motor_params(m: &MotorPlantSection) -> MotorParams {
    MotorParams {
        inertia_kg_m2: m.inertia_kg_m2,
        viscous_nm_s_per_rad: m.viscous_nm_s_per_rad,
    }
}

fn gamma_type(g: GammaTypeSection) -> GammaType {
    match g {
        GammaTypeSection::P => GammaType::P,
        GammaTypeSection::Pi => GammaType::Pi,
        GammaTypeSection::Pid => GammaType::Pid,
    }
}

fn sign(s: AdaptationSignSection) -> AdaptationSign {
    match s {
        AdaptationSignSection::Corrected => AdaptationSign::Corrected,
        AdaptationSignSection::Paper => AdaptationSign::Paper,
    }
}

fn diag(d: [f64; 2]) -> [[f64; 2]; 2] {
    [[d[0], 0.0], [0.0, d[1]]]
}

/// Pad a `[p, i, d]` prefix of length 1..=3 into an array (unused entries zero).
pub fn gamma3(v: &[f64]) -> [f64; 3] {
    let mut g = [0.0; 3];
    for (d, s) in g.iter_mut().zip(v.iter()) {
        *d = *s;
    }
    g
}

#[allow(clippy::too_many_arguments)]
fn law(
    gt: GammaTypeSection,
    adaptive: bool,
    rate: f64,
    s: AdaptationSignSection,
    robust_term: bool,
    a_k_lower_row: [f64; 2],
    q_diag: [f64; 2],
    c1: f64,
) -> AdaptiveLawConfig {
    AdaptiveLawConfig {
        gamma_type: gamma_type(gt),
        adaptive,
        adaptation_rate: rate,
        adaptation_sign: sign(s),
        robust_term,
        a_k_lower_row,
        q_lyapunov: diag(q_diag),
        backstepping_c1_per_s: c1,
    }
}

/// The motor observer config of a section.
pub fn motor_observer_config(o: &MotorObserverSection, period_s: f64) -> MotorObserverConfig {
    MotorObserverConfig {
        nominal_inertia_kg_m2: o.nominal_inertia_kg_m2,
        nominal_viscous_nm_s_per_rad: o.nominal_viscous_nm_s_per_rad,
        law: law(
            o.gamma_type,
            o.adaptive,
            o.adaptation_rate,
            o.adaptation_sign,
            o.robust_term,
            o.a_k_lower_row,
            o.q_lyapunov_diag,
            o.backstepping_c1_per_s,
        ),
        gamma_min: gamma3(&o.gamma_min),
        gamma_max: gamma3(&o.gamma_max),
        gamma_init: gamma3(&o.gamma_init),
        output: match o.output {
            ObserverOutputSection::Velocity => MotorOutput::Velocity,
            ObserverOutputSection::Position => MotorOutput::Position,
        },
        period_s,
    }
}

/// The arm observer config of a section.
pub fn arm_observer_config(
    o: &ArmObserverSection,
    nominal: ArmParams,
    period_s: f64,
) -> ArmObserverConfig {
    ArmObserverConfig {
        nominal,
        law: law(
            o.gamma_type,
            o.adaptive,
            o.adaptation_rate,
            o.adaptation_sign,
            o.robust_term,
            o.a_k_lower_row,
            o.q_lyapunov_diag,
            o.backstepping_c1_per_s,
        ),
        gamma_min: [gamma3(&o.gamma_min[0]), gamma3(&o.gamma_min[1])],
        gamma_max: [gamma3(&o.gamma_max[0]), gamma3(&o.gamma_max[1])],
        gamma_init: [gamma3(&o.gamma_init[0]), gamma3(&o.gamma_init[1])],
        period_s,
    }
}

fn spec_errors(prefix: impl Fn(&str) -> String, errors: Vec<SpecError>) -> BuildError {
    // The first error (the old shape reported one); the config path keeps the section
    // names of this config format.
    let e = errors
        .into_iter()
        .next()
        .unwrap_or_else(|| SpecError::new("", "invalid"));
    let (head, rest) = e.field.split_once('.').unwrap_or((e.field.as_str(), ""));
    let base = prefix(head);
    let field = if rest.is_empty() {
        base
    } else {
        format!("{base}.{}", rest.strip_prefix("law.").unwrap_or(rest))
    };
    BuildError {
        field,
        problem: e.problem,
    }
}

/// The motor controller of an experiment: velocity PI plus the scheme's compensator.
pub fn motor_controller(
    m: &MotorExperiment,
    torque_limit_nm: f64,
    period_s: f64,
) -> Result<Scheme, BuildError> {
    let missing = |s: &str| BuildError {
        field: format!("motor.{s}"),
        problem: format!("scheme `{}` needs a [motor.{s}] section", m.scheme.as_str()),
    };
    let compensator = match m.scheme {
        MotorScheme::Pi => None,
        MotorScheme::PiDob => {
            let d = m.dob.as_ref().ok_or_else(|| missing("dob"))?;
            Some(CompensatorSpec::Dob(DobSpec {
                nominal_inertia_kg_m2: vec![d.nominal_inertia_kg_m2],
                nominal_viscous_nm_s_per_rad: vec![d.nominal_viscous_nm_s_per_rad],
                bandwidth_hz: d.bandwidth_hz,
                order: match d.order {
                    QOrderSection::First => QOrder::First,
                    QOrderSection::Second => QOrder::Second,
                },
            }))
        }
        MotorScheme::PiEso => {
            let e = m.eso.as_ref().ok_or_else(|| missing("eso"))?;
            Some(CompensatorSpec::Eso(EsoSpec {
                observer_bandwidth_hz: e.observer_bandwidth_hz,
                nominal_inertia_kg_m2: Some(vec![e.nominal_inertia_kg_m2]),
            }))
        }
        MotorScheme::PiProposed => {
            let o = m.observer.as_ref().ok_or_else(|| missing("observer"))?;
            let c = motor_observer_config(o, period_s);
            Some(CompensatorSpec::Observer(ObserverSpec {
                gamma_min: vec![o.gamma_min.clone()],
                gamma_max: vec![o.gamma_max.clone()],
                gamma_init: vec![o.gamma_init.clone()],
                nominal_input_delay_ticks: 0,
                nominal_inertia_kg_m2: Some(c.nominal_inertia_kg_m2),
                nominal_viscous_nm_s_per_rad: Some(c.nominal_viscous_nm_s_per_rad),
                output: Some(c.output),
                law: c.law,
            }))
        }
    };
    let spec = SchemeSpec {
        feedback: FeedbackSpec::VelocityPi(VelocityPiSpec {
            kp_nm_s_per_rad: m.pi.kp_nm_s_per_rad,
            ki_nm_per_rad: m.pi.ki_nm_per_rad,
            velocity_filter_hz: m.pi.velocity_filter_hz,
        }),
        friction: None,
        compensator,
    };
    let ctx = BuildContext {
        axes: 1,
        period_s,
        torque_limit_nm: [torque_limit_nm, 0.0],
        rig: RigModel::Motor,
    };
    let section = match m.scheme {
        MotorScheme::PiDob => "dob",
        MotorScheme::PiEso => "eso",
        _ => "observer",
    };
    spec.build(&ctx).map_err(|e| {
        spec_errors(
            |head| match head {
                "feedback" => "motor.pi".to_string(),
                _ => format!("motor.{section}"),
            },
            e,
        )
    })
}

/// Diagonal joint inertia the cascade is tuned against, kg m^2: `M_jj` of the nominal
/// arm at the start pose of the circle.
pub fn tuning_inertia(nominal: &ArmParams, q_start_rad: [f64; 2]) -> [f64; 2] {
    let m = nominal.mass_matrix(q_start_rad);
    [m[0][0], m[1][1]]
}

/// The arm controller of an experiment: the cascade, the friction compensation and the
/// scheme's compensator.
pub fn arm_controller(
    c: &CircleExperiment,
    q_start_rad: [f64; 2],
    torque_limit_nm: [f64; 2],
    period_s: f64,
) -> Result<Scheme, BuildError> {
    let nominal = nominal_arm(&c.arm);
    let missing = |s: &str| BuildError {
        field: format!("circle.{s}"),
        problem: format!(
            "scheme `{}` needs a [circle.{s}] section",
            c.scheme.as_str()
        ),
    };
    let friction = if c.scheme.uses_friction_comp() {
        let f = c
            .friction_comp
            .as_ref()
            .ok_or_else(|| missing("friction_comp"))?;
        Some(FrictionSpec {
            mode: match f.mode {
                FrictionModeSection::FeedForward => FrictionCompMode::FeedForward,
                FrictionModeSection::Observer => FrictionCompMode::Observer,
            },
            identified: vec![lugre(&f.identified[0]), lugre(&f.identified[1])],
        })
    } else {
        None
    };
    let compensator = match c.scheme {
        CircleScheme::Pi | CircleScheme::PiFriction => None,
        CircleScheme::PiFrictionProposed => {
            let o = c.observer.as_ref().ok_or_else(|| missing("observer"))?;
            let cfg = arm_observer_config(o, nominal, period_s);
            Some(CompensatorSpec::Observer(ObserverSpec {
                gamma_min: o.gamma_min.to_vec(),
                gamma_max: o.gamma_max.to_vec(),
                gamma_init: o.gamma_init.to_vec(),
                nominal_input_delay_ticks: o.nominal_input_delay_ticks,
                nominal_inertia_kg_m2: None,
                nominal_viscous_nm_s_per_rad: None,
                output: None,
                law: cfg.law,
            }))
        }
        CircleScheme::PiFrictionEso => {
            let e = c.eso.as_ref().ok_or_else(|| missing("eso"))?;
            Some(CompensatorSpec::Eso(EsoSpec {
                observer_bandwidth_hz: e.observer_bandwidth_hz,
                nominal_inertia_kg_m2: None,
            }))
        }
    };
    let cs = &c.cascade;
    let spec = SchemeSpec {
        feedback: FeedbackSpec::Cascade(CascadeSpec {
            position_bandwidth_hz: cs.position_bandwidth_hz.to_vec(),
            ki_pos_per_s2: cs.ki_pos_per_s2.to_vec(),
            velocity_bandwidth_hz: cs.velocity_bandwidth_hz.to_vec(),
            velocity_filter_hz: cs.velocity_filter_hz,
            velocity_limit_rad_s: cs.velocity_limit_rad_s.to_vec(),
            inertia_kg_m2: None,
        }),
        friction,
        compensator,
    };
    let ctx = BuildContext {
        axes: 2,
        period_s,
        torque_limit_nm,
        rig: RigModel::Arm {
            nominal,
            tuning_pose_rad: q_start_rad,
        },
    };
    let section = match c.scheme {
        CircleScheme::PiFrictionEso => "eso",
        _ => "observer",
    };
    spec.build(&ctx).map_err(|e| {
        spec_errors(
            |head| match head {
                "feedback" => "circle.cascade".to_string(),
                "friction" => "circle.friction_comp".to_string(),
                _ => format!("circle.{section}"),
            },
            e,
        )
    })
}
