//! # servolab-hal
//!
//! The hardware abstraction between a servo controller and a motion card: the
//! [`MotionCard`] trait, the plain data it carries ([`Capabilities`], [`CardConfig`],
//! [`Feedback`], [`Command`], [`TickInfo`]), an error kind generic code can match on
//! ([`ErrorKind`], embedded-hal style), and helpers every backend and user needs
//! ([`EncoderUnwrapper`] for wrapping counters, [`DacSpec`] for DAC quantisation).
//!
//! The trait is shaped for a PCI card with counter, DAC and timer registers (the paper's
//! rig used an EPCIO-6000) as much as for a network-attached card: everything crosses
//! it as fixed-size plain data, nothing allocates, and no method assumes a simulator.
//!
//! ## For users (controller / runner authors)
//! ```text
//! card.configure(&cfg)?;   // checked against card.capabilities()
//! card.enable()?;          // amplifiers on, outputs held at zero
//! card.start()?;           // servo timer running
//! loop {
//!     let tick = card.wait_tick()?;  // blocks until the next servo period
//!     card.read(&mut fb)?;           // raw encoder counters, amplifier-fault inputs
//!     // ... controller ...
//!     card.write(&cmd)?;             // latched, applied from the next tick
//! }
//! card.safe_state()?;      // always, on every exit path
//! ```
//! [`SafeStop`] makes the last line automatic: it holds the card, derefs to it, and
//! calls `safe_state` when it goes out of scope, on an early `?` return or a panic as
//! much as on the normal path ([`SafeStop::finish`] reports the final result).
//!
//! Errors report a [`ErrorKind`] through [`Error::kind`]; match on it to decide whether to
//! stop (`Watchdog`, `AmplifierFault`, `EncoderFault`) or retry (`Timeout`).
//!
//! ## For driver authors
//! See `docs/drivers.md` in the repository: what each method must guarantee, the timing
//! contract of [`MotionCard::wait_tick`], error mapping, and how to run the
//! [`conformance`] kit against real hardware. [`Lifecycle`] is the state machine of the
//! documented model: keep one in the backend and ask it whether each call is allowed,
//! rather than writing the state guards again.

#![deny(missing_docs)]

pub mod conformance;
mod lifecycle;
mod safe_stop;

pub use lifecycle::{Lifecycle, Operation, Refusal, RefusalKind};
pub use safe_stop::SafeStop;

/// The most axes one card may expose through this trait.
pub const MAX_AXES: usize = 8;

/// What went wrong, in terms generic code can act on. Backends keep their own rich
/// error type and map it onto one of these kinds.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The card did not answer in time (a missed interrupt, a lost network frame).
    Timeout,
    /// The link to the card failed (bus error, broken connection, bad checksum).
    Communication,
    /// An encoder channel reported a fault (broken line, counter error).
    EncoderFault,
    /// An amplifier reported a fault through its fault input.
    AmplifierFault,
    /// The card's watchdog expired: no command was written within the configured ticks.
    Watchdog,
    /// A command was written while the outputs were not enabled.
    NotEnabled,
    /// The call is not allowed in the card's current lifecycle state.
    InvalidState,
    /// The configuration does not fit the card's capabilities.
    Config,
    /// A command value was not acceptable (non-finite, wrong axis count).
    InvalidCommand,
    /// Anything else the backend cannot classify.
    Other,
}

impl ErrorKind {
    /// A stable lower-case name, as used in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Timeout => "timeout",
            ErrorKind::Communication => "communication",
            ErrorKind::EncoderFault => "encoder_fault",
            ErrorKind::AmplifierFault => "amplifier_fault",
            ErrorKind::Watchdog => "watchdog",
            ErrorKind::NotEnabled => "not_enabled",
            ErrorKind::InvalidState => "invalid_state",
            ErrorKind::Config => "config",
            ErrorKind::InvalidCommand => "invalid_command",
            ErrorKind::Other => "other",
        }
    }
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A backend error: any error type that can say which [`ErrorKind`] it is.
pub trait Error: core::error::Error {
    /// The kind of this error, for generic handling.
    fn kind(&self) -> ErrorKind;
}

