//! Property: whatever is done to a bundled config (keys deleted, types changed, NaN,
//! inf, huge, tiny, zero or negative numbers injected, the text truncated), servolab
//! never panics and never hangs: the config is rejected with errors naming the file and
//! a problem, or the run completes or faults. What `validate` accepts, `run` runs (it
//! never fails later in its set-up).
//!
//! Runs that pass validation are capped at a few thousand ticks (through the duration,
//! as `--duration` would) and must finish within a wall-clock deadline. 64 cases from a
//! fixed seed by default; `PROPTEST_CASES=2000 SERVOLAB_FUZZ_RANDOM=1 cargo test --release
//! -p servolab-suite --test bad_input_fuzz` digs deeper. `sweep_single_scalings`
//! (ignored, ~minutes) applies every type-preserving scaling to every node of every
//! bundled config, one at a time.

mod faults_support;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use proptest::prelude::*;
use proptest::sample::Index;
use servolab::config::parse;
use servolab::run::RunOptions;
use toml::{Table, Value};

/// One step of a path into a TOML document.
#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Idx(usize),
}

/// Every node's path (tables, arrays and leaves), depth first.
fn paths(v: &Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                prefix.push(Seg::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(Seg::Idx(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn node_mut<'a>(v: &'a mut Value, path: &[Seg]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Seg::Key(k), Value::Table(t)) => t.get_mut(k)?,
            (Seg::Idx(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// What to do at a node.
#[derive(Debug, Clone)]
enum Mutation {
    Delete,
    Float(f64),
    Int(i64),
    Scale(f64),
    Str,
    Bool,
    EmptyArray,
    EmptyTable,
}

fn special_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        Just(-1e300),
        Just(1e-300),
        Just(0.0),
        Just(-0.0),
        Just(-1.0),
        Just(1e9),
        any::<f64>(),
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        2 => Just(Mutation::Delete),
        3 => special_float().prop_map(Mutation::Float),
        2 => prop_oneof![
            Just(0i64),
            Just(-1),
            Just(i64::MAX),
            Just(i64::MIN),
            Just(1 << 32),
            Just(1 << 40),
            any::<i64>()
        ]
        .prop_map(Mutation::Int),
        // type-preserving: more of these pass validation and exercise the loop
        3 => prop_oneof![
            Just(1e6),
            Just(1e3),
            Just(1e-3),
            Just(1e-6),
            Just(-1.0),
            Just(2.0),
            Just(0.5)
        ]
        .prop_map(Mutation::Scale),
        1 => Just(Mutation::Str),
        1 => Just(Mutation::Bool),
        1 => Just(Mutation::EmptyArray),
        1 => Just(Mutation::EmptyTable),
    ]
}

fn apply(doc: &mut Value, path: &[Seg], m: &Mutation) {
    if let Mutation::Delete = m {
        let (last, parent) = path.split_last().unwrap();
        match (last, node_mut(doc, parent)) {
            (Seg::Key(k), Some(Value::Table(t))) => {
                t.remove(k);
            }
            (Seg::Idx(i), Some(Value::Array(a))) if *i < a.len() => {
                a.remove(*i);
            }
            _ => {}
        }
        return;
    }
    let Some(node) = node_mut(doc, path) else {
        return;
    };
    *node = match (m, &*node) {
        (Mutation::Float(f), _) => Value::Float(*f),
        (Mutation::Int(i), _) => Value::Integer(*i),
        (Mutation::Scale(k), Value::Float(f)) => Value::Float(f * k),
        (Mutation::Scale(k), Value::Integer(i)) => Value::Integer((*i as f64 * k) as i64),
        (Mutation::Scale(_), other) => other.clone(),
        (Mutation::Str, _) => Value::String("x".into()),
        (Mutation::Bool, _) => Value::Boolean(true),
        (Mutation::EmptyArray, _) => Value::Array(Vec::new()),
        (Mutation::EmptyTable, _) => Value::Table(Table::new()),
        (Mutation::Delete, _) => unreachable!(),
    };
}

/// A mutated config text: `edits` node mutations, then maybe a truncation.
fn mutate(base: &str, edits: &[(Index, Mutation)], truncate: Option<Index>) -> String {
    let mut doc = Value::Table(base.parse::<Table>().unwrap());
    for (at, m) in edits {
        let mut all = Vec::new();
        paths(&doc, &mut Vec::new(), &mut all);
        if all.is_empty() {
            break;
        }
        let p = &all[at.index(all.len())];
        apply(&mut doc, p, m);
    }
    let mut text = toml::to_string(&doc).unwrap_or_else(|_| base.to_string());
    if let Some(at) = truncate {
        let mut cut = at.index(text.len() + 1);
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        text.truncate(cut);
    }
    text
}

/// What happened to one mutated config.
#[derive(Debug)]
enum Verdict {
    Rejected,
    Ran(String),
}

/// Parse, validate and (when valid) run a config text, in-process, capped in ticks.
fn judge(text: String) -> Verdict {
    const FILE: &str = "fuzzed.toml";
    let check_errors = |e: &servolab::config::ConfigErrors| {
        assert!(!e.0.is_empty(), "an empty error list");
        for err in &e.0 {
            assert_eq!(err.file, FILE);
            assert!(!err.problem.is_empty(), "{err:?}");
        }
    };
    let mut cfg = match parse(&text, FILE) {
        Ok(c) => c,
        Err(e) => {
            check_errors(&e);
            return Verdict::Rejected;
        }
    };
    if let Err(e) = servolab::validate::validate(&cfg, FILE) {
        check_errors(&e);
        return Verdict::Rejected;
    }
    // Valid: run at most ~3000 ticks (the validated rate is in 10 Hz..1 MHz).
    let s = &mut cfg.scenario;
    let cap_s = 3000.0 / s.rate_hz;
    let duration = (s.duration_s > cap_s).then_some(cap_s);
    if duration.is_some() && s.metrics_start_s >= cap_s {
        s.metrics_start_s = 0.0;
    }
    // Full outputs (CSV, plots, summary): the writers must cope with whatever the
    // run produced, NaN rows of a fault included.
    static CASE: AtomicU64 = AtomicU64::new(0);
    let out =
        faults_support::scratch_path(&format!("fuzz-{}", CASE.fetch_add(1, Ordering::Relaxed)));
    let opts = RunOptions {
        backend: None,
        out_dir: out.clone(),
        realtime: false,
        duration_s: duration,
        seed: None,
        write_files: true,
        keep_series: false,
    };
    let result = servolab::run::run(&cfg, FILE, &opts, &|| false);
    let _ = std::fs::remove_dir_all(&out);
    match result {
        Ok(r) => {
            let status = r.summary.status;
            assert!(status == "completed" || status == "faulted", "{status}");
            assert!(r.summary.loop_stats.ticks <= r.summary.loop_stats.ticks_planned);
            Verdict::Ran(status)
        }
        // validation builds every object the run builds: what it accepts must run
        Err(e) => panic!("validate accepted the config but run refused it: {e}"),
    }
}

/// Run `judge` on a thread with a deadline: a hang fails the case instead of the
/// whole test binary; a panic fails it with the panic's message.
fn judge_with_deadline(text: String) -> Verdict {
    let (tx, rx) = mpsc::channel();
    let t = text.clone();
    let h = std::thread::spawn(move || {
        let v = judge(t);
        let _ = tx.send(());
        v
    });
    match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => match h.join() {
            Ok(v) => v,
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                panic!("panicked: {msg}\n--- config ---\n{text}")
            }
        },
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("hang (> 60 s)\n--- config ---\n{text}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        // PROPTEST_CASES overrides the default (an explicit `cases` would shadow it)
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(64),
        failure_persistence: None,
        // The same cases on every machine (CI included): a failure found once is found
        // again. PROPTEST_RNG_SEED=N explores other cases; SERVOLAB_FUZZ_RANDOM=1 new
        // ones on every run.
        rng_seed: match (std::env::var_os("PROPTEST_RNG_SEED"), std::env::var_os("SERVOLAB_FUZZ_RANDOM")) {
            (Some(_), _) => ProptestConfig::default().rng_seed,
            (None, Some(_)) => proptest::test_runner::RngSeed::Random,
            (None, None) => proptest::test_runner::RngSeed::Fixed(20_261_215),
        },
        // a hang costs a full deadline per shrink step: bound the shrinking so a
        // failure is reported in minutes, not the half hour it took once
        max_shrink_time: 120_000,
        ..ProptestConfig::default()
    })]

    /// No panic, no hang: rejected with named errors, or a completed/faulted run.
    #[test]
    fn mutated_configs_never_panic_or_hang(
        base in 0..servolab::bundled::BUNDLED.len(),
        edits in prop::collection::vec((any::<Index>(), mutation()), 1..4),
        truncate in prop::option::weighted(0.15, any::<Index>()),
    ) {
        let text = mutate(servolab::bundled::BUNDLED[base].1, &edits, truncate);
        judge_with_deadline(text);
    }
}

