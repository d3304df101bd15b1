//! Probing a board at open: its name, the HostMot2 identification, the IDROM, the
//! module and pin descriptors, and from them the addresses of every register the
//! driver touches.

use std::time::Duration;

use servolab_hal::MAX_AXES;

use crate::Hm2Error;
use crate::lbp16::{Packet, Space, Width, le_u32};
use crate::link::Link;
use crate::regmap::{
    self, ADDR_IOCOOKIE, CONFIG_NAME, IOCOOKIE, Idrom, MAX_MODULE_DESCRIPTORS, MAX_PINS,
    ModuleDescriptor, PinDescriptor, gtag,
};

/// Most I/O ports (connectors) the driver handles.
pub const MAX_PORTS: usize = 8;

/// Register addresses of the watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WatchdogRegs {
    /// Timeout register.
    pub timer: u16,
    /// Status register (bit 0: has bitten).
    pub status: u16,
    /// Reload ("pet") register.
    pub reset: u16,
    /// Clock the timer counts, Hz.
    pub clock_hz: u32,
}

/// Register addresses of the encoders (QCOUNT) used as axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncoderRegs {
    /// Instances the board has.
    pub instances: usize,
    /// Count-and-timestamp register per instance (first `instances` valid).
    pub count: [u16; MAX_AXES],
    /// Latch/control register per instance.
    pub control: [u16; MAX_AXES],
    /// Timestamp divider.
    pub ts_div: u16,
    /// Input filter rate.
    pub filter_rate: u16,
    /// Clock of the module, Hz.
    pub clock_hz: u32,
    /// True when the counters of consecutive instances are at consecutive addresses
    /// (one read command fetches them all).
    pub contiguous: bool,
    /// True for multiplexed counters (gtag 12, as on a real 7I97).
    pub muxed: bool,
}

/// Register addresses of the PWM generators used as analog outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PwmRegs {
    /// Instances the board has.
    pub instances: usize,
    /// Value register per instance.
    pub value: [u16; MAX_AXES],
    /// Mode register per instance.
    pub mode: [u16; MAX_AXES],
    /// PWM master rate.
    pub pwm_rate: u16,
    /// PDM master rate.
    pub pdm_rate: u16,
    /// Enable register.
    pub enable: u16,
    /// Clock of the module, Hz.
    pub clock_hz: u32,
    /// True when the value registers of consecutive instances are consecutive.
    pub contiguous: bool,
}

/// Register addresses of the I/O ports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IoPortRegs {
    /// Ports the board has.
    pub ports: usize,
    /// Data-direction register per port.
    pub ddr: [u16; MAX_PORTS],
    /// Alternate-source register per port.
    pub alt_source: [u16; MAX_PORTS],
    /// Open-drain register per port.
    pub open_drain: [u16; MAX_PORTS],
    /// Output-invert register per port.
    pub output_invert: [u16; MAX_PORTS],
}

/// Everything probed from a board when it is opened.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardLayout {
    /// Board name from LBP16 board-info space (e.g. `7I97`), NUL padded.
    pub name: [u8; 16],
    /// Offset of the IDROM in the register space.
    pub idrom_offset: u16,
    /// The IDROM header.
    pub idrom: Idrom,
    /// The module descriptors, without the terminator.
    pub modules: Vec<ModuleDescriptor>,
    /// One descriptor per I/O pin.
    pub pins: Vec<PinDescriptor>,
    /// Watchdog registers.
    pub watchdog: WatchdogRegs,
    /// Encoder registers.
    pub encoder: EncoderRegs,
    /// PWM generator registers.
    pub pwm: PwmRegs,
    /// I/O port registers.
    pub ioport: IoPortRegs,
}