/// Lifecycle state of a card.
///
/// ```text
/// Unconfigured --configure--> Configured --enable--> Enabled --start--> Running
///                             Configured --configure--> Configured (reconfigure)
///                             Configured <--disable-- Enabled | Running
///                             Configured <--reset_fault-- Faulted
///   a fault while Enabled or Running (watchdog, amplifier, encoder) --> Faulted
///   safe_state: Enabled | Running -> Configured; Unconfigured, Configured, Faulted unchanged
/// ```
/// Every transition method accepts exactly the source states drawn above; from any
/// other state it returns [`ErrorKind::InvalidState`] and changes nothing.
/// [`MotionCard::safe_state`] is the one call accepted everywhere. [`Lifecycle`]
/// implements exactly this model for backends to reuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CardState {
    /// Opened, not configured: no output can be enabled.
    Unconfigured,
    /// Configured, amplifiers off, outputs zero.
    Configured,
    /// Amplifiers on, commands accepted, servo timer not yet running.
    Enabled,
    /// Amplifiers on and the servo timer running: `wait_tick` paces the loop.
    Running,
    /// A fault is latched: outputs zero, amplifiers off, until `reset_fault`.
    Faulted,
}

/// What a card can do, reported before configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capabilities {
    /// Number of axes the card drives.
    pub axes: usize,
    /// Encoder counts per motor revolution, per axis (after quadrature decoding).
    pub counts_per_rev: [u32; MAX_AXES],
    /// Width of the hardware position counters in bits (1..=32); raw counts wrap modulo
    /// `2^bits`. Use [`EncoderUnwrapper`] to turn them into a continuous count.
    pub encoder_counter_bits: u8,
    /// DAC resolution and range (the same for every axis).
    pub dac: DacSpec,
    /// Shortest servo period the card's timer supports, ns.
    pub min_period_ns: u64,
    /// Longest servo period the card's timer supports, ns.
    pub max_period_ns: u64,
    /// Longest watchdog the card supports, in ticks.
    pub max_watchdog_ticks: u32,
}

/// The configuration a user asks of a card; checked against [`Capabilities`] by
/// [`MotionCard::configure`], which refuses a mismatch with [`ErrorKind::Config`].
///
/// [`CardConfig::matching`] builds one that fits a card's capabilities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CardConfig {
    /// Number of axes to use (at most `Capabilities::axes`).
    pub axes: usize,
    /// Servo period, ns.
    pub period_ns: u64,
    /// Encoder counts per motor revolution expected per axis; must match the card.
    pub counts_per_rev: [u32; MAX_AXES],
    /// DAC the user expects; must match the card.
    pub dac: DacSpec,
    /// Ticks without a `write` after which the card zeroes its outputs and latches
    /// [`ErrorKind::Watchdog`]. Motion cards commonly default to about 5 ms.
    pub watchdog_ticks: u32,
}

impl CardConfig {
    /// A configuration using every axis of a card with `capabilities`, at `period_ns`,
    /// with a watchdog of `watchdog_ticks` ticks. `configure` may still refuse it if the
    /// period or watchdog is outside what the card supports.
    pub fn matching(capabilities: &Capabilities, period_ns: u64, watchdog_ticks: u32) -> Self {
        CardConfig {
            axes: capabilities.axes,
            period_ns,
            counts_per_rev: capabilities.counts_per_rev,
            dac: capabilities.dac,
            watchdog_ticks,
        }
    }

    /// Checks this configuration on its own, before any card is opened: the first field
    /// that no card could accept, with the problem (`None` when it is usable). A card
    /// still compares it with its capabilities in `configure`.
    pub fn check(&self) -> Option<(&'static str, &'static str)> {
        if self.axes == 0 || self.axes > MAX_AXES {
            return Some(("axes", "must be in 1..=MAX_AXES (8)"));
        }
        if self.period_ns == 0 {
            return Some(("period_ns", "must be > 0"));
        }
        if self.counts_per_rev[..self.axes].contains(&0) {
            return Some(("counts_per_rev", "must be >= 1"));
        }
        if let Some(field) = self.dac.check() {
            return Some(field);
        }
        if self.watchdog_ticks == 0 {
            return Some(("watchdog_ticks", "must be >= 1"));
        }
        None
    }

