//! The HostMot2 register map: identification, the IDROM with its module and pin
//! descriptors, and the registers of the four modules this driver uses (watchdog,
//! IOPort, QCOUNT encoder, PWMGen). Shared with the simulated board
//! (`servolab-hm2-board`), so both sides agree on one definition.
//!
//! Addresses are byte addresses in LBP16 space 0; every register is 32 bits wide.
//!
//! | address | register |
//! |---|---|
//! | `0x0100` | I/O cookie, always `0x55AACAFE` |
//! | `0x0104` | configuration name, 8 ASCII bytes `HOSTMOT2` |
//! | `0x010C` | offset of the IDROM (low 16 bits), normally `0x0400` |
//! | IDROM + 0 | the 16-word IDROM header ([`Idrom`]) |
//! | IDROM + `offset_to_modules` | module descriptors, 3 words each, ended by gtag 0 ([`ModuleDescriptor`]) |
//! | IDROM + `offset_to_pin_desc` | one word per I/O pin ([`PinDescriptor`]) |
//!
//! A module's register `r` of instance `i` is at
//! `base + r * register_stride + i * instance_stride` when bit `r` of the descriptor's
//! multiple-register map is set (one register per instance), and at
//! `base + r * register_stride` otherwise (one register for the whole module). The
//! strides come from the IDROM, selected by the descriptor ([`ModuleDescriptor::register_addr`]).

/// Address of the I/O cookie.
pub const ADDR_IOCOOKIE: u16 = 0x0100;
/// The I/O cookie value.
pub const IOCOOKIE: u32 = 0x55AA_CAFE;
/// Address of the 8-byte configuration name.
pub const ADDR_CONFIG_NAME: u16 = 0x0104;
/// The configuration name.
pub const CONFIG_NAME: [u8; 8] = *b"HOSTMOT2";
/// Address of the IDROM offset word.
pub const ADDR_IDROM_OFFSET: u16 = 0x010C;
/// Most module descriptors the driver reads before giving up on the terminator.
pub const MAX_MODULE_DESCRIPTORS: usize = 48;
/// Most pins (pin descriptors) the driver accepts.
pub const MAX_PINS: usize = 144;

/// General function tags (module types) of the HostMot2 firmware that matter here.
pub mod gtag {
    /// Watchdog timer.
    pub const WATCHDOG: u8 = 2;
    /// General-purpose I/O ports (the pin multiplexer).
    pub const IOPORT: u8 = 3;
    /// Quadrature counter (QCOUNT) with timestamps.
    pub const ENCODER: u8 = 4;
    /// Step/direction generator (not used).
    pub const STEPGEN: u8 = 5;
    /// PWM generator.
    pub const PWMGEN: u8 = 6;
    /// Multiplexed quadrature counter: same registers as [`ENCODER`].
    pub const MUXED_ENCODER: u8 = 12;
    /// Multiplexed-encoder select lines.
    pub const MUXED_ENCODER_SEL: u8 = 13;
}

/// The IDROM header (IDROM type 2 or 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Idrom {
    /// IDROM format, 2 or 3.
    pub idrom_type: u32,
    /// Offset of the module descriptors from the IDROM start, bytes.
    pub offset_to_modules: u32,
    /// Offset of the pin descriptors from the IDROM start, bytes.
    pub offset_to_pin_desc: u32,
    /// Board name, 8 ASCII bytes, not terminated (e.g. `MESA7I97`).
    pub board_name: [u8; 8],
    /// FPGA size code.
    pub fpga_size: u32,
    /// FPGA pin count.
    pub fpga_pins: u32,
    /// Number of I/O ports (connectors).
    pub io_ports: u32,
    /// Total I/O pins (`io_ports * port_width`).
    pub io_width: u32,
    /// Pins per port.
    pub port_width: u32,
    /// Low clock (timers, encoders, watchdog), Hz.
    pub clock_low_hz: u32,
    /// High clock (PWM), Hz.
    pub clock_high_hz: u32,
    /// Instance strides selectable by descriptors, bytes.
    pub instance_stride: [u32; 2],
    /// Register strides selectable by descriptors, bytes.
    pub register_stride: [u32; 2],
}

impl Idrom {
    /// Words in the header (64 bytes).
    pub const WORDS: usize = 16;

