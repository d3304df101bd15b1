//! The driver conformance kit on `Hm2EthCard` against the simulated board, lock-step.

use std::net::{Ipv4Addr, SocketAddrV4};

use servolab_hal::conformance::{self, CheckId, ConstantVoltage, Outcome, RunOptions};
use servolab_hal::{CardConfig, MAX_AXES, MotionCard};
use servolab_hal_hm2eth::{Hm2EthCard, Hm2EthOptions, Pacing};
use servolab_hm2_board::{
    BoardConfig, BoardFaultHooks, BoardHandle, Clock, HostedSimCard, PlantKind, ServerConfig,
    SimSetup, spawn,
};

fn board(plant: PlantKind) -> BoardHandle<HostedSimCard> {
    let cfg = ServerConfig::new(BoardConfig::new(Clock::LockStep, 1_000_000))
        .with_bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0));
    spawn(cfg, SimSetup::new(plant).build().unwrap()).unwrap()
}

fn options(addr: SocketAddrV4, axes: usize) -> Hm2EthOptions {
    let mut o = Hm2EthOptions::new(addr);
    o.pacing = Pacing::LockStep;
    o.max_axes = Some(axes);
    // A provoked timeout waits this long (the lock-step default is 500 ms).
    o.reply_timeout_ns = Some(50_000_000);
    o
}

/// The checks that need the board's cooperation.
const HOOKED: [CheckId; 3] = [
    CheckId::TimeoutRetryable,
    CheckId::CommunicationError,
    CheckId::DropSafeState,
];

/// On the motor board, every check of the kit passes, the counter wrap included: the
/// board's QCOUNT counters are 16 bits (what the card reports), and a constant 0.5 V
/// turns the motor through about 1.6 counter ranges in 300 ticks.
#[test]
fn hm2eth_passes_the_kit_on_the_motor_board_including_the_16_bit_wrap() {
    let b = board(PlantKind::Motor);
    let addr = b.addr();
    let make = || Hm2EthCard::open(options(addr, 1)).unwrap();
    let caps = make().capabilities();
    assert_eq!(caps.axes, 1);
    assert_eq!(caps.encoder_counter_bits, 16);
    assert_eq!(
        caps.dac.bits, 12,
        "12-bit PWM at 20 kHz with a 200 MHz clock"
    );
    assert_eq!(caps.dac.range_v, 10.0);
    let cfg = CardConfig::matching(&caps, 1_000_000, 5);
    let mut dac_v = [0.0; MAX_AXES];
    dac_v[0] = 0.5;
    let mut motion = ConstantVoltage {
        dac_v,
        ticks: 300,
        max_counts_per_tick: 1_000,
    };
    let mut hooks = BoardFaultHooks::new(b.probe());
    let report = conformance::run_all_with(
        make,
        &cfg,
        RunOptions::new().motion(&mut motion).hooks(&mut hooks),
    );
    assert!(report.all_passed(), "{report}");
    for id in [CheckId::CounterWrap].into_iter().chain(HOOKED) {
        assert_eq!(
            report.outcome(id),
            Some(&Outcome::Passed),
            "{id:?}:\n{report}"
        );
    }
    let stopped = b.stop().unwrap();
    assert_eq!(stopped.stats().rejected_total(), 0, "{}", stopped.stats());
    assert_eq!(stopped.stats().replies_dropped, 1, "{}", stopped.stats());
    assert_eq!(stopped.stats().replies_truncated, 1, "{}", stopped.stats());
}

/// On the arm board (two axes), every check but the wrap passes, the timeout,
/// communication-error and drop checks included (the board withholds or truncates a
/// reply on request and shows its outputs through `BoardFaultHooks`); the wrap check
/// is skipped without a motion provider. Also with one axis of the two.
#[test]
fn hm2eth_passes_the_kit_on_the_arm_board() {
    let b = board(PlantKind::Arm);
    let addr = b.addr();
    for axes in [2, 1] {
        let make = || Hm2EthCard::open(options(addr, 2)).unwrap();
        let mut cfg = CardConfig::matching(&make().capabilities(), 1_000_000, 5);
        cfg.axes = axes;
        let mut hooks = BoardFaultHooks::new(b.probe());
        let report = conformance::run_all_with(make, &cfg, RunOptions::new().hooks(&mut hooks));
        assert!(report.all_passed(), "{axes} axes:\n{report}");
        for id in HOOKED {
            assert_eq!(
                report.outcome(id),
                Some(&Outcome::Passed),
                "{id:?}:\n{report}"
            );
        }
        assert!(matches!(
            report.outcome(CheckId::CounterWrap),
            Some(Outcome::Skipped(_))
        ));
    }
}

