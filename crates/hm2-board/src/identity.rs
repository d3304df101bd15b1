//! The simulated board's identity: a 7I97-like HostMot2 configuration.

use servolab_hal_hm2eth::regmap::{Idrom, ModuleDescriptor, PinDescriptor, gtag};

/// Base address of the watchdog (LinuxCNC's hm2_eth also writes 0x0C00 directly to make
/// a board's watchdog bite when it unloads).
pub const WATCHDOG_BASE: u16 = 0x0C00;
/// Base address of the I/O ports.
pub const IOPORT_BASE: u16 = 0x1000;
/// Base address of the QCOUNT encoders.
pub const ENCODER_BASE: u16 = 0x3000;
/// Base address of the PWM generators.
pub const PWMGEN_BASE: u16 = 0x4000;
/// Where the IDROM starts (the word at 0x010C points here).
pub const IDROM_OFFSET: u16 = 0x0400;
/// Size of the read-only IDROM region (header, module and pin descriptors), bytes.
pub const ROM_BYTES: u16 = 0x0400;
/// Register stride between a module's registers, bytes.
pub const REGISTER_STRIDE: u16 = 0x0100;
/// Instance stride between a module's instances, bytes.
pub const INSTANCE_STRIDE: u16 = 4;

/// Encoder and PWM channels (the 7I97 has six of each).
pub const CHANNELS: usize = 6;
/// I/O ports.
pub const PORTS: usize = 3;
/// Pins per port.
pub const PORT_WIDTH: usize = 17;
/// Total I/O pins.
pub const PINS: usize = PORTS * PORT_WIDTH;

/// Pin of PWM channel `ch`'s output (Out0, the analog PWM).
pub const fn pwm_out_pin(ch: usize) -> usize {
    ch
}
/// Pin of PWM channel `ch`'s not-enable output (the drive enable).
pub const fn pwm_enable_pin(ch: usize) -> usize {
    CHANNELS + ch
}
/// Pin of encoder channel `ch`'s input `k` (0 = A, 1 = B, 2 = index).
pub const fn encoder_pin(ch: usize, k: usize) -> usize {
    2 * CHANNELS + 3 * ch + k
}

/// The identity the board reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// Name in LBP16 board-info space, NUL padded (`7I97`).
    pub board_name: [u8; 16],
    /// The IDROM header.
    pub idrom: Idrom,
    /// Module descriptors (without the terminator).
    pub modules: Vec<ModuleDescriptor>,
    /// Pin descriptors.
    pub pins: Vec<PinDescriptor>,
    /// Full scale of the analog outputs, volts.
    pub analog_range_v: f64,
}

impl Identity {
    /// A Mesa 7I97-like board: the 7I97's name, clocks (100 MHz low, 200 MHz high),
    /// three 17-pin ports, a watchdog, six QCOUNT encoders and six PWM generators
    /// whose outputs are ±10 V analog outputs in offset form.
    ///
    /// Differences from a real 7I97 (whose firmware multiplexes its encoders and has
    /// more modules): plain QCOUNT encoders (gtag 4), no SSR, InMux, serial or LED
    /// modules, and a simpler pin order (PWM outputs on pins 0..=5, drive enables on
    /// 6..=11, encoder A/B/index on 12..=29, GPIO on the rest).
    pub fn mesa_7i97() -> Identity {
        let mut board_name = [0u8; 16];
        board_name[..4].copy_from_slice(b"7I97");
        let idrom = Idrom {
            idrom_type: 3,
            offset_to_modules: 0x40,
            offset_to_pin_desc: 0x200,
            board_name: *b"MESA7I97",
            fpga_size: 9,
            fpga_pins: 144,
            io_ports: PORTS as u32,
            io_width: PINS as u32,
            port_width: PORT_WIDTH as u32,
            clock_low_hz: 100_000_000,
            clock_high_hz: 200_000_000,
            instance_stride: [u32::from(INSTANCE_STRIDE), 0x40],
            register_stride: [u32::from(REGISTER_STRIDE), 4],
        };
        let md = |tag, version, clock_tag, instances, base, regs, mp| ModuleDescriptor {
            gtag: tag,
            version,
            clock_tag,
            instances,
            base_address: base,
            num_registers: regs,
            strides: 0,
            multiple_registers: mp,
        };
        let modules = vec![
            md(gtag::WATCHDOG, 0, 1, 1, WATCHDOG_BASE, 3, 0),
            md(gtag::IOPORT, 0, 1, PORTS as u8, IOPORT_BASE, 5, 0x1F),
            md(gtag::ENCODER, 2, 1, CHANNELS as u8, ENCODER_BASE, 5, 0x03),
            md(gtag::PWMGEN, 0, 2, CHANNELS as u8, PWMGEN_BASE, 5, 0x03),
        ];
        let mut pins = vec![
            PinDescriptor {
                sec_pin: 0,
                sec_tag: 0,
                sec_unit: 0,
                primary_tag: gtag::IOPORT,
            };
            PINS
        ];
        for ch in 0..CHANNELS {
            pins[pwm_out_pin(ch)] = PinDescriptor {
                sec_pin: 0x81,
                sec_tag: gtag::PWMGEN,
                sec_unit: ch as u8,
                primary_tag: gtag::IOPORT,
            };
            pins[pwm_enable_pin(ch)] = PinDescriptor {
                sec_pin: 0x83,
                sec_tag: gtag::PWMGEN,
                sec_unit: ch as u8,
                primary_tag: gtag::IOPORT,
            };
            for k in 0..3 {
                pins[encoder_pin(ch, k)] = PinDescriptor {
                    sec_pin: k as u8 + 1,
                    sec_tag: gtag::ENCODER,
                    sec_unit: ch as u8,
                    primary_tag: gtag::IOPORT,
                };
            }
        }
        Identity {
            board_name,
            idrom,
            modules,
            pins,
            analog_range_v: 10.0,
        }
    }

    /// The read-only region from [`IDROM_OFFSET`]: IDROM header, module descriptors
    /// with their terminator, pin descriptors; zero elsewhere.
    pub fn rom_image(&self) -> [u32; ROM_BYTES as usize / 4] {
        let mut rom = [0u32; ROM_BYTES as usize / 4];
        rom[..Idrom::WORDS].copy_from_slice(&self.idrom.to_words());
        let md_at = self.idrom.offset_to_modules as usize / 4;
        for (k, md) in self.modules.iter().enumerate() {
            let at = md_at + 3 * k;
            if at + 3 <= rom.len() {
                rom[at..at + 3].copy_from_slice(&md.to_words());
            }
        }
        let pin_at = self.idrom.offset_to_pin_desc as usize / 4;
        for (k, pin) in self.pins.iter().enumerate() {
            if let Some(slot) = rom.get_mut(pin_at + k) {
                *slot = pin.to_word();
            }
        }
        rom
    }
}