    /// Decodes the header from its words.
    pub fn from_words(w: &[u32; Self::WORDS]) -> Idrom {
        let mut name = [0u8; 8];
        name[..4].copy_from_slice(&w[3].to_le_bytes());
        name[4..].copy_from_slice(&w[4].to_le_bytes());
        Idrom {
            idrom_type: w[0],
            offset_to_modules: w[1],
            offset_to_pin_desc: w[2],
            board_name: name,
            fpga_size: w[5],
            fpga_pins: w[6],
            io_ports: w[7],
            io_width: w[8],
            port_width: w[9],
            clock_low_hz: w[10],
            clock_high_hz: w[11],
            instance_stride: [w[12], w[13]],
            register_stride: [w[14], w[15]],
        }
    }

    /// Encodes the header.
    pub fn to_words(&self) -> [u32; Self::WORDS] {
        let n = &self.board_name;
        [
            self.idrom_type,
            self.offset_to_modules,
            self.offset_to_pin_desc,
            u32::from_le_bytes([n[0], n[1], n[2], n[3]]),
            u32::from_le_bytes([n[4], n[5], n[6], n[7]]),
            self.fpga_size,
            self.fpga_pins,
            self.io_ports,
            self.io_width,
            self.port_width,
            self.clock_low_hz,
            self.clock_high_hz,
            self.instance_stride[0],
            self.instance_stride[1],
            self.register_stride[0],
            self.register_stride[1],
        ]
    }
}

/// One module descriptor (three words).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModuleDescriptor {
    /// General function tag ([`gtag`]); 0 ends the list.
    pub gtag: u8,
    /// Module version.
    pub version: u8,
    /// Clock: 1 = the IDROM's low clock, 2 = its high clock.
    pub clock_tag: u8,
    /// Number of instances.
    pub instances: u8,
    /// Address of register 0 of instance 0.
    pub base_address: u16,
    /// Registers per instance.
    pub num_registers: u8,
    /// Stride selectors: low nibble picks the register stride, high nibble the
    /// instance stride (0 or 1, into the IDROM's pairs).
    pub strides: u8,
    /// Bit `r` set: register `r` exists once per instance.
    pub multiple_registers: u32,
}

impl ModuleDescriptor {
    /// Decodes a descriptor from its words.
    pub fn from_words(w: [u32; 3]) -> ModuleDescriptor {
        ModuleDescriptor {
            gtag: w[0] as u8,
            version: (w[0] >> 8) as u8,
            clock_tag: (w[0] >> 16) as u8,
            instances: (w[0] >> 24) as u8,
            base_address: w[1] as u16,
            num_registers: (w[1] >> 16) as u8,
            strides: (w[1] >> 24) as u8,
            multiple_registers: w[2],
        }
    }

    /// Encodes the descriptor.
    pub fn to_words(&self) -> [u32; 3] {
        [
            u32::from(self.gtag)
                | u32::from(self.version) << 8
                | u32::from(self.clock_tag) << 16
                | u32::from(self.instances) << 24,
            u32::from(self.base_address)
                | u32::from(self.num_registers) << 16
                | u32::from(self.strides) << 24,
            self.multiple_registers,
        ]
    }

    /// The register stride this descriptor selects, bytes (None for a bad selector).
    pub fn register_stride(&self, idrom: &Idrom) -> Option<u32> {
        match self.strides & 0x0F {
            0 => Some(idrom.register_stride[0]),
            1 => Some(idrom.register_stride[1]),
            _ => None,
        }
    }

    /// The instance stride this descriptor selects, bytes (None for a bad selector).
    pub fn instance_stride(&self, idrom: &Idrom) -> Option<u32> {
        match self.strides >> 4 {
            0 => Some(idrom.instance_stride[0]),
            1 => Some(idrom.instance_stride[1]),
            _ => None,
        }
    }

    /// The clock this module runs from, Hz (None for a bad clock tag).
    pub fn clock_hz(&self, idrom: &Idrom) -> Option<u32> {
        match self.clock_tag {
            1 => Some(idrom.clock_low_hz),
            2 => Some(idrom.clock_high_hz),
            _ => None,
        }
    }