    /// Checks this configuration against `capabilities`, in the order `configure`
    /// should: returns the name of the first field that does not fit, or `None`.
    /// Backends may use it to implement the capability check of
    /// [`MotionCard::configure`] (and then add their own checks).
    pub fn mismatch(&self, capabilities: &Capabilities) -> Option<&'static str> {
        if self.axes == 0 || self.axes > capabilities.axes || self.axes > MAX_AXES {
            return Some("axes");
        }
        if self.period_ns == 0
            || self.period_ns < capabilities.min_period_ns
            || self.period_ns > capabilities.max_period_ns
        {
            return Some("period_ns");
        }
        if self.counts_per_rev[..self.axes] != capabilities.counts_per_rev[..self.axes] {
            return Some("counts_per_rev");
        }
        if !self.dac.is_valid() || self.dac != capabilities.dac {
            return Some("dac");
        }
        if self.watchdog_ticks == 0 || self.watchdog_ticks > capabilities.max_watchdog_ticks {
            return Some("watchdog_ticks");
        }
        None
    }
}

/// DAC resolution and symmetric range.
///
/// A two's-complement DAC with `bits` bits spans codes `-2^(bits-1) ..= 2^(bits-1)-1`,
/// one code per [`DacSpec::lsb_v`] volts:
/// ```
/// use servolab_hal::DacSpec;
/// let dac = DacSpec { bits: 16, range_v: 10.0 };
/// assert_eq!(dac.code_limits(), (-32768, 32767));
/// assert_eq!(dac.code_for(1.0), 3277);          // nearest step
/// assert_eq!(dac.code_for(12.0), 32767);        // saturates one step below the rail
/// assert_eq!(dac.quantise_v(-12.0), -10.0);     // the negative rail is a code
/// ```
/// The methods never panic; for a spec that is not [`DacSpec::is_valid`] they clamp
/// `bits` into `2..=24` and their results are meaningless.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DacSpec {
    /// Resolution in bits (2..=24).
    pub bits: u8,
    /// Full scale: the DAC spans `[-range_v, +range_v]`, volts.
    pub range_v: f64,
}

impl DacSpec {
    /// Volts per DAC code, `range_v / 2^(bits-1)`: the step of a two's-complement DAC
    /// whose codes span `-2^(bits-1) ..= 2^(bits-1)-1` (so `+range_v` itself saturates
    /// one step below the rail).
    pub fn lsb_v(&self) -> f64 {
        // range_v / 2^(bits-1) as a product with the exact 2^-(bits-1) (bits <= 24): the
        // same correctly rounded value as the division, without a divide per call.
        let exponent = 1023 - u64::from(self.clamped_bits() - 1);
        self.range_v * f64::from_bits(exponent << 52)
    }

    /// Smallest and largest code.
    pub fn code_limits(&self) -> (i32, i32) {
        let half = 1i32 << (self.clamped_bits() - 1);
        (-half, half - 1)
    }

    /// `bits` forced into the valid range, so that no method can overflow a shift.
    fn clamped_bits(&self) -> u32 {
        u32::from(self.bits.clamp(2, 24))
    }

    /// The code a DAC writes for `volts`: rounded to the nearest step and saturated at
    /// the rails. Non-finite input maps to code 0 (and should have been refused earlier).
    pub fn code_for(&self, volts: f64) -> i32 {
        self.quantiser().code_for(volts)
    }

    /// Output voltage for a code.
    pub fn volts_for(&self, code: i32) -> f64 {
        self.quantiser().volts_for(code)
    }

    /// `volts` as the DAC actually outputs it (quantised and saturated).
    pub fn quantise_v(&self, volts: f64) -> f64 {
        self.quantiser().quantise_v(volts)
    }

