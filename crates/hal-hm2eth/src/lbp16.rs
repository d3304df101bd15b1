//! The LBP16 wire format: Mesa's register-access protocol over UDP port 27181.
//!
//! A datagram is a sequence of commands. Each command is a 16-bit command word, an
//! optional 16-bit address, and (for writes) the data; all little-endian. The board
//! answers a datagram with one datagram holding the data of every read command in the
//! order they appear, and sends nothing back for a datagram without reads.
//!
//! Command word (bit 15 first):
//!
//! | bits | field |
//! |---|---|
//! | 15 | write (1) or read (0) |
//! | 14 | an address follows (1); without it the board uses its running address |
//! | 13 | access the memory space's *info area* instead of the space |
//! | 12..10 | memory space, 0..=7 (see [`Space`]) |
//! | 9..8 | transfer size: 0 = 8, 1 = 16, 2 = 32, 3 = 64 bits |
//! | 7 | increment the address after each element |
//! | 6..0 | element count, 1..=127 |
//!
//! Addresses are byte addresses inside the space. The spaces used here:
//!
//! | space | contents | access |
//! |---|---|---|
//! | 0 | HostMot2 registers (see [`crate::regmap`]) | 32-bit |
//! | 2 | Ethernet EEPROM: MAC address at 0x02 (3 words, lowest first), IP at 0x20 | 16-bit, read |
//! | 4 | timers: microsecond timestamp at 0x00, scratch at 0x10..=0x1F | 16-bit |
//! | 6 | communication status: error counters, packet counts | 16-bit |
//! | 7 | board info: 16-byte board name at 0x00 | 16-bit, read |
//!
//! Everything here is fixed-size: [`Packet`] builds a request into a buffer allocated
//! once, so the per-tick path does not allocate.

/// UDP port LBP16 boards listen on.
pub const UDP_PORT: u16 = 27181;

/// Largest element count one command can carry.
pub const MAX_COUNT: usize = 127;

/// Largest datagram either side builds or accepts, bytes. The LinuxCNC driver keeps its
/// packets below 1400 bytes; so do we (an Ethernet frame carries 1472 bytes of UDP).
pub const MAX_DATAGRAM: usize = 1400;

/// Command bit: write.
pub const CMD_WRITE: u16 = 0x8000;
/// Command bit: an address follows the command word.
pub const CMD_ADDR: u16 = 0x4000;
/// Command bit: access the info area of the space.
pub const CMD_INFO: u16 = 0x2000;
/// Command bit: increment the address after each element.
pub const CMD_AUTO_INC: u16 = 0x0080;

/// The eight LBP16 memory spaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Space {
    /// 0: the HostMot2 register file (32-bit registers).
    Hm2,
    /// 1: the Ethernet controller chip.
    EthChip,
    /// 2: the Ethernet configuration EEPROM (MAC and IP address).
    EthEeprom,
    /// 3: the FPGA configuration flash.
    FpgaFlash,
    /// 4: the LBP16 timers and the scratch registers used to confirm transactions.
    Timer,
    /// 5: unassigned.
    Reserved5,
    /// 6: communication control and error counters.
    CommCtrl,
    /// 7: board information (name, versions).
    BoardInfo,
}

impl Space {
    /// The space's number on the wire, 0..=7.
    pub const fn number(self) -> u16 {
        match self {
            Space::Hm2 => 0,
            Space::EthChip => 1,
            Space::EthEeprom => 2,
            Space::FpgaFlash => 3,
            Space::Timer => 4,
            Space::Reserved5 => 5,
            Space::CommCtrl => 6,
            Space::BoardInfo => 7,
        }
    }

    /// The space for a wire number (the low three bits are used).
    pub const fn from_number(n: u16) -> Space {
        match n & 7 {
            0 => Space::Hm2,
            1 => Space::EthChip,
            2 => Space::EthEeprom,
            3 => Space::FpgaFlash,
            4 => Space::Timer,
            5 => Space::Reserved5,
            6 => Space::CommCtrl,
            _ => Space::BoardInfo,
        }
    }
}

/// Transfer size of one element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Width {
    /// 8 bits.
    W8,
    /// 16 bits.
    W16,
    /// 32 bits.
    W32,
    /// 64 bits.
    W64,
}

impl Width {
    /// Bytes per element.
    pub const fn bytes(self) -> usize {
        match self {
            Width::W8 => 1,
            Width::W16 => 2,
            Width::W32 => 4,
            Width::W64 => 8,
        }
    }

    const fn code(self) -> u16 {
        match self {
            Width::W8 => 0,
            Width::W16 => 1,
            Width::W32 => 2,
            Width::W64 => 3,
        }
    }

    const fn from_code(c: u16) -> Width {
        match c & 3 {
            0 => Width::W8,
            1 => Width::W16,
            2 => Width::W32,
            _ => Width::W64,
        }
    }
}

