//! The simulated card passes the driver conformance kit (`servolab_hal::conformance`),
//! hosting the paper's motor, the two-link arm, and a plant chosen at run time; behind a
//! driver handle with fault hooks it passes the timeout, communication and drop checks
//! too; and the HAL's running guard (`servolab_hal::SafeStop`) safes a running sim card
//! on every exit path.

mod hal_common;

use servolab_hal::conformance::{self, CheckId, ConstantVoltage, FaultHooks, Outcome, RunOptions};
use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, ErrorKind, Feedback, MAX_AXES, MotionCard,
    SafeStop, TickInfo,
};
use servolab_hal_sim::{FaultPlan, MissedTicks, SimCard, SimCardConfig, SimError};
use servolab_plant::{ArmParams, Disturbance, Motor, MotorParams, Plant, TwoLinkArm};
use std::cell::RefCell;
use std::rc::Rc;

fn motor() -> Motor {
    Motor::new(MotorParams::paper(), Disturbance::None, 1).unwrap()
}

fn sim_config(bits: u8) -> SimCardConfig {
    SimCardConfig {
        encoder_counter_bits: bits,
        ..SimCardConfig::default()
    }
}

/// With 16-bit counters and a constant torque on the paper's motor, every check passes,
/// the counter wrap included (the motor turns several counter ranges).
#[test]
fn sim_card_with_motor_passes_the_kit_including_wrap() {
    let make = || SimCard::new(motor(), sim_config(16)).unwrap();
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    // 0.5 V x 1 N m/V on J = 3.3e-4 kg m^2: ~1500 rad/s^2. After 0.3 s the motor has
    // turned ~68 rad (~108000 counts, 1.6 ranges of 65536), at < 730 counts per tick.
    let mut dac_v = [0.0; MAX_AXES];
    dac_v[0] = 0.5;
    let mut motion = ConstantVoltage {
        dac_v,
        ticks: 300,
        max_counts_per_tick: 1_000,
    };
    let report = conformance::run_all_with_motion(make, &cfg, &mut motion);
    assert!(report.all_passed(), "{report}");
    assert_eq!(
        report.outcome(CheckId::CounterWrap),
        Some(&Outcome::Passed),
        "{report}"
    );
}

/// The same, backwards and on a 12-bit counter.
#[test]
fn sim_card_wraps_backwards_on_a_12_bit_counter() {
    let make = || SimCard::new(motor(), sim_config(12)).unwrap();
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    let mut dac_v = [0.0; MAX_AXES];
    dac_v[0] = -0.5;
    // ~1500 rad/s^2 for 0.1 s: ~7.6 rad ~ 12000 counts (3 ranges of 4096), < 250 counts
    // per tick
    let mut motion = ConstantVoltage {
        dac_v,
        ticks: 100,
        max_counts_per_tick: 300,
    };
    let report = conformance::run_all_with_motion(make, &cfg, &mut motion);
    assert!(report.all_passed(), "{report}");
    assert_eq!(
        report.outcome(CheckId::CounterWrap),
        Some(&Outcome::Passed),
        "{report}"
    );
}

/// With the default 32-bit counters and no motion provider, everything but the wrap
/// check passes, and the wrap check is reported as skipped.
#[test]
fn sim_card_with_arm_passes_the_kit() {
    let make = || {
        let arm = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
        let config = SimCardConfig {
            torque_constant_nm_per_v: vec![0.38, 0.19],
            ..SimCardConfig::default()
        };
        SimCard::new(arm, config).unwrap()
    };
    let caps = make().capabilities();
    assert_eq!(caps.axes, 2);
    let cfg = CardConfig::matching(&caps, 1_000_000, 5);
    let report = conformance::run_all(make, &cfg);
    assert!(report.all_passed(), "{report}");
    assert!(matches!(
        report.outcome(CheckId::CounterWrap),
        Some(Outcome::Skipped(_))
    ));
}

/// A card built around a plant chosen at run time (`Box<SimCard<dyn Plant>>`) is a
/// `MotionCard` too, and conforms; so does a card using fewer axes than it has.
#[test]
fn boxed_dyn_plant_card_and_partial_axes_pass_the_kit() {
    let make = || -> Box<SimCard<dyn Plant>> {
        let arm = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 1).unwrap();
        Box::new(SimCard::new(arm, SimCardConfig::default()).unwrap())
    };
    let mut cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 3);
    let report = conformance::run_all(make, &cfg);
    assert!(report.all_passed(), "{report}");
    cfg.axes = 1;
    let report = conformance::run_all(make, &cfg);
    assert!(report.all_passed(), "{report}");
}

