//! Unit tests for the HAL helpers, and tests that the conformance kit can fail: an
//! in-memory card that follows the contract passes it, and each deliberately broken
//! variant fails exactly the check aimed at that part of the contract.

use super::*;
use crate::conformance::{self, CheckId, ConstantVoltage, FaultHooks, Outcome, RunOptions};
use proptest::prelude::*;
use std::cell::Cell;
use std::rc::Rc;

// ---------------------------------------------------------------------------------
// DacSpec

const DAC16: DacSpec = DacSpec {
    bits: 16,
    range_v: 10.0,
};

/// The LSB is `range / 2^(bits-1)` and the code range is two's complement.
#[test]
fn dac_lsb_and_code_limits_follow_twos_complement() {
    assert_eq!(DAC16.lsb_v(), 10.0 / 32768.0);
    assert_eq!(DAC16.code_limits(), (-32768, 32767));
    let d12 = DacSpec {
        bits: 12,
        range_v: 5.0,
    };
    assert_eq!(d12.lsb_v(), 5.0 / 2048.0);
    assert_eq!(d12.code_limits(), (-2048, 2047));
    let d2 = DacSpec {
        bits: 2,
        range_v: 1.0,
    };
    assert_eq!(d2.code_limits(), (-2, 1));
}

/// Out-of-range voltages saturate at the extreme codes: the positive rail is one LSB
/// short of `+range_v`, the negative rail is exactly `-range_v`.
#[test]
fn dac_saturates_at_the_rails() {
    for v in [10.0, 10.0 + 1e-9, 11.0, 1e300] {
        assert_eq!(DAC16.code_for(v), 32767, "v = {v}");
        assert_eq!(DAC16.quantise_v(v), 10.0 - DAC16.lsb_v());
    }
    for v in [-10.0, -10.0 - 1e-9, -11.0, -1e300] {
        assert_eq!(DAC16.code_for(v), -32768, "v = {v}");
        assert_eq!(DAC16.quantise_v(v), -10.0);
    }
}

/// Non-finite input maps to code 0 rather than a rail.
#[test]
fn dac_non_finite_maps_to_zero() {
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(DAC16.code_for(v), 0);
    }
}

/// Invalid specs are reported by `is_valid` and never make a method panic.
#[test]
fn dac_invalid_specs_do_not_panic() {
    for bits in [0u8, 1, 25, 32, 33, 255] {
        let d = DacSpec {
            bits,
            range_v: 10.0,
        };
        assert!(!d.is_valid(), "bits {bits}");
        let _ = (
            d.lsb_v(),
            d.code_limits(),
            d.code_for(3.0),
            d.quantise_v(-3.0),
        );
    }
    for range_v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let d = DacSpec { bits: 16, range_v };
        assert!(!d.is_valid(), "range {range_v}");
        let _ = (d.lsb_v(), d.code_for(3.0), d.quantise_v(-3.0));
    }
    assert!(DAC16.is_valid());
    assert!(
        DacSpec {
            bits: 2,
            range_v: 1.0
        }
        .is_valid()
    );
    assert!(
        DacSpec {
            bits: 24,
            range_v: 1.0
        }
        .is_valid()
    );
}

/// Every code of an 8-bit DAC survives volts -> code -> volts exactly.
#[test]
fn dac_every_code_round_trips() {
    let d = DacSpec {
        bits: 8,
        range_v: 10.0,
    };
    let (lo, hi) = d.code_limits();
    for code in lo..=hi {
        assert_eq!(d.code_for(d.volts_for(code)), code);
    }
}

/// The DAC step is `range_v / 2^(bits-1)` to the last bit, and the code is that of
/// `f64::round` (ties away from zero) for ties, the double just below a tie, and values
/// far past the rails: `code_for` avoids the library call but not its result.
#[test]
fn dac_code_is_f64_round_of_volts_over_the_step() {
    let below_half = 0.5f64.next_down();
    for bits in 2u8..=24 {
        for range_v in [0.1, 1.0, 3.3, 10.0, 12.345_678_9, 100.0] {
            let d = DacSpec { bits, range_v };
            let step = range_v / f64::from(1u32 << (bits - 1));
            assert_eq!(
                d.lsb_v().to_bits(),
                step.to_bits(),
                "bits {bits} range {range_v}"
            );
            let (lo, hi) = d.code_limits();
            let reference = |v: f64| {
                let c = (v / step).round();
                if c <= f64::from(lo) {
                    lo
                } else if c >= f64::from(hi) {
                    hi
                } else {
                    c as i32
                }
            };
            for q in [
                0.0,
                -0.0,
                0.5,
                -0.5,
                1.5,
                -1.5,
                2.5,
                -2.5,
                below_half,
                -below_half,
                1.0 + below_half,
                -(1.0 + below_half),
                7.25,
                -7.75,
                1e9,
                -1e9,
                4.6e18,
                -4.6e18,
                1e300,
                -1e300,
            ] {
                let v = q * step;
                assert_eq!(
                    d.code_for(v),
                    reference(v),
                    "bits {bits} range {range_v} q {q}"
                );
            }
        }
    }
    // An invalid spec's step 0 makes 0 V NaN steps and 1 V infinitely many: code 0 and
    // the rail, as `f64::round` and the saturating casts gave them.
    let zero = DacSpec {
        bits: 16,
        range_v: 0.0,
    };
    assert_eq!(zero.code_for(0.0), 0);
    assert_eq!(zero.code_for(1.0), 32767);
    assert_eq!(zero.code_for(-1.0), -32768);
}

