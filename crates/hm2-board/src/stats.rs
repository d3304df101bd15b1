//! What the board counts: accepted datagrams, every kind of rejection, ticks, bites.

use core::fmt;

/// Why a datagram was rejected. A rejected datagram has no effect and gets no reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// Zero bytes.
    Empty,
    /// Longer than the largest datagram the board accepts.
    TooLarge,
    /// Ends inside a command word, an address or write data.
    Truncated,
    /// A command without an address (the running-address form is not supported).
    NoAddress,
    /// An info-area access (not supported).
    InfoArea,
    /// A command with an element count of zero.
    ZeroCount,
    /// An element size the memory space does not have.
    BadWidth,
    /// A memory space the board does not implement.
    UnknownSpace,
    /// An element past the end of its space (beyond 0xFFFF, or beyond a small 16-bit
    /// space's registers).
    OutOfRange,
    /// An element address not aligned to the element size.
    Unaligned,
    /// A write to a read-only memory space.
    ReadOnlySpace,
    /// The reply would not fit one datagram.
    ReplyTooLarge,
}

impl Reject {
    /// Every reason, in a fixed order (for reports).
    pub const ALL: [Reject; 12] = [
        Reject::Empty,
        Reject::TooLarge,
        Reject::Truncated,
        Reject::NoAddress,
        Reject::InfoArea,
        Reject::ZeroCount,
        Reject::BadWidth,
        Reject::UnknownSpace,
        Reject::OutOfRange,
        Reject::Unaligned,
        Reject::ReadOnlySpace,
        Reject::ReplyTooLarge,
    ];

    /// A stable name.
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Empty => "empty",
            Reject::TooLarge => "too_large",
            Reject::Truncated => "truncated",
            Reject::NoAddress => "no_address",
            Reject::InfoArea => "info_area",
            Reject::ZeroCount => "zero_count",
            Reject::BadWidth => "bad_width",
            Reject::UnknownSpace => "unknown_space",
            Reject::OutOfRange => "out_of_range",
            Reject::Unaligned => "unaligned",
            Reject::ReadOnlySpace => "read_only_space",
            Reject::ReplyTooLarge => "reply_too_large",
        }
    }

    fn index(self) -> usize {
        Reject::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Counters the board keeps. Every datagram handed to the board is counted exactly
/// once, as accepted or under one rejection reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoardStats {
    /// Datagrams handed to the board.
    pub received: u64,
    /// Datagrams executed.
    pub accepted: u64,
    /// Rejected datagrams, per [`Reject::ALL`] reason.
    pub rejected: [u64; 12],
    /// Replies the server sent.
    pub replies_sent: u64,
    /// Replies the server failed to send.
    pub send_errors: u64,
    /// Replies withheld on request ([`crate::BoardProbe::drop_next_replies`]).
    pub replies_dropped: u64,
    /// Replies sent one byte short on request
    /// ([`crate::BoardProbe::truncate_next_replies`]).
    pub replies_truncated: u64,
    /// Writes to read-only registers inside accepted datagrams (ignored, as the
    /// hardware does).
    pub ignored_writes: u64,
    /// Reads and writes of HostMot2 addresses where no register is (reads return 0,
    /// writes are ignored; inside accepted datagrams).
    pub unmapped_accesses: u64,
    /// Write transactions (datagrams carrying the write-confirmation counter).
    pub write_transactions: u64,
    /// Plant periods simulated.
    pub plant_steps: u64,
    /// Periods the free-running clock skipped because the board fell too far behind.
    pub skipped_steps: u64,
    /// Times the watchdog bit.
    pub watchdog_bites: u64,
    /// Errors returned by the hosted card.
    pub card_errors: u64,
}

impl BoardStats {
    /// Rejected datagrams, all reasons.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// Rejected datagrams for one reason.
    pub fn rejected_for(&self, reason: Reject) -> u64 {
        self.rejected[reason.index()]
    }

    pub(crate) fn reject(&mut self, reason: Reject) {
        self.rejected[reason.index()] += 1;
    }
}

impl fmt::Display for BoardStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "received {} accepted {} rejected {} (",
            self.received,
            self.accepted,
            self.rejected_total()
        )?;
        let mut first = true;
        for r in Reject::ALL {
            let n = self.rejected_for(r);
            if n > 0 {
                if !first {
                    f.write_str(", ")?;
                }
                write!(f, "{r} {n}")?;
                first = false;
            }
        }
        write!(
            f,
            ") replies {} write-transactions {} plant-steps {} watchdog-bites {} ignored-writes {} unmapped-accesses {} card-errors {}",
            self.replies_sent,
            self.write_transactions,
            self.plant_steps,
            self.watchdog_bites,
            self.ignored_writes,
            self.unmapped_accesses,
            self.card_errors
        )?;
        if self.replies_dropped + self.replies_truncated > 0 {
            write!(
                f,
                " replies-dropped {} replies-truncated {} (on request)",
                self.replies_dropped, self.replies_truncated
            )?;
        }
        Ok(())
    }
}
