//! The card: `servolab_hal::MotionCard` over LBP16.

use std::time::{Duration, Instant};

use servolab_hal::{
    Capabilities, CardConfig, CardState, Command, DacSpec, Feedback, Lifecycle, MAX_AXES,
    MotionCard, Operation, TickInfo,
};

use crate::Hm2Error;
use crate::lbp16::{Packet, Space, Width, le_u16, le_u32};
use crate::link::Link;
use crate::options::{Hm2EthOptions, Pacing};
use crate::probe::{BoardLayout, MAX_PORTS, probe};
use crate::regmap::{encoder, pwmgen, timer_space, watchdog};

/// Longest hardware watchdog timeout the timer can hold, in clock counts.
const WATCHDOG_MAX_COUNTS: u64 = 0x7FFF_FFFF;

/// Periods the hardware watchdog allows beyond the driver's own count before it bites:
/// the driver trips first in every orderly run, the board bites if the host is gone.
const WATCHDOG_MARGIN_TICKS: u64 = 2;

/// Default reply timeout with [`Pacing::LockStep`], ns.
pub const LOCK_STEP_REPLY_TIMEOUT_NS: u64 = 500_000_000;

/// Diagnostics of the link, kept by the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Ticks completed.
    pub ticks: u64,
    /// Transactions that got no reply in time.
    pub timeouts: u64,
    /// Transactions that got only malformed or mismatched replies.
    pub bad_replies: u64,
    /// Datagrams received and discarded (stale replies of earlier transactions).
    pub discarded: u64,
}

/// Where the parts of a read transaction's reply are.
#[derive(Debug, Clone, Copy, Default)]
struct ReadLayout {
    status: usize,
    enable: usize,
    us: usize,
    confirm: usize,
    len: usize,
}

/// A Mesa HostMot2 Ethernet board (a 7I97 or any board with QCOUNT encoders, PWM
/// generators and a watchdog), as a [`MotionCard`].
///
/// * **Open** probes the board ([`Hm2EthCard::open`]): the board name, the HostMot2
///   cookie, the IDROM, the module and pin descriptors. [`MotionCard::capabilities`]
///   then reports what the board has: one axis per encoder/PWM pair, the encoders'
///   16-bit counters, the analog outputs' resolution (the PWM width the board's clock
///   allows at [`Hm2EthOptions::pwm_frequency_hz`]: 12 bits on a 7I97), the watchdog.
/// * **Each tick is two datagrams.** `wait_tick` sends one write transaction (the
///   latched output of every axis, the drive enables, the watchdog pet if a command
///   was written since the last tick, and a write counter the board echoes), then,
///   after pacing, one read transaction (the encoder counters, the watchdog status,
///   the board's microsecond clock, and a read counter). `write` only latches codes;
///   `read` returns what the last read transaction brought. Nothing allocates.
/// * **Watchdog**: the driver counts silent periods exactly as the contract says
///   (tick `s+N+1` returns `Watchdog`), and arms the board's own watchdog with
///   `N + 2` periods, so the board drops its outputs if the host disappears.
/// * **Errors**: no reply within the bound → `Timeout`; replies of the wrong size or
///   with the wrong confirmation counters, socket errors → `Communication`; neither is
///   latched. The driver's watchdog count or the board's watchdog bit → `Watchdog`,
///   latched.
/// * **`safe_state`** sends the zero outputs, the enables off, and a watchdog timeout
///   of one clock (so the board drops its outputs even if the two earlier datagrams
///   are lost) as three datagrams, each tried whatever happened to the others, then
///   confirms with a read. `Drop` calls it.
///
/// The 7I97's drive-fault inputs are general-purpose inputs the driver does not map:
/// `Feedback::amp_fault` is always false.
pub struct Hm2EthCard {
    opts: Hm2EthOptions,
    link: Link,
    layout: BoardLayout,
    caps: Capabilities,
    pwm_bits: u8,
    pwm_rate: u32,
    cfg: Option<CardConfig>,
    life: Lifecycle,
    latched: Option<Hm2Error>,

    codes: [i32; MAX_AXES],
    written_since_tick: bool,
    silent_ticks: u64,

    seq: u64,
    pending_missed: u64,
    last_tick: TickInfo,
    raw_counts: [u32; MAX_AXES],
    board_bitten: bool,
    board_enable: u32,

    period: Duration,
    tick_timeout: Duration,
    setup_timeout: Duration,
    next_deadline: Instant,
    last_read_at: Instant,
    board_us: u16,
    board_time_ns: u64,