impl BoardLayout {
    /// The board name as text (up to the first NUL, non-ASCII replaced by `?`).
    pub fn name_str(&self) -> String {
        self.name
            .iter()
            .take_while(|b| **b != 0)
            .map(|b| {
                if b.is_ascii_graphic() || *b == b' ' {
                    *b as char
                } else {
                    '?'
                }
            })
            .collect()
    }

    /// For the first `axes` axes: per port, the alternate-source and data-direction
    /// bits of every pin the encoders and PWM generators of those axes use (outputs
    /// get a DDR bit). Other pins stay GPIO inputs.
    pub fn pin_setup(&self, axes: usize) -> ([u32; MAX_PORTS], [u32; MAX_PORTS]) {
        let mut alt = [0u32; MAX_PORTS];
        let mut ddr = [0u32; MAX_PORTS];
        let width = self.idrom.port_width.max(1) as usize;
        for (i, pin) in self.pins.iter().enumerate() {
            let unit = usize::from(pin.sec_unit);
            let ours = match pin.sec_tag {
                gtag::ENCODER | gtag::PWMGEN => unit < axes,
                // A multiplexed pin pair carries two encoders; the select lines serve
                // them all (as LinuxCNC allocates them).
                gtag::MUXED_ENCODER => unit < axes.div_ceil(2),
                gtag::MUXED_ENCODER_SEL => unit < axes || pin.sec_unit & 0x80 != 0,
                _ => false,
            };
            if !ours {
                continue;
            }
            let (port, bit) = (i / width, i % width);
            if port >= MAX_PORTS || bit >= 32 {
                continue;
            }
            alt[port] |= 1 << bit;
            if pin.is_output() {
                ddr[port] |= 1 << bit;
            }
        }
        (alt, ddr)
    }
}

/// Reads `words` consecutive registers from `addr` into `out`, in as few datagrams as
/// the size limits allow.
fn read_words(
    link: &mut Link,
    addr: u16,
    out: &mut [u32],
    timeout: Duration,
) -> Result<(), Hm2Error> {
    let mut done = 0usize;
    while done < out.len() {
        let n = (out.len() - done).min(96);
        let start = u32::from(addr) + 4 * done as u32;
        let start = u16::try_from(start).map_err(|_| Hm2Error::UnsupportedBoard {
            what: "a descriptor table runs past the end of the register space",
        })?;
        let mut p = Packet::new();
        p.read_hm2(start, n)
            .map_err(|_| Hm2Error::UnsupportedBoard {
                what: "descriptor read does not fit a datagram",
            })?;
        link.transact("probe read", 0, p.bytes(), 4 * n, timeout, |_| true)?;
        for k in 0..n {
            out[done + k] = le_u32(&link.rx, 4 * k);
        }
        done += n;
    }
    Ok(())
}

fn find(modules: &[ModuleDescriptor], tag: &[u8]) -> Option<ModuleDescriptor> {
    modules.iter().copied().find(|m| tag.contains(&m.gtag))
}

fn unsupported(what: &'static str) -> Hm2Error {
    Hm2Error::UnsupportedBoard { what }
}