proptest! {
    /// `code_for` gives the code of `f64::round` for any voltage.
    #[test]
    fn dac_code_matches_f64_round(bits in 2u8..=24, v in -1e3f64..1e3) {
        let d = DacSpec { bits, range_v: 10.0 };
        let (lo, hi) = d.code_limits();
        let c = (v / d.lsb_v()).round();
        let expected = if c <= f64::from(lo) { lo } else if c >= f64::from(hi) { hi } else { c as i32 };
        prop_assert_eq!(d.code_for(v), expected);
    }

    /// Inside the rails the quantisation error is at most half an LSB.
    #[test]
    fn dac_error_within_half_lsb(bits in 2u8..=24, range_v in 0.1f64..100.0, frac in -1.0f64..1.0) {
        let d = DacSpec { bits, range_v };
        let v = frac * (range_v - d.lsb_v());
        let err = (d.quantise_v(v) - v).abs();
        prop_assert!(err <= 0.5 * d.lsb_v() * (1.0 + 1e-12), "err {err} lsb {}", d.lsb_v());
    }

    /// Quantisation is monotone (a larger voltage never gives a smaller code), so a
    /// DAC never reverses the sign of a torque step.
    #[test]
    fn dac_is_monotone(bits in 2u8..=24, a in -20.0f64..20.0, b in -20.0f64..20.0) {
        let d = DacSpec { bits, range_v: 10.0 };
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        prop_assert!(d.code_for(lo) <= d.code_for(hi));
    }
}

// ---------------------------------------------------------------------------------
// EncoderUnwrapper and wrap_count

/// `wrap_count` reduces modulo `2^bits`, negatives included.
#[test]
fn wrap_count_is_modulo() {
    assert_eq!(wrap_count(-1, 32), u32::MAX);
    assert_eq!(wrap_count(1 << 32, 32), 0);
    assert_eq!(wrap_count(256, 8), 0);
    assert_eq!(wrap_count(-1, 8), 255);
    assert_eq!(wrap_count(65_537, 16), 1);
    assert_eq!(wrap_count(3, 1), 1);
    assert_eq!(wrap_count(-70_000, 16), (65_536 * 2 - 70_000) as u32);
}

/// A delta of exactly half the range is taken as negative; one less is positive.
#[test]
fn unwrapper_half_range_is_negative() {
    let mut u = EncoderUnwrapper::new(16);
    assert_eq!(u.update(0), 0);
    assert_eq!(u.update(32_767), 32_767);
    let mut u = EncoderUnwrapper::new(16);
    u.update(0);
    assert_eq!(u.update(32_768), -32_768);
}

/// The first value is sign-extended, so a counter just below zero reads negative.
#[test]
fn unwrapper_first_value_sign_extended() {
    assert_eq!(EncoderUnwrapper::new(16).update(65_535), -1);
    assert_eq!(EncoderUnwrapper::new(32).update(u32::MAX), -1);
    assert_eq!(EncoderUnwrapper::new(12).update(2047), 2047);
    assert_eq!(EncoderUnwrapper::new(12).update(2048), -2048);
}

/// Widths are clamped into 1..=32; high bits of a raw value beyond the width are ignored.
#[test]
fn unwrapper_clamps_bits_and_ignores_high_bits() {
    assert_eq!(EncoderUnwrapper::new(0).bits(), 1);
    assert_eq!(EncoderUnwrapper::new(40).bits(), 32);
    let mut u = EncoderUnwrapper::new(8);
    assert_eq!(u.update(0x1_05), 5);
    assert_eq!(u.update(0xF_07), 7);
    assert_eq!(u.count(), 7);
}

/// Forward through many wraps of a 16-bit counter, then back, ends where it started.
#[test]
fn unwrapper_many_wraps_round_trip() {
    let mut u = EncoderUnwrapper::new(16);
    let mut c: i64 = 0;
    u.update(wrap_count(c, 16));
    for _ in 0..1000 {
        c += 30_001;
        assert_eq!(u.update(wrap_count(c, 16)), c);
    }
    for _ in 0..1000 {
        c -= 30_001;
        assert_eq!(u.update(wrap_count(c, 16)), c);
    }
    assert_eq!(u.count(), 0);
}

proptest! {
    /// For any width, start and sequence of moves smaller than half the range, the
    /// unwrapped count tracks the true count exactly (up to the origin set by the
    /// first, sign-extended sample).
    #[test]
    fn unwrapper_tracks_true_count(
        bits in 1u8..=32,
        start in -(1i64 << 40)..(1i64 << 40),
        steps in proptest::collection::vec(-1.0f64..1.0, 1..200),
    ) {
        let half = 1i64 << (bits - 1);
        let mut u = EncoderUnwrapper::new(bits);
        let first = u.update(wrap_count(start, bits));
        prop_assert!((-half..half).contains(&first));
        prop_assert_eq!((first - start).rem_euclid(2 * half), 0);
        let mut c = start;
        for s in steps {
            // |delta| <= half - 1: strictly less than half the range
            let delta = (s * (half - 1) as f64) as i64;
            c += delta;
            prop_assert_eq!(u.update(wrap_count(c, bits)) - first, c - start);
        }
    }
}

#[test]
fn counts_to_motor_rad_is_one_rev_per_counts_per_rev() {
    assert_eq!(counts_to_motor_rad(10_000, 10_000), core::f64::consts::TAU);
    assert_eq!(counts_to_motor_rad(-5_000, 10_000), -core::f64::consts::PI);
    assert_eq!(counts_to_motor_rad(7, 0), 0.0);
}

// ---------------------------------------------------------------------------------
// CardConfig

fn caps() -> Capabilities {
    let mut counts_per_rev = [0; MAX_AXES];
    counts_per_rev[..2].copy_from_slice(&[10_000, 10_000]);
    Capabilities {
        axes: 2,
        counts_per_rev,
        encoder_counter_bits: 16,
        dac: DAC16,
        min_period_ns: 10_000,
        max_period_ns: 10_000_000,
        max_watchdog_ticks: 100,
    }
}

