//! `summary.json`: the machine-readable result of a run (the contract in
//! `docs/architecture.md`), and the short human summary printed on stdout.

use serde::{Deserialize, Serialize};

use crate::metrics::{ContourMetrics, ErrorMetrics, RmsMax};

/// A fault as reported in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultJson {
    /// Stable kind (`following_error`, `watchdog`, `amplifier_fault`, ...).
    pub kind: String,
    /// Tick at which it was detected.
    pub tick: u64,
    /// What happened.
    pub message: String,
}

/// Metrics of a run. Arm runs fill the contour and lag keys, motor runs the velocity
/// keys; both the following error and the per-segment table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MetricsJson {
    /// Contour error from the encoder-measured joints, um.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub contour_error_um: Option<ContourMetrics>,
    /// Contour error from the true joint state, um (simulation only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub contour_error_true_um: Option<ContourMetrics>,
    /// Velocity error from the encoder-difference estimate, rad/s.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub velocity_error_rad_s: Option<RmsMax>,
    /// Velocity error from the true velocity, rad/s (simulation only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub velocity_error_true_rad_s: Option<RmsMax>,
    /// Start and end of the window the metrics cover, s.
    pub window_s: [f64; 2],
    /// Samples in the window.
    pub samples: u64,
    /// Tracking error along the path (the lag) from the encoders, um: arm runs (`null`
    /// without samples); absent for the motor.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lag_um: Figure,
    /// The lag from the true joint state, um (arm runs; `null` without truth).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lag_true_um: Figure,
    /// Following error per axis (position reference minus the encoder position), rad;
    /// `null` for an axis without samples.
    #[serde(default)]
    pub following_error_rad: Vec<Option<ErrorMetrics>>,
    /// Following error per axis from the true position, rad (`null` without truth).
    #[serde(default)]
    pub following_error_true_rad: Vec<Option<ErrorMetrics>>,
    /// The same figures per reference segment (the segment the reference reports active
    /// at each sample), in segment order.
    #[serde(default)]
    pub segments: Vec<SegmentJson>,
}

/// A figure that applies to some experiments only: `None` is left out of the JSON (not
/// this experiment's), `Some(None)` is `null` (no samples), never zeros that would read
/// as a perfect result.
pub type Figure = Option<Option<ErrorMetrics>>;

/// The metrics of one reference segment over the window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SegmentJson {
    /// Segment index (the `segment` column of `timeseries.csv`).
    pub segment: u32,
    /// Where the segment comes from: the spec field, the file line, what it is.
    pub origin: String,
    /// First and last time counted in the segment, s (`null`: none).
    pub window_s: Option<[f64; 2]>,
    /// Samples counted in the segment.
    pub samples: u64,
    /// Contour error from the encoders, um (arm).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub contour_error_um: Figure,
    /// Contour error from the true state, um (arm, simulation only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub contour_error_true_um: Figure,
    /// Lag from the encoders, um (arm).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lag_um: Figure,
    /// Lag from the true state, um (arm, simulation only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lag_true_um: Figure,
    /// Velocity error from the encoder estimate, rad/s (motor).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub velocity_error_rad_s: Figure,
    /// Velocity error from the true velocity, rad/s (motor, simulation only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub velocity_error_true_rad_s: Figure,
}

/// Wake-up jitter percentiles, us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JitterJson {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

/// Loop statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopJson {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks planned.
    pub ticks_planned: u64,
    /// Ticks that started more than a period late (realtime only; 0 in simulated time).
    pub overruns: u64,
    /// Ticks the card reported missed.
    pub missed_ticks: u64,
    /// Servo periods lost by wall time under the runner's pacer (`--realtime`): a stall
    /// of `n` periods counts `n` here however few overruns it makes. Absent in
    /// simulated time and when the card paces itself (its own lost ticks are
    /// `missed_ticks`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missed_periods: Option<u64>,
    /// `wait_tick` timeouts retried (a fault only past `supervisor.timeout_retries` in a
    /// row; always 0 on the simulated card).
    #[serde(default)]
    pub timeouts: u64,
    /// Ticks with a saturated torque command.
    pub saturated_ticks: u64,
    /// "simulated" or "realtime".
    pub clock: String,
    /// Wake-up jitter (with `--realtime` only).
    pub jitter_us: Option<JitterJson>,
    /// The ring between the loop and the time-series writer thread (with a wall clock
    /// only: `--realtime` or a card that paces itself).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record_ring: Option<RingJson>,
    /// Wall time spent in the loop alone, s.
    pub loop_wall_s: f64,
    /// Mean wall time per tick in the loop, ns.
    pub ns_per_tick: f64,
}

/// How full the recorder's ring got: the loop hands recorded rows to a writer thread
/// through it (see `crates/runner/src/record.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RingJson {
    /// Rows the ring holds.
    pub capacity_rows: u64,
    /// Most rows recorded but not yet written at once (the high-water mark).
    pub high_water_rows: u64,
    /// Times the loop waited for the writer because the ring was full (0 in a healthy
    /// real-time run).
    pub stalls: u64,
}