    read_seq: u32,
    write_seq: u32,
    pkt: Packet,
    stats: LinkStats,
}

impl Hm2EthCard {
    /// Opens the board at `opts.board` and probes it. Nothing answering within
    /// `opts.setup_timeout_ns` is a `Timeout`; a device that is not HostMot2 is
    /// `Communication`; a HostMot2 board without a watchdog, encoders, PWM generators
    /// and I/O ports, or options that do not fit it, are `Config`.
    ///
    /// The card opens Unconfigured, with the board's PWM outputs at zero volts and its
    /// enables off.
    pub fn open(opts: Hm2EthOptions) -> Result<Self, Hm2Error> {
        let setup_timeout = Duration::from_nanos(opts.setup_timeout_ns.max(1_000));
        let mut link = Link::open(opts.board)?;
        let layout = probe(&mut link, setup_timeout)?;
        let axes = layout
            .encoder
            .instances
            .min(layout.pwm.instances)
            .min(opts.max_axes.unwrap_or(MAX_AXES))
            .min(MAX_AXES);
        if axes == 0 {
            return Err(Hm2Error::UnsupportedBoard {
                what: "the board has no encoder/PWM channel pair",
            });
        }
        if !(opts.analog_range_v.is_finite() && opts.analog_range_v > 0.0) {
            return Err(Hm2Error::BadOption {
                reason: "analog_range_v must be finite and > 0",
            });
        }
        if opts.min_period_ns == 0 || opts.min_period_ns > opts.max_period_ns {
            return Err(Hm2Error::BadOption {
                reason: "the period range is empty",
            });
        }
        let (pwm_bits, pwm_rate) = pwm_width_for(opts.pwm_frequency_hz, layout.pwm.clock_hz)?;
        let mut counts_per_rev = [0u32; MAX_AXES];
        counts_per_rev[..axes].copy_from_slice(&opts.counts_per_rev[..axes]);
        if counts_per_rev[..axes].contains(&0) {
            return Err(Hm2Error::BadOption {
                reason: "counts_per_rev must be at least 1",
            });
        }
        let wd_max_ns = (WATCHDOG_MAX_COUNTS + 1).saturating_mul(1_000_000_000)
            / u64::from(layout.watchdog.clock_hz.max(1));
        let max_watchdog_ticks = (wd_max_ns / opts.min_period_ns)
            .saturating_sub(WATCHDOG_MARGIN_TICKS)
            .clamp(1, u64::from(u32::MAX)) as u32;
        let caps = Capabilities {
            axes,
            counts_per_rev,
            encoder_counter_bits: encoder::COUNTER_BITS,
            dac: DacSpec {
                bits: pwm_bits,
                range_v: opts.analog_range_v,
            },
            min_period_ns: opts.min_period_ns,
            max_period_ns: opts.max_period_ns,
            max_watchdog_ticks,
        };
        let now = Instant::now();
        let mut card = Hm2EthCard {
            opts,
            link,
            layout,
            caps,
            pwm_bits,
            pwm_rate,
            cfg: None,
            life: Lifecycle::new(),
            latched: None,
            codes: [0; MAX_AXES],
            written_since_tick: false,
            silent_ticks: 0,
            seq: 0,
            pending_missed: 0,
            last_tick: TickInfo::default(),
            raw_counts: [0; MAX_AXES],
            board_bitten: false,
            board_enable: 0,
            period: Duration::from_millis(1),
            tick_timeout: Duration::from_millis(2),
            setup_timeout,
            next_deadline: now,
            last_read_at: now,
            board_us: 0,
            board_time_ns: 0,
            read_seq: 0,
            write_seq: 0,
            pkt: Packet::new(),
            stats: LinkStats::default(),
        };
        // Outputs off before anything else (whatever a previous user left behind).
        card.send_outputs_off("open: outputs off")?;
        Ok(card)
    }

    /// Opens the board at a [`Hm2EthOptions::parse`] address such as
    /// `hm2eth://198.51.100.2?pacing=lockstep`.
    pub fn open_address(address: &str) -> Result<Self, Hm2Error> {
        Hm2EthCard::open(Hm2EthOptions::parse(address)?)
    }

    /// What the probe found.
    pub fn layout(&self) -> &BoardLayout {
        &self.layout
    }

    /// The options the card was opened with.
    pub fn options(&self) -> &Hm2EthOptions {
        &self.opts
    }

    /// Link diagnostics.
    pub fn link_stats(&self) -> LinkStats {
        LinkStats {
            discarded: self.link.discarded,
            ..self.stats
        }
    }

