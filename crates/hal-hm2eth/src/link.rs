//! The UDP link to the board: one connected socket, a receive buffer allocated once.

use std::io::ErrorKind as IoKind;
use std::net::{SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

use crate::Hm2Error;
use crate::lbp16::MAX_DATAGRAM;

/// Most stale datagrams discarded while waiting for one reply: bounds every receive
/// loop even if something floods the socket.
const MAX_DISCARDS: usize = 64;

/// What one receive attempt produced.
pub(crate) enum Received {
    /// A datagram of this many bytes is in the buffer.
    Datagram(usize),
    /// Nothing arrived before the deadline.
    TimedOut,
}

pub(crate) struct Link {
    sock: UdpSocket,
    /// Receive timeout currently set on the socket (setsockopt only when it changes).
    timeout: Option<Duration>,
    pub(crate) rx: [u8; MAX_DATAGRAM + 1],
    /// Datagrams received but discarded (stale or malformed), for diagnostics.
    pub(crate) discarded: u64,
}

impl Link {
    pub(crate) fn open(board: SocketAddrV4) -> Result<Link, Hm2Error> {
        let sock =
            UdpSocket::bind(("0.0.0.0", 0)).map_err(|e| Hm2Error::io("bind a UDP socket", &e))?;
        sock.connect(board)
            .map_err(|e| Hm2Error::io("connect to the board", &e))?;
        Ok(Link {
            sock,
            timeout: None,
            rx: [0; MAX_DATAGRAM + 1],
            discarded: 0,
        })
    }

    pub(crate) fn send(&self, op: &'static str, bytes: &[u8]) -> Result<(), Hm2Error> {
        match self.sock.send(bytes) {
            Ok(n) if n == bytes.len() => Ok(()),
            Ok(_) => Err(Hm2Error::Io {
                op,
                kind: IoKind::WriteZero,
            }),
            Err(e) => Err(Hm2Error::io(op, &e)),
        }
    }

    fn set_timeout(&mut self, d: Duration) -> Result<(), Hm2Error> {
        let d = d.max(Duration::from_micros(1));
        if self.timeout != Some(d) {
            self.sock
                .set_read_timeout(Some(d))
                .map_err(|e| Hm2Error::io("set the receive timeout", &e))?;
            self.timeout = Some(d);
        }
        Ok(())
    }

    /// Waits for one datagram until `deadline`.
    pub(crate) fn recv(
        &mut self,
        op: &'static str,
        deadline: Instant,
    ) -> Result<Received, Hm2Error> {
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(Received::TimedOut);
            }
            // Keep the socket timeout unless it would overshoot the deadline by more
            // than a millisecond (so the steady tick path makes no setsockopt call).
            let remaining = deadline - now;
            if self
                .timeout
                .is_none_or(|t| t > remaining + Duration::from_millis(1))
            {
                self.set_timeout(remaining)?;
            }
            match self.sock.recv(&mut self.rx) {
                Ok(n) => return Ok(Received::Datagram(n)),
                Err(e) if matches!(e.kind(), IoKind::WouldBlock | IoKind::TimedOut) => continue,
                Err(e) if e.kind() == IoKind::Interrupted => continue,
                Err(e) => return Err(Hm2Error::io(op, &e)),
            }
        }
    }

    /// Discards every datagram already queued (bounded).
    pub(crate) fn drain(&mut self) {
        if self.sock.set_nonblocking(true).is_err() {
            return;
        }
        for _ in 0..MAX_DISCARDS {
            match self.sock.recv(&mut self.rx) {
                Ok(_) => self.discarded += 1,
                Err(e) if e.kind() == IoKind::WouldBlock => break,
                // a queued ICMP error (port unreachable) is consumed by this read
                Err(_) => continue,
            }
        }
        let _ = self.sock.set_nonblocking(false);
    }

    /// Sends `request` and waits for a reply of exactly `reply_len` bytes for which
    /// `accept` returns true, discarding others (bounded), until `timeout` has passed.
    ///
    /// A datagram of the right length that `accept` refuses is a stale reply to an
    /// earlier transaction (a reply that came after its own deadline): it is discarded
    /// and, if nothing better arrives, the transaction times out (retryable). Only a
    /// datagram of the wrong length makes the failure a malformed reply.
    pub(crate) fn transact(
        &mut self,
        op: &'static str,
        tick: u64,
        request: &[u8],
        reply_len: usize,
        timeout: Duration,
        mut accept: impl FnMut(&[u8]) -> bool,
    ) -> Result<(), Hm2Error> {
        let start = Instant::now();
        let deadline = start + timeout;
        self.set_timeout(timeout)?;
        self.send(op, request)?;
        let mut last_bad: Option<usize> = None;
        for _ in 0..MAX_DISCARDS {
            match self.recv(op, deadline)? {
                Received::Datagram(n) if n == reply_len => {
                    if accept(&self.rx[..n]) {
                        return Ok(());
                    }
                    self.discarded += 1;
                }
                Received::Datagram(n) => {
                    self.discarded += 1;
                    last_bad = Some(n);
                }
                Received::TimedOut => break,
            }
        }
        match last_bad {
            Some(got) => Err(Hm2Error::BadReply {
                op,
                tick,
                got,
                expected: reply_len,
            }),
            None => Err(Hm2Error::Timeout {
                op,
                tick,
                waited_us: start.elapsed().as_micros().min(u128::from(u64::MAX)) as u64,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::{Ipv4Addr, SocketAddr};

    /// A peer on the loopback that answers one request with `replies`.
    fn peer_answering(replies: Vec<Vec<u8>>) -> (Link, std::thread::JoinHandle<()>) {
        let peer = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
        let SocketAddr::V4(addr) = peer.local_addr().unwrap() else {
            unreachable!("bound to an IPv4 address")
        };
        let mut link = Link::open(addr).unwrap();
        // the peer answers whoever sent the request
        let h = std::thread::spawn(move || {
            let mut buf = [0u8; 64];
            let (_, from) = peer.recv_from(&mut buf).unwrap();
            for r in replies {
                peer.send_to(&r, from).unwrap();
            }
        });
        link.discarded = 0;
        (link, h)
    }

    /// A reply of the right length that the caller refuses (a stale reply to an earlier
    /// request) is discarded, and with nothing else arriving the transaction times out
    /// (retryable), not a malformed-reply error.
    #[test]
    fn only_stale_replies_time_out() {
        let (mut link, h) = peer_answering(vec![vec![1, 0, 0, 0], vec![2, 0, 0, 0]]);
        let r = link.transact("t", 7, &[0], 4, Duration::from_millis(300), |r| r[0] == 9);
        h.join().unwrap();
        assert!(matches!(r, Err(Hm2Error::Timeout { tick: 7, .. })), "{r:?}");
        assert_eq!(link.discarded, 2);
    }

    /// A stale reply followed by the expected one: the expected one is taken.
    #[test]
    fn a_stale_reply_then_the_right_one_succeeds() {
        let (mut link, h) = peer_answering(vec![vec![1, 0, 0, 0], vec![9, 0, 0, 0]]);
        let r = link.transact("t", 7, &[0], 4, Duration::from_secs(5), |r| r[0] == 9);
        h.join().unwrap();
        assert!(r.is_ok(), "{r:?}");
        assert_eq!(link.discarded, 1);
        assert_eq!(link.rx[0], 9);
    }

    /// A datagram of the wrong length is malformed: the transaction fails with a bad
    /// reply naming both lengths.
    #[test]
    fn a_short_reply_is_malformed() {
        let (mut link, h) = peer_answering(vec![vec![9, 0, 0]]);
        let r = link.transact("t", 7, &[0], 4, Duration::from_millis(300), |r| r[0] == 9);
        h.join().unwrap();
        assert!(
            matches!(
                r,
                Err(Hm2Error::BadReply {
                    got: 3,
                    expected: 4,
                    ..
                })
            ),
            "{r:?}"
        );
    }
}