/// Probes the board on `link`.
pub(crate) fn probe(link: &mut Link, timeout: Duration) -> Result<BoardLayout, Hm2Error> {
    link.drain();

    // Board name (LBP16 board-info space).
    let mut p = Packet::new();
    let _ = p.read(
        Space::BoardInfo,
        Width::W16,
        regmap::board_info_space::NAME,
        8,
    );
    link.transact("read board name", 0, p.bytes(), 16, timeout, |_| true)?;
    let mut name = [0u8; 16];
    name.copy_from_slice(&link.rx[..16]);

    // Cookie, configuration name, IDROM offset: four consecutive registers.
    let mut id = [0u32; 4];
    read_words(link, ADDR_IOCOOKIE, &mut id, timeout)?;
    if id[0] != IOCOOKIE {
        return Err(Hm2Error::NotHostMot2 {
            what: "wrong I/O cookie at 0x0100",
        });
    }
    let mut cfg_name = [0u8; 8];
    cfg_name[..4].copy_from_slice(&id[1].to_le_bytes());
    cfg_name[4..].copy_from_slice(&id[2].to_le_bytes());
    if cfg_name != CONFIG_NAME {
        return Err(Hm2Error::NotHostMot2 {
            what: "configuration name at 0x0104 is not HOSTMOT2",
        });
    }
    let idrom_offset = id[3] as u16;

    let mut w = [0u32; Idrom::WORDS];
    read_words(link, idrom_offset, &mut w, timeout)?;
    let idrom = Idrom::from_words(&w);
    if !matches!(idrom.idrom_type, 2 | 3) {
        return Err(unsupported("IDROM type is not 2 or 3"));
    }
    if idrom.clock_low_hz < 1_000_000 || idrom.clock_high_hz < 1_000_000 {
        return Err(unsupported("IDROM clocks below 1 MHz"));
    }
    if idrom.port_width == 0
        || idrom.port_width > 32
        || idrom.io_ports as usize > MAX_PORTS
        || idrom.io_width != idrom.io_ports * idrom.port_width
        || idrom.io_width as usize > MAX_PINS
    {
        return Err(unsupported("IDROM port sizes are inconsistent"));
    }

    // Module descriptors, up to the gtag-0 terminator.
    let md_addr = u32::from(idrom_offset) + idrom.offset_to_modules;
    let md_addr =
        u16::try_from(md_addr).map_err(|_| unsupported("module descriptors out of range"))?;
    // Read eight descriptors at a time and stop at the terminator, so nothing past
    // the table is read.
    let mut modules = Vec::new();
    let mut terminated = false;
    'chunks: for chunk_start in (0..MAX_MODULE_DESCRIPTORS).step_by(8) {
        let mut raw = [0u32; 24];
        let at = u32::from(md_addr) + 12 * chunk_start as u32;
        let at = u16::try_from(at).map_err(|_| unsupported("module descriptors out of range"))?;
        read_words(link, at, &mut raw, timeout)?;
        for d in raw.chunks_exact(3) {
            let md = ModuleDescriptor::from_words([d[0], d[1], d[2]]);
            if md.gtag == 0 {
                terminated = true;
                break 'chunks;
            }
            modules.push(md);
        }
    }
    if !terminated {
        return Err(unsupported("module descriptor list has no terminator"));
    }

    // Pin descriptors.
    let pd_addr = u32::from(idrom_offset) + idrom.offset_to_pin_desc;
    let pd_addr =
        u16::try_from(pd_addr).map_err(|_| unsupported("pin descriptors out of range"))?;
    let mut raw = vec![0u32; idrom.io_width as usize];
    read_words(link, pd_addr, &mut raw, timeout)?;
    let pins: Vec<PinDescriptor> = raw.iter().map(|w| PinDescriptor::from_word(*w)).collect();

    let reg = |md: &ModuleDescriptor, r: u8, i: u8, what: &'static str| {
        md.register_addr(&idrom, r, i).ok_or(unsupported(what))
    };

    let wd = find(&modules, &[gtag::WATCHDOG]).ok_or(unsupported("no watchdog module"))?;
    if wd.num_registers < regmap::watchdog::NUM_REGISTERS {
        return Err(unsupported("watchdog module has too few registers"));
    }
    let watchdog = WatchdogRegs {
        timer: reg(&wd, regmap::watchdog::TIMER, 0, "watchdog timer register")?,
        status: reg(&wd, regmap::watchdog::STATUS, 0, "watchdog status register")?,
        reset: reg(&wd, regmap::watchdog::RESET, 0, "watchdog reset register")?,
        clock_hz: wd
            .clock_hz(&idrom)
            .ok_or(unsupported("watchdog clock tag"))?,
    };

    let enc = find(&modules, &[gtag::ENCODER, gtag::MUXED_ENCODER])
        .ok_or(unsupported("no encoder (QCOUNT) module"))?;
    if enc.num_registers < regmap::encoder::NUM_REGISTERS || enc.multiple_registers & 0b11 != 0b11 {
        return Err(unsupported(
            "encoder module descriptor is not a QCOUNT layout",
        ));
    }
    let mut encoder = EncoderRegs {
        instances: usize::from(enc.instances).min(MAX_AXES),
        count: [0; MAX_AXES],
        control: [0; MAX_AXES],
        ts_div: reg(&enc, regmap::encoder::TS_DIV, 0, "encoder TS_DIV register")?,
        filter_rate: reg(
            &enc,
            regmap::encoder::FILTER_RATE,
            0,
            "encoder filter register",
        )?,
        clock_hz: enc
            .clock_hz(&idrom)
            .ok_or(unsupported("encoder clock tag"))?,
        contiguous: true,
        muxed: enc.gtag == gtag::MUXED_ENCODER,
    };
    for i in 0..encoder.instances {
        encoder.count[i] = reg(
            &enc,
            regmap::encoder::COUNT,
            i as u8,
            "encoder count register",
        )?;
        encoder.control[i] = reg(
            &enc,
            regmap::encoder::LATCH_CONTROL,
            i as u8,
            "encoder control register",
        )?;
        if i > 0 && encoder.count[i] != encoder.count[i - 1].wrapping_add(4) {
            encoder.contiguous = false;
        }
    }

    let pwm_md = find(&modules, &[gtag::PWMGEN]).ok_or(unsupported("no PWM generator module"))?;
    if pwm_md.num_registers < regmap::pwmgen::NUM_REGISTERS
        || pwm_md.multiple_registers & 0b11 != 0b11
    {
        return Err(unsupported(
            "PWM generator module descriptor has an unknown layout",
        ));
    }
    let mut pwm = PwmRegs {
        instances: usize::from(pwm_md.instances).min(MAX_AXES),
        value: [0; MAX_AXES],
        mode: [0; MAX_AXES],
        pwm_rate: reg(&pwm_md, regmap::pwmgen::PWM_RATE, 0, "PWM rate register")?,
        pdm_rate: reg(&pwm_md, regmap::pwmgen::PDM_RATE, 0, "PDM rate register")?,
        enable: reg(&pwm_md, regmap::pwmgen::ENABLE, 0, "PWM enable register")?,
        clock_hz: pwm_md
            .clock_hz(&idrom)
            .ok_or(unsupported("PWM clock tag"))?,
        contiguous: true,
    };
    for i in 0..pwm.instances {
        pwm.value[i] = reg(
            &pwm_md,
            regmap::pwmgen::VALUE,
            i as u8,
            "PWM value register",
        )?;
        pwm.mode[i] = reg(&pwm_md, regmap::pwmgen::MODE, i as u8, "PWM mode register")?;
        if i > 0 && pwm.value[i] != pwm.value[i - 1].wrapping_add(4) {
            pwm.contiguous = false;
        }
    }

    let io = find(&modules, &[gtag::IOPORT]).ok_or(unsupported("no IOPort module"))?;
    if io.num_registers < regmap::ioport::NUM_REGISTERS
        || usize::from(io.instances) < idrom.io_ports as usize
    {
        return Err(unsupported(
            "IOPort module does not cover the IDROM's ports",
        ));
    }
    let mut ioport = IoPortRegs {
        ports: idrom.io_ports as usize,
        ddr: [0; MAX_PORTS],
        alt_source: [0; MAX_PORTS],
        open_drain: [0; MAX_PORTS],
        output_invert: [0; MAX_PORTS],
    };
    for p in 0..ioport.ports {
        let p8 = p as u8;
        ioport.ddr[p] = reg(&io, regmap::ioport::DDR, p8, "IOPort DDR register")?;
        ioport.alt_source[p] = reg(
            &io,
            regmap::ioport::ALT_SOURCE,
            p8,
            "IOPort alt-source register",
        )?;
        ioport.open_drain[p] = reg(
            &io,
            regmap::ioport::OPEN_DRAIN,
            p8,
            "IOPort open-drain register",
        )?;
        ioport.output_invert[p] = reg(
            &io,
            regmap::ioport::OUTPUT_INVERT,
            p8,
            "IOPort invert register",
        )?;
    }

    Ok(BoardLayout {
        name,
        idrom_offset,
        idrom,
        modules,
        pins,
        watchdog,
        encoder,
        pwm,
        ioport,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pin(sec_pin: u8, sec_tag: u8, sec_unit: u8) -> PinDescriptor {
        PinDescriptor {
            sec_pin,
            sec_tag,
            sec_unit,
            primary_tag: gtag::IOPORT,
        }
    }

    /// Pins of the used axes' encoders and PWM generators (and, for multiplexed
    /// encoders, the pin pairs carrying them and the shared select lines) are routed
    /// to their modules; outputs get a DDR bit; everything else stays GPIO.
    #[test]
    fn pin_setup_routes_the_used_channels() {
        let idrom = Idrom {
            idrom_type: 3,
            offset_to_modules: 0x40,
            offset_to_pin_desc: 0x200,
            board_name: *b"MESA7I97",
            fpga_size: 9,
            fpga_pins: 144,
            io_ports: 2,
            io_width: 8,
            port_width: 4,
            clock_low_hz: 100_000_000,
            clock_high_hz: 200_000_000,
            instance_stride: [4, 0x40],
            register_stride: [0x100, 4],
        };
        let pins = vec![
            pin(0x81, gtag::PWMGEN, 0),               // port 0 bit 0
            pin(0x81, gtag::PWMGEN, 2),               // port 0 bit 1: axis 2, unused
            pin(0x01, gtag::MUXED_ENCODER, 0),        // port 0 bit 2: encoders 0 and 1
            pin(0x01, gtag::MUXED_ENCODER, 1),        // port 0 bit 3: encoders 2 and 3
            pin(0x81, gtag::MUXED_ENCODER_SEL, 0x80), // port 1 bit 0: shared select
            pin(0x03, gtag::ENCODER, 1),              // port 1 bit 1
            pin(0x00, 0, 0),                          // port 1 bit 2: GPIO
            pin(0x83, gtag::PWMGEN, 1),               // port 1 bit 3
        ];
        let regs = |n| [0u16; MAX_AXES].map(|_| n);
        let layout = BoardLayout {
            name: [0; 16],
            idrom_offset: 0x400,
            idrom,
            modules: Vec::new(),
            pins,
            watchdog: WatchdogRegs {
                timer: 0,
                status: 0,
                reset: 0,
                clock_hz: 1,
            },
            encoder: EncoderRegs {
                instances: 4,
                count: regs(0),
                control: regs(0),
                ts_div: 0,
                filter_rate: 0,
                clock_hz: 1,
                contiguous: true,
                muxed: true,
            },
            pwm: PwmRegs {
                instances: 3,
                value: regs(0),
                mode: regs(0),
                pwm_rate: 0,
                pdm_rate: 0,
                enable: 0,
                clock_hz: 1,
                contiguous: true,
            },
            ioport: IoPortRegs {
                ports: 2,
                ddr: [0; MAX_PORTS],
                alt_source: [0; MAX_PORTS],
                open_drain: [0; MAX_PORTS],
                output_invert: [0; MAX_PORTS],
            },
        };
        let (alt, ddr) = layout.pin_setup(2);
        assert_eq!(alt[0], 0b0101, "PWM 0 and the first muxed pair");
        assert_eq!(ddr[0], 0b0001);
        assert_eq!(alt[1], 0b1011, "select, encoder 1, PWM 1");
        assert_eq!(ddr[1], 0b1001);
    }
}