/// A sim card whose loop misses two ticks at tick 4 of every run (as a wall-clock card
/// on a busy host would): the checks that count ticks exactly are skipped as
/// inconclusive after their retries, never failed, and the rest pass.
#[test]
fn missed_ticks_make_timing_checks_inconclusive_not_failed() {
    let make = || {
        let config = SimCardConfig {
            faults: FaultPlan {
                missed_ticks: Some(MissedTicks {
                    at_tick: 4,
                    count: 2,
                }),
                ..FaultPlan::default()
            },
            ..SimCardConfig::default()
        };
        SimCard::new(motor(), config).unwrap()
    };
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    let report = conformance::run_all(make, &cfg);
    assert!(report.all_passed(), "{report}");
    for id in [CheckId::Watchdog, CheckId::WriteRefusedWhenNotEnabled] {
        assert!(
            matches!(report.outcome(id), Some(Outcome::Skipped(why)) if why.contains("inconclusive")),
            "{id:?}\n{report}"
        );
    }
    assert_eq!(
        report.outcome(CheckId::TickSequence),
        Some(&Outcome::Passed),
        "{report}"
    );
}

/// The kit's verdict depends on the card: a watchdog limit the kit is not told about
/// (the card configured for 5, the kit expecting 4) is caught.
#[test]
fn kit_detects_a_watchdog_mismatch_on_the_sim_card() {
    let make = || SimCard::new(motor(), sim_config(32)).unwrap();
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 4);
    let mut card = make();
    // A wrapper that configures the card with one tick more than it was asked for.
    struct Sticky<C>(C);
    impl<C: MotionCard> MotionCard for Sticky<C> {
        type Error = C::Error;
        fn capabilities(&self) -> servolab_hal::Capabilities {
            self.0.capabilities()
        }
        fn state(&self) -> servolab_hal::CardState {
            self.0.state()
        }
        fn configure(&mut self, c: &CardConfig) -> Result<(), C::Error> {
            let c = CardConfig {
                watchdog_ticks: c.watchdog_ticks + 1,
                ..*c
            };
            self.0.configure(&c)
        }
        fn enable(&mut self) -> Result<(), C::Error> {
            self.0.enable()
        }
        fn start(&mut self) -> Result<(), C::Error> {
            self.0.start()
        }
        fn wait_tick(&mut self) -> Result<servolab_hal::TickInfo, C::Error> {
            self.0.wait_tick()
        }
        fn read(&mut self, f: &mut servolab_hal::Feedback) -> Result<(), C::Error> {
            self.0.read(f)
        }
        fn write(&mut self, c: &servolab_hal::Command) -> Result<(), C::Error> {
            self.0.write(c)
        }
        fn disable(&mut self) -> Result<(), C::Error> {
            self.0.disable()
        }
        fn safe_state(&mut self) -> Result<(), C::Error> {
            self.0.safe_state()
        }
        fn reset_fault(&mut self) -> Result<(), C::Error> {
            self.0.reset_fault()
        }
    }
    let outcome = conformance::check_watchdog(&mut Sticky(&mut card), &cfg);
    assert!(outcome.is_failed(), "{outcome:?}");
}

// ---------------------------------------------------------------------------------
// The sim card behind a driver handle, with fault hooks

/// What the next `wait_tick` of a [`Handle`] returns instead of a tick.
#[derive(Debug, Clone, Copy)]
enum Injected {
    Timeout,
    LinkError,
}

/// A [`Handle`]'s error: the device's own, or one the bench injected.
#[derive(Debug)]
enum HandleError {
    Sim(SimError),
    Timeout,
    LinkError,
}

impl std::fmt::Display for HandleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HandleError::Sim(e) => e.fmt(f),
            HandleError::Timeout => f.write_str("no tick within the bound"),
            HandleError::LinkError => f.write_str("frame lost on the link"),
        }
    }
}

impl std::error::Error for HandleError {}

impl servolab_hal::Error for HandleError {
    fn kind(&self) -> ErrorKind {
        match self {
            HandleError::Sim(e) => e.kind(),
            HandleError::Timeout => ErrorKind::Timeout,
            HandleError::LinkError => ErrorKind::Communication,
        }
    }
}

/// A driver handle over a simulated device, as a real driver is to its hardware: the
/// device (a `SimCard`) outlives the handle behind an `Rc`, so the bench can look at its
/// outputs once the handle is dropped. The handle's `Drop` calls `safe_state` (unless
/// `safe_on_drop` is off, to prove the drop check can fail); an injected error comes
/// back from the next `wait_tick` without the device ticking.
struct Handle<P: Plant> {
    device: Rc<RefCell<SimCard<P>>>,
    inject: Option<Injected>,
    safe_on_drop: bool,
}

