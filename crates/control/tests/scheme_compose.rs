//! Schemes composed from parts: the composition is `tau = u + tau_ff - c` exactly, the
//! registries build every kind they list, and spec errors name the spec's own fields.

use servolab_control::filter::VelocityEstimator;
use servolab_control::observer::{MotorObserver, MotorObserverConfig};
use servolab_control::pi::{VelocityPi, VelocityPiConfig};
use servolab_control::scheme::{
    BuildContext, COMPENSATOR_KINDS, FEEDBACK_KINDS, RigModel, SchemeSpec,
};
use servolab_control::{ControlOutput, Measurement, ServoController, Setpoint};
use servolab_plant::ArmParams;

const T: f64 = 1e-5;

fn motor_ctx() -> BuildContext {
    BuildContext {
        axes: 1,
        period_s: T,
        torque_limit_nm: [40.0, 0.0],
        rig: RigModel::Motor,
    }
}

fn arm_ctx() -> BuildContext {
    BuildContext {
        axes: 2,
        period_s: 1e-3,
        torque_limit_nm: [190.0, 95.0],
        rig: RigModel::Arm {
            nominal: ArmParams::paper().without_friction(),
            tuning_pose_rad: [0.3, 1.2],
        },
    }
}

fn spec(text: &str) -> SchemeSpec {
    toml::from_str(text).unwrap_or_else(|e| panic!("{e}"))
}

const MOTOR_PROPOSED: &str = r#"
[feedback.velocity_pi]
kp_nm_s_per_rad = 2.0
ki_nm_per_rad = 0.8
velocity_filter_hz = 20000.0

[compensator.observer]
gamma_min = [[10.0, 5.0]]
gamma_max = [[60.0, 40.0]]
gamma_init = [[10.0, 5.0]]
nominal_inertia_kg_m2 = 2.747e-4
nominal_viscous_nm_s_per_rad = 2.7312e-4

[compensator.observer.law]
gamma_type = "pi"
adaptive = true
adaptation_rate = 10.0
adaptation_sign = "corrected"
robust_term = true
a_k_lower_row = [-2.0, -10.0]
q_lyapunov = [[4.0, 0.0], [0.0, 4.0]]
backstepping_c1_per_s = 10.0
"#;

const ARM_CASCADE: &str = r#"
[feedback.cascade]
position_bandwidth_hz = [6.0, 6.0]
ki_pos_per_s2 = [0.0, 0.0]
velocity_bandwidth_hz = [30.0, 30.0]
velocity_filter_hz = 150.0
velocity_limit_rad_s = [5.0, 5.0]
"#;

/// A PI + observer scheme built from its spec produces, tick for tick, exactly what the
/// laws assembled by hand produce: `u` from the PI on the filtered encoder velocity,
/// `c` from the observer driven by that `u`, and `tau = u - c` (no feed-forward).
#[test]
fn composed_motor_scheme_equals_hand_assembled_laws() {
    let mut scheme = spec(MOTOR_PROPOSED).build(&motor_ctx()).unwrap();
    assert_eq!(scheme.label(), "pi+proposed");
    assert!(scheme.has_adaptive_gains());
    let mut est = VelocityEstimator::new(20_000.0, T).unwrap();
    let mut pi = VelocityPi::new(VelocityPiConfig {
        kp_nm_s_per_rad: 2.0,
        ki_nm_per_rad: 0.8,
        torque_limit_nm: 40.0,
        period_s: T,
    })
    .unwrap();
    let mut obs = MotorObserver::new(MotorObserverConfig {
        period_s: T,
        ..MotorObserverConfig::paper()
    })
    .unwrap();
    let meas0 = Measurement {
        pos_rad: [0.25, 0.0],
    };
    scheme.reset(&meas0);
    est.reset(0.25);
    pi.reset();
    obs.reset(0.25, 0.0);
    let mut out = ControlOutput::default();
    for k in 1..2000u32 {
        let t = f64::from(k) * T;
        let pos = 0.25 + 50.0 * t * t + 1e-3 * (300.0 * t).sin();
        let meas = Measurement {
            pos_rad: [pos, 0.0],
        };
        let sp = Setpoint {
            vel_rad_s: [100.0 * t.min(0.01), 0.0],
            ..Setpoint::default()
        };
        scheme
            .step(&meas, &sp, &[out.torque_nm[0], 0.0], &mut out)
            .unwrap();
        let vel = est.update(pos);
        let u = pi.step(sp.vel_rad_s[0], vel);
        let c = obs.step(pos, vel, u).unwrap().compensation_nm;
        assert_eq!(out.u_nm[0], u, "tick {k}");
        assert_eq!(out.comp_nm[0], c, "tick {k}");
        assert_eq!(out.torque_nm[0], u + 0.0 - c, "tick {k}");
        assert_eq!(out.gains[0], obs.gains(), "tick {k}");
        assert_eq!(out.vel_est_rad_s[0], vel);
    }
}