/// `matching` fits; each field pushed out of range is named by `mismatch`.
#[test]
fn card_config_mismatch_names_the_field() {
    let c = caps();
    let ok = CardConfig::matching(&c, 1_000_000, 5);
    assert_eq!(ok.mismatch(&c), None);
    assert_eq!(CardConfig { axes: 1, ..ok }.mismatch(&c), None);
    assert_eq!(CardConfig { axes: 3, ..ok }.mismatch(&c), Some("axes"));
    assert_eq!(CardConfig { axes: 0, ..ok }.mismatch(&c), Some("axes"));
    assert_eq!(
        CardConfig {
            period_ns: 9_999,
            ..ok
        }
        .mismatch(&c),
        Some("period_ns")
    );
    assert_eq!(
        CardConfig {
            period_ns: 10_000_001,
            ..ok
        }
        .mismatch(&c),
        Some("period_ns")
    );
    let mut cpr = ok;
    cpr.counts_per_rev[1] = 4096;
    assert_eq!(cpr.mismatch(&c), Some("counts_per_rev"));
    // a mismatch on an unused axis does not matter
    cpr.axes = 1;
    assert_eq!(cpr.mismatch(&c), None);
    let mut dac = ok;
    dac.dac.bits = 12;
    assert_eq!(dac.mismatch(&c), Some("dac"));
    assert_eq!(
        CardConfig {
            watchdog_ticks: 0,
            ..ok
        }
        .mismatch(&c),
        Some("watchdog_ticks")
    );
    assert_eq!(
        CardConfig {
            watchdog_ticks: 101,
            ..ok
        }
        .mismatch(&c),
        Some("watchdog_ticks")
    );
}

// ---------------------------------------------------------------------------------
// Lifecycle

/// The documented model, written out independently of `Lifecycle::transition`: every
/// allowed (operation, from, to). Everything not listed is refused.
const MODEL: [(Operation, CardState, CardState); 19] = {
    use CardState::*;
    use Operation as Op;
    [
        (Op::Configure, Unconfigured, Configured),
        (Op::Configure, Configured, Configured),
        (Op::Enable, Configured, Enabled),
        (Op::Start, Enabled, Running),
        (Op::WaitTick, Running, Running),
        (Op::Read, Configured, Configured),
        (Op::Read, Enabled, Enabled),
        (Op::Read, Running, Running),
        (Op::Read, Faulted, Faulted),
        (Op::Write, Enabled, Enabled),
        (Op::Write, Running, Running),
        (Op::Disable, Enabled, Configured),
        (Op::Disable, Running, Configured),
        (Op::SafeState, Unconfigured, Unconfigured),
        (Op::SafeState, Configured, Configured),
        (Op::SafeState, Enabled, Configured),
        (Op::SafeState, Running, Configured),
        (Op::SafeState, Faulted, Faulted),
        (Op::ResetFault, Faulted, Configured),
    ]
};

const STATES: [CardState; 5] = [
    CardState::Unconfigured,
    CardState::Configured,
    CardState::Enabled,
    CardState::Running,
    CardState::Faulted,
];

/// A lifecycle brought to `state` along the documented path.
fn lifecycle_in(state: CardState) -> Lifecycle {
    let mut life = Lifecycle::new();
    let path: &[Operation] = match state {
        CardState::Unconfigured => &[],
        CardState::Configured => &[Operation::Configure],
        CardState::Enabled => &[Operation::Configure, Operation::Enable],
        CardState::Running | CardState::Faulted => {
            &[Operation::Configure, Operation::Enable, Operation::Start]
        }
    };
    for op in path {
        life.commit(*op).unwrap();
    }
    if state == CardState::Faulted {
        assert!(life.latch_fault());
    }
    assert_eq!(life.state(), state);
    life
}

/// For every state and every operation, `check` and `commit` agree with the documented
/// model: an allowed call leads to the listed state; any other call is refused with the
/// operation and state it was refused in, `NotEnabled` for `write` and `InvalidState`
/// otherwise, and changes nothing.
#[test]
fn lifecycle_follows_the_documented_model_exhaustively() {
    for from in STATES {
        for op in Operation::ALL {
            let expected = MODEL
                .iter()
                .find(|(o, f, _)| *o == op && *f == from)
                .map(|(_, _, to)| *to);
            let mut life = lifecycle_in(from);
            match expected {
                Some(to) => {
                    assert_eq!(life.check(op), Ok(to), "{op} from {from:?}");
                    assert_eq!(life.state(), from, "check({op}) changed the state");
                    assert_eq!(life.commit(op), Ok(to), "{op} from {from:?}");
                    assert_eq!(life.state(), to);
                }
                None => {
                    let refusal = life.check(op).expect_err("refused");
                    assert_eq!(life.commit(op), Err(refusal));
                    assert_eq!(life.state(), from, "refused {op} changed the state");
                    assert_eq!(refusal.operation(), op);
                    assert_eq!(refusal.state(), from);
                    let (kind, refusal_kind) = if op == Operation::Write {
                        (ErrorKind::NotEnabled, RefusalKind::NotEnabled)
                    } else {
                        (ErrorKind::InvalidState, RefusalKind::InvalidState)
                    };
                    assert_eq!(refusal.kind(), kind);
                    assert_eq!(refusal.refusal_kind(), refusal_kind);
                    assert_eq!(
                        refusal.fault_latched(),
                        op == Operation::WaitTick && from == CardState::Faulted
                    );
                    let text = refusal.to_string();
                    assert!(text.contains(op.as_str()), "{text}");
                }
            }
        }
    }
}

/// `safe_state` is never refused and lands where the model says; a latched fault
/// survives it.
#[test]
fn lifecycle_safe_state_is_total() {
    for from in STATES {
        let mut life = lifecycle_in(from);
        let to = life.safe_state();
        let expected = match from {
            CardState::Enabled | CardState::Running => CardState::Configured,
            s => s,
        };
        assert_eq!((to, life.state()), (expected, expected), "from {from:?}");
        assert_eq!(
            life.safe_state(),
            expected,
            "second safe_state from {from:?}"
        );
    }
}