impl<P: Plant> Handle<P> {
    fn new(card: SimCard<P>) -> Self {
        Handle {
            device: Rc::new(RefCell::new(card)),
            inject: None,
            safe_on_drop: true,
        }
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut SimCard<P>) -> Result<T, SimError>,
    ) -> Result<T, HandleError> {
        f(&mut self.device.borrow_mut()).map_err(HandleError::Sim)
    }
}

impl<P: Plant> Drop for Handle<P> {
    fn drop(&mut self) {
        if self.safe_on_drop {
            let _ = self.device.borrow_mut().safe_state();
        }
    }
}

impl<P: Plant> MotionCard for Handle<P> {
    type Error = HandleError;
    fn capabilities(&self) -> Capabilities {
        self.device.borrow().capabilities()
    }
    fn state(&self) -> CardState {
        self.device.borrow().state()
    }
    fn configure(&mut self, c: &CardConfig) -> Result<(), HandleError> {
        self.with(|d| d.configure(c))
    }
    fn enable(&mut self) -> Result<(), HandleError> {
        self.with(|d| d.enable())
    }
    fn start(&mut self) -> Result<(), HandleError> {
        self.with(|d| d.start())
    }
    fn wait_tick(&mut self) -> Result<TickInfo, HandleError> {
        match self.inject.take() {
            Some(Injected::Timeout) => Err(HandleError::Timeout),
            Some(Injected::LinkError) => Err(HandleError::LinkError),
            None => self.with(|d| d.wait_tick()),
        }
    }
    fn read(&mut self, f: &mut Feedback) -> Result<(), HandleError> {
        self.with(|d| d.read(f))
    }
    fn write(&mut self, c: &Command) -> Result<(), HandleError> {
        self.with(|d| d.write(c))
    }
    fn disable(&mut self) -> Result<(), HandleError> {
        self.with(|d| d.disable())
    }
    fn safe_state(&mut self) -> Result<(), HandleError> {
        self.with(|d| d.safe_state())
    }
    fn reset_fault(&mut self) -> Result<(), HandleError> {
        self.with(|d| d.reset_fault())
    }
}

/// The bench: injects into the handle, and watches the device's outputs.
struct Bench<P: Plant> {
    device: Option<Rc<RefCell<SimCard<P>>>>,
}

impl<P: Plant> FaultHooks<Handle<P>> for Bench<P> {
    fn provoke_timeout(&mut self, card: &mut Handle<P>) -> bool {
        card.inject = Some(Injected::Timeout);
        true
    }
    fn provoke_communication_error(&mut self, card: &mut Handle<P>) -> bool {
        card.inject = Some(Injected::LinkError);
        true
    }
    fn watch_outputs(&mut self, card: &mut Handle<P>) -> bool {
        self.device = Some(card.device.clone());
        true
    }
    fn outputs_safe(&mut self) -> Option<bool> {
        let device = self.device.as_ref()?.borrow();
        let axes = device.capabilities().axes;
        Some(!device.amplifiers_enabled() && (0..axes).all(|a| device.latched_dac_v(a) == 0.0))
    }
}

/// Behind a driver handle with fault hooks and a motion provider, the sim card passes
/// every check, none skipped: a Timeout and a link error injected at `wait_tick` are
/// handled as the contract says, and dropping the handle leaves the device safe.
#[test]
fn sim_card_behind_a_handle_with_hooks_passes_every_check() {
    let make = || Handle::new(SimCard::new(motor(), sim_config(16)).unwrap());
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    let mut dac_v = [0.0; MAX_AXES];
    dac_v[0] = 0.5;
    let mut motion = ConstantVoltage {
        dac_v,
        ticks: 300,
        max_counts_per_tick: 1_000,
    };
    let mut bench = Bench { device: None };
    let report = conformance::run_all_with(
        make,
        &cfg,
        RunOptions::new().motion(&mut motion).hooks(&mut bench),
    );
    for r in &report.results {
        assert_eq!(r.outcome, Outcome::Passed, "{report}");
    }
}