    /// Address of register `reg` of `instance`, or None if the register or instance
    /// does not exist or the address leaves the 16-bit space.
    pub fn register_addr(&self, idrom: &Idrom, reg: u8, instance: u8) -> Option<u16> {
        if reg >= self.num_registers || instance >= self.instances {
            return None;
        }
        let rs = u64::from(self.register_stride(idrom)?);
        let is = u64::from(self.instance_stride(idrom)?);
        let per_instance = self.multiple_registers >> reg & 1 == 1;
        if !per_instance && instance != 0 {
            return None;
        }
        let addr = u64::from(self.base_address)
            + u64::from(reg) * rs
            + if per_instance {
                u64::from(instance) * is
            } else {
                0
            };
        u16::try_from(addr).ok()
    }
}

/// One pin descriptor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PinDescriptor {
    /// Which pin of the secondary function; bit 7 set for an output.
    pub sec_pin: u8,
    /// Secondary function tag ([`gtag`]), 0 for none.
    pub sec_tag: u8,
    /// Secondary function instance (0x80 and up: shared by all instances).
    pub sec_unit: u8,
    /// Primary function tag, always [`gtag::IOPORT`].
    pub primary_tag: u8,
}

impl PinDescriptor {
    /// Decodes a pin descriptor word.
    pub fn from_word(w: u32) -> PinDescriptor {
        PinDescriptor {
            sec_pin: w as u8,
            sec_tag: (w >> 8) as u8,
            sec_unit: (w >> 16) as u8,
            primary_tag: (w >> 24) as u8,
        }
    }

    /// Encodes the descriptor.
    pub fn to_word(&self) -> u32 {
        u32::from(self.sec_pin)
            | u32::from(self.sec_tag) << 8
            | u32::from(self.sec_unit) << 16
            | u32::from(self.primary_tag) << 24
    }

    /// True when the secondary function drives this pin (an output).
    pub fn is_output(&self) -> bool {
        self.sec_pin & 0x80 != 0
    }

    /// The secondary pin number without the output bit.
    pub fn sec_pin_number(&self) -> u8 {
        self.sec_pin & 0x7F
    }
}

/// Watchdog (gtag 2): registers, all one per module.
///
/// The timer counts down at the low clock from the value written to `TIMER`; the
/// watchdog "bites" when it runs out, `(TIMER + 1) / clock_low` after the last reload.
/// A bite sets bit 0 of `STATUS`, and the firmware turns every I/O pin into a
/// high-impedance input (pulled up): PWM outputs and drive enables stop, so the
/// drives drop. Writing `RESET_COOKIE` to `RESET` reloads the timer ("pets" it); a
/// `TIMER` value with bit 31 set disables the watchdog; writing 0 to `STATUS` clears
/// the bite.
pub mod watchdog {
    /// Register index: timeout, low-clock counts minus one (bit 31: disabled).
    pub const TIMER: u8 = 0;
    /// Register index: status, bit 0 = has bitten.
    pub const STATUS: u8 = 1;
    /// Register index: reload ("pet") register.
    pub const RESET: u8 = 2;
    /// Value whose top byte 0x5A reloads the timer.
    pub const RESET_COOKIE: u32 = 0x5A00_0000;
    /// `TIMER` bit that disables the watchdog.
    pub const TIMER_DISABLE: u32 = 0x8000_0000;
    /// `STATUS` bit: the watchdog has bitten.
    pub const STATUS_BITTEN: u32 = 1;
    /// Registers in the module.
    pub const NUM_REGISTERS: u8 = 3;
}

/// IOPort (gtag 3): registers, all one per port (instance).
///
/// Bit `b` of each register is pin `b` of that port. A pin whose `ALT_SOURCE` bit is
/// set is driven by its secondary function (encoder, PWM) instead of the GPIO output
/// register; a `DDR` bit set makes the pin an output.
pub mod ioport {
    /// Register index: data (write: GPIO outputs; read: pin levels).
    pub const DATA: u8 = 0;
    /// Register index: data direction (1 = output).
    pub const DDR: u8 = 1;
    /// Register index: alternate source (1 = secondary function drives the pin).
    pub const ALT_SOURCE: u8 = 2;
    /// Register index: open-drain select.
    pub const OPEN_DRAIN: u8 = 3;
    /// Register index: output invert.
    pub const OUTPUT_INVERT: u8 = 4;
    /// Registers in the module.
    pub const NUM_REGISTERS: u8 = 5;
}