/// A fault latches from Enabled and Running (and keeps a Faulted card Faulted); from
/// Unconfigured or Configured nothing is latched.
#[test]
fn lifecycle_latches_faults_only_with_outputs_on() {
    for from in STATES {
        let mut life = lifecycle_in(from);
        let latched = life.latch_fault();
        let on = matches!(
            from,
            CardState::Enabled | CardState::Running | CardState::Faulted
        );
        assert_eq!(latched, on, "from {from:?}");
        let expected = if on { CardState::Faulted } else { from };
        assert_eq!(life.state(), expected, "from {from:?}");
    }
}

/// `commit` re-checks: a fault latched between `check` and `commit` is not overwritten
/// by the transition that was checked.
#[test]
fn lifecycle_commit_does_not_overwrite_a_fault_latched_meanwhile() {
    let mut life = lifecycle_in(CardState::Running);
    assert_eq!(life.check(Operation::Disable), Ok(CardState::Configured));
    assert!(life.latch_fault());
    let refusal = life.commit(Operation::Disable).unwrap_err();
    assert_eq!(refusal.state(), CardState::Faulted);
    assert_eq!(life.state(), CardState::Faulted);
}

/// The guard is plain data, as cheap as the state it holds.
#[test]
fn lifecycle_and_refusal_are_small_copy_values() {
    fn copy<T: Copy>() {}
    copy::<Lifecycle>();
    copy::<Refusal>();
    assert_eq!(core::mem::size_of::<Lifecycle>(), 1);
    assert!(core::mem::size_of::<Refusal>() <= 2);
    assert_eq!(Lifecycle::default().state(), CardState::Unconfigured);
}

// ---------------------------------------------------------------------------------
// The conformance kit against an in-memory card, correct and broken.

/// Deliberate contract violations for [`MockCard`].
#[derive(Debug, Clone, Copy, Default)]
struct Bugs {
    write_accepted_when_configured: bool,
    watchdog_one_tick_late: bool,
    counter_modulus: Option<u64>,
    safe_state_clears_fault: bool,
    configure_ignores_dac: bool,
    enable_twice_ok: bool,
    nan_accepted: bool,
    seq_skips: bool,
    /// `Drop` does not call `safe_state`: a card dropped while running keeps its
    /// amplifiers on and its last command latched.
    drop_leaves_outputs_on: bool,
    /// A timeout latches a fault (the card goes Faulted).
    timeout_latches_fault: bool,
    /// A timeout counts a tick it never returned (`seq` jumps, `missed_ticks` 0).
    timeout_consumes_a_tick: bool,
    /// A communication failure is reported with kind `Other`.
    communication_reported_as_other: bool,
    /// After a communication failure, the next `safe_state` returns the stale error
    /// and does nothing.
    link_error_breaks_safe_state: bool,
    /// After a communication failure, `safe_state` returns Ok and changes the state
    /// but leaves the outputs as they were.
    link_error_skips_safe_steps: bool,
}

#[derive(Debug)]
struct MockError(ErrorKind);

impl core::fmt::Display for MockError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "mock card: {}", self.0)
    }
}
impl core::error::Error for MockError {}
impl Error for MockError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}
impl From<Refusal> for MockError {
    fn from(refusal: Refusal) -> Self {
        MockError(refusal.kind())
    }
}

/// The outputs of the device behind a [`MockCard`]: they outlive the card (handle), so a
/// test can look at them after a drop.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outputs {
    volts: [f64; MAX_AXES],
    amps_on: bool,
}

impl Outputs {
    const OFF: Outputs = Outputs {
        volts: [0.0; MAX_AXES],
        amps_on: false,
    };
    /// Zero outputs and amplifiers off: what the device must show after a safe stop.
    fn are_safe(&self) -> bool {
        !self.amps_on && self.volts.iter().all(|v| *v == 0.0)
    }
}

/// A card with no plant: the DAC voltage accelerates a counter (1 count/tick^2 per
/// volt). Follows the contract unless `bugs` says otherwise; its state guards are the
/// shared [`Lifecycle`], bypassed only where a bug needs it.
struct MockCard {
    bugs: Bugs,
    cfg: Option<CardConfig>,
    life: Lifecycle,
    latched: Option<ErrorKind>,
    written: bool,
    silent: u32,
    seq: u64,
    /// The device's outputs (shared with whoever watches them).
    device: Rc<Cell<Outputs>>,
    pos: [f64; MAX_AXES],
    vel: [f64; MAX_AXES],
    tick: TickInfo,
    /// How many times `safe_state` was called.
    safe_calls: u32,
    /// `safe_state` does its work but reports a failure (a step that failed).
    fail_safe_state: bool,
    /// A host that is late once per run (not a bug of the card).
    host_stall: Option<Stall>,
    /// What the next `wait_tick` returns instead of a tick (set by [`MockHooks`]).
    armed: Option<ErrorKind>,
    /// A communication failure happened (what the link bugs remember).
    link_error: bool,
}

/// The `wait_tick` that would return tick `at_seq` returns `missed` periods late, while
/// `budget` (shared by the cards of a run) lasts.
#[derive(Debug, Clone)]
struct Stall {
    at_seq: u64,
    missed: u64,
    budget: Rc<Cell<u32>>,
}