/// One decoded command word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Command {
    /// Write (true) or read (false).
    pub write: bool,
    /// An address word follows the command word.
    pub has_addr: bool,
    /// Info-area access.
    pub info: bool,
    /// Memory space.
    pub space: Space,
    /// Element size.
    pub width: Width,
    /// Address increments after each element.
    pub auto_inc: bool,
    /// Element count (0..=127 on the wire; 0 is not a valid command).
    pub count: u8,
}

impl Command {
    /// A read of `count` elements with an address, incrementing.
    pub const fn read(space: Space, width: Width, count: u8) -> Command {
        Command {
            write: false,
            has_addr: true,
            info: false,
            space,
            width,
            auto_inc: true,
            count,
        }
    }

    /// A write of `count` elements with an address, incrementing.
    pub const fn write(space: Space, width: Width, count: u8) -> Command {
        Command {
            write: true,
            ..Command::read(space, width, count)
        }
    }

    /// The 16-bit command word.
    pub const fn encode(self) -> u16 {
        let mut w = 0u16;
        if self.write {
            w |= CMD_WRITE;
        }
        if self.has_addr {
            w |= CMD_ADDR;
        }
        if self.info {
            w |= CMD_INFO;
        }
        w |= self.space.number() << 10;
        w |= self.width.code() << 8;
        if self.auto_inc {
            w |= CMD_AUTO_INC;
        }
        w | (self.count as u16 & 0x7F)
    }

    /// Decodes a command word (every 16-bit value decodes; validity is the receiver's
    /// business).
    pub const fn decode(w: u16) -> Command {
        Command {
            write: w & CMD_WRITE != 0,
            has_addr: w & CMD_ADDR != 0,
            info: w & CMD_INFO != 0,
            space: Space::from_number(w >> 10),
            width: Width::from_code(w >> 8),
            auto_inc: w & CMD_AUTO_INC != 0,
            count: (w & 0x7F) as u8,
        }
    }

    /// Data bytes the command carries (writes) or asks for (reads).
    pub const fn data_bytes(self) -> usize {
        self.count as usize * self.width.bytes()
    }
}

/// A request did not fit in one datagram (a programming error of the caller: the tick
/// transactions are sized when the card is opened).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("LBP16 request does not fit in one {MAX_DATAGRAM}-byte datagram")]
pub struct PacketFull;

/// A request datagram under construction, in a fixed buffer.
///
/// Each read returns the offset of its data in the reply, so the caller can find it
/// again; [`Packet::reply_len`] is the size the reply must have.
#[derive(Clone)]
pub struct Packet {
    buf: [u8; MAX_DATAGRAM],
    len: usize,
    reply_len: usize,
}

impl Default for Packet {
    fn default() -> Self {
        Packet::new()
    }
}

impl core::fmt::Debug for Packet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Packet")
            .field("len", &self.len)
            .field("reply_len", &self.reply_len)
            .finish_non_exhaustive()
    }
}

impl Packet {
    /// An empty request.
    pub const fn new() -> Packet {
        Packet {
            buf: [0; MAX_DATAGRAM],
            len: 0,
            reply_len: 0,
        }
    }

    /// Empties the request.
    pub fn clear(&mut self) {
        self.len = 0;
        self.reply_len = 0;
    }

    /// The request bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    /// Size the reply to this request must have, bytes.
    pub fn reply_len(&self) -> usize {
        self.reply_len
    }

