//! # servolab-loop
//!
//! The servo loop core: the tick through the [`servolab_hal::MotionCard`] trait, the
//! safety [`supervisor`], wall-clock [`pacer`], real-time set-up ([`rt`]), and the
//! traits the loop is composed with: [`reference::Reference`] (what to track),
//! [`sink::Sink`] (where each tick's record goes), [`truth::TruthProbe`] (a simulator's
//! true state, optional). Evaluation is a sink too ([`eval::Evaluator`]).
//!
//! Its parameters are plain typed structs: this crate knows no file format, no CLI and
//! no plotting. It runs an experiment on any card, any controller, any reference:
//!
//! ```
//! use servolab_hal::{CardConfig, DacSpec, MotionCard};
//! use servolab_hal_sim::{SimCard, SimCardConfig};
//! use servolab_loop::{LoopPlan, MissedTickPolicy, ServoLoop, sink::Discard};
//! use servolab_loop::reference::{RefSample, Reference, ReferenceError};
//! use servolab_loop::supervisor::{Supervisor, SupervisorLimits};
//! use servolab_control::scheme::{BuildContext, RigModel, SchemeSpec};
//! use servolab_plant::{Disturbance, Motor, MotorParams};
//!
//! // Hold 10 rad/s on a motor (a reference is a trait: write your own).
//! struct Hold;
//! impl Reference for Hold {
//!     fn axes(&self) -> usize { 1 }
//!     fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
//!         out.setpoint.vel_rad_s[0] = 10.0;
//!         out.setpoint.pos_rad[0] = 10.0 * t_s;
//!         Ok(())
//!     }
//!     fn motion_end_s(&self) -> f64 { f64::INFINITY }
//! }
//!
//! let motor = Motor::new(MotorParams::paper(), Disturbance::None, 1)?;
//! let mut card = SimCard::new(motor, SimCardConfig { torque_constant_nm_per_v: vec![4.0], ..SimCardConfig::default() })?;
//! let spec: SchemeSpec = toml::from_str(r#"
//!     [feedback.velocity_pi]
//!     kp_nm_s_per_rad = 0.05
//!     ki_nm_per_rad = 0.5
//!     velocity_filter_hz = 200.0
//! "#)?;
//! let period_s = 1e-3;
//! let ctx = BuildContext { axes: 1, period_s, torque_limit_nm: [10.0, 0.0], rig: RigModel::Motor };
//! let mut controller = spec.build(&ctx).map_err(|e| format!("{e:?}"))?;
//! let limits = SupervisorLimits {
//!     torque_limit_nm: [10.0, 0.0],
//!     position_limit_rad: [[-1e6, 1e6]; 2],
//!     velocity_limit_rad_s: [100.0; 2],
//!     following_error_min_rad: 0.05,
//!     following_error_max_rad: 0.05,
//!     following_error_speed_rad_s: 0.0,
//!     max_encoder_step_counts: 10_000,
//! };
//! let mut supervisor = Supervisor::new(&limits, 1)?;
//! let caps = card.capabilities();
//! let plan = LoopPlan {
//!     card: CardConfig::matching(&caps, 1_000_000, 5),
//!     counter_bits: caps.encoder_counter_bits,
//!     end_seq: 500,
//!     period_s,
//!     axes: 1,
//!     rad_per_count: [std::f64::consts::TAU / 10_000.0, 0.0],
//!     volts_per_nm: [0.25, 0.0],
//!     check_following: false,
//!     stop_writing_at_tick: None,
//!     missed: MissedTickPolicy::STRICT,
//!     timeout_retries: 0,
//! };
//! let outcome = ServoLoop {
//!     card: &mut card,
//!     controller: &mut controller,
//!     reference: &mut Hold,
//!     sink: &mut Discard,
//!     truth: None,
//!     supervisor: &mut supervisor,
//!     pacer: None,
//!     interrupted: &|| false,
//! }
//! .run(&plan);
//! assert_eq!(outcome.end, servolab_loop::LoopEnd::Completed);
//! assert_eq!(outcome.ticks, 500);
//! assert!((card.plant().joint_velocity_rad_s(0) - 10.0).abs() < 0.5);
//! # use servolab_plant::Plant;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod eval;
pub mod metrics;
pub mod pacer;
pub mod reference;
pub mod rt;
mod servo_loop;
pub mod sink;
pub mod supervisor;
pub mod truth;

pub use servo_loop::{
    LoopEnd, LoopFault, LoopOutcome, LoopPlan, MIN_FOLLOWING_ERROR_COUNTS, MissedTickPolicy,
    ServoLoop,
};
