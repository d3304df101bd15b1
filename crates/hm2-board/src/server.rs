//! The board on a UDP socket: receive a datagram, let the [`Board`] handle it, send the
//! reply to whoever asked. Single-threaded, every loop bounded, stops on a flag.

use std::io::ErrorKind as IoKind;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use servolab_hal::MotionCard;
use servolab_hal_hm2eth::lbp16::{MAX_DATAGRAM, UDP_PORT};

use crate::board::{Board, BoardConfig, BoardError, Clock, Handled, StepHook};
use crate::identity::CHANNELS;
use crate::netif;

/// A running board's handle for tests and benches, shared with the server's thread:
/// misbehave on request (withhold or truncate the next replies, as a lossy or corrupting
/// link would) and show the outputs as they are after every datagram (what a DAQ on the
/// analog outputs and drive-enable lines would see), also after the host's driver
/// handle is gone. Atomics only: the server never blocks on it.
#[derive(Debug, Default)]
pub struct BoardProbe {
    drop_replies: AtomicU32,
    truncate_replies: AtomicU32,
    volts_bits: [AtomicU64; CHANNELS],
    drives: AtomicU32,
    datagrams: AtomicU64,
}

impl BoardProbe {
    /// A probe with nothing requested and every output off.
    pub fn new() -> Self {
        BoardProbe::default()
    }

    /// Withhold the next `n` replies (the datagrams are still executed): the host
    /// waits in vain, as for a reply lost on the wire.
    pub fn drop_next_replies(&self, n: u32) {
        self.drop_replies.store(n, Ordering::SeqCst);
    }

    /// Send the next `n` replies one byte short (the datagrams are still executed): a
    /// reply of the wrong size, which the host must not accept.
    pub fn truncate_next_replies(&self, n: u32) {
        self.truncate_replies.store(n, Ordering::SeqCst);
    }

    /// The analog output voltages after the last datagram handled, per channel.
    pub fn output_volts(&self) -> [f64; CHANNELS] {
        let mut v = [0.0; CHANNELS];
        for (slot, bits) in v.iter_mut().zip(&self.volts_bits) {
            *slot = f64::from_bits(bits.load(Ordering::SeqCst));
        }
        v
    }

    /// Bit `ch` set: channel `ch`'s drive is enabled (after the last datagram).
    pub fn drives_enabled_mask(&self) -> u32 {
        self.drives.load(Ordering::SeqCst)
    }

    /// Every analog output at 0 V and every drive disabled.
    pub fn outputs_safe(&self) -> bool {
        self.drives_enabled_mask() == 0 && self.output_volts().iter().all(|v| *v == 0.0)
    }

    /// Datagrams handled so far (published with the outputs).
    pub fn datagrams(&self) -> u64 {
        self.datagrams.load(Ordering::SeqCst)
    }

    fn publish<C: MotionCard>(&self, board: &Board<C>) {
        for (bits, v) in self.volts_bits.iter().zip(board.output_volts()) {
            bits.store(v.to_bits(), Ordering::SeqCst);
        }
        let mask = board
            .drives_enabled()
            .iter()
            .enumerate()
            .fold(0u32, |m, (ch, on)| m | u32::from(*on) << ch);
        self.drives.store(mask, Ordering::SeqCst);
        self.datagrams.fetch_add(1, Ordering::SeqCst);
    }

    /// Takes one pending request from `counter`, if any.
    fn take(counter: &AtomicU32) -> bool {
        counter
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
            .is_ok()
    }
}

/// Most plant periods simulated in one catch-up of the free-running clock; beyond
/// that the board skips time (and counts it) rather than stall its replies.
pub const MAX_CATCH_UP_STEPS: u64 = 10_000;

/// How often an idle server wakes to advance the free-running clock and check the
/// stop flag.
pub const IDLE_POLL: Duration = Duration::from_millis(1);

/// Where and how the board serves.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Address to bind. Default `127.0.0.1:27181`; port 0 picks a free port.
    pub bind: SocketAddrV4,
    /// The board itself.
    pub board: BoardConfig,
    /// Interface whose MAC the board reports (default: the one carrying `bind`, or
    /// the peer's route when bound to 0.0.0.0).
    pub interface: Option<String>,
}

impl ServerConfig {
    /// A board at 127.0.0.1:27181.
    pub fn new(board: BoardConfig) -> Self {
        ServerConfig {
            bind: SocketAddrV4::new(Ipv4Addr::LOCALHOST, UDP_PORT),
            board,
            interface: None,
        }
    }

    /// The same, bound to `bind`.
    pub fn with_bind(mut self, bind: SocketAddrV4) -> Self {
        self.bind = bind;
        self
    }
}

