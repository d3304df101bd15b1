//! Side-by-side timing of a floor loop and the real loop, printed after criterion's
//! own groups: rounds alternate between the contenders (so the other tenants' load hits
//! both alike) and the medians and their ratios are printed.

use std::time::Instant;

use servolab::config::Config;
use servolab::run::{RunOptions, run};

/// One contender: a name and a run that returns the seconds its loop took (the real
/// loop reports its own `loop_wall_s`, which leaves out config and output set-up).
pub struct Contender<'a> {
    /// Shown in the table.
    pub name: &'a str,
    /// Runs once, returns the loop's wall time, s.
    pub run: &'a dyn Fn() -> f64,
}

/// Whether to print the ratio table: not under `--profile-time` (callgrind, a profiler)
/// and not when a name filter is given that does not contain `ratio`.
pub fn wanted() -> bool {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a.starts_with("--profile-time")) {
        return false;
    }
    let filters: Vec<&String> = args
        .iter()
        .filter(|a| !a.starts_with('-') && a.parse::<f64>().is_err())
        .collect();
    filters.is_empty() || filters.iter().any(|f| f.contains("ratio"))
}

/// Wall time of `f`, s.
pub fn timed(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Run every contender `rounds` times, interleaved, and print the medians, each as
/// a multiple of the first contender (the floor) and as a real-time factor for a
/// run of `sim_s` simulated seconds in `ticks` ticks.
pub fn print_ratios(
    title: &str,
    contenders: &[Contender<'_>],
    rounds: usize,
    sim_s: f64,
    ticks: u64,
) {
    let mut times = vec![Vec::with_capacity(rounds); contenders.len()];
    for c in contenders {
        (c.run)(); // warm-up
    }
    for _ in 0..rounds {
        for (c, t) in contenders.iter().zip(times.iter_mut()) {
            t.push((c.run)());
        }
    }
    let medians: Vec<f64> = times.iter_mut().map(|t| median(t)).collect();
    println!("\n{title}: medians of {rounds} interleaved rounds");
    println!(
        "{:<44} {:>10} {:>10} {:>10} {:>8}",
        "loop", "ms", "ns/tick", "x real", "x floor"
    );
    for (c, m) in contenders.iter().zip(&medians) {
        println!(
            "{:<44} {:>10.3} {:>10.1} {:>10.0} {:>8.2}",
            c.name,
            m * 1e3,
            m * 1e9 / ticks as f64,
            sim_s / m,
            m / medians[0]
        );
    }
}

/// Run options of the real loop: files written to a scratch folder `dir`, or none.
pub fn opts(write_files: bool, dir: &str) -> RunOptions {
    RunOptions {
        backend: None,
        out_dir: std::env::temp_dir().join(dir),
        realtime: false,
        duration_s: None,
        seed: None,
        write_files,
        keep_series: false,
    }
}

/// One real run of `cfg`; the loop's own wall time, s.
pub fn real_loop_s(cfg: &Config, file: &str, o: &RunOptions) -> f64 {
    let r = run(cfg, file, o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed");
    r.summary.loop_stats.loop_wall_s
}

/// The floor against the real loop of `cfg` three ways (outputs off, the plot series in
/// memory with the CSV off, and as the CLI runs it: CSV + series), `rounds` interleaved
/// rounds; `tag` names the scratch folders.
#[allow(clippy::too_many_arguments)]
pub fn floor_vs_real(
    title: &str,
    floor_name: &str,
    floor: &dyn Fn(),
    cfg: &Config,
    file: &str,
    tag: &str,
    rounds: usize,
    sim_s: f64,
    ticks: u64,
) {
    let off = opts(false, "servolab-bench-unused");
    let mut series_cfg = cfg.clone();
    series_cfg.output.csv = false;
    let series = opts(true, &format!("servolab-floor-bench-{tag}series"));
    let cli = opts(true, &format!("servolab-floor-bench-{tag}cli"));
    print_ratios(
        title,
        &[
            Contender {
                name: floor_name,
                run: &|| timed(floor),
            },
            Contender {
                name: "servolab, outputs off",
                run: &|| real_loop_s(cfg, file, &off),
            },
            Contender {
                name: "servolab, plot series in memory (csv off)",
                run: &|| real_loop_s(&series_cfg, file, &series),
            },
            Contender {
                name: "servolab as the CLI runs it (CSV + series)",
                run: &|| real_loop_s(cfg, file, &cli),
            },
        ],
        rounds,
        sim_s,
        ticks,
    );
}