    /// The step and code limits taken once, for per-tick quantisation: the same codes
    /// and volts as [`Self::code_for`], [`Self::volts_for`] and [`Self::quantise_v`]
    /// (which are this quantiser's, derived at each call).
    pub fn quantiser(&self) -> DacQuantiser {
        let (lo, hi) = self.code_limits();
        DacQuantiser {
            lsb_v: self.lsb_v(),
            lo,
            hi,
        }
    }

    /// True when the spec is usable (bits in 2..=24, finite positive range).
    pub fn is_valid(&self) -> bool {
        self.check().is_none()
    }

    /// The first field that makes the spec unusable, with the problem.
    pub fn check(&self) -> Option<(&'static str, &'static str)> {
        if !(2..=24).contains(&self.bits) {
            Some(("dac.bits", "must be in 2..=24"))
        } else if !(self.range_v.is_finite() && self.range_v > 0.0) {
            Some(("dac.range_v", "must be finite and > 0"))
        } else {
            None
        }
    }
}

/// A [`DacSpec`]'s step ([`DacSpec::lsb_v`]) and code limits ([`DacSpec::code_limits`])
/// derived once ([`DacSpec::quantiser`]), so that a loop quantising every tick does not
/// derive them again per call. The one implementation of the DAC's rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DacQuantiser {
    lsb_v: f64,
    lo: i32,
    hi: i32,
}

impl DacQuantiser {
    /// Volts per code ([`DacSpec::lsb_v`]).
    #[inline]
    pub fn lsb_v(&self) -> f64 {
        self.lsb_v
    }

    /// The code a DAC writes for `volts`: rounded to the nearest step and saturated at
    /// the rails. Non-finite input maps to code 0 (and should have been refused earlier).
    #[inline]
    pub fn code_for(&self, volts: f64) -> i32 {
        if !volts.is_finite() {
            return 0;
        }
        let steps = volts / self.lsb_v;
        // NaN (only from an invalid spec, e.g. range_v = 0) is code 0, as `NaN as i32`.
        if steps.is_nan() {
            return 0;
        }
        // From 2^52 on every double is an integer, far past either rail.
        if steps.abs() >= 4_503_599_627_370_496.0 {
            return if steps > 0.0 { self.hi } else { self.lo };
        }
        round_half_away(steps).clamp(i64::from(self.lo), i64::from(self.hi)) as i32
    }

    /// Output voltage for a code.
    #[inline]
    pub fn volts_for(&self, code: i32) -> f64 {
        f64::from(code) * self.lsb_v
    }

    /// `volts` as the DAC actually outputs it (quantised and saturated).
    #[inline]
    pub fn quantise_v(&self, volts: f64) -> f64 {
        self.volts_for(self.code_for(volts))
    }
}

/// `x.round()` (to the nearest integer, ties away from zero) for `|x| < 2^52`, as an
/// integer, without the library call `f64::round` is on the baseline x86-64 target (the
/// supervisor's quantisation and the card's DAC call it per axis and tick).
#[inline]
fn round_half_away(x: f64) -> i64 {
    // Truncation toward zero is exact below 2^52, and so is the fractional part.
    let t = x as i64;
    let frac = x - t as f64;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// One servo tick as the card saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickInfo {
    /// Tick sequence number, strictly increasing from 1 after `start` (missed ticks
    /// advance it too).
    pub seq: u64,
    /// Card timestamp of this tick, ns since `start`.
    pub timestamp_ns: u64,
    /// Configured period, ns.
    pub nominal_period_ns: u64,
    /// Time since the previous tick as the card measured it, ns.
    pub measured_period_ns: u64,
    /// Ticks missed since the previous `wait_tick` returned (0 when on time).
    pub missed_ticks: u64,
}

/// Inputs sampled at a tick. Fixed-size, caller-owned: `read` fills it in place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Feedback {
    /// Number of valid axes in the arrays.
    pub axes: usize,
    /// Raw hardware position counters, modulo `2^encoder_counter_bits`.
    pub raw_counts: [u32; MAX_AXES],
    /// Amplifier-fault inputs (true = the drive reports a fault).
    pub amp_fault: [bool; MAX_AXES],
    /// The tick these samples belong to.
    pub tick: TickInfo,
}

