//! `servolab board-sim`: the command line of the simulated board (run as the built
//! `servolab` binary).

#[path = "../../../tests/faults_support/mod.rs"]
mod faults_support;

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use faults_support::{scratch, servolab_binary};

/// A bundled config (16-bit DAC) is hosted behind the board's 12-bit outputs with a
/// note saying so; the board listens on 127.0.0.1 (a free port here), prints the
/// address for the host, and on SIGTERM, and on SIGINT, stops, prints its counters and
/// exits 0.
#[test]
fn board_sim_serves_a_bundled_config_and_stops_on_sigterm_and_sigint() {
    let bin = servolab_binary();
    for sig in ["-TERM", "-INT"] {
        let mut child = Command::new(&bin)
            .args(["board-sim", "circle-pi", "--bind", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut first = String::new();
        out.read_line(&mut first).unwrap();
        assert!(first.starts_with("listening on 127.0.0.1:"), "{first}");
        assert!(
            first.contains("2 axes") && first.contains("LockStep"),
            "{first}"
        );
        let mut second = String::new();
        out.read_line(&mut second).unwrap();
        assert!(
            second.starts_with("host address: hm2eth://127.0.0.1:")
                && second.contains("pacing=lockstep"),
            "{second}"
        );
        let ok = Command::new("kill")
            .args([sig, &child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let started = Instant::now();
        let status = child.wait().unwrap();
        assert!(started.elapsed() < Duration::from_secs(2));
        assert_eq!(status.code(), Some(0), "{sig}");
        let mut rest = String::new();
        out.read_to_string(&mut rest).unwrap();
        assert!(rest.contains("stopped: received 0"), "{rest}");
        let mut err = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert!(
            err.contains("card.dac_bits = 16") && err.contains("12-bit"),
            "{err}"
        );
    }
}

/// A config the board cannot host exits 2 naming the field: one without a `[card.sim]`
/// section, and one whose DAC range is not the board's +-10 V.
#[test]
fn board_sim_refuses_what_it_cannot_host() {
    let bin = servolab_binary();
    let dir = scratch("board-sim-cli-bad");
    let text = servolab::bundled::text("circle-pi").unwrap();
    let cut = text.find("\n[card.sim]\n").unwrap();
    let rest = &text[cut + 1..];
    let next = rest.find("\n[supervisor]\n").unwrap();
    let no_sim = format!("{}{}", &text[..cut + 1], &rest[next + 1..]);
    let range = text.replace("\ndac_range_v = 10.0\n", "\ndac_range_v = 20.0\n");
    assert_ne!(range, text);
    for (name, body, field) in [
        ("no-sim.toml", no_sim, "card.sim"),
        ("range.toml", range, "card.dac_range_v"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, body).unwrap();
        let o = Command::new(&bin)
            .args(["board-sim", path.to_str().unwrap(), "--bind", "127.0.0.1:0"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(field), "{name}: {err}");
    }
}