    /// True when nothing has been added.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn header(&mut self, cmd: Command, addr: u16, data: usize) -> Result<(), PacketFull> {
        if cmd.count == 0 || usize::from(cmd.count) > MAX_COUNT {
            return Err(PacketFull);
        }
        let need = 4 + data;
        if self.len + need > MAX_DATAGRAM {
            return Err(PacketFull);
        }
        let w = cmd.encode().to_le_bytes();
        let a = addr.to_le_bytes();
        self.buf[self.len..self.len + 4].copy_from_slice(&[w[0], w[1], a[0], a[1]]);
        self.len += 4;
        Ok(())
    }

    /// Adds a read of `count` elements of `width` from `addr` in `space`; returns the
    /// offset of the data in the reply.
    pub fn read(
        &mut self,
        space: Space,
        width: Width,
        addr: u16,
        count: usize,
    ) -> Result<usize, PacketFull> {
        let count = u8::try_from(count).map_err(|_| PacketFull)?;
        let cmd = Command::read(space, width, count);
        if self.reply_len + cmd.data_bytes() > MAX_DATAGRAM {
            return Err(PacketFull);
        }
        self.header(cmd, addr, 0)?;
        let at = self.reply_len;
        self.reply_len += cmd.data_bytes();
        Ok(at)
    }

    /// Adds a read of `count` consecutive HostMot2 registers from `addr`; returns the
    /// offset of the data in the reply.
    pub fn read_hm2(&mut self, addr: u16, count: usize) -> Result<usize, PacketFull> {
        self.read(Space::Hm2, Width::W32, addr, count)
    }

    /// Adds a write of consecutive 32-bit HostMot2 registers from `addr`.
    pub fn write_hm2(&mut self, addr: u16, values: &[u32]) -> Result<(), PacketFull> {
        let count = u8::try_from(values.len()).map_err(|_| PacketFull)?;
        let cmd = Command::write(Space::Hm2, Width::W32, count);
        self.header(cmd, addr, cmd.data_bytes())?;
        for v in values {
            self.buf[self.len..self.len + 4].copy_from_slice(&v.to_le_bytes());
            self.len += 4;
        }
        Ok(())
    }

    /// Adds a write of consecutive 16-bit words from `addr` in a 16-bit `space`.
    pub fn write_u16(&mut self, space: Space, addr: u16, values: &[u16]) -> Result<(), PacketFull> {
        let count = u8::try_from(values.len()).map_err(|_| PacketFull)?;
        let cmd = Command::write(space, Width::W16, count);
        self.header(cmd, addr, cmd.data_bytes())?;
        for v in values {
            self.buf[self.len..self.len + 2].copy_from_slice(&v.to_le_bytes());
            self.len += 2;
        }
        Ok(())
    }

    /// Adds a 32-bit value written as two 16-bit words (low first) at `addr` in a
    /// 16-bit space: how the transaction-confirmation counters are written.
    pub fn write_u32_as_u16(
        &mut self,
        space: Space,
        addr: u16,
        value: u32,
    ) -> Result<(), PacketFull> {
        self.write_u16(space, addr, &[value as u16, (value >> 16) as u16])
    }
}

/// Little-endian `u32` at `at` in `bytes` (0 if out of range: callers check sizes first).
pub fn le_u32(bytes: &[u8], at: usize) -> u32 {
    match bytes.get(at..at + 4) {
        Some(b) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        None => 0,
    }
}

/// Little-endian `u16` at `at` in `bytes` (0 if out of range: callers check sizes first).
pub fn le_u16(bytes: &[u8], at: usize) -> u16 {
    match bytes.get(at..at + 2) {
        Some(b) => u16::from_le_bytes([b[0], b[1]]),
        None => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The command words LinuxCNC's hm2_eth sends decode to what its source says they
    /// are: the MAC read (0x4983: EEPROM, 16-bit, increment, 3 words), the board-name
    /// read (0x5D88: board info, 16-bit, increment, 8 words) and the 32-bit HostMot2
    /// read of one register (0x4281).
    #[test]
    fn linuxcnc_command_words_decode() {
        let mac = Command::decode(0x4983);
        assert_eq!(
            mac,
            Command::read(Space::EthEeprom, Width::W16, 3),
            "MAC read"
        );
        let name = Command::decode(0x5D88);
        assert_eq!(name, Command::read(Space::BoardInfo, Width::W16, 8));
        let reg = Command::decode(0x4281);
        assert_eq!(reg, Command::read(Space::Hm2, Width::W32, 1));
        for w in [0x4983u16, 0x5D88, 0x4281, 0xC281, 0x9102, 0x5184] {
            assert_eq!(Command::decode(w).encode(), w, "round trip of {w:#06x}");
        }
    }

    /// A packet lays out command word, address and data little-endian, and tracks
    /// where each read's data will be in the reply.
    #[test]
    fn packet_layout_and_reply_offsets() {
        let mut p = Packet::new();
        let a = p.read_hm2(0x3000, 2).unwrap();
        p.write_hm2(0x4000, &[0x1234_5678]).unwrap();
        let b = p.read(Space::Timer, Width::W16, 0x10, 4).unwrap();
        assert_eq!((a, b, p.reply_len()), (0, 8, 16));
        assert_eq!(
            p.bytes(),
            &[
                0x82, 0x42, 0x00, 0x30, // read 2 x 32 bit at 0x3000
                0x81, 0xC2, 0x00, 0x40, 0x78, 0x56, 0x34, 0x12, // write one
                0x84, 0x51, 0x10, 0x00, // read 4 x 16 bit timer space at 0x10
            ]
        );
    }

    /// Requests that would not fit one datagram (or one command) are refused, never
    /// truncated.
    #[test]
    fn oversize_requests_are_refused() {
        let mut p = Packet::new();
        assert_eq!(p.read_hm2(0, 128), Err(PacketFull));
        assert_eq!(p.read_hm2(0, 0), Err(PacketFull));
        let many = [0u32; 127];
        p.write_hm2(0, &many).unwrap();
        p.write_hm2(0, &many).unwrap();
        assert_eq!(p.write_hm2(0, &many), Err(PacketFull));
    }
}