impl Default for Feedback {
    fn default() -> Self {
        Feedback {
            axes: 0,
            raw_counts: [0; MAX_AXES],
            amp_fault: [false; MAX_AXES],
            tick: TickInfo::default(),
        }
    }
}

/// Outputs to latch. The card applies them from the next tick on (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Number of valid axes in the array.
    pub axes: usize,
    /// DAC voltage per axis (torque/current command to the drive), volts. The card
    /// quantises to its DAC resolution and saturates at the rails.
    pub dac_v: [f64; MAX_AXES],
}

impl Command {
    /// All outputs zero for `axes` axes.
    pub fn zero(axes: usize) -> Self {
        Command {
            axes,
            dac_v: [0.0; MAX_AXES],
        }
    }
}

/// A motion card: encoders in, DAC commands out, paced by its servo timer.
///
/// Every method is non-allocating and must not panic. See the crate docs for the call
/// order, and `docs/drivers.md` for each method's contract.
pub trait MotionCard {
    /// The backend's error type.
    type Error: Error;

    /// What the card can do. Callable in any state.
    fn capabilities(&self) -> Capabilities;

    /// Current lifecycle state.
    fn state(&self) -> CardState;

    /// Apply a configuration (Unconfigured or Configured -> Configured). Refuses a
    /// configuration that does not fit [`MotionCard::capabilities`] with
    /// [`ErrorKind::Config`], and any other state with [`ErrorKind::InvalidState`].
    fn configure(&mut self, config: &CardConfig) -> Result<(), Self::Error>;

    /// Switch the amplifiers on with zero output (Configured -> Enabled).
    fn enable(&mut self) -> Result<(), Self::Error>;

    /// Start the servo timer (Enabled -> Running); the first tick is one period later.
    fn start(&mut self) -> Result<(), Self::Error>;

    /// Block until the next servo tick (Running only). A real card waits for its timer
    /// interrupt; a simulated card advances its plant by one period with the latched
    /// command. Returns a latched fault (watchdog, amplifier, encoder) as an error.
    fn wait_tick(&mut self) -> Result<TickInfo, Self::Error>;

    /// Sample the inputs of the current tick into `feedback`. Allowed in every state
    /// except Unconfigured (encoders and fault inputs are inputs: reading them is safe,
    /// and after a fault the runner wants the final position); refused there with
    /// [`ErrorKind::InvalidState`].
    fn read(&mut self, feedback: &mut Feedback) -> Result<(), Self::Error>;

    /// Latch outputs for the next tick (Enabled or Running; otherwise
    /// [`ErrorKind::NotEnabled`], and nothing is applied). Non-finite values are refused
    /// with [`ErrorKind::InvalidCommand`]. Resets the watchdog.
    fn write(&mut self, command: &Command) -> Result<(), Self::Error>;

    /// Outputs to zero, amplifiers off, timer stopped (Enabled/Running -> Configured).
    fn disable(&mut self) -> Result<(), Self::Error>;

    /// Outputs to zero and amplifiers off, from any state, idempotent. A latched fault
    /// stays latched. Implementations try every step even if one fails, and report the
    /// first failure.
    fn safe_state(&mut self) -> Result<(), Self::Error>;

    /// Clear a latched fault (Faulted -> Configured). Outputs stay zero.
    fn reset_fault(&mut self) -> Result<(), Self::Error>;
}