/// Something the server did, for a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoardEvent<'a> {
    /// A datagram came in from `peer` and was handled so.
    Datagram {
        /// Sender.
        peer: SocketAddr,
        /// The bytes.
        bytes: &'a [u8],
        /// What the board did with them.
        handled: Handled,
    },
    /// The watchdog bit at this board time.
    WatchdogBite {
        /// Board time, ns.
        time_ns: u64,
        /// Board time, ns, of the last pet (or timer load) before the bite.
        pet_ns: u64,
    },
    /// The MAC reported to a new peer, and the interface it came from.
    Peer {
        /// The peer.
        peer: SocketAddr,
        /// The interface name (if found).
        interface: Option<&'a str>,
        /// The MAC the EEPROM space reports to it.
        mac: [u8; 6],
    },
}

/// A board serving on a socket.
pub struct BoardServer<C: MotionCard> {
    sock: UdpSocket,
    board: Board<C>,
    start: Instant,
    fixed_interface: Option<String>,
    peer_macs: Vec<(Ipv4Addr, Option<String>, [u8; 6])>,
    rx: [u8; MAX_DATAGRAM + 1],
    probe: Option<Arc<BoardProbe>>,
}

impl<C: MotionCard> BoardServer<C> {
    /// Binds the socket and builds the board around `card`.
    pub fn bind(cfg: ServerConfig, card: C) -> Result<Self, BoardError> {
        let sock = UdpSocket::bind(cfg.bind)
            .map_err(|e| BoardError::Io(format!("bind {}: {e}", cfg.bind)))?;
        sock.set_read_timeout(Some(IDLE_POLL))
            .map_err(|e| BoardError::Io(format!("set the receive timeout: {e}")))?;
        let ip = *cfg.bind.ip();
        let fixed_interface = cfg.interface.clone().or_else(|| {
            if ip.is_unspecified() {
                None
            } else {
                netif::interface_for(ip)
            }
        });
        let mut board = Board::new(cfg.board, card)?;
        if let Some(mac) = fixed_interface.as_deref().and_then(netif::mac_of) {
            board.set_mac(mac);
        }
        Ok(BoardServer {
            sock,
            board,
            start: Instant::now(),
            fixed_interface,
            peer_macs: Vec::new(),
            rx: [0; MAX_DATAGRAM + 1],
            probe: None,
        })
    }

    /// Serve with `probe` attached: it sees the outputs after every datagram and can
    /// ask for replies to be withheld or truncated.
    pub fn set_probe(&mut self, probe: Arc<BoardProbe>) {
        probe.publish(&self.board);
        self.probe = Some(probe);
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddrV4 {
        match self.sock.local_addr() {
            Ok(SocketAddr::V4(a)) => a,
            _ => SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0),
        }
    }

    /// The interface whose MAC is reported (when fixed at bind).
    pub fn interface(&self) -> Option<&str> {
        self.fixed_interface.as_deref()
    }

    /// The board.
    pub fn board(&self) -> &Board<C> {
        &self.board
    }

    /// The board, mutably (before serving: to install a step hook).
    pub fn board_mut(&mut self) -> &mut Board<C> {
        &mut self.board
    }

    /// The board, taken out.
    pub fn into_board(self) -> Board<C> {
        self.board
    }

    fn now_ns(&self) -> u64 {
        self.start.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64
    }

