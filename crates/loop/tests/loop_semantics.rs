//! The loop's semantics for real cards, checked on the simulated card driven through the
//! `MotionCard` trait (wrapped where a real card's behaviour must be injected):
//!
//! * the run ends by card time: missed ticks shorten the row count, never the duration;
//! * a `Timeout` is retried and counted, and only more than the retry limit in a row
//!   faults the run;
//! * missed ticks within the per-event and per-second budgets are tolerated, beyond
//!   either they fault;
//! * a panic inside the loop (here in the controller) still leaves the card in its safe
//!   state: outputs zero, amplifiers off.

use std::panic::{AssertUnwindSafe, catch_unwind};

use servolab_control::scheme::{BuildContext, RigModel, SchemeSpec};
use servolab_control::{AXES, ControlError, ControlOutput, Measurement, ServoController, Setpoint};
use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, ErrorKind, Feedback, MotionCard, TickInfo,
};
use servolab_hal_sim::{FaultPlan, MissedTicks, SimCard, SimCardConfig, SimError};
use servolab_loop::reference::{RefSample, Reference, ReferenceError};
use servolab_loop::sink::{Sink, TickRecord};
use servolab_loop::supervisor::{Supervisor, SupervisorLimits};
use servolab_loop::{LoopEnd, LoopOutcome, LoopPlan, MissedTickPolicy, ServoLoop};
use servolab_plant::{Disturbance, Motor, MotorParams};

const PERIOD_S: f64 = 1e-3;

/// 10 rad/s held on the motor.
struct Hold;

impl Reference for Hold {
    fn axes(&self) -> usize {
        1
    }
    fn sample(&mut self, t_s: f64, out: &mut RefSample) -> Result<(), ReferenceError> {
        out.setpoint.vel_rad_s[0] = 10.0;
        out.setpoint.pos_rad[0] = 10.0 * t_s;
        Ok(())
    }
    fn motion_end_s(&self) -> f64 {
        f64::INFINITY
    }
}

fn motor_card(faults: FaultPlan) -> SimCard<Motor> {
    let motor = Motor::new(MotorParams::paper(), Disturbance::None, 1).unwrap();
    SimCard::new(
        motor,
        SimCardConfig {
            torque_constant_nm_per_v: vec![4.0],
            faults,
            ..SimCardConfig::default()
        },
    )
    .unwrap()
}

fn controller() -> Box<dyn ServoController> {
    let spec: SchemeSpec = toml::from_str(
        r#"
        [feedback.velocity_pi]
        kp_nm_s_per_rad = 0.05
        ki_nm_per_rad = 0.5
        velocity_filter_hz = 200.0
        "#,
    )
    .unwrap();
    let ctx = BuildContext {
        axes: 1,
        period_s: PERIOD_S,
        torque_limit_nm: [10.0, 0.0],
        rig: RigModel::Motor,
    };
    Box::new(spec.build(&ctx).unwrap())
}

fn plan<C: MotionCard>(card: &C, end_seq: u64, missed: MissedTickPolicy, retries: u32) -> LoopPlan {
    let caps = card.capabilities();
    LoopPlan {
        // a 20 ms watchdog: the 7 missed periods below count as silent ones
        card: CardConfig::matching(&caps, 1_000_000, 20),
        counter_bits: caps.encoder_counter_bits,
        end_seq,
        period_s: PERIOD_S,
        axes: 1,
        rad_per_count: [
            std::f64::consts::TAU / f64::from(caps.counts_per_rev[0]),
            0.0,
        ],
        volts_per_nm: [0.25, 0.0],
        check_following: false,
        stop_writing_at_tick: None,
        missed,
        timeout_retries: retries,
    }
}

/// Keeps the sequence number of every row.
#[derive(Default)]
struct Seqs(Vec<u64>);

impl Sink for Seqs {
    fn record(&mut self, rec: &mut TickRecord) -> std::io::Result<()> {
        self.0.push(rec.seq);
        Ok(())
    }
}

fn run<C: MotionCard>(
    card: &mut C,
    controller: &mut dyn ServoController,
    plan: &LoopPlan,
    sink: &mut Seqs,
) -> LoopOutcome {
    let limits = SupervisorLimits {
        torque_limit_nm: [10.0, 0.0],
        position_limit_rad: [[-1e6, 1e6]; AXES],
        velocity_limit_rad_s: [100.0; AXES],
        following_error_min_rad: 0.05,
        following_error_max_rad: 0.05,
        following_error_speed_rad_s: 0.0,
        max_encoder_step_counts: 100_000,
    };
    let mut supervisor = Supervisor::new(&limits, 1).unwrap();
    ServoLoop {
        card,
        controller,
        reference: &mut Hold,
        sink,
        truth: None,
        supervisor: &mut supervisor,
        pacer: None,
        interrupted: &|| false,
    }
    .run(plan)
}