/// The mutator itself: a mutation of a finite number to NaN reaches the parser as the
/// TOML `nan` literal and is rejected, and an untouched config still runs (so the
/// property above is not vacuous on either side).
#[test]
fn the_mutator_reaches_both_outcomes() {
    let base = servolab::bundled::text("circle-pi-friction-proposed").unwrap();
    let doc = Value::Table(base.parse::<Table>().unwrap());
    let mut all = Vec::new();
    paths(&doc, &mut Vec::new(), &mut all);
    let radius = all
        .iter()
        .find(|p| matches!(p.last(), Some(Seg::Key(k)) if k == "radius_m"))
        .unwrap();
    let mut nan = doc.clone();
    apply(&mut nan, radius, &Mutation::Float(f64::NAN));
    let text = toml::to_string(&nan).unwrap();
    assert!(text.contains("radius_m = nan"), "{text}");
    assert!(matches!(judge(text), Verdict::Rejected));
    let mut same = doc.clone();
    apply(&mut same, radius, &Mutation::Scale(1.0));
    let untouched = toml::to_string(&same).unwrap();
    assert!(matches!(judge(untouched), Verdict::Ran(s) if s == "completed"));
}

/// Exhaustive single edits (ad hoc; `--ignored`): every node of every bundled config
/// scaled by each factor of the mutator, the slowest judged cases printed.
#[test]
#[ignore]
fn sweep_single_scalings() {
    let mut times = Vec::new();
    for (name, base) in servolab::bundled::BUNDLED {
        let doc = Value::Table(base.parse::<Table>().unwrap());
        let mut all = Vec::new();
        paths(&doc, &mut Vec::new(), &mut all);
        for p in &all {
            for m in [
                Mutation::Scale(1e6),
                Mutation::Scale(1e3),
                Mutation::Scale(1e-6),
                Mutation::Scale(-1.0),
                Mutation::Int(1 << 32),
                Mutation::Float(1e9),
            ] {
                let mut d = doc.clone();
                apply(&mut d, p, &m);
                let text = toml::to_string(&d).unwrap();
                let t0 = std::time::Instant::now();
                eprintln!("CASE {name} {p:?} {m:?}");
                let v = judge_with_deadline(text);
                times.push((
                    t0.elapsed().as_secs_f64(),
                    format!("{name} {p:?} {m:?} {v:?}"),
                ));
            }
        }
    }
    times.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    let total: f64 = times.iter().map(|t| t.0).sum();
    eprintln!("{} cases, {total:.1} s", times.len());
    for t in times.iter().take(25) {
        eprintln!("{:.3} s  {}", t.0, t.1);
    }
}