    /// The last tick completed (what `read` reports in `Feedback::tick`): with
    /// [`Pacing::LockStep`], its `timestamp_ns` is the board's time at the end of the
    /// period it simulated.
    pub fn last_tick(&self) -> TickInfo {
        self.last_tick
    }

    /// PWM width used for the analog outputs, bits (the DAC resolution).
    pub fn pwm_bits(&self) -> u8 {
        self.pwm_bits
    }

    fn invalid_state(&self, operation: &'static str) -> Hm2Error {
        Hm2Error::InvalidState {
            operation,
            state: self.life.state(),
        }
    }

    fn axes(&self) -> usize {
        self.cfg.map_or(self.caps.axes, |c| c.axes)
    }

    /// Mask of the enable bits of the configured axes.
    fn axes_mask(&self) -> u32 {
        let n = self.axes();
        if n >= 32 { u32::MAX } else { (1u32 << n) - 1 }
    }

    fn zero_value(&self) -> u32 {
        pwmgen::analog_value(0, self.pwm_bits)
    }

    /// Appends the PWM values of every PWM instance: `codes` for the first `axes`,
    /// 0 V for the rest.
    fn push_values(&mut self, codes: &[i32; MAX_AXES], axes: usize) -> Result<(), Hm2Error> {
        let pwm = self.layout.pwm;
        let mut values = [self.zero_value(); MAX_AXES];
        for (v, c) in values.iter_mut().zip(codes.iter()).take(axes) {
            *v = pwmgen::analog_value(*c, self.pwm_bits);
        }
        if pwm.contiguous {
            self.pkt
                .write_hm2(pwm.value[0], &values[..pwm.instances])
                .map_err(|_| too_big())?;
        } else {
            for (addr, v) in pwm.value.iter().zip(values.iter()).take(pwm.instances) {
                self.pkt.write_hm2(*addr, &[*v]).map_err(|_| too_big())?;
            }
        }
        Ok(())
    }

    /// Appends a read of the encoder counters, watchdog status, PWM enables, board
    /// clock and the read-confirmation counter; returns where each part is.
    fn push_read(&mut self, axes: usize) -> Result<ReadLayout, Hm2Error> {
        let enc = self.layout.encoder;
        if enc.contiguous {
            self.pkt
                .read_hm2(enc.count[0], axes)
                .map_err(|_| too_big())?;
        } else {
            for addr in enc.count.iter().take(axes) {
                self.pkt.read_hm2(*addr, 1).map_err(|_| too_big())?;
            }
        }
        let status = self
            .pkt
            .read_hm2(self.layout.watchdog.status, 1)
            .map_err(|_| too_big())?;
        let enable = self
            .pkt
            .read_hm2(self.layout.pwm.enable, 1)
            .map_err(|_| too_big())?;
        let us = self
            .pkt
            .read(Space::Timer, Width::W16, timer_space::US_TIMESTAMP, 1)
            .map_err(|_| too_big())?;
        self.read_seq = self.read_seq.wrapping_add(1);
        self.pkt
            .write_u32_as_u16(Space::Timer, timer_space::READ_CONFIRM, self.read_seq)
            .map_err(|_| too_big())?;
        let confirm = self
            .pkt
            .read(Space::Timer, Width::W16, timer_space::READ_CONFIRM, 4)
            .map_err(|_| too_big())?;
        Ok(ReadLayout {
            status,
            enable,
            us,
            confirm,
            len: self.pkt.reply_len(),
        })
    }

    /// Sends the packet built in `self.pkt` (which ends with [`Self::push_read`]) and
    /// waits for its reply; updates counters, watchdog status, enables and board clock.
    fn finish_read(
        &mut self,
        op: &'static str,
        tick: u64,
        layout: ReadLayout,
        timeout: Duration,
        check_write: bool,
    ) -> Result<(), Hm2Error> {
        let want = self.read_seq;
        let res = self
            .link
            .transact(op, tick, self.pkt.bytes(), layout.len, timeout, |r| {
                le_u32(r, layout.confirm) == want
            });
        if let Err(e) = res {
            match e {
                Hm2Error::Timeout { .. } => self.stats.timeouts += 1,
                _ => self.stats.bad_replies += 1,
            }
            return Err(e);
        }
        let rx = &self.link.rx;
        let axes = self.axes();
        for (axis, raw) in self.raw_counts.iter_mut().enumerate() {
            *raw = if axis < axes {
                le_u32(rx, 4 * axis) & 0xFFFF
            } else {
                0
            };
        }
        self.board_bitten = le_u32(rx, layout.status) & watchdog::STATUS_BITTEN != 0;
        self.board_enable = le_u32(rx, layout.enable);
        self.board_us = le_u16(rx, layout.us);
        let confirmed_write = le_u32(rx, layout.confirm + 4);
        if check_write && confirmed_write != self.write_seq {
            self.stats.bad_replies += 1;
            return Err(Hm2Error::WriteNotConfirmed {
                tick,
                expected: self.write_seq,
                got: confirmed_write,
            });
        }
        Ok(())
    }

