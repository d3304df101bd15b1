//! Which network interface carries an address, and its MAC: read from `/proc/net/route`
//! and `/sys/class/net/<if>/address` (no raw sockets, no `unsafe`). Inside a network
//! namespace both show that namespace's view.

use std::net::Ipv4Addr;

/// The interface whose route covers `ip` (longest prefix; `lo` for loopback
/// addresses, which live in the local routing table that `/proc/net/route` does not
/// show), or None.
pub fn interface_for(ip: Ipv4Addr) -> Option<String> {
    if ip.is_loopback() {
        return Some("lo".to_string());
    }
    let table = std::fs::read_to_string("/proc/net/route").ok()?;
    route_lookup(&table, ip)
}

/// Longest-prefix match of `ip` in the text of `/proc/net/route`.
pub fn route_lookup(table: &str, ip: Ipv4Addr) -> Option<String> {
    let target = u32::from(ip);
    let mut best: Option<(u32, String)> = None;
    for line in table.lines().skip(1) {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 8 {
            continue;
        }
        // Destination and mask are the network-order bytes printed as a host-order
        // (little-endian) hex number.
        let (Ok(dest), Ok(mask)) = (u32::from_str_radix(f[1], 16), u32::from_str_radix(f[7], 16))
        else {
            continue;
        };
        let dest = u32::from_be_bytes(dest.to_le_bytes());
        let mask = u32::from_be_bytes(mask.to_le_bytes());
        if target & mask == dest & mask {
            let len = mask.count_ones();
            if best.as_ref().is_none_or(|(l, _)| len > *l) {
                best = Some((len, f[0].to_string()));
            }
        }
    }
    best.map(|(_, name)| name)
}

/// The MAC address of interface `name`, from sysfs.
pub fn mac_of(name: &str) -> Option<[u8; 6]> {
    if name.is_empty() || name.contains('/') || name.contains("..") {
        return None;
    }
    let text = std::fs::read_to_string(format!("/sys/class/net/{name}/address")).ok()?;
    parse_mac(text.trim())
}

/// Parses `aa:bb:cc:dd:ee:ff`.
pub fn parse_mac(s: &str) -> Option<[u8; 6]> {
    let mut mac = [0u8; 6];
    let mut parts = s.split(':');
    for byte in mac.iter_mut() {
        *byte = u8::from_str_radix(parts.next()?, 16).ok()?;
    }
    if parts.next().is_some() {
        return None;
    }
    Some(mac)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The longest matching prefix wins, and the kernel's byte order is decoded: a
    /// /30 on a veth beats the default route.
    #[test]
    fn route_table_lookup() {
        let table = "Iface\tDestination\tGateway \tFlags\tRefCnt\tUse\tMetric\tMask\t\tMTU\tWindow\tIRTT\n\
eth0\t00000000\t010200C0\t0003\t0\t0\t0\t00000000\t0\t0\t0\n\
eth0\t000200C0\t00000000\t0001\t0\t0\t0\t00FFFFFF\t0\t0\t0\n\
veth-b\t006433C6\t00000000\t0001\t0\t0\t0\tFCFFFFFF\t0\t0\t0\n";
        assert_eq!(
            route_lookup(table, Ipv4Addr::new(198, 51, 100, 2)).as_deref(),
            Some("veth-b")
        );
        assert_eq!(
            route_lookup(table, Ipv4Addr::new(192, 0, 2, 7)).as_deref(),
            Some("eth0")
        );
        assert_eq!(interface_for(Ipv4Addr::LOCALHOST).as_deref(), Some("lo"));
        assert_eq!(
            parse_mac("02:00:5e:10:00:0a"),
            Some([2, 0, 0x5e, 0x10, 0, 0x0a])
        );
        assert_eq!(parse_mac("02:00:5e"), None);
        assert_eq!(parse_mac("02:00:5e:10:00:0a:01"), None);
    }
}
