//! The board model: the HostMot2 register file, the LBP16 datagram interpreter, and the
//! hosted card behind the encoder and analog-output registers. No sockets here (see
//! [`crate::server`]), so every behaviour is testable with plain byte slices.

use servolab_hal::{CardConfig, CardState, Command, Feedback, MotionCard};
use servolab_hal_hm2eth::lbp16::{
    Command as LbpCommand, MAX_DATAGRAM, Space, Width, le_u16, le_u32,
};
use servolab_hal_hm2eth::regmap::{
    self, ADDR_CONFIG_NAME, ADDR_IDROM_OFFSET, ADDR_IOCOOKIE, CONFIG_NAME, IOCOOKIE,
    board_info_space, comm_space, eeprom_space, encoder, pwmgen, timer_space, watchdog,
};

use crate::identity::{
    CHANNELS, ENCODER_BASE, IDROM_OFFSET, INSTANCE_STRIDE, IOPORT_BASE, Identity, PORT_WIDTH,
    PORTS, PWMGEN_BASE, REGISTER_STRIDE, ROM_BYTES, WATCHDOG_BASE, pwm_enable_pin, pwm_out_pin,
};
use crate::stats::{BoardStats, Reject};

/// How the board's time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// The plant advances one period per write transaction (a datagram that writes
    /// the write-confirmation counter at timer-space 0x14): deterministic, as fast as
    /// the host drives it. The watchdog counts in the same simulated time.
    #[default]
    LockStep,
    /// The plant advances on the wall clock, one period at a time; the watchdog bites
    /// when the host stops petting it.
    FreeRunning,
}

/// What the board is and how it runs.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardConfig {
    /// How time advances.
    pub clock: Clock,
    /// The plant period, ns (lock-step: per write transaction; free-running: on the
    /// wall clock).
    pub period_ns: u64,
    /// MAC address reported by the EEPROM space (the listening interface's).
    pub mac: [u8; 6],
    /// What the board reports itself to be.
    pub identity: Identity,
}

impl BoardConfig {
    /// A 7I97-like board with `clock` and a plant period of `period_ns`, MAC all zero
    /// (the server fills in the interface's).
    pub fn new(clock: Clock, period_ns: u64) -> Self {
        BoardConfig {
            clock,
            period_ns,
            mac: [0; 6],
            identity: Identity::mesa_7i97(),
        }
    }
}

/// The board failed to start its hosted card.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BoardError {
    /// The hosted card refused to start: what and why.
    #[error("the hosted card refused to {step}: {message}")]
    Card {
        /// The lifecycle step.
        step: &'static str,
        /// The card's error.
        message: String,
    },
    /// A configuration value is out of range.
    #[error("bad board configuration: {0}")]
    Config(&'static str),
    /// A socket operation failed.
    #[error("board socket: {0}")]
    Io(String),
}

/// What handling one datagram produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// Executed; the reply (this many bytes of [`Board::reply`]) must be sent back.
    Reply(usize),
    /// Executed; nothing to send (a datagram without reads).
    NoReply,
    /// Rejected with no effect.
    Rejected(Reject),
}

/// A simulated HostMot2 board hosting card `C` (normally a
/// `servolab_hal_sim::SimCard`) behind its registers.
///
/// The board drives the card only through [`MotionCard`]: it configures, enables and
/// starts it once, and then, every plant period, writes the analog outputs decoded
/// from the PWM registers, calls `wait_tick`, and reads the counters into the encoder
/// registers.
pub struct Board<C: MotionCard> {
    cfg: BoardConfig,
    rom: [u32; ROM_BYTES as usize / 4],
    card: C,
    card_axes: usize,
    fb: Feedback,
    last_card_error: Option<C::Error>,

    /// Board time, ns since the board started.
    time_ns: u64,
    /// Time up to which the plant has been simulated (a multiple of the period).
    plant_time_ns: u64,

    wd_timer: u32,
    wd_deadline_ns: Option<u64>,
    /// Board time of the last timer load or pet.
    wd_pet_ns: u64,
    wd_status: u32,

    io_out: [u32; PORTS],
    io_ddr: [u32; PORTS],
    io_alt: [u32; PORTS],
    io_open_drain: [u32; PORTS],
    io_invert: [u32; PORTS],

    enc_control: [u32; CHANNELS],
    enc_offset: [u32; CHANNELS],
    enc_count: [u16; CHANNELS],
    enc_stamp: [u16; CHANNELS],
    enc_ts_div: u32,
    enc_filter: u32,

    pwm_value: [u32; CHANNELS],
    pwm_mode: [u32; CHANNELS],
    pwm_rate: u32,
    pdm_rate: u32,
    pwm_enable: u32,

    timer_regs: [u16; timer_space::SIZE as usize / 2],
    comm_regs: [u16; comm_space::SIZE as usize / 2],

    stats: BoardStats,
    reply: [u8; MAX_DATAGRAM],
    /// Set when the watchdog bit since the last [`Board::take_bite`].
    bite_pending: bool,
    step_hook: Option<StepHook<C>>,
}

/// Called after every plant period with the hosted card and the board time at the
/// period's end, ns (see [`Board::set_step_hook`]).
pub type StepHook<C> = Box<dyn FnMut(&C, u64) + Send>;

/// Where an element of the HostMot2 space lands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    ReadWrite,
    ReadOnly,
    /// No register: reads return 0 and writes are ignored (as the FPGA's address
    /// decoder does), and both are counted.
    Unmapped,
}