/// One forwarding impl of [`MotionCard`] for a pointer type to a card.
macro_rules! forward_motion_card {
    ($(#[$doc:meta])* $ptr:ty) => {
        $(#[$doc])*
        impl<C: MotionCard + ?Sized> MotionCard for $ptr {
            type Error = C::Error;
            fn capabilities(&self) -> Capabilities {
                (**self).capabilities()
            }
            fn state(&self) -> CardState {
                (**self).state()
            }
            fn configure(&mut self, config: &CardConfig) -> Result<(), Self::Error> {
                (**self).configure(config)
            }
            fn enable(&mut self) -> Result<(), Self::Error> {
                (**self).enable()
            }
            fn start(&mut self) -> Result<(), Self::Error> {
                (**self).start()
            }
            fn wait_tick(&mut self) -> Result<TickInfo, Self::Error> {
                (**self).wait_tick()
            }
            fn read(&mut self, feedback: &mut Feedback) -> Result<(), Self::Error> {
                (**self).read(feedback)
            }
            fn write(&mut self, command: &Command) -> Result<(), Self::Error> {
                (**self).write(command)
            }
            fn disable(&mut self) -> Result<(), Self::Error> {
                (**self).disable()
            }
            fn safe_state(&mut self) -> Result<(), Self::Error> {
                (**self).safe_state()
            }
            fn reset_fault(&mut self) -> Result<(), Self::Error> {
                (**self).reset_fault()
            }
        }
    };
}

forward_motion_card!(
    /// Forwarding impl, so generic code can take `&mut C` (as embedded-hal does).
    &mut C
);
forward_motion_card!(
    /// Forwarding impl, so a card chosen at run time (`Box<dyn MotionCard<Error = E>>`,
    /// or a boxed card hosting a `dyn` plant) is a card too.
    Box<C>
);

/// Turns a wrapping hardware counter into a continuous 64-bit count.
///
/// Correct as long as the counter moves less than half its range between two calls
/// (a delta of exactly half the range is read as negative).
/// ```
/// use servolab_hal::{EncoderUnwrapper, wrap_count};
/// let mut u = EncoderUnwrapper::new(16);
/// assert_eq!(u.update(wrap_count(-3, 16)), -3); // raw 65533 read as -3
/// assert_eq!(u.update(wrap_count(30_000, 16)), 30_000);
/// assert_eq!(u.update(wrap_count(60_000, 16)), 60_000); // raw 60000
/// assert_eq!(u.update(wrap_count(70_000, 16)), 70_000); // raw 4464: through the wrap
/// ```
#[derive(Debug, Clone, Copy)]
pub struct EncoderUnwrapper {
    bits: u8,
    last_raw: u32,
    count: i64,
    primed: bool,
}

impl EncoderUnwrapper {
    /// An unwrapper for a counter `bits` wide (clamped to 1..=32).
    pub fn new(bits: u8) -> Self {
        EncoderUnwrapper {
            bits: bits.clamp(1, 32),
            last_raw: 0,
            count: 0,
            primed: false,
        }
    }

    /// Feed a raw counter value; returns the continuous count. The first value sets the
    /// origin to the raw value read, sign-extended (so a counter that starts at 0 reads 0).
    pub fn update(&mut self, raw: u32) -> i64 {
        let shift = 32 - u32::from(self.bits);
        if !self.primed {
            self.primed = true;
            self.last_raw = raw;
            // sign-extend the first value so small negative positions read negative
            self.count = i64::from(((raw << shift) as i32) >> shift);
            return self.count;
        }
        let delta = ((raw.wrapping_sub(self.last_raw) << shift) as i32) >> shift;
        self.last_raw = raw;
        self.count += i64::from(delta);
        self.count
    }

    /// The last continuous count.
    pub fn count(&self) -> i64 {
        self.count
    }

    /// Counter width in bits this unwrapper assumes (after clamping to 1..=32).
    pub fn bits(&self) -> u8 {
        self.bits
    }
}

/// Motor-shaft angle, rad, for a continuous encoder count: `count * 2 pi / counts_per_rev`
/// (the lower edge of the count's quantisation interval). 0 for `counts_per_rev == 0`.
pub fn counts_to_motor_rad(count: i64, counts_per_rev: u32) -> f64 {
    if counts_per_rev == 0 {
        return 0.0;
    }
    count as f64 * core::f64::consts::TAU / f64::from(counts_per_rev)
}

/// Raw counter value for a continuous count, modulo `2^bits` (what a card reports).
pub fn wrap_count(count: i64, bits: u8) -> u32 {
    let bits = bits.clamp(1, 32);
    let mask: u64 = if bits == 32 {
        u64::from(u32::MAX)
    } else {
        (1u64 << bits) - 1
    };
    ((count as u64) & mask) as u32
}

#[cfg(test)]
mod tests;