/// Missed ticks advance the card's sequence, and the run ends when the sequence reaches
/// its end: 1000 periods with 7 missed at tick 300 are 993 rows, the last at tick 1000.
#[test]
fn the_run_ends_by_card_time() {
    let faults = FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 300,
            count: 7,
        }),
        ..FaultPlan::default()
    };
    let mut card = motor_card(faults);
    let tolerant = MissedTickPolicy {
        max_per_event: 10,
        max_per_second: 10,
    };
    let p = plan(&card, 1000, tolerant, 0);
    let mut rows = Seqs::default();
    let out = run(&mut card, &mut *controller(), &p, &mut rows);
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(out.ticks, 993);
    assert_eq!(out.missed_ticks, 7);
    assert_eq!(rows.0.len(), 993);
    assert_eq!(*rows.0.last().unwrap(), 1000);
    assert!((out.sim_time_s - 1.0).abs() < 1e-12);
}

/// A host that sleeps through the end of the run gets a tick past `end_seq`: that tick
/// is not executed, and the periods up to the end count as missed, so executed plus
/// missed ticks are exactly the run's periods (7 missed from tick 996 of 1000: 995 rows,
/// 5 missed, card time 1 s).
#[test]
fn a_tick_past_the_end_is_not_executed() {
    let faults = FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 996,
            count: 7,
        }),
        ..FaultPlan::default()
    };
    let mut card = motor_card(faults);
    let tolerant = MissedTickPolicy {
        max_per_event: 10,
        max_per_second: 10,
    };
    let p = plan(&card, 1000, tolerant, 0);
    let mut rows = Seqs::default();
    let out = run(&mut card, &mut *controller(), &p, &mut rows);
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(out.ticks, 995);
    assert_eq!(out.missed_ticks, 5);
    assert_eq!(*rows.0.last().unwrap(), 995);
    assert!((out.sim_time_s - 1.0).abs() < 1e-12);
    // With a per-event budget below the 5 periods lost at the end, the run faults.
    let mut card = motor_card(FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 996,
            count: 7,
        }),
        ..FaultPlan::default()
    });
    let strict_end = MissedTickPolicy {
        max_per_event: 4,
        max_per_second: 10,
    };
    let p = plan(&card, 1000, strict_end, 0);
    let out = run(&mut card, &mut *controller(), &p, &mut Seqs::default());
    match out.end {
        LoopEnd::Faulted(f) => assert_eq!((f.kind.as_str(), f.tick), ("missed_ticks", 1000)),
        e => panic!("{e:?}"),
    }
    assert_eq!(
        card.state(),
        CardState::Configured,
        "safe state after the fault"
    );
}

/// Beyond the per-event budget, or beyond the per-second budget, missed ticks fault the
/// run with kind `missed_ticks` at the tick that broke the budget; within both they do
/// not. The strict policy (the simulated card's) faults on the first miss.
#[test]
fn missed_ticks_fault_past_either_budget() {
    let faults = FaultPlan {
        missed_ticks: Some(MissedTicks {
            at_tick: 300,
            count: 7,
        }),
        ..FaultPlan::default()
    };
    for (policy, faults_at) in [
        (MissedTickPolicy::STRICT, Some(307)),
        (
            MissedTickPolicy {
                max_per_event: 6,
                max_per_second: 100,
            },
            Some(307),
        ),
        (
            MissedTickPolicy {
                max_per_event: 100,
                max_per_second: 6,
            },
            Some(307),
        ),
        (
            MissedTickPolicy {
                max_per_event: 7,
                max_per_second: 7,
            },
            None,
        ),
    ] {
        let mut card = motor_card(faults);
        let p = plan(&card, 1000, policy, 0);
        let out = run(&mut card, &mut *controller(), &p, &mut Seqs::default());
        match faults_at {
            Some(tick) => {
                let LoopEnd::Faulted(f) = &out.end else {
                    panic!("{policy:?}: {:?}", out.end)
                };
                assert_eq!(
                    (f.kind.as_str(), f.tick),
                    ("missed_ticks", tick),
                    "{policy:?}"
                );
            }
            None => assert_eq!(out.end, LoopEnd::Completed, "{policy:?}"),
        }
        assert_ne!(card.state(), CardState::Running, "{policy:?}");
    }
}

/// A card whose `wait_tick` times out (without ticking) at chosen calls, as a network
/// card does when a reply is late; everything else goes to the simulated card.
struct Flaky {
    inner: SimCard<Motor>,
    calls: u64,
    timeout_at: Vec<u64>,
}

/// The flaky card's error: the sim card's, or a timeout.
#[derive(Debug, thiserror::Error)]
enum FlakyError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("no tick within the bound")]
    Timeout,
}

impl servolab_hal::Error for FlakyError {
    fn kind(&self) -> ErrorKind {
        match self {
            FlakyError::Sim(e) => servolab_hal::Error::kind(e),
            FlakyError::Timeout => ErrorKind::Timeout,
        }
    }
}