    /// One confirmed read (counters, status) outside the tick path.
    fn setup_read(&mut self, op: &'static str) -> Result<(), Hm2Error> {
        self.pkt.clear();
        let layout = self.push_read(self.axes())?;
        self.finish_read(op, self.seq, layout, self.setup_timeout, false)
    }

    /// Sends outputs at zero volts and the enables off (no reply expected).
    fn send_outputs_off(&mut self, op: &'static str) -> Result<(), Hm2Error> {
        self.pkt.clear();
        self.push_values(&[0; MAX_AXES], 0)?;
        self.pkt
            .write_hm2(self.layout.pwm.enable, &[0])
            .map_err(|_| too_big())?;
        self.link.send(op, self.pkt.bytes())
    }

    /// Appends the module set-up: PWM modes and rate, encoder control, the pins of the
    /// configured axes routed to their modules.
    fn push_setup(&mut self) -> Result<(), Hm2Error> {
        let l = &self.layout;
        let (pwm, enc, io) = (l.pwm, l.encoder, l.ioport);
        let (alt, ddr) = l.pin_setup(self.axes());
        let mode = pwmgen::mode_width(self.pwm_bits) | pwmgen::MODE_DOUBLE_BUFFERED;
        let p = &mut self.pkt;
        for addr in pwm.mode.iter().take(pwm.instances) {
            p.write_hm2(*addr, &[mode]).map_err(|_| too_big())?;
        }
        p.write_hm2(pwm.pwm_rate, &[self.pwm_rate])
            .map_err(|_| too_big())?;
        // Encoders: plain quadrature counting, no index latching; 2 MHz timestamps; the
        // input filter sampling at 25 MHz, 8 MHz for multiplexed counters (LinuxCNC's
        // defaults).
        for addr in enc.control.iter().take(enc.instances) {
            p.write_hm2(*addr, &[0]).map_err(|_| too_big())?;
        }
        let ts_div = (enc.clock_hz / 2_000_000).saturating_sub(2);
        p.write_hm2(enc.ts_div, &[ts_div]).map_err(|_| too_big())?;
        let sample_hz = if enc.muxed { 8_000_000 } else { 25_000_000 };
        let filter = (enc.clock_hz / sample_hz).saturating_sub(2);
        p.write_hm2(enc.filter_rate, &[filter])
            .map_err(|_| too_big())?;
        for port in 0..io.ports.min(MAX_PORTS) {
            p.write_hm2(io.open_drain[port], &[0])
                .map_err(|_| too_big())?;
            p.write_hm2(io.output_invert[port], &[0])
                .map_err(|_| too_big())?;
            p.write_hm2(io.alt_source[port], &[alt[port]])
                .map_err(|_| too_big())?;
            p.write_hm2(io.ddr[port], &[ddr[port]])
                .map_err(|_| too_big())?;
        }
        Ok(())
    }

    fn watchdog_counts(&self, cfg: &CardConfig) -> Option<u32> {
        let ticks = u64::from(cfg.watchdog_ticks) + WATCHDOG_MARGIN_TICKS;
        let ns = u128::from(ticks) * u128::from(cfg.period_ns);
        let counts = ns * u128::from(self.layout.watchdog.clock_hz) / 1_000_000_000;
        let counts = counts.checked_sub(1)?;
        if counts > u128::from(WATCHDOG_MAX_COUNTS) {
            None
        } else {
            Some(counts as u32)
        }
    }

    /// Zeroes the outputs locally and latches `fault` (the caller tells the board).
    fn latch_fault(&mut self, fault: Hm2Error) {
        self.codes = [0; MAX_AXES];
        self.life.latch_fault();
        if self.latched.is_none() {
            self.latched = Some(fault);
        }
    }