/// Every kind in the feedback and compensator registries deserializes from its `kind`
/// name and builds for the rig it suits; the labels compose the scheme's name.
#[test]
fn every_registered_kind_builds() {
    assert_eq!(FEEDBACK_KINDS, ["velocity_pi", "cascade"]);
    assert_eq!(COMPENSATOR_KINDS, ["dob", "eso", "observer"]);
    let cascade = ARM_CASCADE;
    let friction = r#"
[friction]
mode = "feed_forward"
[[friction.identified]]
sigma0_nm_per_rad = 0.18535
sigma1_nm_s_per_rad = 0.011494
sigma2_nm_s_per_rad = 0.00070987
coulomb_nm = 0.044398
stiction_nm = 0.05078
stribeck = { kind = "exponential", alpha_s_per_rad = 0.11953 }
[[friction.identified]]
sigma0_nm_per_rad = 0.11208
sigma1_nm_s_per_rad = 0.020577
sigma2_nm_s_per_rad = 0.00089763
coulomb_nm = 0.022801
stiction_nm = 0.04575
stribeck = { kind = "exponential", alpha_s_per_rad = 0.05971 }
"#;
    let cases = [
        (cascade.to_string(), arm_ctx(), "pi"),
        (format!("{cascade}{friction}"), arm_ctx(), "pi+friction"),
        (
            format!("{cascade}{friction}\n[compensator.eso]\nobserver_bandwidth_hz = 40.0\n"),
            arm_ctx(),
            "pi+friction+eso",
        ),
        (MOTOR_PROPOSED.to_string(), motor_ctx(), "pi+proposed"),
        (
            "[feedback.velocity_pi]\nkp_nm_s_per_rad = 2.0\nki_nm_per_rad = 0.8\nvelocity_filter_hz = 20000.0\n[compensator.dob]\nnominal_inertia_kg_m2 = [2.0e-4]\nnominal_viscous_nm_s_per_rad = [0.0]\nbandwidth_hz = 100.0\norder = \"first\"\n".to_string(),
            motor_ctx(),
            "pi+dob",
        ),
    ];
    for (text, ctx, label) in cases {
        let s = spec(&text)
            .build(&ctx)
            .unwrap_or_else(|e| panic!("{label}: {e:?}"));
        assert_eq!(s.label(), label);
    }
}

/// Spec errors name the spec's own fields (a per-axis entry by index), not the derived
/// gains of the law underneath, and every part's error is collected.
#[test]
fn spec_errors_name_the_spec_field() {
    let bad = r#"
[feedback.cascade]
position_bandwidth_hz = [6.0, 6.0]
ki_pos_per_s2 = [0.0, 0.0]
velocity_bandwidth_hz = [30.0, 800.0]
velocity_filter_hz = 150.0
velocity_limit_rad_s = [5.0, 5.0, 5.0]

[compensator.eso]
observer_bandwidth_hz = 40.0
nominal_inertia_kg_m2 = [0.1, -1.0]
"#;
    let errs = spec(bad).build(&arm_ctx()).unwrap_err();
    let fields: Vec<&str> = errs.iter().map(|e| e.field.as_str()).collect();
    assert_eq!(
        fields,
        [
            "feedback.cascade.velocity_limit_rad_s",
            "compensator.eso.nominal_inertia_kg_m2[1]"
        ],
        "{errs:?}"
    );
    let nyquist = bad.replace("[5.0, 5.0, 5.0]", "[5.0, 5.0]");
    let errs = spec(&nyquist).build(&arm_ctx()).unwrap_err();
    assert_eq!(
        errs[0].field, "feedback.cascade.velocity_bandwidth_hz[1]",
        "{errs:?}"
    );
    assert!(errs[0].problem.contains("Nyquist"), "{errs:?}");
    // Motor-only observer fields are refused on the arm; the motor needs them.
    let on_arm = MOTOR_PROPOSED
        .replace("[[10.0, 5.0]]", "[[10.0, 5.0], [10.0, 5.0]]")
        .replace("[[60.0, 40.0]]", "[[60.0, 40.0], [60.0, 40.0]]");
    let mut s = spec(&on_arm);
    s.feedback = spec(ARM_CASCADE).feedback;
    let errs = s.build(&arm_ctx()).unwrap_err();
    assert_eq!(
        errs[0].field, "compensator.observer.nominal_inertia_kg_m2",
        "{errs:?}"
    );
    assert_eq!(errs[0].problem, "only for a motor rig");
    // A bad law field is reported under `law`.
    let unstable = MOTOR_PROPOSED.replace(
        "a_k_lower_row = [-2.0, -10.0]",
        "a_k_lower_row = [2.0, -10.0]",
    );
    let errs = spec(&unstable).build(&motor_ctx()).unwrap_err();
    assert_eq!(
        errs[0].field, "compensator.observer.law.a_k_lower_row",
        "{errs:?}"
    );
    // Unknown keys and unknown kinds are parse errors.
    assert!(
        toml::from_str::<SchemeSpec>(
            &MOTOR_PROPOSED.replace("[compensator.observer]", "[compensator.kalman]")
        )
        .is_err()
    );
    assert!(toml::from_str::<SchemeSpec>(&format!("{MOTOR_PROPOSED}\nextra = 1\n")).is_err());
}

