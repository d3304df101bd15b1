//! Driver options and the board address string.

use std::net::{Ipv4Addr, SocketAddrV4};
use std::str::FromStr;

use servolab_hal::MAX_AXES;

use crate::Hm2Error;
use crate::lbp16::UDP_PORT;

/// How the driver paces `wait_tick`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// The host's monotonic clock: `wait_tick` sleeps until the next period boundary,
    /// then samples the board (a real board, or the simulated board's free-running
    /// mode). Late ticks are reported as missed.
    #[default]
    WallClock,
    /// No sleeping: each tick is one write transaction and one read transaction as
    /// fast as the board answers. For the simulated board's lock-step mode, where the
    /// board advances its plant by one period per write transaction; timestamps are
    /// `seq * period`, and no tick is ever missed.
    LockStep,
}

/// Everything the driver needs besides the board itself.
///
/// The board reports what it has (encoder and PWM channels, clocks, watchdog); what
/// is wired to it (encoder resolution, the analog range of the outputs) and how the
/// host paces the loop are options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hm2EthOptions {
    /// Board IPv4 address and UDP port (27181 unless changed).
    pub board: SocketAddrV4,
    /// How `wait_tick` is paced.
    pub pacing: Pacing,
    /// Encoder counts per motor revolution per axis, after quadrature decoding (the
    /// encoders' property, not the board's). Default 10000 on every axis.
    pub counts_per_rev: [u32; MAX_AXES],
    /// Use at most this many axes (default: every channel pair the board has).
    pub max_axes: Option<usize>,
    /// Full scale of the analog outputs, volts: the 7I97's are ±10 V.
    pub analog_range_v: f64,
    /// PWM frequency of the analog outputs, Hz. The driver picks the widest PWM (up
    /// to 12 bits) the board's high clock allows at this frequency; that width is the
    /// DAC resolution it reports. Default 20 kHz (12 bits with a 200 MHz clock).
    pub pwm_frequency_hz: u32,
    /// Shortest servo period accepted, ns. LBP16 round trips take tens to hundreds of
    /// microseconds on a real link, so the default is 100 us (10 kHz); a lock-step
    /// simulation may go lower.
    pub min_period_ns: u64,
    /// Longest servo period accepted, ns. Default 1 s.
    pub max_period_ns: u64,
    /// How long a tick waits for the board's reply before returning `Timeout`, ns.
    /// Default with [`Pacing::WallClock`]: twice the period, at least 2 ms; with
    /// [`Pacing::LockStep`]: 500 ms (a simulated board shares the machine and has no
    /// deadline; only a board that is gone should time out). Sockets wait in kernel
    /// timer ticks, so the real bound is this rounded up to the next timer tick.
    pub reply_timeout_ns: Option<u64>,
    /// How long a probe or configuration transaction waits, ns. Default 100 ms.
    pub setup_timeout_ns: u64,
}

impl Hm2EthOptions {
    /// Defaults for the board at `board`.
    pub fn new(board: SocketAddrV4) -> Self {
        Hm2EthOptions {
            board,
            pacing: Pacing::WallClock,
            counts_per_rev: [10_000; MAX_AXES],
            max_axes: None,
            analog_range_v: 10.0,
            pwm_frequency_hz: 20_000,
            min_period_ns: 100_000,
            max_period_ns: 1_000_000_000,
            reply_timeout_ns: None,
            setup_timeout_ns: 100_000_000,
        }
    }