/// Quadrature counter, QCOUNT (gtag 4; the multiplexed version, gtag 12, has the same
/// registers).
///
/// `COUNT` (one per instance): bits 15..0 are the 16-bit count, bits 31..16 the
/// timestamp (`TS_COUNT` value) of the last count change; writing clears the count.
/// `LATCH_CONTROL` (one per instance): bits 31..16 the count latched on index, bits
/// 15..0 the control bits below (bits 2..0 read the live index, B and A inputs).
/// `TS_DIV` sets the timestamp clock to `clock_low / (TS_DIV + 2)`, `TS_COUNT` reads it,
/// `FILTER_RATE` sets the input filter sample rate to `clock_low / (FILTER_RATE + 2)`.
pub mod encoder {
    /// Register index: count and timestamp.
    pub const COUNT: u8 = 0;
    /// Register index: latched count and control.
    pub const LATCH_CONTROL: u8 = 1;
    /// Register index: timestamp divider (one per module).
    pub const TS_DIV: u8 = 2;
    /// Register index: timestamp counter (one per module, read only).
    pub const TS_COUNT: u8 = 3;
    /// Register index: input filter rate (one per module).
    pub const FILTER_RATE: u8 = 4;
    /// Registers in the module.
    pub const NUM_REGISTERS: u8 = 5;
    /// Width of the hardware position counter, bits.
    pub const COUNTER_BITS: u8 = 16;
    /// Control: quadrature error flag.
    pub const CTRL_QUAD_ERROR: u32 = 1 << 15;
    /// Control: up/down counter mode instead of quadrature.
    pub const CTRL_COUNTER_MODE: u32 = 1 << 10;
    /// Control: 15-clock input filter instead of 3.
    pub const CTRL_FILTER: u32 = 1 << 11;
    /// Control: latch the count on index.
    pub const CTRL_LATCH_ON_INDEX: u32 = 1 << 4;
    /// Control (read only): live A input.
    pub const CTRL_INPUT_A: u32 = 1 << 0;
    /// Control (read only): live B input.
    pub const CTRL_INPUT_B: u32 = 1 << 1;
    /// Control (read only): live index input.
    pub const CTRL_INPUT_INDEX: u32 = 1 << 2;
}

/// PWM generator (gtag 6).
///
/// `VALUE` (one per instance): the duty cycle in bits 27..16, right-justified to the
/// width chosen in `MODE`; bit 31 drives the direction output. `MODE` (one per
/// instance): bits 1..0 width (9, 10, 11, 12 bits), bit 2 symmetric PWM, bits 4..3
/// output mode (0 PWM/direction, 1 direction/PWM, 2 up/down, 3 PDM), bit 5 double
/// buffering. `PWM_RATE` (one per module): PWM clock = `clock_high * PWM_RATE / 65536`,
/// PWM frequency = PWM clock / 2^width. `PDM_RATE`: the same for PDM. `ENABLE` (one per
/// module): bit `i` enables instance `i` (its not-enable pin goes low).
///
/// The 7I97 filters the PWM output of each instance into its ±10 V analog output in
/// *offset* form: 0 % duty is −10 V, 50 % is 0 V, 100 % is +10 V (the direction output
/// is not used). [`analog_value`] and [`analog_code`] convert between a two's-complement
/// DAC code (as `servolab_hal::DacSpec` defines it) and that duty cycle.
pub mod pwmgen {
    /// Register index: duty cycle value.
    pub const VALUE: u8 = 0;
    /// Register index: mode.
    pub const MODE: u8 = 1;
    /// Register index: PWM master rate (one per module).
    pub const PWM_RATE: u8 = 2;
    /// Register index: PDM master rate (one per module).
    pub const PDM_RATE: u8 = 3;
    /// Register index: enable bits (one per module).
    pub const ENABLE: u8 = 4;
    /// Registers in the module.
    pub const NUM_REGISTERS: u8 = 5;
    /// `MODE`: double-buffered (update at the start of a PWM cycle).
    pub const MODE_DOUBLE_BUFFERED: u32 = 1 << 5;
    /// `VALUE`: direction bit.
    pub const VALUE_DIR: u32 = 1 << 31;
    /// Widest PWM the module supports, bits.
    pub const MAX_BITS: u8 = 12;