impl MockCard {
    fn new(bugs: Bugs) -> Self {
        MockCard {
            bugs,
            cfg: None,
            life: Lifecycle::new(),
            latched: None,
            written: false,
            silent: 0,
            seq: 0,
            device: Rc::new(Cell::new(Outputs::OFF)),
            pos: [0.0; MAX_AXES],
            vel: [0.0; MAX_AXES],
            tick: TickInfo::default(),
            safe_calls: 0,
            fail_safe_state: false,
            host_stall: None,
            armed: None,
            link_error: false,
        }
    }
    fn err<T>(kind: ErrorKind) -> Result<T, MockError> {
        Err(MockError(kind))
    }
    fn outputs_off(&mut self) {
        self.device.set(Outputs::OFF);
    }
    fn outputs_are_off(&self) -> bool {
        self.device.get().are_safe()
    }
    /// Brought up and ticking, with a non-zero command latched.
    fn running(bugs: Bugs) -> Self {
        let mut card = MockCard::new(bugs);
        let cfg = mock_cfg();
        card.configure(&cfg).unwrap();
        card.enable().unwrap();
        card.start().unwrap();
        let mut cmd = Command::zero(cfg.axes);
        cmd.dac_v[0] = 0.5;
        for _ in 0..3 {
            card.write(&cmd).unwrap();
            card.wait_tick().unwrap();
        }
        assert!(!card.outputs_are_off());
        card
    }
}

impl Drop for MockCard {
    /// A real driver's `Drop`: outputs to their safe state (unless the bug says not).
    fn drop(&mut self) {
        if !self.bugs.drop_leaves_outputs_on {
            let _ = self.safe_state();
        }
    }
}

impl MotionCard for MockCard {
    type Error = MockError;

    fn capabilities(&self) -> Capabilities {
        caps()
    }

    fn state(&self) -> CardState {
        self.life.state()
    }

    fn configure(&mut self, config: &CardConfig) -> Result<(), MockError> {
        self.life.check(Operation::Configure)?;
        let mut checked = *config;
        if self.bugs.configure_ignores_dac {
            checked.dac = caps().dac;
        }
        if checked.mismatch(&caps()).is_some() {
            return Self::err(ErrorKind::Config);
        }
        self.cfg = Some(*config);
        self.life.commit(Operation::Configure)?;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), MockError> {
        // The bug: a second enable is accepted (and leaves the card Enabled).
        let again = self.bugs.enable_twice_ok && self.state() == CardState::Enabled;
        if !again {
            self.life.check(Operation::Enable)?;
        }
        self.device.set(Outputs {
            amps_on: true,
            ..Outputs::OFF
        });
        self.written = false;
        if !again {
            self.life.commit(Operation::Enable)?;
        }
        Ok(())
    }

    fn start(&mut self) -> Result<(), MockError> {
        self.life.check(Operation::Start)?;
        self.seq = 0;
        self.silent = 0;
        self.tick = TickInfo::default();
        self.life.commit(Operation::Start)?;
        Ok(())
    }

    fn wait_tick(&mut self) -> Result<TickInfo, MockError> {
        if let Err(refusal) = self.life.check(Operation::WaitTick) {
            if refusal.fault_latched()
                && let Some(k) = self.latched
            {
                return Self::err(k);
            }
            return Err(refusal.into());
        }
        match self.armed.take() {
            Some(ErrorKind::Timeout) => {
                if self.bugs.timeout_latches_fault {
                    self.outputs_off();
                    self.latched = Some(ErrorKind::Timeout);
                    self.life.latch_fault();
                }
                if self.bugs.timeout_consumes_a_tick {
                    self.seq += 1;
                }
                return Self::err(ErrorKind::Timeout);
            }
            Some(ErrorKind::Communication) => {
                self.link_error = true;
                return Self::err(if self.bugs.communication_reported_as_other {
                    ErrorKind::Other
                } else {
                    ErrorKind::Communication
                });
            }
            _ => {}
        }
        let cfg = self
            .cfg
            .unwrap_or_else(|| CardConfig::matching(&caps(), 1_000_000, 5));
        if self.written {
            self.silent = 0;
        } else {
            self.silent += 1;
        }
        self.written = false;
        // A late host: this call returns `missed` periods late; they count as silent.
        let missed = match &self.host_stall {
            Some(stall) if self.seq + 1 == stall.at_seq && stall.budget.get() > 0 => {
                stall.budget.set(stall.budget.get() - 1);
                stall.missed
            }
            _ => 0,
        };
        self.silent += missed as u32;
        let limit = cfg.watchdog_ticks + u32::from(self.bugs.watchdog_one_tick_late);
        let step = if self.bugs.seq_skips && self.seq == 3 {
            2
        } else {
            1
        };
        self.seq += step + missed;
        if self.silent >= limit {
            self.outputs_off();
            self.latched = Some(ErrorKind::Watchdog);
            self.life.latch_fault();
        }
        let volts = self.device.get().volts;
        for _ in 0..=missed {
            let axes = self.vel.iter_mut().zip(&mut self.pos).zip(&volts);
            for ((vel, pos), v) in axes.take(cfg.axes) {
                *vel += v;
                *pos += *vel;
            }
        }
        self.tick = TickInfo {
            seq: self.seq,
            timestamp_ns: self.seq * cfg.period_ns,
            nominal_period_ns: cfg.period_ns,
            measured_period_ns: (1 + missed) * cfg.period_ns,
            missed_ticks: missed,
        };
        match self.latched {
            Some(k) => Self::err(k),
            None => Ok(self.tick),
        }
    }

    fn read(&mut self, feedback: &mut Feedback) -> Result<(), MockError> {
        self.life.check(Operation::Read)?;
        let Some(cfg) = self.cfg else {
            return Self::err(ErrorKind::InvalidState);
        };
        feedback.axes = cfg.axes;
        for a in 0..cfg.axes {
            let count = self.pos[a].floor() as i64;
            feedback.raw_counts[a] = match self.bugs.counter_modulus {
                Some(m) => count.rem_euclid(m as i64) as u32,
                None => wrap_count(count, caps().encoder_counter_bits),
            };
        }
        feedback.tick = self.tick;
        Ok(())
    }

