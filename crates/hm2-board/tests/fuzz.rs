//! Fuzzing the board's datagram parser: 10^5 random and mutated datagrams.

use servolab_hal_hm2eth::lbp16::{Packet, Space, Width};
use servolab_hal_hm2eth::regmap::timer_space;
use servolab_hm2_board::{Board, BoardConfig, Clock, Handled, PlantKind, Reject, SimSetup};

/// SplitMix64: a small deterministic generator, so a failure reproduces.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// An independent statement of the acceptance rules in `docs/hm2eth.md`, written
/// apart from the board's code: what a datagram must be rejected for, or `Ok`.
fn oracle(d: &[u8]) -> Result<(), Reject> {
    if d.is_empty() {
        return Err(Reject::Empty);
    }
    if d.len() > 1400 {
        return Err(Reject::TooLarge);
    }
    let (mut pos, mut reply) = (0usize, 0usize);
    while pos < d.len() {
        if d.len() - pos < 2 {
            return Err(Reject::Truncated);
        }
        let w = u16::from(d[pos]) | u16::from(d[pos + 1]) << 8;
        if w & 0x4000 == 0 {
            return Err(Reject::NoAddress);
        }
        if d.len() - pos < 4 {
            return Err(Reject::Truncated);
        }
        let addr = u32::from(d[pos + 2]) | u32::from(d[pos + 3]) << 8;
        if w & 0x2000 != 0 {
            return Err(Reject::InfoArea);
        }
        let count = u32::from(w & 0x7F);
        if count == 0 {
            return Err(Reject::ZeroCount);
        }
        let space = (w >> 10) & 7;
        let size_code = (w >> 8) & 3;
        let (bytes, space_size) = match space {
            0 => (4u32, 0x1_0000u32),
            2 => (2, 0x40),
            4 | 6 | 7 => (2, 0x20),
            _ => return Err(Reject::UnknownSpace),
        };
        if (bytes == 4 && size_code != 2) || (bytes == 2 && size_code != 1) {
            return Err(Reject::BadWidth);
        }
        let last = addr
            + if w & 0x80 != 0 {
                (count - 1) * bytes
            } else {
                0
            };
        if last > 0xFFFF {
            return Err(Reject::OutOfRange);
        }
        if addr % bytes != 0 {
            return Err(Reject::Unaligned);
        }
        if last + bytes > space_size {
            return Err(Reject::OutOfRange);
        }
        let data = (count * bytes) as usize;
        if w & 0x8000 != 0 {
            if !matches!(space, 0 | 4 | 6) {
                return Err(Reject::ReadOnlySpace);
            }
            if d.len() - pos - 4 < data {
                return Err(Reject::Truncated);
            }
            pos += 4 + data;
        } else {
            reply += data;
            if reply > 1400 {
                return Err(Reject::ReplyTooLarge);
            }
            pos += 4;
        }
    }
    Ok(())
}

/// Valid datagrams of the kinds LinuxCNC and the servolab driver send.
fn corpus() -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut p = Packet::new();
    p.read(Space::EthEeprom, Width::W16, 0x02, 3).unwrap();
    out.push(p.bytes().to_vec());
    p.clear();
    p.read(Space::BoardInfo, Width::W16, 0, 8).unwrap();
    out.push(p.bytes().to_vec());
    p.clear();
    p.read_hm2(0x0100, 4).unwrap();
    p.read_hm2(0x0400, 16).unwrap();
    out.push(p.bytes().to_vec());
    p.clear();
    p.read_hm2(0x3000, 6).unwrap();
    p.read_hm2(0x0D00, 1).unwrap();
    p.read(Space::Timer, Width::W16, 0, 1).unwrap();
    p.write_u32_as_u16(Space::Timer, timer_space::READ_CONFIRM, 7)
        .unwrap();
    p.read(Space::Timer, Width::W16, timer_space::READ_CONFIRM, 4)
        .unwrap();
    out.push(p.bytes().to_vec());
    p.clear();
    p.write_hm2(0x4000, &[0x0800_0000; 6]).unwrap();
    p.write_hm2(0x4400, &[3]).unwrap();
    p.write_hm2(0x0E00, &[0x5A00_0000]).unwrap();
    p.write_u32_as_u16(Space::Timer, timer_space::WRITE_CONFIRM, 9)
        .unwrap();
    out.push(p.bytes().to_vec());
    p.clear();
    p.read(Space::CommCtrl, Width::W16, 0, 16).unwrap();
    out.push(p.bytes().to_vec());
    out
}