impl MotionCard for Flaky {
    type Error = FlakyError;
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }
    fn state(&self) -> CardState {
        self.inner.state()
    }
    fn configure(&mut self, c: &CardConfig) -> Result<(), FlakyError> {
        Ok(self.inner.configure(c)?)
    }
    fn enable(&mut self) -> Result<(), FlakyError> {
        Ok(self.inner.enable()?)
    }
    fn start(&mut self) -> Result<(), FlakyError> {
        Ok(self.inner.start()?)
    }
    fn wait_tick(&mut self) -> Result<TickInfo, FlakyError> {
        self.calls += 1;
        if self.timeout_at.contains(&self.calls) {
            return Err(FlakyError::Timeout);
        }
        Ok(self.inner.wait_tick()?)
    }
    fn read(&mut self, fb: &mut Feedback) -> Result<(), FlakyError> {
        Ok(self.inner.read(fb)?)
    }
    fn write(&mut self, c: &Command) -> Result<(), FlakyError> {
        Ok(self.inner.write(c)?)
    }
    fn disable(&mut self) -> Result<(), FlakyError> {
        Ok(self.inner.disable()?)
    }
    fn safe_state(&mut self) -> Result<(), FlakyError> {
        Ok(self.inner.safe_state()?)
    }
    fn reset_fault(&mut self) -> Result<(), FlakyError> {
        Ok(self.inner.reset_fault()?)
    }
}

/// Timeouts are retried: two isolated ones and a pair in a row pass with a limit of 2
/// and are all counted; three in a row exceed it and fault with kind `timeout`, the card
/// left safe. A retried timeout costs no row and no period (the card did not tick).
#[test]
fn timeouts_are_retried_up_to_the_limit() {
    let mut card = Flaky {
        inner: motor_card(FaultPlan::default()),
        calls: 0,
        timeout_at: vec![10, 50, 51, 200],
    };
    let p = plan(&card, 500, MissedTickPolicy::STRICT, 2);
    let mut rows = Seqs::default();
    let out = run(&mut card, &mut *controller(), &p, &mut rows);
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(out.timeouts, 4);
    assert_eq!(out.ticks, 500);
    assert_eq!(rows.0, (1..=500).collect::<Vec<u64>>());

    let mut card = Flaky {
        inner: motor_card(FaultPlan::default()),
        calls: 0,
        timeout_at: vec![100, 101, 102],
    };
    let out = run(&mut card, &mut *controller(), &p, &mut Seqs::default());
    let LoopEnd::Faulted(f) = &out.end else {
        panic!("{:?}", out.end)
    };
    assert_eq!((f.kind.as_str(), f.tick), ("timeout", 100));
    assert_eq!(out.timeouts, 3);
    assert_eq!(card.state(), CardState::Configured);
}

/// A controller that panics at a given tick.
struct Panics {
    inner: Box<dyn ServoController>,
    at_tick: u64,
    ticks: u64,
}

impl ServoController for Panics {
    fn axes(&self) -> usize {
        1
    }
    fn reset(&mut self, meas: &Measurement) {
        self.inner.reset(meas)
    }
    fn step(
        &mut self,
        meas: &Measurement,
        sp: &Setpoint,
        applied: &[f64; AXES],
        out: &mut ControlOutput,
    ) -> Result<(), ControlError> {
        self.ticks += 1;
        assert!(self.ticks < self.at_tick, "injected panic");
        self.inner.step(meas, sp, applied, out)
    }
}

/// A panic in the middle of a run is caught at the loop boundary: the guard has put
/// the card in Configured with its DAC at zero and the amplifiers off (not Running with
/// the last command latched), and the run ends as a fault of kind `internal` at the tick
/// that panicked, with the panic's message, so the caller can still write its outputs.
#[test]
fn a_panic_leaves_the_card_safe_and_ends_as_an_internal_fault() {
    let mut card = motor_card(FaultPlan::default());
    let p = plan(&card, 1000, MissedTickPolicy::STRICT, 0);
    let mut ctrl = Panics {
        inner: controller(),
        at_tick: 300,
        ticks: 0,
    };
    let mut seqs = Seqs::default();
    let r = catch_unwind(AssertUnwindSafe(|| {
        run(&mut card, &mut ctrl, &p, &mut seqs)
    }));
    let outcome = r.expect("the loop catches the panic");
    match &outcome.end {
        LoopEnd::Faulted(f) => {
            assert_eq!(f.kind, "internal");
            assert_eq!(f.tick, 300);
            assert!(f.message.contains("injected panic"), "{}", f.message);
        }
        other => panic!("expected an internal fault, got {other:?}"),
    }
    assert_eq!(card.state(), CardState::Configured);
    assert!(!card.amplifiers_enabled());
    assert_eq!(card.latched_dac_v(0), 0.0);
    assert_eq!(ctrl.ticks, 300);
    assert_eq!(outcome.ticks, 299, "rows of the ticks before the panic");
}