const PORT_MASK: u32 = (1 << PORT_WIDTH) - 1;

impl<C: MotionCard> Board<C> {
    /// Builds the board around `card` and brings the card up (configure with every
    /// axis at the board period, enable, start). The card's counters must be at
    /// least 16 bits wide (the board reports their low 16 bits, as QCOUNT does), and
    /// it may have at most six axes.
    pub fn new(cfg: BoardConfig, mut card: C) -> Result<Self, BoardError> {
        let caps = card.capabilities();
        if caps.axes == 0 || caps.axes > CHANNELS {
            return Err(BoardError::Config("the hosted card must have 1 to 6 axes"));
        }
        if caps.encoder_counter_bits < encoder::COUNTER_BITS {
            return Err(BoardError::Config(
                "the hosted card's counters must be at least 16 bits wide",
            ));
        }
        if cfg.period_ns == 0 {
            return Err(BoardError::Config("the period must be above 0"));
        }
        let card_cfg = CardConfig::matching(&caps, cfg.period_ns, caps.max_watchdog_ticks);
        let fail = |step: &'static str, e: &C::Error| BoardError::Card {
            step,
            message: e.to_string(),
        };
        card.configure(&card_cfg)
            .map_err(|e| fail("configure", &e))?;
        card.enable().map_err(|e| fail("enable", &e))?;
        card.write(&Command::zero(caps.axes))
            .map_err(|e| fail("write", &e))?;
        card.start().map_err(|e| fail("start", &e))?;
        let mut fb = Feedback::default();
        card.read(&mut fb).map_err(|e| fail("read", &e))?;
        let rom = cfg.identity.rom_image();
        let mut board = Board {
            cfg,
            rom,
            card,
            card_axes: caps.axes,
            fb,
            last_card_error: None,
            time_ns: 0,
            plant_time_ns: 0,
            wd_timer: watchdog::TIMER_DISABLE,
            wd_deadline_ns: None,
            wd_pet_ns: 0,
            wd_status: 0,
            io_out: [0; PORTS],
            io_ddr: [0; PORTS],
            io_alt: [0; PORTS],
            io_open_drain: [0; PORTS],
            io_invert: [0; PORTS],
            enc_control: [0; CHANNELS],
            enc_offset: [0; CHANNELS],
            enc_count: [0; CHANNELS],
            enc_stamp: [0; CHANNELS],
            enc_ts_div: 0,
            enc_filter: 0,
            pwm_value: [0; CHANNELS],
            pwm_mode: [0; CHANNELS],
            pwm_rate: 0,
            pdm_rate: 0,
            pwm_enable: 0,
            timer_regs: [0; timer_space::SIZE as usize / 2],
            comm_regs: [0; comm_space::SIZE as usize / 2],
            stats: BoardStats::default(),
            reply: [0; MAX_DATAGRAM],
            bite_pending: false,
            step_hook: None,
        };
        board.latch_encoders();
        Ok(board)
    }

    /// The counters.
    pub fn stats(&self) -> &BoardStats {
        &self.stats
    }

    pub(crate) fn stats_mut(&mut self) -> &mut BoardStats {
        &mut self.stats
    }

    /// The hosted card (for evaluation: its plant's true state).
    pub fn card(&self) -> &C {
        &self.card
    }

    /// The board and its card, taken apart.
    pub fn into_card(self) -> C {
        self.card
    }

    /// The configuration.
    pub fn config(&self) -> &BoardConfig {
        &self.cfg
    }

    /// Sets the MAC address the EEPROM space reports.
    pub fn set_mac(&mut self, mac: [u8; 6]) {
        self.cfg.mac = mac;
    }

    /// Board time, ns since start.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// True while the watchdog status shows a bite.
    pub fn watchdog_bitten(&self) -> bool {
        self.wd_status & watchdog::STATUS_BITTEN != 0
    }

    /// True once after each bite (for the server's log).
    pub fn take_bite(&mut self) -> bool {
        core::mem::take(&mut self.bite_pending)
    }

    /// Board time, ns, of the watchdog's last timer load or pet: with
    /// [`Board::time_ns`] at a bite, how long the host was silent.
    pub fn watchdog_pet_ns(&self) -> u64 {
        self.wd_pet_ns
    }

    /// The last error the hosted card returned, if any.
    pub fn last_card_error(&self) -> Option<&C::Error> {
        self.last_card_error.as_ref()
    }

    /// The reply buffer (valid up to the length [`Board::handle`] returned).
    pub fn reply(&self) -> &[u8] {
        &self.reply
    }

    /// The analog output voltages currently driven, per channel (0 V where the
    /// channel is disabled or its pins are not driven).
    pub fn output_volts(&self) -> [f64; CHANNELS] {
        let mut v = [0.0; CHANNELS];
        for (ch, slot) in v.iter_mut().enumerate() {
            *slot = self.channel_volts(ch);
        }
        v
    }

    /// Per channel, whether its drive is enabled: the channel's enable bit is set and
    /// its not-enable pin is routed to the PWM generator and driven (a watchdog bite
    /// turns the pins into inputs, which releases the drives).
    pub fn drives_enabled(&self) -> [bool; CHANNELS] {
        let mut on = [false; CHANNELS];
        for (ch, slot) in on.iter_mut().enumerate() {
            *slot = self.pwm_enable >> ch & 1 == 1 && self.pin_driven(pwm_enable_pin(ch));
        }
        on
    }

    // ------------------------------------------------------------------------------
    // time

    /// Free-running clock: advances board time to `now_ns`, simulating every plant
    /// period that ended by then (at most `max_steps`; periods beyond are skipped and
    /// counted). The watchdog is evaluated at every period boundary up to `bite_by_ns`
    /// and, if `now_ns <= bite_by_ns`, at `now_ns`.
    ///
    /// `bite_by_ns` is the latest time the board is sure nothing arrived: a server that
    /// has just received a datagram passes the time it started waiting, so a pet that
    /// was queued while the board was not scheduled still counts (call
    /// [`Board::check_watchdog_now`] after handling it).
    pub fn advance_to(&mut self, now_ns: u64, max_steps: u64, bite_by_ns: u64) {
        if now_ns <= self.time_ns {
            return;
        }
        let period = self.cfg.period_ns;
        let mut steps = 0;
        while self.plant_time_ns.saturating_add(period) <= now_ns {
            if steps >= max_steps {
                let behind = (now_ns - self.plant_time_ns) / period;
                self.stats.skipped_steps += behind;
                self.plant_time_ns += behind * period;
                break;
            }
            if self.plant_time_ns > self.time_ns {
                self.time_ns = self.plant_time_ns;
            }
            if self.time_ns <= bite_by_ns {
                self.check_watchdog();
            }
            self.step_plant();
            self.plant_time_ns += period;
            steps += 1;
        }
        self.time_ns = now_ns;
        if now_ns <= bite_by_ns {
            self.check_watchdog();
        }
    }

    /// Evaluates the watchdog at the current board time.
    pub fn check_watchdog_now(&mut self) {
        self.check_watchdog();
    }

    /// Lock-step clock: one plant period for one write transaction.
    fn lock_step(&mut self) {
        self.check_watchdog();
        self.step_plant();
        self.time_ns = self.time_ns.saturating_add(self.cfg.period_ns);
        self.plant_time_ns = self.time_ns;
        self.check_watchdog();
    }

    fn check_watchdog(&mut self) {
        if let Some(deadline) = self.wd_deadline_ns
            && self.time_ns >= deadline
        {
            self.wd_deadline_ns = None;
            self.wd_status |= watchdog::STATUS_BITTEN;
            // Every pin becomes an input: PWM outputs and drive enables stop.
            self.io_ddr = [0; PORTS];
            self.io_open_drain = [0; PORTS];
            self.stats.watchdog_bites += 1;
            self.bite_pending = true;
        }
    }

    fn pin_driven(&self, pin: usize) -> bool {
        let (port, bit) = (pin / PORT_WIDTH, pin % PORT_WIDTH);
        port < PORTS && (self.io_alt[port] & self.io_ddr[port]) >> bit & 1 == 1
    }

    /// The voltage channel `ch` outputs: its PWM duty through the 7I97's offset
    /// filter, if the PWM pin and the enable pin are driven and the channel enabled.
    fn channel_volts(&self, ch: usize) -> f64 {
        let enabled = self.pwm_enable >> ch & 1 == 1
            && self.pin_driven(pwm_out_pin(ch))
            && self.pin_driven(pwm_enable_pin(ch));
        if !enabled {
            return 0.0;
        }
        let mode = self.pwm_mode[ch];
        let bits = pwmgen::width_bits(mode);
        let value = self.pwm_value[ch];
        let dir = value & pwmgen::VALUE_DIR != 0;
        let half = f64::from(1u32 << (bits - 1));
        let range = self.cfg.identity.analog_range_v;
        let code = match (mode >> 3) & 3 {
            // PWM (or PDM) on the analog pin.
            0 | 3 => f64::from(pwmgen::analog_code(value, bits)),
            // Direction on the analog pin: a rail.
            1 => {
                if dir {
                    half
                } else {
                    -half
                }
            }
            // Up/down: the up pulses only.
            _ => {
                if dir {
                    -half
                } else {
                    f64::from(pwmgen::analog_code(value, bits))
                }
            }
        };
        code * range / half
    }

    fn step_plant(&mut self) {
        let mut cmd = Command::zero(self.card_axes);
        for (ch, v) in cmd.dac_v.iter_mut().enumerate().take(self.card_axes) {
            *v = self.channel_volts(ch);
        }
        if let Err(e) = self.card.write(&cmd) {
            self.card_error(e);
        }
        if let Err(e) = self.card.wait_tick() {
            self.card_error(e);
        }
        if let Err(e) = self.card.read(&mut self.fb) {
            self.card_error(e);
        }
        self.stats.plant_steps += 1;
        self.latch_encoders();
        if let Some(hook) = self.step_hook.as_mut() {
            let end = self.plant_time_ns + self.cfg.period_ns;
            hook(&self.card, end);
        }
    }

    /// Installs `hook`, called after every plant period with the hosted card (for an
    /// evaluation-only view of its plant, e.g. the true joint state a runner records
    /// beside the encoder counts) and the board time at the end of the period, ns.
    pub fn set_step_hook(&mut self, hook: StepHook<C>) {
        self.step_hook = Some(hook);
    }

    fn card_error(&mut self, e: C::Error) {
        self.stats.card_errors += 1;
        if self.last_card_error.is_none() || self.card.state() == CardState::Faulted {
            self.last_card_error = Some(e);
        }
    }

    fn tsc(&self) -> u16 {
        let div = if self.enc_ts_div & 0x8000 != 0 {
            1
        } else {
            u128::from(self.enc_ts_div & 0xFFFF) + 2
        };
        let clock = u128::from(self.cfg.identity.idrom.clock_low_hz);
        (u128::from(self.time_ns) * clock / 1_000_000_000 / div) as u16
    }

    fn latch_encoders(&mut self) {
        let stamp = self.tsc();
        for ch in 0..CHANNELS {
            let raw = if ch < self.card_axes {
                self.fb.raw_counts[ch]
            } else {
                0
            };
            let count = raw.wrapping_sub(self.enc_offset[ch]) as u16;
            if count != self.enc_count[ch] {
                self.enc_count[ch] = count;
                self.enc_stamp[ch] = stamp;
            }
        }
    }

    // ------------------------------------------------------------------------------
    // register file

    /// Access rights of the 32-bit register at `a` in the HostMot2 space.
    fn hm2_access(&self, a: u16) -> Access {
        let per = |base: u16, reg: u16, n: usize| -> bool {
            let start = base + reg * REGISTER_STRIDE;
            a >= start && a < start + n as u16 * INSTANCE_STRIDE
        };
        if (ADDR_IOCOOKIE..=ADDR_IDROM_OFFSET).contains(&a) {
            return Access::ReadOnly;
        }
        if (IDROM_OFFSET..IDROM_OFFSET + ROM_BYTES).contains(&a) {
            return Access::ReadOnly;
        }
        if a == WATCHDOG_BASE
            || a == WATCHDOG_BASE + REGISTER_STRIDE
            || a == WATCHDOG_BASE + 2 * REGISTER_STRIDE
        {
            return Access::ReadWrite;
        }
        if (0..5).any(|r| per(IOPORT_BASE, r, PORTS)) {
            return Access::ReadWrite;
        }
        if per(ENCODER_BASE, u16::from(encoder::COUNT), CHANNELS)
            || per(ENCODER_BASE, u16::from(encoder::LATCH_CONTROL), CHANNELS)
            || per(ENCODER_BASE, u16::from(encoder::TS_DIV), 1)
            || per(ENCODER_BASE, u16::from(encoder::FILTER_RATE), 1)
        {
            return Access::ReadWrite;
        }
        if per(ENCODER_BASE, u16::from(encoder::TS_COUNT), 1) {
            return Access::ReadOnly;
        }
        if per(PWMGEN_BASE, u16::from(pwmgen::VALUE), CHANNELS)
            || per(PWMGEN_BASE, u16::from(pwmgen::MODE), CHANNELS)
            || (2..5).any(|r| per(PWMGEN_BASE, r, 1))
        {
            return Access::ReadWrite;
        }
        Access::Unmapped
    }

    /// Splits `a` into (module register index, instance) for a module at `base`.
    fn module_reg(a: u16, base: u16) -> (u16, usize) {
        let off = a - base;
        (
            off / REGISTER_STRIDE,
            usize::from(off % REGISTER_STRIDE / INSTANCE_STRIDE),
        )
    }

    fn hm2_read(&mut self, a: u16) -> u32 {
        if self.hm2_access(a) == Access::Unmapped {
            self.stats.unmapped_accesses += 1;
            return 0;
        }
        match a {
            ADDR_IOCOOKIE => return IOCOOKIE,
            ADDR_CONFIG_NAME => {
                return u32::from_le_bytes([
                    CONFIG_NAME[0],
                    CONFIG_NAME[1],
                    CONFIG_NAME[2],
                    CONFIG_NAME[3],
                ]);
            }
            0x0108 => {
                return u32::from_le_bytes([
                    CONFIG_NAME[4],
                    CONFIG_NAME[5],
                    CONFIG_NAME[6],
                    CONFIG_NAME[7],
                ]);
            }
            ADDR_IDROM_OFFSET => return u32::from(IDROM_OFFSET),
            _ => {}
        }
        if (IDROM_OFFSET..IDROM_OFFSET + ROM_BYTES).contains(&a) {
            return self.rom[usize::from((a - IDROM_OFFSET) / 4)];
        }
        if (WATCHDOG_BASE..IOPORT_BASE).contains(&a) {
            return match Self::module_reg(a, WATCHDOG_BASE).0 {
                0 => self.wd_timer,
                1 => self.wd_status,
                _ => 0,
            };
        }
        if (IOPORT_BASE..ENCODER_BASE).contains(&a) {
            let (r, p) = Self::module_reg(a, IOPORT_BASE);
            return match u8::try_from(r).unwrap_or(u8::MAX) {
                regmap::ioport::DATA => {
                    // Outputs read back what they drive; inputs read high (pull-ups).
                    let driven = self.io_ddr[p];
                    ((self.io_out[p] & driven) | (!driven)) & PORT_MASK
                }
                regmap::ioport::DDR => self.io_ddr[p],
                regmap::ioport::ALT_SOURCE => self.io_alt[p],
                regmap::ioport::OPEN_DRAIN => self.io_open_drain[p],
                _ => self.io_invert[p],
            };
        }
        if (ENCODER_BASE..PWMGEN_BASE).contains(&a) {
            let (r, ch) = Self::module_reg(a, ENCODER_BASE);
            return match u8::try_from(r).unwrap_or(u8::MAX) {
                encoder::COUNT => {
                    u32::from(self.enc_count[ch]) | u32::from(self.enc_stamp[ch]) << 16
                }
                encoder::LATCH_CONTROL => {
                    // Live A/B from the count's quadrature phase (Gray code); the
                    // index never fires, so nothing is ever latched.
                    let c = u32::from(self.enc_count[ch]);
                    let gray = (c ^ (c >> 1)) & 3;
                    (self.enc_control[ch] & 0xFFF8) | gray
                }
                encoder::TS_DIV => self.enc_ts_div,
                encoder::TS_COUNT => u32::from(self.tsc()),
                _ => self.enc_filter,
            };
        }
        let (r, ch) = Self::module_reg(a, PWMGEN_BASE);
        match u8::try_from(r).unwrap_or(u8::MAX) {
            pwmgen::VALUE => self.pwm_value[ch],
            pwmgen::MODE => self.pwm_mode[ch],
            pwmgen::PWM_RATE => self.pwm_rate,
            pwmgen::PDM_RATE => self.pdm_rate,
            _ => self.pwm_enable,
        }
    }

    fn wd_reload(&mut self) {
        self.wd_pet_ns = self.time_ns;
        self.wd_deadline_ns = if self.wd_timer & watchdog::TIMER_DISABLE != 0 {
            None
        } else {
            let clock = u128::from(self.cfg.identity.idrom.clock_low_hz.max(1));
            let ns = (u128::from(self.wd_timer) + 1) * 1_000_000_000 / clock;
            Some(
                self.time_ns
                    .saturating_add(ns.max(1).min(u128::from(u64::MAX)) as u64),
            )
        };
    }

    fn hm2_write(&mut self, a: u16, v: u32) {
        match self.hm2_access(a) {
            Access::ReadOnly => {
                self.stats.ignored_writes += 1;
                return;
            }
            Access::Unmapped => {
                self.stats.unmapped_accesses += 1;
                return;
            }
            Access::ReadWrite => {}
        }
        if (WATCHDOG_BASE..IOPORT_BASE).contains(&a) {
            match Self::module_reg(a, WATCHDOG_BASE).0 {
                0 => {
                    self.wd_timer = v;
                    self.wd_reload();
                }
                1 => self.wd_status = v & watchdog::STATUS_BITTEN,
                _ => {
                    if v >> 24 == watchdog::RESET_COOKIE >> 24 {
                        self.wd_reload();
                    }
                }
            }
            return;
        }
        if (IOPORT_BASE..ENCODER_BASE).contains(&a) {
            let (r, p) = Self::module_reg(a, IOPORT_BASE);
            let v = v & PORT_MASK;
            match u8::try_from(r).unwrap_or(u8::MAX) {
                regmap::ioport::DATA => self.io_out[p] = v,
                regmap::ioport::DDR => self.io_ddr[p] = v,
                regmap::ioport::ALT_SOURCE => self.io_alt[p] = v,
                regmap::ioport::OPEN_DRAIN => self.io_open_drain[p] = v,
                _ => self.io_invert[p] = v,
            }
            return;
        }
        if (ENCODER_BASE..PWMGEN_BASE).contains(&a) {
            let (r, ch) = Self::module_reg(a, ENCODER_BASE);
            match u8::try_from(r).unwrap_or(u8::MAX) {
                encoder::COUNT => {
                    // Writing the counter clears it.
                    let raw = if ch < self.card_axes {
                        self.fb.raw_counts[ch]
                    } else {
                        0
                    };
                    self.enc_offset[ch] = raw;
                    self.enc_count[ch] = 0;
                }
                encoder::LATCH_CONTROL => self.enc_control[ch] = v & 0xFFFF,
                encoder::TS_DIV => self.enc_ts_div = v & 0xFFFF,
                _ => self.enc_filter = v & 0xFFFF,
            }
            return;
        }
        let (r, ch) = Self::module_reg(a, PWMGEN_BASE);
        match u8::try_from(r).unwrap_or(u8::MAX) {
            pwmgen::VALUE => self.pwm_value[ch] = v,
            pwmgen::MODE => self.pwm_mode[ch] = v & 0x3F,
            pwmgen::PWM_RATE => self.pwm_rate = v & 0xFFFF,
            pwmgen::PDM_RATE => self.pdm_rate = v & 0xFFFF,
            _ => self.pwm_enable = v & ((1 << CHANNELS) - 1),
        }
    }

    fn space16_size(space: Space) -> Option<u16> {
        match space {
            Space::EthEeprom => Some(eeprom_space::SIZE),
            Space::Timer => Some(timer_space::SIZE),
            Space::CommCtrl => Some(comm_space::SIZE),
            Space::BoardInfo => Some(board_info_space::SIZE),
            _ => None,
        }
    }

    fn read16(&self, space: Space, a: u16) -> u16 {
        match space {
            Space::EthEeprom => {
                let m = self.cfg.mac;
                match a {
                    // Lowest MAC bytes first, so that the six bytes read back reversed.
                    eeprom_space::MAC => u16::from_le_bytes([m[5], m[4]]),
                    0x04 => u16::from_le_bytes([m[3], m[2]]),
                    0x06 => u16::from_le_bytes([m[1], m[0]]),
                    x if (eeprom_space::NAME..eeprom_space::NAME + 16).contains(&x) => {
                        let n = &self.cfg.identity.board_name;
                        let i = usize::from(x - eeprom_space::NAME);
                        u16::from_le_bytes([n[i], n[i + 1]])
                    }
                    _ => 0,
                }
            }
            Space::Timer => {
                if a == timer_space::US_TIMESTAMP {
                    (self.time_ns / 1_000) as u16
                } else {
                    self.timer_regs[usize::from(a / 2)]
                }
            }
            Space::CommCtrl => {
                let s = &self.stats;
                let v = match a {
                    comm_space::PARSE_ERRORS => {
                        s.rejected_total() - s.rejected_for(Reject::OutOfRange)
                    }
                    comm_space::MEM_ERRORS => s.rejected_for(Reject::OutOfRange),
                    comm_space::WRITE_ERRORS => s.rejected_for(Reject::ReadOnlySpace),
                    comm_space::RX_PACKETS | comm_space::RX_UDP => s.received,
                    comm_space::RX_BAD => s.rejected_total(),
                    comm_space::TX_PACKETS | comm_space::TX_UDP => s.replies_sent,
                    comm_space::TX_BAD => s.send_errors,
                    _ => u64::from(self.comm_regs[usize::from(a / 2)]),
                };
                v as u16
            }
            _ => {
                // Board info.
                match a {
                    x if x < 16 => {
                        let n = &self.cfg.identity.board_name;
                        let i = usize::from(x);
                        u16::from_le_bytes([n[i], n[i + 1]])
                    }
                    board_info_space::LBP16_VERSION => 3,
                    board_info_space::FIRMWARE_VERSION => 16,
                    _ => 0,
                }
            }
        }
    }

    fn write16(&mut self, space: Space, a: u16, v: u16) {
        match space {
            Space::Timer => {
                if a != timer_space::US_TIMESTAMP {
                    self.timer_regs[usize::from(a / 2)] = v;
                }
            }
            Space::CommCtrl => match a {
                comm_space::LED_MODE
                | comm_space::DEBUG_LED_PTR
                | comm_space::SCRATCH
                | comm_space::WRITE_ENABLE => self.comm_regs[usize::from(a / 2)] = v,
                _ => self.stats.ignored_writes += 1,
            },
            _ => self.stats.ignored_writes += 1,
        }
    }

    // ------------------------------------------------------------------------------
    // datagrams

    /// Checks one command at `pos`; returns (command, address, bytes it occupies in the
    /// request).
    fn check(&self, d: &[u8], pos: usize) -> Result<(LbpCommand, u16, usize), Reject> {
        if d.len() - pos < 2 {
            return Err(Reject::Truncated);
        }
        let cmd = LbpCommand::decode(le_u16(d, pos));
        if !cmd.has_addr {
            return Err(Reject::NoAddress);
        }
        if d.len() - pos < 4 {
            return Err(Reject::Truncated);
        }
        let addr = le_u16(d, pos + 2);
        if cmd.info {
            return Err(Reject::InfoArea);
        }
        if cmd.count == 0 {
            return Err(Reject::ZeroCount);
        }
        let width = match cmd.space {
            Space::Hm2 => Width::W32,
            s if Self::space16_size(s).is_some() => Width::W16,
            _ => return Err(Reject::UnknownSpace),
        };
        if cmd.width != width {
            return Err(Reject::BadWidth);
        }
        let bytes = width.bytes() as u32;
        let step = if cmd.auto_inc { bytes } else { 0 };
        let last = u32::from(addr) + step * (u32::from(cmd.count) - 1);
        if last > u32::from(u16::MAX) {
            return Err(Reject::OutOfRange);
        }
        if u32::from(addr) % bytes != 0 {
            return Err(Reject::Unaligned);
        }
        for k in 0..u32::from(cmd.count) {
            let a = (u32::from(addr) + step * k) as u16;
            // Every address of the HostMot2 space exists (unmapped ones read 0); the
            // small 16-bit spaces end at their size.
            let mapped = match cmd.space {
                Space::Hm2 => true,
                s => Self::space16_size(s).is_some_and(|size| u32::from(a) + 2 <= u32::from(size)),
            };
            if !mapped {
                return Err(Reject::OutOfRange);
            }
            if step == 0 {
                break;
            }
        }
        let mut used = 4;
        if cmd.write {
            if !matches!(cmd.space, Space::Hm2 | Space::Timer | Space::CommCtrl) {
                return Err(Reject::ReadOnlySpace);
            }
            let data = cmd.data_bytes();
            if d.len() - pos - 4 < data {
                return Err(Reject::Truncated);
            }
            used += data;
        }
        Ok((cmd, addr, used))
    }

    /// Handles one datagram: validates all of it first (a datagram with any bad
    /// command is rejected whole, with no effect, and counted), then executes its
    /// commands in order. In lock-step, a write transaction then advances the plant by
    /// one period. Never panics, whatever the bytes.
    pub fn handle(&mut self, d: &[u8]) -> Handled {
        self.stats.received += 1;
        let reject = |s: &mut BoardStats, r| {
            s.reject(r);
            Handled::Rejected(r)
        };
        if d.is_empty() {
            return reject(&mut self.stats, Reject::Empty);
        }
        if d.len() > MAX_DATAGRAM {
            return reject(&mut self.stats, Reject::TooLarge);
        }
        // Pass 1: validate.
        let mut pos = 0;
        let mut reply_len = 0usize;
        // A datagram holds at most MAX_DATAGRAM / 4 commands: the loop is bounded.
        while pos < d.len() {
            match self.check(d, pos) {
                Ok((cmd, _, used)) => {
                    if !cmd.write {
                        reply_len += cmd.data_bytes();
                        if reply_len > MAX_DATAGRAM {
                            return reject(&mut self.stats, Reject::ReplyTooLarge);
                        }
                    }
                    pos += used;
                }
                Err(r) => return reject(&mut self.stats, r),
            }
        }
        // Pass 2: execute.
        let mut pos = 0;
        let mut out = 0usize;
        let mut tick = false;
        while pos < d.len() {
            let Ok((cmd, addr, used)) = self.check(d, pos) else {
                break; // unreachable: validated above
            };
            let bytes = cmd.width.bytes() as u16;
            let step = if cmd.auto_inc { bytes } else { 0 };
            for k in 0..u16::from(cmd.count) {
                let a = addr + step * k;
                let data_at = pos + 4 + usize::from(k) * usize::from(bytes);
                match (cmd.space, cmd.write) {
                    (Space::Hm2, false) => {
                        let v = self.hm2_read(a);
                        self.reply[out..out + 4].copy_from_slice(&v.to_le_bytes());
                        out += 4;
                    }
                    (Space::Hm2, true) => {
                        let v = le_u32(d, data_at);
                        self.hm2_write(a, v);
                    }
                    (s, false) => {
                        let v = self.read16(s, a);
                        self.reply[out..out + 2].copy_from_slice(&v.to_le_bytes());
                        out += 2;
                    }
                    (s, true) => {
                        let v = le_u16(d, data_at);
                        if s == Space::Timer && a == timer_space::WRITE_CONFIRM {
                            tick = true;
                        }
                        self.write16(s, a, v);
                    }
                }
            }
            pos += used;
        }
        self.stats.accepted += 1;
        if tick {
            self.stats.write_transactions += 1;
            if self.cfg.clock == Clock::LockStep {
                self.lock_step();
            }
        }
        if out > 0 {
            Handled::Reply(out)
        } else {
            Handled::NoReply
        }
    }
}