/// The hooks observe the board, not the card: with a card whose `Drop` leaves the
/// drives enabled (it forgets its safe state), the drop check fails.
#[test]
fn the_drop_check_fails_on_a_card_that_leaves_the_drives_on() {
    struct Forgetful(Option<Hm2EthCard>);
    impl Drop for Forgetful {
        fn drop(&mut self) {
            // Leak the handle: its own Drop (which calls safe_state) never runs.
            std::mem::forget(self.0.take());
        }
    }
    impl MotionCard for Forgetful {
        type Error = <Hm2EthCard as MotionCard>::Error;
        fn capabilities(&self) -> servolab_hal::Capabilities {
            self.0.as_ref().unwrap().capabilities()
        }
        fn state(&self) -> servolab_hal::CardState {
            self.0.as_ref().unwrap().state()
        }
        fn configure(&mut self, c: &CardConfig) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().configure(c)
        }
        fn enable(&mut self) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().enable()
        }
        fn start(&mut self) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().start()
        }
        fn wait_tick(&mut self) -> Result<servolab_hal::TickInfo, Self::Error> {
            self.0.as_mut().unwrap().wait_tick()
        }
        fn read(&mut self, f: &mut servolab_hal::Feedback) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().read(f)
        }
        fn write(&mut self, c: &servolab_hal::Command) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().write(c)
        }
        fn disable(&mut self) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().disable()
        }
        fn safe_state(&mut self) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().safe_state()
        }
        fn reset_fault(&mut self) -> Result<(), Self::Error> {
            self.0.as_mut().unwrap().reset_fault()
        }
    }
    let b = board(PlantKind::Motor);
    let card = Forgetful(Some(Hm2EthCard::open(options(b.addr(), 1)).unwrap()));
    let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 5);
    let mut hooks = BoardFaultHooks::new(b.probe());
    let outcome = conformance::check_drop_safe_state(card, &cfg, Some(&mut hooks));
    match &outcome {
        Outcome::Failed(why) => assert!(why.contains("left outputs on"), "{why}"),
        other => panic!("expected a failure, got {other:?}"),
    }
}

/// The kit can fail on this driver: told to expect a watchdog of 4 ticks while the
/// card is configured for 5, the watchdog check fails.
#[test]
fn the_kit_catches_a_watchdog_mismatch_on_hm2eth() {
    struct OneMore(Hm2EthCard);
    impl MotionCard for OneMore {
        type Error = <Hm2EthCard as MotionCard>::Error;
        fn capabilities(&self) -> servolab_hal::Capabilities {
            self.0.capabilities()
        }
        fn state(&self) -> servolab_hal::CardState {
            self.0.state()
        }
        fn configure(&mut self, c: &CardConfig) -> Result<(), Self::Error> {
            self.0.configure(&CardConfig {
                watchdog_ticks: c.watchdog_ticks + 1,
                ..*c
            })
        }
        fn enable(&mut self) -> Result<(), Self::Error> {
            self.0.enable()
        }
        fn start(&mut self) -> Result<(), Self::Error> {
            self.0.start()
        }
        fn wait_tick(&mut self) -> Result<servolab_hal::TickInfo, Self::Error> {
            self.0.wait_tick()
        }
        fn read(&mut self, f: &mut servolab_hal::Feedback) -> Result<(), Self::Error> {
            self.0.read(f)
        }
        fn write(&mut self, c: &servolab_hal::Command) -> Result<(), Self::Error> {
            self.0.write(c)
        }
        fn disable(&mut self) -> Result<(), Self::Error> {
            self.0.disable()
        }
        fn safe_state(&mut self) -> Result<(), Self::Error> {
            self.0.safe_state()
        }
        fn reset_fault(&mut self) -> Result<(), Self::Error> {
            self.0.reset_fault()
        }
    }
    let b = board(PlantKind::Motor);
    let mut card = OneMore(Hm2EthCard::open(options(b.addr(), 1)).unwrap());
    let cfg = CardConfig::matching(&card.capabilities(), 1_000_000, 4);
    let outcome = conformance::check_watchdog(&mut card, &cfg);
    assert!(outcome.is_failed(), "{outcome:?}");
}
