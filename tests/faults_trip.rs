//! Every config under `configs/faults/` that must trip does trip, with the right kind,
//! at the expected tick, with a safe stop in the tick of detection and nothing lost:
//!
//! * `summary.json` says `status: "faulted"` and `fault: {kind, tick, message}`, with
//!   every contract key present;
//! * `timeseries.csv` has exactly one row per executed tick (header excluded), the rows
//!   are consecutive ticks, and the last row is the faulting tick;
//! * the faulting row's torque and DAC columns are zero: nothing was commanded in the
//!   tick the fault was detected (the card was put into its safe state before the row
//!   was written), and since the loop ends there, nothing after it.
//!
//! The order of card calls around a fault (safe state before anything else) is pinned
//! separately in `faults_loop.rs`, the exit codes of the binary in `crates/cli/tests/faults_cli.rs`.

mod faults_support;

use faults_support::*;

/// A fault config and what it must produce.
struct Case {
    /// File stem under `configs/faults/`.
    name: &'static str,
    /// `fault.kind`.
    kind: &'static str,
    /// Inclusive range of `fault.tick`.
    ticks: (u64, u64),
    /// `Some(true)`: saturation must precede the trip; `Some(false)`: none may.
    saturated: Option<bool>,
}

const CASES: &[Case] = &[
    // the supervisor's plausibility check, in the tick of the bad sample
    Case {
        name: "encoder-glitch",
        kind: "encoder_jump",
        ticks: (1500, 1500),
        saturated: Some(false),
    },
    // a slip below the plausibility limit is a following error
    Case {
        name: "encoder-slip",
        kind: "following_error",
        ticks: (1500, 1510),
        saturated: None,
    },
    // frozen counter on the arm: the stuck check, within ~10 ms at cruise
    Case {
        name: "stuck-encoder",
        kind: "encoder_stuck",
        ticks: (1500, 1510),
        saturated: None,
    },
    // frozen counter on the motor's velocity loop (no following error there)
    Case {
        name: "motor-stuck-encoder",
        kind: "encoder_stuck",
        ticks: (20000, 20010),
        saturated: None,
    },
    // the card's line-break detection
    Case {
        name: "encoder-loss",
        kind: "encoder_fault",
        ticks: (1500, 1500),
        saturated: Some(false),
    },
    // 3 missed at 1500: the late tick is 1503
    Case {
        name: "missed-ticks",
        kind: "missed_ticks",
        ticks: (1503, 1503),
        saturated: Some(false),
    },
    Case {
        name: "amplifier-fault",
        kind: "amplifier_fault",
        ticks: (1500, 1500),
        saturated: Some(false),
    },
    // the last write is in tick 1499 (it drives the period ending at 1500); the periods
    // ending at 1501..=1505 are silent, and the 5th (watchdog_ticks) trips
    Case {
        name: "watchdog",
        kind: "watchdog",
        ticks: (1505, 1505),
        saturated: Some(false),
    },
    // sustained saturation, then the arm is pushed out of the following-error band
    Case {
        name: "dac-saturation",
        kind: "following_error",
        ticks: (500, 1000),
        saturated: Some(true),
    },
    // a sudden disturbance within the torque limit
    Case {
        name: "large-disturbance",
        kind: "following_error",
        ticks: (1500, 1520),
        saturated: Some(false),
    },
];

fn check(case: &Case) {
    let (cfg, file) = load_fault_config(case.name);
    let out = scratch(&format!("trip-{}", case.name));
    let result = run_to(&cfg, &file, &out);
    let s = read_summary(&out);
    assert_summary_complete(&s);
    let name = case.name;
    assert_eq!(s["status"], "faulted", "{name}: {s}");
    assert_eq!(s["fault"]["kind"], case.kind, "{name}: {}", s["fault"]);
    let tick = s["fault"]["tick"].as_u64().unwrap();
    assert!(
        (case.ticks.0..=case.ticks.1).contains(&tick),
        "{name}: fault at tick {tick}, expected {:?}",
        case.ticks
    );
    // the in-memory summary is the one written
    assert_eq!(result.summary.fault.as_ref().unwrap().tick, tick);

    let ticks = s["loop"]["ticks"].as_u64().unwrap();
    let csv = Csv::read(&out);
    assert_eq!(
        csv.rows.len() as u64,
        ticks,
        "{name}: one row per executed tick"
    );
    let rate = s["loop"]["rate_hz"].as_f64().unwrap();
    let t = csv.col("time_s");
    // Consecutive ticks, except across missed ticks (the card reports them).
    let seq: Vec<u64> = csv
        .rows
        .iter()
        .map(|r| (r[t] * rate).round() as u64)
        .collect();
    assert_eq!(seq[0], 1, "{name}: the first row is tick 1");
    for w in seq.windows(2) {
        assert!(w[1] > w[0], "{name}: ticks out of order: {w:?}");
    }
    assert_eq!(
        *seq.last().unwrap(),
        tick,
        "{name}: the last row is the faulting tick"
    );
    // Safe stop in the tick of detection: zero command on the faulting row. The rows
    // before it carry real commands (the controller was running: not all zero).
    let cmd_cols: Vec<usize> = csv
        .header
        .iter()
        .enumerate()
        .filter(|(_, h)| h.starts_with("dac") || (h.starts_with("torque") && h.ends_with("_nm")))
        .map(|(i, _)| i)
        .collect();
    assert!(
        cmd_cols.len() >= 2,
        "{name}: command columns {:?}",
        csv.header
    );
    let last = csv.rows.last().unwrap();
    for &c in &cmd_cols {
        assert_eq!(
            last[c], 0.0,
            "{name}: {} is not zero on the faulting row",
            csv.header[c]
        );
    }
    let before = &csv.rows[csv.rows.len() - 2];
    assert!(
        cmd_cols.iter().any(|&c| before[c] != 0.0),
        "{name}: the tick before the fault already had a zero command"
    );
    let saturated = s["loop"]["saturated_ticks"].as_u64().unwrap();
    match case.saturated {
        Some(true) => assert!(saturated > 0, "{name}: expected saturation first"),
        Some(false) => assert_eq!(saturated, 0, "{name}: unexpected saturation"),
        None => {}
    }
}

/// Every trip config, checked as described in the module docs.
#[test]
fn every_trip_config_stops_safely_with_its_fault_kind() {
    for case in CASES {
        check(case);
    }
}

/// The table above covers every trip config shipped (any file not named `ok-*`), so a
/// new fault config cannot be added without a test.
#[test]
fn every_shipped_trip_config_is_tested() {
    let dir = root().join("configs/faults");
    let mut shipped: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            let stem = name.strip_suffix(".toml")?.to_string();
            (!stem.starts_with("ok-")).then_some(stem)
        })
        .collect();
    shipped.sort();
    let mut tested: Vec<String> = CASES.iter().map(|c| c.name.to_string()).collect();
    tested.sort();
    assert_eq!(shipped, tested);
}