impl<C: MotionCard> core::fmt::Debug for Board<C> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Board")
            .field("clock", &self.cfg.clock)
            .field("time_ns", &self.time_ns)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PlantKind, SimSetup};
    use servolab_hal_hm2eth::lbp16::Packet;

    fn board(clock: Clock) -> Board<crate::HostedSimCard> {
        let mut cfg = BoardConfig::new(clock, 1_000_000);
        cfg.mac = [0x02, 0x11, 0x22, 0x33, 0x44, 0x55];
        Board::new(cfg, SimSetup::new(PlantKind::Motor).build().unwrap()).unwrap()
    }

    fn reply(b: &mut Board<crate::HostedSimCard>, d: &[u8]) -> Vec<u8> {
        match b.handle(d) {
            Handled::Reply(n) => b.reply()[..n].to_vec(),
            other => panic!("{other:?}"),
        }
    }

    /// LinuxCNC's MAC read (command 0x4983 at 0x0002, six bytes) returns the MAC in
    /// reverse byte order, which hm2_eth reverses back.
    #[test]
    fn mac_read_returns_the_mac_reversed() {
        let mut b = board(Clock::LockStep);
        let r = reply(&mut b, &[0x83, 0x49, 0x02, 0x00]);
        assert_eq!(r, vec![0x55, 0x44, 0x33, 0x22, 0x11, 0x02]);
    }

    /// What LinuxCNC reads before registering a board: the board name, the cookie and
    /// configuration name, the IDROM offset and header, the module descriptors (ended
    /// by gtag 0) and pin descriptors (all IOPort primaries).
    #[test]
    fn identification_reads() {
        let mut b = board(Clock::LockStep);
        let name = reply(&mut b, &[0x88, 0x5D, 0x00, 0x00]);
        assert_eq!(&name[..5], b"7I97\0");
        let mut p = Packet::new();
        p.read_hm2(0x0100, 4).unwrap();
        let id = reply(&mut b, p.bytes());
        assert_eq!(le_u32(&id, 0), IOCOOKIE);
        assert_eq!(&id[4..12], b"HOSTMOT2");
        assert_eq!(le_u32(&id, 12), 0x0400);
        p.clear();
        p.read_hm2(0x0400, 16).unwrap();
        let idrom = reply(&mut b, p.bytes());
        let mut w = [0u32; 16];
        for (k, v) in w.iter_mut().enumerate() {
            *v = le_u32(&idrom, 4 * k);
        }
        let idrom = regmap::Idrom::from_words(&w);
        assert_eq!(
            (
                idrom.idrom_type,
                idrom.io_ports,
                idrom.port_width,
                idrom.io_width
            ),
            (3, 3, 17, 51)
        );
        p.clear();
        p.read_hm2(0x0440, 15).unwrap();
        let mds = reply(&mut b, p.bytes());
        let tags: Vec<u8> = (0..5).map(|k| mds[12 * k]).collect();
        assert_eq!(tags, vec![2, 3, 4, 6, 0]);
        p.clear();
        p.read_hm2(0x0600, 51).unwrap();
        let pins = reply(&mut b, p.bytes());
        assert!((0..51).all(|k| pins[4 * k + 3] == regmap::gtag::IOPORT));
    }

    /// In lock-step, a datagram writing the write-confirmation counter advances the
    /// plant one period; other datagrams do not; the microsecond timer follows.
    #[test]
    fn lock_step_advances_one_period_per_write_transaction() {
        let mut b = board(Clock::LockStep);
        let mut p = Packet::new();
        p.write_hm2(0x4000, &[0x0800_0000]).unwrap();
        assert_eq!(b.handle(p.bytes()), Handled::NoReply);
        assert_eq!(b.time_ns(), 0);
        p.write_u32_as_u16(Space::Timer, timer_space::WRITE_CONFIRM, 1)
            .unwrap();
        b.handle(p.bytes());
        b.handle(p.bytes());
        assert_eq!(b.time_ns(), 2_000_000);
        assert_eq!(b.stats().plant_steps, 2);
        let r = reply(&mut b, &[0x81, 0x51, 0x00, 0x00]);
        assert_eq!(u16::from_le_bytes([r[0], r[1]]), 2_000, "microseconds");
    }

    fn enable_channel0(b: &mut Board<crate::HostedSimCard>, value: u32) {
        let mut p = Packet::new();
        // PWM pin 0 and enable pin 6 routed to the PWM generator and driven.
        p.write_hm2(IOPORT_BASE + 0x200, &[1 | 1 << 6]).unwrap();
        p.write_hm2(IOPORT_BASE + 0x100, &[1 | 1 << 6]).unwrap();
        p.write_hm2(PWMGEN_BASE + 0x100, &[3]).unwrap(); // 12-bit PWM
        p.write_hm2(PWMGEN_BASE, &[value]).unwrap();
        p.write_hm2(PWMGEN_BASE + 0x400, &[1]).unwrap();
        b.handle(p.bytes());
    }

    /// The analog output is the PWM duty in offset form, and only when the channel is
    /// enabled and its pins are driven.
    #[test]
    fn analog_output_follows_duty_enable_and_pins() {
        let mut b = board(Clock::LockStep);
        assert_eq!(b.output_volts()[0], 0.0);
        enable_channel0(&mut b, pwmgen::analog_value(1024, 12));
        assert_eq!(b.output_volts()[0], 5.0);
        enable_channel0(&mut b, pwmgen::analog_value(-2048, 12));
        assert_eq!(b.output_volts()[0], -10.0);
        let mut p = Packet::new();
        p.write_hm2(PWMGEN_BASE + 0x400, &[0]).unwrap();
        b.handle(p.bytes());
        assert_eq!(b.output_volts()[0], 0.0, "disabled");
    }

    /// A bite (timer expired) sets the status bit and turns every pin into an input,
    /// which drops the outputs; a pet before the deadline prevents it; writing 0 to the
    /// status clears it.
    #[test]
    fn watchdog_bite_drops_the_outputs() {
        let mut b = board(Clock::LockStep);
        enable_channel0(&mut b, pwmgen::analog_value(1024, 12));
        let mut arm = Packet::new();
        // 2.5 ms at 100 MHz
        arm.write_hm2(WATCHDOG_BASE, &[249_999]).unwrap();
        b.handle(arm.bytes());
        let mut tick = Packet::new();
        tick.write_u32_as_u16(Space::Timer, timer_space::WRITE_CONFIRM, 1)
            .unwrap();
        let mut pet_tick = Packet::new();
        pet_tick
            .write_hm2(WATCHDOG_BASE + 0x200, &[watchdog::RESET_COOKIE])
            .unwrap();
        pet_tick
            .write_u32_as_u16(Space::Timer, timer_space::WRITE_CONFIRM, 1)
            .unwrap();
        for _ in 0..10 {
            b.handle(pet_tick.bytes());
        }
        assert!(!b.watchdog_bitten());
        assert_eq!(b.output_volts()[0], 5.0);
        // The last pet came at the start of the last period: 1 ms ago.
        b.handle(tick.bytes());
        assert!(!b.watchdog_bitten(), "2 ms after the last pet");
        b.handle(tick.bytes());
        assert!(b.watchdog_bitten(), "3 ms after the last pet");
        assert_eq!(
            b.time_ns() - b.watchdog_pet_ns(),
            3_000_000,
            "the silence a bite log reports"
        );
        assert_eq!(b.output_volts()[0], 0.0);
        assert_eq!(b.stats().watchdog_bites, 1);
        let mut clear = Packet::new();
        clear.write_hm2(WATCHDOG_BASE + 0x100, &[0]).unwrap();
        b.handle(clear.bytes());
        assert!(!b.watchdog_bitten());
    }

    /// Reads of addresses without a register return 0, writes there change nothing,
    /// and both are counted; writes to read-only registers are ignored and counted.
    #[test]
    fn unmapped_and_read_only_accesses() {
        let mut b = board(Clock::LockStep);
        let mut p = Packet::new();
        p.write_hm2(0x0000, &[0xDEAD_BEEF]).unwrap();
        p.write_hm2(0x0100, &[0]).unwrap();
        p.read_hm2(0x0000, 1).unwrap();
        p.read_hm2(0x0100, 1).unwrap();
        let r = reply(&mut b, p.bytes());
        assert_eq!((le_u32(&r, 0), le_u32(&r, 4)), (0, IOCOOKIE));
        assert_eq!(b.stats().unmapped_accesses, 2);
        assert_eq!(b.stats().ignored_writes, 1);
    }

    /// A datagram with one bad command has no effect at all, even if its first
    /// commands were good.
    #[test]
    fn a_bad_command_rejects_the_whole_datagram() {
        let mut b = board(Clock::LockStep);
        let mut p = Packet::new();
        p.write_hm2(PWMGEN_BASE + 0x400, &[1]).unwrap();
        let mut d = p.bytes().to_vec();
        d.extend_from_slice(&[0x81, 0x02, 0x00, 0x00]); // no address bit
        assert_eq!(b.handle(&d), Handled::Rejected(Reject::NoAddress));
        let mut q = Packet::new();
        q.read_hm2(PWMGEN_BASE + 0x400, 1).unwrap();
        assert_eq!(le_u32(&reply(&mut b, q.bytes()), 0), 0);
    }
}