fn mutate(rng: &mut Rng, base: &[u8], corpus: &[Vec<u8>]) -> Vec<u8> {
    let mut d = base.to_vec();
    match rng.below(7) {
        0 => {
            for _ in 0..1 + rng.below(4) {
                if !d.is_empty() {
                    let i = rng.below(d.len());
                    d[i] ^= 1 << rng.below(8);
                }
            }
        }
        1 => d.truncate(rng.below(d.len() + 1)),
        2 => {
            for _ in 0..1 + rng.below(8) {
                d.push(rng.next() as u8);
            }
        }
        3 => {
            // rewrite one command word's count or flags
            if d.len() >= 2 {
                let i = 4 * rng.below(d.len() / 4 + 1).min((d.len() - 2) / 4);
                d[i] = rng.next() as u8;
            }
        }
        4 => {
            let other = &corpus[rng.below(corpus.len())];
            d.extend_from_slice(other);
        }
        5 => {
            // change an address
            if d.len() >= 4 {
                let i = 4 * rng.below(d.len() / 4).min((d.len() - 4) / 4) + 2;
                d[i] = rng.next() as u8;
                d[i + 1] = rng.next() as u8;
            }
        }
        _ => {
            // repeat the datagram until it is too large for one reply or datagram
            let n = 1 + rng.below(40);
            let copy = d.clone();
            for _ in 0..n {
                d.extend_from_slice(&copy);
            }
        }
    }
    d
}

/// 10^5 random and mutated datagrams into the board: it never panics; every
/// datagram is counted exactly once, as accepted or under one rejection reason; and
/// the board accepts exactly the datagrams the independent oracle accepts and rejects
/// the others for the reason the oracle gives. Rejected datagrams get no reply.
#[test]
fn hundred_thousand_random_and_mutated_datagrams() {
    let card = SimSetup::new(PlantKind::Motor).build().unwrap();
    let mut board = Board::new(BoardConfig::new(Clock::LockStep, 1_000_000), card).unwrap();
    let corpus = corpus();
    for d in &corpus {
        assert_eq!(oracle(d), Ok(()), "corpus datagram is valid");
    }
    let mut rng = Rng(0x5EED_1234);
    let mut bad = 0u64;
    let mut per_reason = std::collections::HashMap::new();
    let n = 100_000;
    for i in 0..n {
        let d = if rng.below(10) < 3 {
            let len = rng.below(1500);
            (0..len).map(|_| rng.next() as u8).collect::<Vec<u8>>()
        } else {
            let base = &corpus[rng.below(corpus.len())];
            mutate(&mut rng, base, &corpus)
        };
        let before = *board.stats();
        let handled = board.handle(&d);
        let after = *board.stats();
        assert_eq!(
            after.received,
            before.received + 1,
            "datagram {i} not counted"
        );
        match oracle(&d) {
            Ok(()) => {
                assert!(
                    !matches!(handled, Handled::Rejected(_)),
                    "datagram {i} {d:02x?} rejected ({handled:?}) but valid"
                );
                assert_eq!(after.accepted, before.accepted + 1);
                assert_eq!(after.rejected_total(), before.rejected_total());
            }
            Err(reason) => {
                bad += 1;
                *per_reason.entry(reason).or_insert(0u64) += 1;
                assert_eq!(handled, Handled::Rejected(reason), "datagram {i} {d:02x?}");
                assert_eq!(after.accepted, before.accepted);
                assert_eq!(
                    after.rejected_for(reason),
                    before.rejected_for(reason) + 1,
                    "datagram {i}: rejection not counted under {reason}"
                );
            }
        }
    }
    let stats = board.stats();
    assert_eq!(stats.received, n);
    assert_eq!(stats.rejected_total(), bad, "every bad datagram counted");
    assert_eq!(stats.accepted + bad, n);
    // The fuzz reached most rejection paths and accepted a fair share too.
    assert!(per_reason.len() >= 9, "reasons exercised: {per_reason:?}");
    assert!(stats.accepted > 10_000, "{stats}");
    println!("{stats}");
}