    /// The `MODE` width field for a PWM of `bits` (9..=12) bits.
    pub const fn mode_width(bits: u8) -> u32 {
        match bits {
            0..=9 => 0,
            10 => 1,
            11 => 2,
            _ => 3,
        }
    }

    /// PWM width in bits selected by a `MODE` value (PDM mode is always 12 bits).
    pub const fn width_bits(mode: u32) -> u8 {
        if (mode >> 3) & 3 == 3 {
            return 12;
        }
        9 + (mode & 3) as u8
    }

    /// `VALUE` for a two's-complement DAC `code` on a `bits`-wide PWM in offset form:
    /// duty counts `code + 2^(bits-1)`, direction bit set for negative codes (as
    /// LinuxCNC's offset mode does; the 7I97 ignores it). `code` is clamped to the
    /// representable range.
    pub const fn analog_value(code: i32, bits: u8) -> u32 {
        let half = 1i32 << (bits - 1);
        let code = if code < -half {
            -half
        } else if code > half - 1 {
            half - 1
        } else {
            code
        };
        let duty = (code + half) as u32;
        let dir = if code < 0 { VALUE_DIR } else { 0 };
        duty << 16 | dir
    }

    /// The two's-complement DAC code a `bits`-wide PWM in offset form outputs for a
    /// `VALUE` register: duty counts minus `2^(bits-1)`. A duty of 100 % (`2^bits`
    /// counts and more) gives `+2^(bits-1)`, one step above what a DAC code can
    /// express (the caller saturates).
    pub const fn analog_code(value: u32, bits: u8) -> i32 {
        let full = 1u32 << bits;
        let duty = (value >> 16) & 0x1FFF;
        let duty = if duty > full { full } else { duty };
        duty as i32 - (1i32 << (bits - 1))
    }
}

/// LBP16 timer space (space 4): 16-bit registers.
pub mod timer_space {
    /// Free-running microsecond timestamp (16 bits, wraps every 65.536 ms).
    pub const US_TIMESTAMP: u16 = 0x00;
    /// Write: wait this many microseconds before executing the rest of the datagram.
    pub const WAIT_US: u16 = 0x02;
    /// First scratch register. The LinuxCNC driver writes a read-transaction counter
    /// here (32 bits: two words) and reads it back with the read data.
    pub const READ_CONFIRM: u16 = 0x10;
    /// Scratch: write-transaction counter (32 bits), appended to every cyclic write.
    pub const WRITE_CONFIRM: u16 = 0x14;
    /// Size of the space, bytes.
    pub const SIZE: u16 = 0x20;
}

/// LBP16 Ethernet EEPROM space (space 2): 16-bit words.
pub mod eeprom_space {
    /// MAC address: three words at 0x02, 0x04, 0x06, lowest bytes first. Read as six
    /// bytes, the MAC comes out in reverse order.
    pub const MAC: u16 = 0x02;
    /// Board's 16-byte EEPROM name.
    pub const NAME: u16 = 0x10;
    /// IP address (two words, low first).
    pub const IP: u16 = 0x20;
    /// Size of the space, bytes.
    pub const SIZE: u16 = 0x40;
}

/// LBP16 communication-control space (space 6): 16-bit counters.
pub mod comm_space {
    /// Error register.
    pub const ERROR_REG: u16 = 0x00;
    /// Count of datagrams that failed to parse.
    pub const PARSE_ERRORS: u16 = 0x02;
    /// Count of accesses outside a memory space.
    pub const MEM_ERRORS: u16 = 0x04;
    /// Count of refused writes.
    pub const WRITE_ERRORS: u16 = 0x06;
    /// Received packets.
    pub const RX_PACKETS: u16 = 0x08;
    /// Received UDP datagrams.
    pub const RX_UDP: u16 = 0x0A;
    /// Bad received packets.
    pub const RX_BAD: u16 = 0x0C;
    /// Sent packets.
    pub const TX_PACKETS: u16 = 0x0E;
    /// Sent UDP datagrams.
    pub const TX_UDP: u16 = 0x10;
    /// Bad sent packets.
    pub const TX_BAD: u16 = 0x12;
    /// LED mode (writable).
    pub const LED_MODE: u16 = 0x14;
    /// Debug LED pointer (writable).
    pub const DEBUG_LED_PTR: u16 = 0x16;
    /// Scratch (writable).
    pub const SCRATCH: u16 = 0x18;
    /// Write enable for the EEPROM and flash.
    pub const WRITE_ENABLE: u16 = 0x1A;
    /// Size of the space, bytes.
    pub const SIZE: u16 = 0x20;
}