    /// Parses a board address: `hm2eth://HOST[:PORT][?KEY=VALUE&...]`, or the same
    /// without the `hm2eth://` prefix. `HOST` is an IPv4 address (or `localhost`).
    ///
    /// Keys: `pacing=wallclock|lockstep`, `cpr=N` (every axis) or `cpr=N1,N2,...`,
    /// `axes=N`, `range_v=X`, `pwm_hz=N`, `min_period_us=N`, `timeout_us=N`.
    /// ```
    /// use servolab_hal_hm2eth::{Hm2EthOptions, Pacing};
    /// let o = Hm2EthOptions::parse("hm2eth://198.51.100.2?pacing=lockstep&cpr=10000,4096").unwrap();
    /// assert_eq!(o.board.to_string(), "198.51.100.2:27181");
    /// assert_eq!(o.pacing, Pacing::LockStep);
    /// assert_eq!(&o.counts_per_rev[..3], &[10000, 4096, 4096]);
    /// assert!(Hm2EthOptions::parse("hm2eth://198.51.100.2?colour=blue").is_err());
    /// ```
    pub fn parse(address: &str) -> Result<Self, Hm2Error> {
        let bad = |reason| Hm2Error::BadOption { reason };
        let rest = address.strip_prefix("hm2eth://").unwrap_or(address);
        let (hostport, query) = match rest.split_once('?') {
            Some((h, q)) => (h, Some(q)),
            None => (rest, None),
        };
        let hostport = hostport.trim_end_matches('/');
        let (host, port) = match hostport.rsplit_once(':') {
            Some((h, p)) => (
                h,
                u16::from_str(p).map_err(|_| bad("the port is not a number in 1..=65535"))?,
            ),
            None => (hostport, UDP_PORT),
        };
        if port == 0 {
            return Err(bad("the port is not a number in 1..=65535"));
        }
        let ip = if host.eq_ignore_ascii_case("localhost") {
            Ipv4Addr::LOCALHOST
        } else {
            Ipv4Addr::from_str(host).map_err(|_| bad("the host is not an IPv4 address"))?
        };
        let mut o = Hm2EthOptions::new(SocketAddrV4::new(ip, port));
        for pair in query.into_iter().flat_map(|q| q.split('&')) {
            if pair.is_empty() {
                continue;
            }
            let (key, value) = pair
                .split_once('=')
                .ok_or(bad("an option is not KEY=VALUE"))?;
            let num = |v: &str| {
                u64::from_str(v).map_err(|_| bad("an option value is not a whole number"))
            };
            match key {
                "pacing" => {
                    o.pacing = match value {
                        "wallclock" | "wall" | "free" => Pacing::WallClock,
                        "lockstep" | "lock-step" => Pacing::LockStep,
                        _ => return Err(bad("pacing must be wallclock or lockstep")),
                    }
                }
                "cpr" => {
                    let mut last = 0u32;
                    let mut n = 0;
                    for (axis, item) in value.split(',').enumerate() {
                        if axis >= MAX_AXES {
                            return Err(bad("cpr lists more values than MAX_AXES"));
                        }
                        let v =
                            u32::from_str(item).map_err(|_| bad("cpr is not a whole number"))?;
                        if v == 0 {
                            return Err(bad("cpr must be at least 1"));
                        }
                        o.counts_per_rev[axis] = v;
                        last = v;
                        n = axis + 1;
                    }
                    for slot in o.counts_per_rev.iter_mut().skip(n) {
                        *slot = last;
                    }
                }
                "axes" => {
                    let v = num(value)?;
                    if v == 0 || v > MAX_AXES as u64 {
                        return Err(bad("axes must be in 1..=MAX_AXES"));
                    }
                    o.max_axes = Some(v as usize);
                }
                "range_v" => {
                    let v = f64::from_str(value).map_err(|_| bad("range_v is not a number"))?;
                    if !(v.is_finite() && v > 0.0) {
                        return Err(bad("range_v must be finite and > 0"));
                    }
                    o.analog_range_v = v;
                }
                "pwm_hz" => {
                    let v = num(value)?;
                    o.pwm_frequency_hz =
                        u32::try_from(v).map_err(|_| bad("pwm_hz is out of range"))?;
                    if o.pwm_frequency_hz == 0 {
                        return Err(bad("pwm_hz must be at least 1"));
                    }
                }
                "min_period_us" => {
                    let v = num(value)?;
                    if v == 0 {
                        return Err(bad("min_period_us must be at least 1"));
                    }
                    o.min_period_ns = v.saturating_mul(1_000);
                }
                "timeout_us" => {
                    let v = num(value)?;
                    if v == 0 {
                        return Err(bad("timeout_us must be at least 1"));
                    }
                    o.reply_timeout_ns = Some(v.saturating_mul(1_000));
                }
                _ => {
                    return Err(bad(
                        "unknown option (known: pacing, cpr, axes, range_v, pwm_hz, min_period_us, timeout_us)",
                    ));
                }
            }
        }
        Ok(o)
    }
}

impl FromStr for Hm2EthOptions {
    type Err = Hm2Error;
    fn from_str(s: &str) -> Result<Self, Hm2Error> {
        Hm2EthOptions::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Addresses with and without the scheme, a port and options parse; malformed
    /// ones are refused with kind `Config`.
    #[test]
    fn address_strings() {
        use servolab_hal::Error as _;
        let o = Hm2EthOptions::parse("198.51.100.2").unwrap();
        assert_eq!(
            o.board,
            SocketAddrV4::new(Ipv4Addr::new(198, 51, 100, 2), 27181)
        );
        let o = Hm2EthOptions::parse("hm2eth://localhost:40000/?axes=2&timeout_us=500").unwrap();
        assert_eq!(o.board.port(), 40000);
        assert_eq!(o.max_axes, Some(2));
        assert_eq!(o.reply_timeout_ns, Some(500_000));
        for bad in [
            "hm2eth://",
            "hm2eth://1.2.3",
            "hm2eth://1.2.3.4:0",
            "hm2eth://1.2.3.4:99999",
            "hm2eth://1.2.3.4?axes=0",
            "hm2eth://1.2.3.4?axes=9",
            "hm2eth://1.2.3.4?cpr=0",
            "hm2eth://1.2.3.4?range_v=-1",
            "hm2eth://1.2.3.4?pacing=fast",
            "hm2eth://1.2.3.4?novalue",
        ] {
            let e = Hm2EthOptions::parse(bad).unwrap_err();
            assert_eq!(e.kind(), servolab_hal::ErrorKind::Config, "{bad}");
        }
    }
}