    /// Sends this tick's write transaction.
    fn send_tick_write(&mut self, enabled: bool, pet: bool) -> Result<(), Hm2Error> {
        let axes = self.axes();
        let codes = if enabled { self.codes } else { [0; MAX_AXES] };
        self.pkt.clear();
        self.push_values(&codes, axes)?;
        let mask = if enabled { self.axes_mask() } else { 0 };
        self.pkt
            .write_hm2(self.layout.pwm.enable, &[mask])
            .map_err(|_| too_big())?;
        if pet {
            self.pkt
                .write_hm2(self.layout.watchdog.reset, &[watchdog::RESET_COOKIE])
                .map_err(|_| too_big())?;
        }
        self.write_seq = self.write_seq.wrapping_add(1);
        self.pkt
            .write_u32_as_u16(Space::Timer, timer_space::WRITE_CONFIRM, self.write_seq)
            .map_err(|_| too_big())?;
        self.link.send("tick write", self.pkt.bytes())
    }

    /// Sleeps to the next period boundary (wall-clock pacing) and returns the number of
    /// whole periods overslept (missed ticks).
    fn pace(&mut self) -> u64 {
        if self.opts.pacing == Pacing::LockStep {
            return 0;
        }
        let now = Instant::now();
        if now < self.next_deadline {
            std::thread::sleep(self.next_deadline - now);
        }
        let late = Instant::now().saturating_duration_since(self.next_deadline);
        let period_ns = self.period.as_nanos().max(1);
        let missed = (late.as_nanos() / period_ns).min(1_000_000_000) as u64;
        let advance = u128::from(missed + 1) * period_ns;
        self.next_deadline += Duration::from_nanos(advance.min(u128::from(u64::MAX)) as u64);
        missed
    }

    /// Advances the board clock from the 16-bit microsecond counter just read, using
    /// the host's elapsed time to resolve its wraps; returns the board time elapsed, ns.
    fn advance_board_clock(&mut self, previous_us: u16) -> u64 {
        let now = Instant::now();
        let host_us = now.duration_since(self.last_read_at).as_micros() as u64;
        self.last_read_at = now;
        let d16 = u64::from(self.board_us.wrapping_sub(previous_us));
        let wraps = (host_us.saturating_sub(d16) + 32_768) / 65_536;
        let mut d_us = d16 + wraps * 65_536;
        if d_us == 0 {
            // The board's clock did not move (a board without it): use the host's.
            d_us = host_us.max(1);
        }
        let d_ns = d_us.saturating_mul(1_000);
        self.board_time_ns = self.board_time_ns.saturating_add(d_ns);
        d_ns
    }
}

fn too_big() -> Hm2Error {
    Hm2Error::UnsupportedBoard {
        what: "the board's register layout does not fit one LBP16 datagram per transaction",
    }
}

/// The widest PWM (9..=12 bits) the module's clock allows at `freq_hz`, and its rate
/// register value (`rate = freq * 65536 * 2^bits / clock`, below 65536).
fn pwm_width_for(freq_hz: u32, clock_hz: u32) -> Result<(u8, u32), Hm2Error> {
    if freq_hz == 0 || clock_hz == 0 {
        return Err(Hm2Error::BadOption {
            reason: "the PWM frequency and clock must be above 0",
        });
    }
    for bits in (9..=pwmgen::MAX_BITS).rev() {
        let rate = u64::from(freq_hz) * 65_536 * (1u64 << bits) / u64::from(clock_hz);
        if rate < 65_536 {
            if rate == 0 {
                return Err(Hm2Error::BadOption {
                    reason: "the PWM frequency is too low for the board's clock",
                });
            }
            return Ok((bits, rate as u32));
        }
    }
    Err(Hm2Error::BadOption {
        reason: "the PWM frequency is too high for the board's clock",
    })
}

impl MotionCard for Hm2EthCard {
    type Error = Hm2Error;

    fn capabilities(&self) -> Capabilities {
        self.caps
    }

    fn state(&self) -> CardState {
        self.life.state()
    }