    fn write(&mut self, command: &Command) -> Result<(), MockError> {
        if let Err(refusal) = self.life.check(Operation::Write) {
            // The bug: a write in Configured is accepted.
            let bug = self.bugs.write_accepted_when_configured
                && refusal.state() == CardState::Configured;
            if !bug {
                return Err(refusal.into());
            }
        }
        let axes = self.cfg.map_or(0, |c| c.axes);
        if command.axes != axes {
            return Self::err(ErrorKind::InvalidCommand);
        }
        if !self.bugs.nan_accepted && command.dac_v[..axes].iter().any(|v| !v.is_finite()) {
            return Self::err(ErrorKind::InvalidCommand);
        }
        let mut outputs = self.device.get();
        outputs.volts[..axes].copy_from_slice(&command.dac_v[..axes]);
        self.device.set(outputs);
        self.written = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), MockError> {
        self.life.check(Operation::Disable)?;
        self.outputs_off();
        self.life.commit(Operation::Disable)?;
        Ok(())
    }

    fn safe_state(&mut self) -> Result<(), MockError> {
        self.safe_calls += 1;
        if core::mem::take(&mut self.link_error) {
            if self.bugs.link_error_breaks_safe_state {
                return Self::err(ErrorKind::Communication);
            }
            if self.bugs.link_error_skips_safe_steps {
                self.life.safe_state();
                return Ok(());
            }
        }
        self.outputs_off();
        if self.life.safe_state() == CardState::Faulted && self.bugs.safe_state_clears_fault {
            // The bug: safe_state also does what only reset_fault may.
            self.latched = None;
            self.life.commit(Operation::ResetFault)?;
        }
        if self.fail_safe_state {
            return Self::err(ErrorKind::Communication);
        }
        Ok(())
    }

    fn reset_fault(&mut self) -> Result<(), MockError> {
        self.life.check(Operation::ResetFault)?;
        self.latched = None;
        self.life.commit(Operation::ResetFault)?;
        Ok(())
    }
}

fn mock_cfg() -> CardConfig {
    CardConfig::matching(&caps(), 1_000_000, 5)
}

/// Accelerates axis 0 through several 16-bit wraps at under 600 counts per tick.
fn motion() -> ConstantVoltage {
    let mut dac_v = [0.0; MAX_AXES];
    dac_v[0] = 1.0;
    dac_v[1] = -0.5;
    ConstantVoltage {
        dac_v,
        ticks: 600,
        max_counts_per_tick: 601,
    }
}

/// The checks that are skipped without a motion provider or fault hooks.
const NEED_MOTION_OR_HOOKS: [CheckId; 4] = [
    CheckId::CounterWrap,
    CheckId::TimeoutRetryable,
    CheckId::CommunicationError,
    CheckId::DropSafeState,
];

/// The bench side for [`MockCard`]: arms the next `wait_tick` with a timeout or a link
/// error, and watches the device's outputs.
#[derive(Default)]
struct MockHooks {
    device: Option<Rc<Cell<Outputs>>>,
}

impl FaultHooks<MockCard> for MockHooks {
    fn provoke_timeout(&mut self, card: &mut MockCard) -> bool {
        card.armed = Some(ErrorKind::Timeout);
        true
    }
    fn provoke_communication_error(&mut self, card: &mut MockCard) -> bool {
        card.armed = Some(ErrorKind::Communication);
        true
    }
    fn watch_outputs(&mut self, card: &mut MockCard) -> bool {
        self.device = Some(card.device.clone());
        true
    }
    fn outputs_safe(&mut self) -> Option<bool> {
        self.device.as_ref().map(|d| d.get().are_safe())
    }
}

/// Every check with motion and hooks, on cards with `bugs`.
fn full_run(bugs: Bugs) -> conformance::ConformanceReport {
    let mut motion = motion();
    let mut hooks = MockHooks::default();
    conformance::run_all_with(
        || MockCard::new(bugs),
        &mock_cfg(),
        RunOptions::new().motion(&mut motion).hooks(&mut hooks),
    )
}

/// A card that follows the contract passes every check when the bench gives motion and
/// hooks: nothing is skipped.
#[test]
fn kit_passes_a_conforming_card() {
    let report = full_run(Bugs::default());
    assert_eq!(report.results.len(), conformance::CHECK_COUNT);
    for r in &report.results {
        assert_eq!(r.outcome, Outcome::Passed, "{report}");
    }
}

/// Hooks that decline everything (the trait's defaults) skip the three checks that
/// need them, each with a reason, and fail nothing.
#[test]
fn kit_skips_hook_checks_when_the_hooks_decline() {
    struct Declines;
    impl FaultHooks<MockCard> for Declines {}
    let report = conformance::run_all_with(
        || MockCard::new(Bugs::default()),
        &mock_cfg(),
        RunOptions::new().hooks(&mut Declines),
    );
    assert!(report.all_passed(), "{report}");
    for id in &NEED_MOTION_OR_HOOKS[1..] {
        match report.outcome(*id) {
            Some(Outcome::Skipped(why)) => assert!(why.contains("FaultHooks cannot"), "{why}"),
            other => panic!("{id:?}: {other:?}"),
        }
    }
}

/// Hooks that claim the outputs are safe while the card runs with a command latched do
/// not observe anything: the drop check says so rather than passing.
#[test]
fn kit_fails_the_drop_check_with_a_blind_probe() {
    struct Blind;
    impl FaultHooks<MockCard> for Blind {
        fn watch_outputs(&mut self, _card: &mut MockCard) -> bool {
            true
        }
        fn outputs_safe(&mut self) -> Option<bool> {
            Some(true)
        }
    }
    let outcome = conformance::check_drop_safe_state(
        MockCard::new(Bugs::default()),
        &mock_cfg(),
        Some(&mut Blind),
    );
    assert!(
        matches!(&outcome, Outcome::Failed(why) if why.contains("do not observe")),
        "{outcome:?}"
    );
}