/// `friction.lead_ticks = L` evaluates the LuGre feed-forward at `v_ref + L T a_ref`:
/// tick by tick its output equals that of the unled feed-forward given the extrapolated
/// velocity; and the lead is refused outside `feed_forward` mode, with the field named.
#[test]
fn friction_lead_extrapolates_the_desired_velocity() {
    let friction = |extra: &str| {
        format!(
            r#"{ARM_CASCADE}
[friction]
mode = "feed_forward"
{extra}
[[friction.identified]]
sigma0_nm_per_rad = 0.18535
sigma1_nm_s_per_rad = 0.011494
sigma2_nm_s_per_rad = 0.00070987
coulomb_nm = 0.044398
stiction_nm = 0.05078
stribeck = {{ kind = "exponential", alpha_s_per_rad = 0.11953 }}
[[friction.identified]]
sigma0_nm_per_rad = 0.11208
sigma1_nm_s_per_rad = 0.020577
sigma2_nm_s_per_rad = 0.00089763
coulomb_nm = 0.022801
stiction_nm = 0.04575
stribeck = {{ kind = "exponential", alpha_s_per_rad = 0.05971 }}
"#
        )
    };
    let ctx = arm_ctx();
    let mut led = spec(&friction("lead_ticks = 2")).build(&ctx).unwrap();
    let mut plain = spec(&friction("")).build(&ctx).unwrap();
    let meas = Measurement::default();
    led.reset(&meas);
    plain.reset(&meas);
    let (mut a, mut b) = (ControlOutput::default(), ControlOutput::default());
    let lead_s = 2.0 * 1e-3;
    for k in 0..400 {
        let t = k as f64 * 1e-3;
        let (v, acc) = ((20.0 * t).sin(), 20.0 * (20.0 * t).cos());
        let sp = Setpoint {
            pos_rad: [0.0; 2],
            vel_rad_s: [v, -0.5 * v],
            acc_rad_s2: [acc, -0.5 * acc],
        };
        let ahead = Setpoint {
            vel_rad_s: [v + lead_s * acc, -0.5 * (v + lead_s * acc)],
            ..sp
        };
        led.step(&meas, &sp, &[0.0; 2], &mut a).unwrap();
        plain.step(&meas, &ahead, &[0.0; 2], &mut b).unwrap();
        assert_eq!(a.ff_nm, b.ff_nm, "tick {k}");
    }
    assert!(a.ff_nm[0].abs() > 0.0);
    let bad = friction("lead_ticks = 2").replace("feed_forward", "observer");
    let errs = spec(&bad).build(&ctx).unwrap_err();
    assert!(
        errs.iter().any(|e| e.field == "friction.lead_ticks"),
        "{errs:?}"
    );
}

/// `auto_inertia_range` must be finite factors with `0 < lo <= 1 <= hi`; anything else
/// is refused with the field named.
#[test]
fn auto_inertia_range_is_checked() {
    for bad in ["[1.2, 1.5]", "[0.0, 1.2]", "[0.8, 0.9]", "[0.8, inf]"] {
        let text = MOTOR_PROPOSED.replace(
            "nominal_viscous_nm_s_per_rad = 2.7312e-4\n",
            &format!("nominal_viscous_nm_s_per_rad = 2.7312e-4\nauto_inertia_range = {bad}\n"),
        );
        let errs = spec(&text).build(&motor_ctx()).unwrap_err();
        assert!(
            errs.iter()
                .any(|e| e.field == "compensator.observer.auto_inertia_range"),
            "{bad}: {errs:?}"
        );
    }
    let ok = MOTOR_PROPOSED.replace(
        "nominal_viscous_nm_s_per_rad = 2.7312e-4\n",
        "nominal_viscous_nm_s_per_rad = 2.7312e-4\nauto_inertia_range = [0.8, 1.25]\n",
    );
    assert!(spec(&ok).build(&motor_ctx()).is_ok());
}