/// LBP16 board-information space (space 7): 16-bit words.
pub mod board_info_space {
    /// Board name, 16 bytes, NUL padded (e.g. `7I97`).
    pub const NAME: u16 = 0x00;
    /// LBP16 protocol version.
    pub const LBP16_VERSION: u16 = 0x10;
    /// Firmware version.
    pub const FIRMWARE_VERSION: u16 = 0x12;
    /// Jumper settings.
    pub const JUMPERS: u16 = 0x14;
    /// Size of the space, bytes.
    pub const SIZE: u16 = 0x20;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Descriptors survive a round trip through their words, and the register
    /// address rule picks per-instance or per-module registers by the bitmap.
    #[test]
    fn descriptor_round_trip_and_addresses() {
        let idrom = Idrom {
            idrom_type: 3,
            offset_to_modules: 0x40,
            offset_to_pin_desc: 0x200,
            board_name: *b"MESA7I97",
            fpga_size: 9,
            fpga_pins: 144,
            io_ports: 3,
            io_width: 51,
            port_width: 17,
            clock_low_hz: 100_000_000,
            clock_high_hz: 200_000_000,
            instance_stride: [4, 0x40],
            register_stride: [0x100, 4],
        };
        assert_eq!(Idrom::from_words(&idrom.to_words()), idrom);
        let md = ModuleDescriptor {
            gtag: gtag::ENCODER,
            version: 2,
            clock_tag: 1,
            instances: 6,
            base_address: 0x3000,
            num_registers: 5,
            strides: 0,
            multiple_registers: 0b11,
        };
        assert_eq!(ModuleDescriptor::from_words(md.to_words()), md);
        assert_eq!(md.register_addr(&idrom, 0, 5), Some(0x3014));
        assert_eq!(md.register_addr(&idrom, 1, 2), Some(0x3108));
        assert_eq!(md.register_addr(&idrom, 3, 0), Some(0x3300));
        assert_eq!(
            md.register_addr(&idrom, 3, 1),
            None,
            "TS_COUNT is per module"
        );
        assert_eq!(md.register_addr(&idrom, 5, 0), None, "no register 5");
        assert_eq!(md.register_addr(&idrom, 0, 6), None, "no instance 6");
        let pin = PinDescriptor {
            sec_pin: 0x81,
            sec_tag: gtag::PWMGEN,
            sec_unit: 3,
            primary_tag: gtag::IOPORT,
        };
        assert_eq!(PinDescriptor::from_word(pin.to_word()), pin);
        assert!(pin.is_output());
        assert_eq!(pin.sec_pin_number(), 1);
    }

    /// The offset-form analog encoding maps every 12-bit code to a distinct duty and
    /// back, with 0 V at 50 % duty and the rails at 0 % and 4095/4096.
    #[test]
    fn analog_encoding_round_trips_every_code() {
        for code in -2048..=2047 {
            let v = pwmgen::analog_value(code, 12);
            assert_eq!(pwmgen::analog_code(v, 12), code);
        }
        assert_eq!(pwmgen::analog_value(0, 12), 2048 << 16);
        assert_eq!(pwmgen::analog_value(-2048, 12), pwmgen::VALUE_DIR);
        assert_eq!(pwmgen::analog_value(5000, 12), 4095 << 16, "clamped");
        assert_eq!(pwmgen::analog_code(4096 << 16, 12), 2048, "100 % duty");
        assert_eq!(pwmgen::width_bits(pwmgen::mode_width(12)), 12);
        assert_eq!(pwmgen::width_bits(pwmgen::mode_width(9)), 9);
    }
}