/// The whole `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Experiment: "motor", "circle" (the paper's arm experiment) or "arm" (the arm on
    /// another reference).
    pub experiment: String,
    /// The reference's kind (`circle`, `path`, `gcode`, `velocity_setpoint`, `chirp`, ...).
    #[serde(default)]
    pub reference: String,
    /// Scheme, e.g. "pi+friction+proposed".
    pub controller: String,
    /// "completed", "faulted" or "interrupted".
    pub status: String,
    /// The fault, when `status` is "faulted".
    pub fault: Option<FaultJson>,
    /// Error metrics.
    pub metrics: MetricsJson,
    /// Final observer gains per axis `[p, i, d]` (absent for schemes without one).
    pub gains_final: Option<Vec<[f64; 3]>>,
    /// Loop statistics.
    #[serde(rename = "loop")]
    pub loop_stats: LoopJson,
    /// Wall time of the whole run including outputs, s.
    pub wall_s: f64,
    /// Simulated time over loop wall time.
    pub realtime_factor: f64,
    /// Seed used.
    pub seed: u64,
    /// Config file (or `<embedded default>`).
    pub config: String,
    /// The card backend the run used (`sim`, ...).
    pub backend: String,
    /// Where the true-state metrics come from (the simulator's backend), or `null` when
    /// the card knows nothing beyond its encoders: then only encoder-based metrics exist.
    pub truth: Option<String>,
    /// Largest following error per axis, rad.
    pub max_following_error_rad: Vec<f64>,
    /// Files written, relative to the output folder (`summary.json` last).
    pub files: Vec<String>,
    /// Every file beside `summary.json`, with its size and row count, as it was on disk
    /// when the summary was written (see [`crate::run_dir`]): the summary matches the
    /// folder exactly when every entry does.
    #[serde(default)]
    pub manifest: Vec<ManifestEntry>,
    /// The servolab version that ran (the runner package's version).
    #[serde(default)]
    pub version: String,
    /// The machine that ran it.
    #[serde(default)]
    pub host: HostJson,
}

/// The host a run ran on, for provenance (what `compare` needs to tell two machines
/// apart). Read once per run, outside the loop; unknown fields are empty.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HostJson {
    /// CPU model (`/proc/cpuinfo` "model name"), empty where unknown.
    pub cpu: String,
    /// Logical CPUs available to the process.
    pub cpus: usize,
    /// Operating system and kernel release, e.g. `linux 6.8.0-45-generic`.
    pub os: String,
}

impl HostJson {
    /// This machine.
    pub fn this() -> HostJson {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_default();
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| s.trim().to_string())
            .unwrap_or_default();
        let os = if kernel.is_empty() {
            std::env::consts::OS.to_string()
        } else {
            format!("{} {kernel}", std::env::consts::OS)
        };
        HostJson {
            cpu,
            cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
            os,
        }
    }
}

/// One file of a run folder, as `summary.json` lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// File name, relative to the folder.
    pub file: String,
    /// Size, bytes.
    pub bytes: u64,
    /// Data rows of the time-series file (in a CSV, the lines after the header); `null`
    /// for other files.
    pub rows: Option<u64>,
    /// The time-series file's decimation: it holds every `every_ticks`-th tick
    /// (`output.record_every`; 1: every tick). Absent for other files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every_ticks: Option<u64>,
}

impl Summary {
    /// A few lines for a person at a terminal.
    pub fn human(&self) -> String {
        let mut s = format!(
            "{} ({} / {}): {}",
            self.scenario, self.experiment, self.controller, self.status
        );
        if let Some(f) = &self.fault {
            s += &format!("\n  fault: {} at tick {}: {}", f.kind, f.tick, f.message);
        }
        let m = &self.metrics;
        if let Some(c) = &m.contour_error_um {
            s += &format!(
                "\n  contour error (encoders): AIAE {:.2} um, RMS {:.2} um, MAX {:.2} um",
                c.aiae, c.rms, c.max
            );
        }
        if let Some(c) = &m.contour_error_true_um {
            s += &format!(
                "\n  contour error (true):     AIAE {:.2} um, RMS {:.2} um, MAX {:.2} um",
                c.aiae, c.rms, c.max
            );
        }
        if let Some(v) = &m.velocity_error_rad_s {
            s += &format!(
                "\n  velocity error (encoder): RMS {:.4} rad/s, MAX {:.4} rad/s",
                v.rms, v.max
            );
        }
        if let Some(v) = &m.velocity_error_true_rad_s {
            s += &format!(
                "\n  velocity error (true):    RMS {:.4} rad/s, MAX {:.4} rad/s",
                v.rms, v.max
            );
        }
        if let Some(Some(l)) = &m.lag_um {
            s += &format!(
                "\n  lag along the path (encoders): AIAE {:.2} um, RMS {:.2} um, MAX {:.2} um",
                l.aiae, l.rms, l.max
            );
        }
        s += &format!(
            "\n  window {:.3}..{:.3} s, {} samples",
            m.window_s[0], m.window_s[1], m.samples
        );
        if m.segments.len() > 1 {
            s += &format!(
                "; {} segments (per-segment figures in summary.json)",
                m.segments.len()
            );
        }
        if let Some(g) = &self.gains_final {
            let parts: Vec<String> = g
                .iter()
                .map(|a| format!("[{:.3}, {:.3}, {:.3}]", a[0], a[1], a[2]))
                .collect();
            s += &format!("\n  final gains [p, i, d]: {}", parts.join(" "));
        }
        let l = &self.loop_stats;
        s += &format!(
            "\n  loop: {} ticks at {} Hz ({}), {:.0} ns/tick, {:.0}x real time, {} saturated",
            l.ticks, l.rate_hz, l.clock, l.ns_per_tick, self.realtime_factor, l.saturated_ticks
        );
        if let Some(j) = &l.jitter_us {
            s += &format!(
                "\n  jitter: p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; {} overruns, {} periods missed",
                j.p50,
                j.p99,
                j.p999,
                j.max,
                l.overruns,
                l.missed_periods.unwrap_or(0)
            );
        }
        s += &format!("\n  wall {:.3} s", self.wall_s);
        s
    }
}