/// Without a motion provider or hooks, those checks are skipped, not passed.
#[test]
fn kit_skips_wrap_without_motion() {
    let report = conformance::run_all(|| MockCard::new(Bugs::default()), &mock_cfg());
    assert!(report.all_passed(), "{report}");
    for id in NEED_MOTION_OR_HOOKS {
        assert!(
            matches!(report.outcome(id), Some(Outcome::Skipped(_))),
            "{id:?}\n{report}"
        );
    }
}

/// The report has one result per check, each id and each name once, and the by-name
/// lookup agrees with the typed one.
#[test]
fn kit_reports_each_check_once_by_id_and_name() {
    let report = conformance::run_all(|| MockCard::new(Bugs::default()), &mock_cfg());
    assert_eq!(report.results.len(), conformance::CHECK_COUNT);
    for (i, a) in report.results.iter().enumerate() {
        for b in &report.results[i + 1..] {
            assert_ne!(a.id, b.id);
            assert_ne!(a.name, b.name);
        }
        assert_eq!(report.outcome_named(a.name), report.outcome(a.id));
        assert!(!a.name.is_empty() && a.name.bytes().all(|c| c.is_ascii_lowercase() || c == b'_'));
    }
    assert_eq!(report.outcome_named("no_such_check"), None);
}

/// A motion too short to wrap the counter fails the wrap check (it is not silently
/// passed).
#[test]
fn kit_fails_wrap_that_was_not_exercised() {
    let mut m = motion();
    m.ticks = 50;
    let report =
        conformance::run_all_with_motion(|| MockCard::new(Bugs::default()), &mock_cfg(), &mut m);
    assert!(
        report.outcome(CheckId::CounterWrap).unwrap().is_failed(),
        "{report}"
    );
}