    fn configure(&mut self, config: &CardConfig) -> Result<(), Hm2Error> {
        self.life.check(Operation::Configure)?;
        if let Some(field) = config.mismatch(&self.caps) {
            return Err(Hm2Error::CapabilityMismatch { field });
        }
        if self.watchdog_counts(config).is_none() {
            return Err(Hm2Error::CapabilityMismatch {
                field: "watchdog_ticks",
            });
        }
        let previous = self.cfg;
        self.cfg = Some(*config);
        let result = (|| {
            self.pkt.clear();
            self.push_values(&[0; MAX_AXES], 0)?;
            self.pkt
                .write_hm2(self.layout.pwm.enable, &[0])
                .map_err(|_| too_big())?;
            self.push_setup()?;
            let wd = self.layout.watchdog;
            self.pkt
                .write_hm2(wd.timer, &[watchdog::TIMER_DISABLE])
                .map_err(|_| too_big())?;
            self.pkt.write_hm2(wd.status, &[0]).map_err(|_| too_big())?;
            let layout = self.push_read(config.axes)?;
            self.finish_read("configure", 0, layout, self.setup_timeout, false)
        })();
        if let Err(e) = result {
            self.cfg = previous;
            return Err(e);
        }
        self.period = Duration::from_nanos(config.period_ns);
        // Wall clock: a reply later than two periods is a lost tick. Lock-step: the
        // board is a simulation sharing the machine, not a deadline; only a board that
        // is gone should time out.
        let default_timeout = match self.opts.pacing {
            Pacing::WallClock => config.period_ns.saturating_mul(2).max(2_000_000),
            Pacing::LockStep => LOCK_STEP_REPLY_TIMEOUT_NS,
        };
        self.tick_timeout =
            Duration::from_nanos(self.opts.reply_timeout_ns.unwrap_or(default_timeout));
        self.codes = [0; MAX_AXES];
        self.life.commit(Operation::Configure)?;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), Hm2Error> {
        self.life.check(Operation::Enable)?;
        let Some(cfg) = self.cfg else {
            return Err(self.invalid_state("enable"));
        };
        let counts = self.watchdog_counts(&cfg).unwrap_or(0);
        let result = (|| {
            self.pkt.clear();
            // Zero volts first, then the pins, the watchdog, and the enables last.
            self.push_values(&[0; MAX_AXES], 0)?;
            self.push_setup()?;
            let wd = self.layout.watchdog;
            self.pkt.write_hm2(wd.status, &[0]).map_err(|_| too_big())?;
            self.pkt
                .write_hm2(wd.timer, &[counts])
                .map_err(|_| too_big())?;
            self.pkt
                .write_hm2(wd.reset, &[watchdog::RESET_COOKIE])
                .map_err(|_| too_big())?;
            let mask = self.axes_mask();
            self.pkt
                .write_hm2(self.layout.pwm.enable, &[mask])
                .map_err(|_| too_big())?;
            let layout = self.push_read(cfg.axes)?;
            self.finish_read("enable", self.seq, layout, self.setup_timeout, false)?;
            if self.board_enable & mask != mask || self.board_bitten {
                return Err(Hm2Error::BadReply {
                    op: "enable: the board did not take the enables",
                    tick: self.seq,
                    got: 0,
                    expected: 0,
                });
            }
            Ok(())
        })();
        if let Err(e) = result {
            // Do not leave drives enabled behind a failed call.
            let _ = self.send_outputs_off("enable failed: outputs off");
            return Err(e);
        }
        self.codes = [0; MAX_AXES];
        self.written_since_tick = false;
        self.life.commit(Operation::Enable)?;
        Ok(())
    }

    fn start(&mut self) -> Result<(), Hm2Error> {
        self.life.check(Operation::Start)?;
        // Pet, and read the board clock as the time origin.
        self.pkt.clear();
        self.pkt
            .write_hm2(self.layout.watchdog.reset, &[watchdog::RESET_COOKIE])
            .map_err(|_| too_big())?;
        let layout = self.push_read(self.axes())?;
        self.finish_read("start", 0, layout, self.setup_timeout, false)?;
        let now = Instant::now();
        self.last_read_at = now;
        self.next_deadline = now + self.period;
        self.board_time_ns = 0;
        self.seq = 0;
        self.pending_missed = 0;
        self.silent_ticks = 0;
        self.last_tick = TickInfo::default();
        self.life.commit(Operation::Start)?;
        Ok(())
    }