/// The same with the two-link arm on both axes (no motion: only the wrap is skipped).
#[test]
fn arm_sim_card_behind_a_handle_with_hooks_passes() {
    let make = || {
        let arm = TwoLinkArm::new(ArmParams::paper(), [Disturbance::None; 2], 4).unwrap();
        Handle::new(SimCard::new(arm, SimCardConfig::default()).unwrap())
    };
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    let mut bench = Bench { device: None };
    let report = conformance::run_all_with(make, &cfg, RunOptions::new().hooks(&mut bench));
    assert!(report.all_passed(), "{report}");
    for id in [
        CheckId::TimeoutRetryable,
        CheckId::CommunicationError,
        CheckId::DropSafeState,
    ] {
        assert_eq!(report.outcome(id), Some(&Outcome::Passed), "{report}");
    }
}

/// A handle whose `Drop` forgets `safe_state` leaves the simulated device with its
/// amplifiers on: the drop check fails, and only it.
#[test]
fn handle_that_does_not_safe_on_drop_fails_the_drop_check() {
    let make = || {
        let mut handle = Handle::new(SimCard::new(motor(), SimCardConfig::default()).unwrap());
        handle.safe_on_drop = false;
        handle
    };
    let cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
    let mut bench = Bench { device: None };
    let report = conformance::run_all_with(make, &cfg, RunOptions::new().hooks(&mut bench));
    let failed: Vec<_> = report.failures().map(|r| r.id).collect();
    assert_eq!(failed, [CheckId::DropSafeState], "{report}");
}

// ---------------------------------------------------------------------------------
// SafeStop on the sim card

/// Brings `card` up and runs ten ticks at 0.5 V, leaving the command latched.
fn run_at_half_volt<C: MotionCard>(card: &mut C) -> Result<(), C::Error> {
    let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
    card.configure(&cfg)?;
    card.enable()?;
    card.start()?;
    let cmd = hal_common::command(cfg.axes, &[0.5]);
    for _ in 0..10 {
        card.write(&cmd)?;
        card.wait_tick()?;
    }
    Ok(())
}

/// Outputs on: Running, 0.5 V latched, amplifiers on.
fn assert_running_with_outputs_on<P: servolab_plant::Plant>(card: &SimCard<P>) {
    assert_eq!(card.state(), CardState::Running);
    assert!(card.amplifiers_enabled());
    assert!((card.latched_dac_v(0) - 0.5).abs() < 1e-3);
}

/// Safe: Configured, DAC zero, amplifiers off.
fn assert_safe<P: servolab_plant::Plant>(card: &SimCard<P>) {
    assert_eq!(card.state(), CardState::Configured);
    assert!(!card.amplifiers_enabled());
    assert_eq!(card.latched_dac_v(0), 0.0);
}

/// A panic inside a scope holding the guard (caught with `catch_unwind`) leaves a
/// Running sim card in Configured with its DAC at zero and amplifiers off.
#[test]
fn safe_stop_safes_a_running_sim_card_when_a_panic_unwinds() {
    let mut card = SimCard::new(motor(), SimCardConfig::default()).unwrap();
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut guard = SafeStop::new(&mut card);
        run_at_half_volt(&mut *guard).unwrap();
        assert_running_with_outputs_on(&guard);
        panic!("a bug in the controller");
    }));
    assert!(unwound.is_err());
    assert_safe(&card);
}

/// Control for the test above: without the guard the same panic leaves the card
/// Running with its outputs on.
#[test]
fn without_safe_stop_a_panic_leaves_the_sim_card_running() {
    let mut card = SimCard::new(motor(), SimCardConfig::default()).unwrap();
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_at_half_volt(&mut card).unwrap();
        panic!("a bug in the controller");
    }));
    assert!(unwound.is_err());
    assert_running_with_outputs_on(&card);
}

/// An early `?` return out of a scope holding the guard leaves the card safe too, and
/// the error reaches the caller; the normal path reports the final `safe_state`
/// through `finish`.
#[test]
fn safe_stop_safes_a_running_sim_card_on_an_early_return() {
    fn servo<P: servolab_plant::Plant>(card: &mut SimCard<P>, volts: f64) -> Result<(), SimError> {
        let mut card = SafeStop::new(card);
        run_at_half_volt(&mut *card)?;
        assert_running_with_outputs_on(&card);
        card.write(&hal_common::command(1, &[volts]))?;
        card.wait_tick()?;
        card.finish()
    }
    let mut card = SimCard::new(motor(), SimCardConfig::default()).unwrap();
    let err = servo(&mut card, f64::NAN).unwrap_err();
    assert_eq!(err, SimError::NonFiniteCommand { axis: 0 });
    assert_safe(&card);

    let mut card = SimCard::new(motor(), SimCardConfig::default()).unwrap();
    servo(&mut card, 0.25).unwrap();
    assert_safe(&card);
    assert!(card.write(&Command::zero(1)).is_err());
}