/// Each broken card fails the check aimed at its bug (run with motion and hooks, so
/// that no check is skipped).
#[test]
fn kit_catches_each_bug() {
    let cases: [(CheckId, Bugs); 14] = [
        (
            CheckId::WriteRefusedWhenNotEnabled,
            Bugs {
                write_accepted_when_configured: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::Watchdog,
            Bugs {
                watchdog_one_tick_late: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::CounterWrap,
            Bugs {
                counter_modulus: Some(60_000),
                ..Bugs::default()
            },
        ),
        (
            CheckId::SafeStateIdempotent,
            Bugs {
                safe_state_clears_fault: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::ConfigureRejectsMismatch,
            Bugs {
                configure_ignores_dac: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::LifecycleOrder,
            Bugs {
                enable_twice_ok: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::InvalidCommandRefused,
            Bugs {
                nan_accepted: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::TickSequence,
            Bugs {
                seq_skips: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::TimeoutRetryable,
            Bugs {
                timeout_latches_fault: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::TimeoutRetryable,
            Bugs {
                timeout_consumes_a_tick: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::CommunicationError,
            Bugs {
                communication_reported_as_other: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::CommunicationError,
            Bugs {
                link_error_breaks_safe_state: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::CommunicationError,
            Bugs {
                link_error_skips_safe_steps: true,
                ..Bugs::default()
            },
        ),
        (
            CheckId::DropSafeState,
            Bugs {
                drop_leaves_outputs_on: true,
                ..Bugs::default()
            },
        ),
    ];
    for (check, bugs) in cases {
        let report = full_run(bugs);
        let outcome = report.outcome(check).unwrap();
        assert!(
            outcome.is_failed(),
            "{bugs:?} should fail {check:?}:\n{report}"
        );
    }
}

// ---------------------------------------------------------------------------------
// SafeStop

/// A panic that unwinds through a scope holding the guard leaves the card safe: state
/// Configured, outputs zero, amplifiers off, `safe_state` called exactly once.
#[test]
fn safe_stop_safes_the_card_when_a_panic_unwinds() {
    let mut card = MockCard::running(Bugs::default());
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut guard = SafeStop::new(&mut card);
        guard.write(&Command::zero(2)).unwrap();
        guard.wait_tick().unwrap();
        panic!("a bug in the controller");
    }));
    assert!(unwound.is_err());
    assert_eq!(card.state(), CardState::Configured);
    assert!(card.outputs_are_off());
    assert_eq!(card.safe_calls, 1);
}

/// The same card without the guard stays Running with its outputs on after the panic:
/// the test above observes the guard, not something the card does by itself.
#[test]
fn without_safe_stop_a_panic_leaves_the_card_running() {
    let mut card = MockCard::running(Bugs::default());
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        card.wait_tick().unwrap();
        panic!("a bug in the controller");
    }));
    assert!(unwound.is_err());
    assert_eq!(card.state(), CardState::Running);
    assert!(!card.outputs_are_off());
    assert_eq!(card.safe_calls, 0);
}

/// An early return through `?` leaves the card safe, and the caller gets the error.
#[test]
fn safe_stop_safes_the_card_on_an_early_return() {
    fn servo(card: &mut MockCard) -> Result<u64, MockError> {
        let mut card = SafeStop::new(card);
        let tick = card.wait_tick()?;
        let mut nan = Command::zero(2);
        nan.dac_v[1] = f64::NAN;
        card.write(&nan)?; // refused: leaves through `?`
        card.finish()?;
        Ok(tick.seq)
    }
    let mut card = MockCard::running(Bugs::default());
    let err = servo(&mut card).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidCommand);
    assert_eq!(card.state(), CardState::Configured);
    assert!(card.outputs_are_off());
    assert_eq!(card.safe_calls, 1);
}

/// `finish` runs the final `safe_state` once (the guard's `Drop` does not repeat it)
/// and returns its result, a failure included.
#[test]
fn safe_stop_finish_reports_the_final_safe_state_once() {
    let mut card = MockCard::running(Bugs::default());
    assert!(SafeStop::new(&mut card).finish().is_ok());
    assert_eq!(card.state(), CardState::Configured);
    assert_eq!(card.safe_calls, 1);

    let mut card = MockCard::running(Bugs::default());
    card.fail_safe_state = true;
    let err = SafeStop::new(&mut card).finish().unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Communication);
    assert!(card.outputs_are_off());
    assert_eq!(card.safe_calls, 1);
}

/// An owned card: the guard safes it before the card itself is dropped, even when the
/// card's own `Drop` would not (and without the guard, that card is dropped unsafe).
#[test]
fn safe_stop_owning_the_card_safes_it_before_it_drops() {
    let bugs = Bugs {
        drop_leaves_outputs_on: true,
        ..Bugs::default()
    };
    let card = MockCard::running(bugs);
    let device = card.device.clone();
    let mut guard = SafeStop::new(card);
    guard.wait_tick().unwrap();
    assert_eq!(guard.state(), CardState::Running);
    drop(guard);
    assert!(device.get().are_safe());

    let card = MockCard::running(bugs);
    let device = card.device.clone();
    drop(card);
    assert!(!device.get().are_safe());
}

// ---------------------------------------------------------------------------------
// Inconclusive results

/// Cards that each miss `missed` ticks at seq 4 of every run, `budget` times in all.
fn stalling(missed: u64, budget: u32) -> (impl FnMut() -> MockCard, Rc<Cell<usize>>) {
    let budget = Rc::new(Cell::new(budget));
    let made = Rc::new(Cell::new(0usize));
    let make = {
        let budget = budget.clone();
        let made = made.clone();
        move || {
            made.set(made.get() + 1);
            let mut card = MockCard::new(Bugs::default());
            card.host_stall = Some(Stall {
                at_seq: 4,
                missed,
                budget: budget.clone(),
            });
            card
        }
    };
    (make, made)
}

/// A host that is late every time makes the checks that count ticks exactly
/// inconclusive: each is tried `INCONCLUSIVE_ATTEMPTS` times and reported as skipped
/// with the reason, never failed; the checks that tolerate missed ticks still pass.
#[test]
fn kit_skips_checks_made_inconclusive_by_missed_ticks() {
    let (make, made) = stalling(2, u32::MAX);
    let report = conformance::run_all(make, &mock_cfg());
    assert!(report.all_passed(), "{report}");
    for id in [CheckId::Watchdog, CheckId::WriteRefusedWhenNotEnabled] {
        match report.outcome(id) {
            Some(Outcome::Skipped(why)) => {
                assert!(why.contains("inconclusive in 3 attempts"), "{why}")
            }
            other => panic!("{id:?}: {other:?}\n{report}"),
        }
    }
    assert_eq!(
        report.outcome(CheckId::TickSequence),
        Some(&Outcome::Passed)
    );
    assert_eq!(
        made.get(),
        conformance::CHECK_COUNT + 2 * (conformance::INCONCLUSIVE_ATTEMPTS as usize - 1)
    );

    // Late by more than the watchdog: a loop that writes every tick trips, after the
    // card reported the missed ticks; still inconclusive, not a failure.
    let (make, _) = stalling(7, u32::MAX);
    let report = conformance::run_all(make, &mock_cfg());
    assert!(report.all_passed(), "{report}");
    assert!(
        matches!(report.outcome(CheckId::TickSequence), Some(Outcome::Skipped(why)) if why.contains("watchdog tripped")),
        "{report}"
    );
}

/// A host that is late once: the check that hit it is retried on a fresh card and
/// passes; nothing is skipped but the checks that need motion or hooks (none given).
#[test]
fn kit_retries_an_inconclusive_check_on_a_fresh_card() {
    let (make, made) = stalling(2, 1);
    let report = conformance::run_all(make, &mock_cfg());
    let skipped: Vec<_> = report
        .results
        .iter()
        .filter(|r| !matches!(r.outcome, Outcome::Passed))
        .map(|r| r.id)
        .collect();
    assert_eq!(skipped, NEED_MOTION_OR_HOOKS, "{report}");
    assert_eq!(made.get(), conformance::CHECK_COUNT + 1);
}

/// Called directly, a check cannot retry: an inconclusive attempt is reported as
/// skipped with the reason.
#[test]
fn single_check_reports_inconclusive_as_skipped() {
    let (mut make, _) = stalling(2, 1);
    match conformance::check_watchdog(&mut make(), &mock_cfg()) {
        Outcome::Skipped(why) => assert!(why.starts_with("inconclusive: "), "{why}"),
        other => panic!("{other:?}"),
    }
}

/// Missed ticks do not hide a real bug: with a watchdog that trips one tick late, the
/// check that met the late host (`write_refused_when_not_enabled`, the first to reach
/// seq 4) is retried on a fresh card and then fails, as does `watchdog`.
#[test]
fn kit_still_fails_a_real_bug_after_an_inconclusive_attempt() {
    let budget = Rc::new(Cell::new(1));
    let made = Cell::new(0usize);
    let make = || {
        made.set(made.get() + 1);
        let mut card = MockCard::new(Bugs {
            watchdog_one_tick_late: true,
            ..Bugs::default()
        });
        card.host_stall = Some(Stall {
            at_seq: 4,
            missed: 2,
            budget: budget.clone(),
        });
        card
    };
    let report = conformance::run_all(make, &mock_cfg());
    assert_eq!(budget.get(), 0, "the late tick happened");
    assert_eq!(made.get(), conformance::CHECK_COUNT + 1, "one retry");
    for id in [CheckId::WriteRefusedWhenNotEnabled, CheckId::Watchdog] {
        assert!(report.outcome(id).unwrap().is_failed(), "{id:?}\n{report}");
    }
}