    fn wait_tick(&mut self) -> Result<TickInfo, Hm2Error> {
        if let Err(r) = self.life.check(Operation::WaitTick) {
            // A latched fault is returned again, as the contract asks.
            return Err(match self.latched {
                Some(fault) if r.fault_latched() => fault,
                _ => r.into(),
            });
        }
        let Some(cfg) = self.cfg else {
            return Err(self.invalid_state("wait_tick"));
        };
        let n = u64::from(cfg.watchdog_ticks);
        let wrote = core::mem::take(&mut self.written_since_tick);
        self.silent_ticks = if wrote { 0 } else { self.silent_ticks + 1 };
        let mut this_seq = self.seq + 1 + self.pending_missed;
        let mut tripped = false;
        if self.silent_ticks >= n {
            tripped = true;
            self.latch_fault(Hm2Error::Watchdog {
                tick: this_seq,
                silent_ticks: self.silent_ticks,
                watchdog_ticks: cfg.watchdog_ticks,
            });
        }

        // 1. The write transaction: outputs for the period that starts now.
        if let Err(e) = self.send_tick_write(!tripped, wrote && !tripped) {
            self.pending_missed += 1;
            return Err(if tripped {
                self.latched.unwrap_or(e)
            } else {
                e
            });
        }

        // 2. Pacing, and missed periods (silent for the watchdog).
        let missed = self.pace();
        if missed > 0 {
            this_seq += missed;
            self.silent_ticks += missed;
            if !tripped && self.silent_ticks >= n {
                tripped = true;
                self.latch_fault(Hm2Error::Watchdog {
                    tick: this_seq,
                    silent_ticks: self.silent_ticks,
                    watchdog_ticks: cfg.watchdog_ticks,
                });
                let _ = self.send_outputs_off("watchdog: outputs off");
            }
        }

        // 3. The read transaction: the counters latched at this tick.
        self.pkt.clear();
        let previous_us = self.board_us;
        let layout = self.push_read(cfg.axes)?;
        let read = self.finish_read("tick read", this_seq, layout, self.tick_timeout, true);
        let ticks = this_seq - self.seq;
        self.seq = this_seq;
        self.pending_missed = 0;
        if let Err(e) = read {
            // The period passed all the same; the next tick reports it as missed.
            if !tripped {
                self.seq -= ticks;
                self.pending_missed = ticks;
            }
            return Err(if tripped {
                self.latched.unwrap_or(e)
            } else {
                e
            });
        }
        if self.opts.pacing == Pacing::LockStep && ticks == 1 {
            // A lock-step board advances its own period per write transaction: its
            // microsecond clock must have moved by ours (within rounding), or the
            // plant would run at the wrong rate unnoticed.
            let moved = i64::from(self.board_us.wrapping_sub(previous_us));
            let expected = ((cfg.period_ns / 1_000) % 65_536) as i64;
            let off = (moved - expected).rem_euclid(65_536);
            if off > 1 && off < 65_535 {
                return Err(Hm2Error::UnsupportedBoard {
                    what: "the lock-step board's period is not the configured period",
                });
            }
        }
        let (timestamp_ns, measured_ns) = match self.opts.pacing {
            Pacing::LockStep => (
                self.seq.saturating_mul(cfg.period_ns),
                ticks.saturating_mul(cfg.period_ns),
            ),
            Pacing::WallClock => {
                let d = self.advance_board_clock(previous_us);
                (self.board_time_ns, d)
            }
        };
        self.last_tick = TickInfo {
            seq: self.seq,
            timestamp_ns,
            nominal_period_ns: cfg.period_ns,
            measured_period_ns: measured_ns,
            missed_ticks: ticks - 1,
        };
        self.stats.ticks += 1;
        if !tripped && self.board_bitten {
            self.latch_fault(Hm2Error::HardwareWatchdog { tick: self.seq });
            let _ = self.send_outputs_off("board watchdog: outputs off");
            tripped = true;
        }
        match (tripped, self.latched) {
            (true, Some(f)) => Err(f),
            _ => Ok(self.last_tick),
        }
    }

    fn read(&mut self, feedback: &mut Feedback) -> Result<(), Hm2Error> {
        self.life.check(Operation::Read)?;
        let Some(cfg) = self.cfg else {
            return Err(self.invalid_state("read"));
        };
        feedback.axes = cfg.axes;
        feedback.raw_counts = [0; MAX_AXES];
        feedback.amp_fault = [false; MAX_AXES];
        feedback.raw_counts[..cfg.axes].copy_from_slice(&self.raw_counts[..cfg.axes]);
        feedback.tick = self.last_tick;
        Ok(())
    }