    /// Picks the MAC for `peer` when the socket is bound to every interface.
    fn mac_for_peer(&mut self, peer: Ipv4Addr, log: &mut dyn FnMut(BoardEvent<'_>)) {
        if self.fixed_interface.is_some() {
            return;
        }
        if let Some((_, _, mac)) = self.peer_macs.iter().find(|(p, _, _)| *p == peer) {
            self.board.set_mac(*mac);
            return;
        }
        let iface = netif::interface_for(peer);
        let mac = iface.as_deref().and_then(netif::mac_of).unwrap_or([0; 6]);
        log(BoardEvent::Peer {
            peer: SocketAddr::V4(SocketAddrV4::new(peer, 0)),
            interface: iface.as_deref(),
            mac,
        });
        if self.peer_macs.len() < 64 {
            self.peer_macs.push((peer, iface, mac));
        }
        self.board.set_mac(mac);
    }

    /// Serves until `stop` is set. Every wait is bounded by [`IDLE_POLL`], so the flag
    /// is seen within about a millisecond (plus one kernel timer tick).
    pub fn run(&mut self, stop: &AtomicBool) {
        self.run_with(stop, &mut |_| {});
    }

    /// [`BoardServer::run`], reporting what happens to `log`.
    pub fn run_with(&mut self, stop: &AtomicBool, log: &mut dyn FnMut(BoardEvent<'_>)) {
        let free = self.board.config().clock == Clock::FreeRunning;
        let mut errors_in_a_row = 0u32;
        while !stop.load(Ordering::Relaxed) {
            // Anything received arrived after this instant.
            let waiting_since = self.now_ns();
            let received = self.sock.recv_from(&mut self.rx);
            if free {
                let now = self.now_ns();
                let bite_by = if received.is_ok() { waiting_since } else { now };
                self.board.advance_to(now, MAX_CATCH_UP_STEPS, bite_by);
            }
            match received {
                Ok((n, peer)) => {
                    errors_in_a_row = 0;
                    if let SocketAddr::V4(p) = peer {
                        self.mac_for_peer(*p.ip(), log);
                    }
                    let handled = self.board.handle(&self.rx[..n]);
                    // The outputs are published before the reply leaves, so a host that
                    // has its reply sees them through the probe.
                    let mut len = match handled {
                        Handled::Reply(len) => Some(len),
                        _ => None,
                    };
                    if let Some(p) = &self.probe {
                        p.publish(&self.board);
                        if len.is_some() && BoardProbe::take(&p.drop_replies) {
                            self.board.stats_mut().replies_dropped += 1;
                            len = None;
                        } else if len.is_some() && BoardProbe::take(&p.truncate_replies) {
                            self.board.stats_mut().replies_truncated += 1;
                            len = len.map(|l| l - 1);
                        }
                    }
                    if let Some(len) = len {
                        match self.sock.send_to(&self.board.reply()[..len], peer) {
                            Ok(_) => self.board.stats_mut().replies_sent += 1,
                            Err(_) => self.board.stats_mut().send_errors += 1,
                        }
                    }
                    if free {
                        self.board.check_watchdog_now();
                    }
                    log(BoardEvent::Datagram {
                        peer,
                        bytes: &self.rx[..n],
                        handled,
                    });
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        IoKind::WouldBlock | IoKind::TimedOut | IoKind::Interrupted
                    ) => {}
                Err(_) => {
                    // e.g. a queued ICMP error; never spin on a broken socket
                    errors_in_a_row += 1;
                    if errors_in_a_row > 100 {
                        std::thread::sleep(IDLE_POLL);
                    }
                }
            }
            if self.board.take_bite() {
                log(BoardEvent::WatchdogBite {
                    time_ns: self.board.time_ns(),
                    pet_ns: self.board.watchdog_pet_ns(),
                });
            }
        }
    }
}

/// A board serving on its own thread.
pub struct BoardHandle<C: MotionCard + Send + 'static> {
    addr: SocketAddrV4,
    probe: Arc<BoardProbe>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Board<C>>>,
}

/// Starts a board serving on a thread; returns once the socket is bound.
pub fn spawn<C>(cfg: ServerConfig, card: C) -> Result<BoardHandle<C>, BoardError>
where
    C: MotionCard + Send + 'static,
    C::Error: Send,
{
    spawn_with_hook(cfg, card, None)
}

/// [`spawn`], with a [`Board::set_step_hook`] hook installed before the board serves.
pub fn spawn_with_hook<C>(
    cfg: ServerConfig,
    card: C,
    hook: Option<StepHook<C>>,
) -> Result<BoardHandle<C>, BoardError>
where
    C: MotionCard + Send + 'static,
    C::Error: Send,
{
    let mut server = BoardServer::bind(cfg, card)?;
    if let Some(hook) = hook {
        server.board_mut().set_step_hook(hook);
    }
    let probe = Arc::new(BoardProbe::new());
    server.set_probe(Arc::clone(&probe));
    let addr = server.local_addr();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("hm2-board".into())
        .spawn(move || {
            server.run(&flag);
            server.into_board()
        })
        .map_err(|e| BoardError::Io(format!("spawn the board thread: {e}")))?;
    Ok(BoardHandle {
        addr,
        probe,
        stop,
        thread: Some(thread),
    })
}

impl<C: MotionCard + Send + 'static> BoardHandle<C> {
    /// Where the board listens.
    pub fn addr(&self) -> SocketAddrV4 {
        self.addr
    }

    /// The board's probe (outputs, and replies withheld or truncated on request).
    pub fn probe(&self) -> Arc<BoardProbe> {
        Arc::clone(&self.probe)
    }

    /// Stops the board (its socket closes: from then on nothing answers) and returns
    /// it, with its hosted card and counters.
    pub fn stop(mut self) -> Option<Board<C>> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

impl<C: MotionCard + Send + 'static> Drop for BoardHandle<C> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