    fn write(&mut self, command: &Command) -> Result<(), Hm2Error> {
        self.life.check(Operation::Write)?;
        let Some(cfg) = self.cfg else {
            return Err(Hm2Error::NotEnabled {
                state: self.life.state(),
            });
        };
        if command.axes != cfg.axes {
            return Err(Hm2Error::AxisCount {
                expected: cfg.axes,
                got: command.axes,
            });
        }
        if let Some(axis) = command.dac_v[..cfg.axes]
            .iter()
            .position(|v| !v.is_finite())
        {
            return Err(Hm2Error::NonFiniteCommand { axis });
        }
        for (code, volts) in self.codes.iter_mut().zip(&command.dac_v[..cfg.axes]) {
            *code = self.caps.dac.code_for(*volts);
        }
        self.written_since_tick = true;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), Hm2Error> {
        // Configured before the board is told: a failed datagram must not leave the card
        // believing its drives may be enabled.
        self.life.commit(Operation::Disable)?;
        self.codes = [0; MAX_AXES];
        self.pkt.clear();
        self.push_values(&[0; MAX_AXES], 0)?;
        self.pkt
            .write_hm2(self.layout.pwm.enable, &[0])
            .map_err(|_| too_big())?;
        self.pkt
            .write_hm2(self.layout.watchdog.timer, &[watchdog::TIMER_DISABLE])
            .map_err(|_| too_big())?;
        let layout = self.push_read(self.axes())?;
        self.finish_read("disable", self.seq, layout, self.setup_timeout, false)?;
        if self.board_enable != 0 {
            return Err(Hm2Error::BadReply {
                op: "disable: the board kept its enables",
                tick: self.seq,
                got: 0,
                expected: 0,
            });
        }
        Ok(())
    }

    fn safe_state(&mut self) -> Result<(), Hm2Error> {
        // Local first: nothing latched can reach the board any more.
        self.codes = [0; MAX_AXES];
        self.written_since_tick = false;
        self.life.safe_state();
        let mut first: Option<Hm2Error> = None;
        // 1. Zero volts on every output.
        self.pkt.clear();
        let r = self
            .push_values(&[0; MAX_AXES], 0)
            .and_then(|_| self.link.send("safe state: zero outputs", self.pkt.bytes()));
        if let Err(e) = r {
            first.get_or_insert(e);
        }
        // 2. Drives disabled.
        self.pkt.clear();
        let r = self
            .pkt
            .write_hm2(self.layout.pwm.enable, &[0])
            .map_err(|_| too_big())
            .and_then(|_| self.link.send("safe state: enables off", self.pkt.bytes()));
        if let Err(e) = r {
            first.get_or_insert(e);
        }
        // 3. The watchdog bites within one clock: if the datagrams above were lost, the
        // board still drops every output.
        self.pkt.clear();
        let r = self
            .pkt
            .write_hm2(self.layout.watchdog.timer, &[0])
            .map_err(|_| too_big())
            .and_then(|_| self.link.send("safe state: watchdog", self.pkt.bytes()));
        if let Err(e) = r {
            first.get_or_insert(e);
        }
        // 4. Confirm.
        if self.cfg.is_some() {
            let r = self.setup_read("safe state: confirm");
            match r {
                Err(e) => {
                    first.get_or_insert(e);
                }
                Ok(()) if self.board_enable != 0 => {
                    first.get_or_insert(Hm2Error::BadReply {
                        op: "safe state: the board kept its enables",
                        tick: self.seq,
                        got: 0,
                        expected: 0,
                    });
                }
                Ok(()) => {}
            }
        }
        match first {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn reset_fault(&mut self) -> Result<(), Hm2Error> {
        self.life.check(Operation::ResetFault)?;
        self.pkt.clear();
        self.pkt
            .write_hm2(self.layout.watchdog.status, &[0])
            .map_err(|_| too_big())?;
        let layout = self.push_read(self.axes())?;
        self.finish_read("reset_fault", self.seq, layout, self.setup_timeout, false)?;
        self.latched = None;
        self.silent_ticks = 0;
        self.codes = [0; MAX_AXES];
        self.life.commit(Operation::ResetFault)?;
        Ok(())
    }
}

impl Drop for Hm2EthCard {
    fn drop(&mut self) {
        let _ = self.safe_state();
    }
}

impl core::fmt::Debug for Hm2EthCard {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Hm2EthCard")
            .field("board", &self.opts.board)
            .field("name", &self.layout.name_str())
            .field("state", &self.life.state())
            .field("seq", &self.seq)
            .field("latched", &self.latched)
            .field("capabilities", &self.caps)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At 20 kHz a 200 MHz clock gives 12-bit PWM (rate 26843, as LinuxCNC computes);
    /// faster PWM costs bits; impossible frequencies are refused.
    #[test]
    fn pwm_width_follows_the_clock() {
        assert_eq!(pwm_width_for(20_000, 200_000_000).unwrap(), (12, 26_843));
        assert_eq!(pwm_width_for(100_000, 200_000_000).unwrap().0, 10);
        assert!(pwm_width_for(1_000_000, 200_000_000).is_err());
        assert!(pwm_width_for(0, 200_000_000).is_err());
    }
}
