//! The time-series file of a run: decimation (`output.record_every`) and the formats
//! (`output.format`), each read back and compared with the full-rate CSV.

use std::path::PathBuf;

use servolab::bundled;
use servolab::config::{Config, OutputFormat};
use servolab::record::{ColumnKind, Layout};
use servolab::run::{RunOptions, RunResult, run};
use servolab::timeseries;

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("servolab-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run bundled `scenario` for `duration_s` with `edit` applied to its config.
fn run_with(scenario: &str, name: &str, duration_s: f64, edit: impl Fn(&mut Config)) -> RunResult {
    let mut cfg = bundled::load(scenario).unwrap().unwrap();
    cfg.scenario.metrics_start_s = 0.0;
    edit(&mut cfg);
    let o = RunOptions {
        duration_s: Some(duration_s),
        ..RunOptions::new(tmp_dir(name))
    };
    let r = run(&cfg, scenario, &o, &|| false).unwrap();
    assert_eq!(r.summary.status, "completed", "{name}");
    r
}

/// With `record_every = 10` the file holds exactly the rows 0, 10, 20, ... of the
/// full-rate file (byte for byte), the manifest says so, and the metrics of
/// summary.json are the full-rate run's (they are computed from every tick).
#[test]
fn decimation_keeps_every_nth_row_and_the_metrics() {
    for (scenario, duration_s) in [
        ("circle-pi-friction-proposed", 0.5),
        ("motor-pi-proposed-80hz", 0.05),
    ] {
        let full = run_with(scenario, &format!("{scenario}-full"), duration_s, |_| {});
        let dec = run_with(scenario, &format!("{scenario}-dec"), duration_s, |c| {
            c.output.record_every = 10
        });
        let a = std::fs::read_to_string(full.out_dir.join("timeseries.csv")).unwrap();
        let b = std::fs::read_to_string(dec.out_dir.join("timeseries.csv")).unwrap();
        let a: Vec<&str> = a.lines().collect();
        let b: Vec<&str> = b.lines().collect();
        assert_eq!(a[0], b[0], "{scenario}: header");
        let want: Vec<&str> = a[1..].iter().step_by(10).copied().collect();
        assert!(want.len() > 10, "{scenario}: a meaningful number of rows");
        assert_eq!(&b[1..], &want[..], "{scenario}: rows 0, 10, 20, ...");
        assert_eq!(full.summary.metrics, dec.summary.metrics, "{scenario}");
        assert_eq!(full.summary.loop_stats.ticks, dec.summary.loop_stats.ticks);
        let entry = |r: &RunResult| {
            r.summary
                .manifest
                .iter()
                .find(|m| m.file == "timeseries.csv")
                .cloned()
                .unwrap()
        };
        assert_eq!(entry(&dec).rows, Some(want.len() as u64));
        assert_eq!(entry(&dec).every_ticks, Some(10));
        assert_eq!(entry(&full).every_ticks, Some(1));
        // the effective config says so too, and only when it is not the default
        let text = std::fs::read_to_string(dec.out_dir.join("config.toml")).unwrap();
        assert!(text.contains("record_every = 10"), "{text}");
        let text = std::fs::read_to_string(full.out_dir.join("config.toml")).unwrap();
        assert!(!text.contains("record_every"), "{text}");
        servolab::run_dir::verify(&dec.out_dir).unwrap().unwrap();
        for r in [full, dec] {
            let _ = std::fs::remove_dir_all(r.out_dir);
        }
    }
}

/// Every column of a layout's CSV, as numbers.
fn csv_table(dir: &std::path::Path, layout: Layout) -> Vec<Vec<f64>> {
    let names: Vec<&str> = layout.columns().iter().map(|c| c.name).collect();
    timeseries::read_csv_columns(&dir.join("timeseries.csv"), &names).unwrap()
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Parquet and MCAP hold the CSV's values exactly (NaN where the CSV has NaN), every
/// column under its CSV name, read back through `timeseries::read_columns` (which finds
/// the file by its format) and the formats' own crates; the manifest lists the file
/// with its rows and decimation, and the folder verifies.
#[test]
fn parquet_and_mcap_hold_the_csv_values() {
    for (scenario, duration_s, layout) in [
        ("circle-pi-friction-proposed", 1.2, Layout::Arm),
        ("motor-pi-proposed-80hz", 0.02, Layout::Motor),
    ] {
        let csv = run_with(scenario, &format!("{scenario}-csv"), duration_s, |_| {});
        let want = csv_table(&csv.out_dir, layout);
        let rows = want[0].len();
        assert!(
            rows > 1000,
            "{scenario}: {rows} rows span several ring blocks"
        );
        let names: Vec<&str> = layout.columns().iter().map(|c| c.name).collect();
        for format in [OutputFormat::Parquet, OutputFormat::Mcap] {
            let r = run_with(
                scenario,
                &format!("{scenario}-{}", format.name()),
                duration_s,
                |c| c.output.format = format,
            );
            assert_eq!(csv.summary.metrics, r.summary.metrics);
            let dir = &r.out_dir;
            assert!(!dir.join("timeseries.csv").exists());
            assert_eq!(
                timeseries::find(dir).map(|(_, f)| f),
                Some(format),
                "{scenario}"
            );
            let got = timeseries::read_columns(dir, &names).unwrap();
            for (k, name) in names.iter().enumerate() {
                assert_eq!(got[k].len(), rows, "{scenario} {format:?} {name}");
                for (i, (a, b)) in want[k].iter().zip(&got[k]).enumerate() {
                    assert!(
                        same(*a, *b),
                        "{scenario} {format:?} {name} row {i}: {a} vs {b}"
                    );
                }
            }
            // columns in the order asked, a missing one named
            let two = timeseries::read_columns(dir, &[names[2], names[0]]).unwrap();
            assert!(same(two[1][5], want[0][5]) && same(two[0][5], want[2][5]));
            let e = timeseries::read_columns(dir, &["no_such_column"]).unwrap_err();
            assert!(e.contains("no_such_column"), "{e}");
            let m = r
                .summary
                .manifest
                .iter()
                .find(|m| m.file == format.file_name())
                .cloned()
                .unwrap();
            assert_eq!(m.rows, Some(rows as u64));
            assert_eq!(m.every_ticks, Some(1));
            servolab::run_dir::verify(dir).unwrap().unwrap();
            match format {
                OutputFormat::Parquet => check_parquet_schema(dir, layout),
                OutputFormat::Mcap => check_mcap_schema(dir, layout, rows),
                OutputFormat::Csv => unreachable!(),
            }
            let _ = std::fs::remove_dir_all(dir);
        }
        let _ = std::fs::remove_dir_all(&csv.out_dir);
    }
}

/// The Parquet schema names every stored column (all but the derived ones) with its
/// unit and description (Arrow field metadata), types flags as booleans, and gives
/// each derived column's formula in the schema metadata.
fn check_parquet_schema(dir: &std::path::Path, layout: Layout) {
    let f = std::fs::File::open(dir.join("timeseries.parquet")).unwrap();
    let b = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
    let schema = b.schema();
    let stored: Vec<_> = layout
        .columns()
        .iter()
        .filter(|c| layout.derived_column(c.name).is_none())
        .collect();
    assert!(stored.len() < layout.columns().len());
    assert_eq!(schema.fields().len(), stored.len());
    // the derived columns left out are named with their formulas
    let derived: serde_json::Value =
        serde_json::from_str(&schema.metadata()["servolab.derived"]).unwrap();
    for d in layout.derived() {
        assert_eq!(derived[d.name], d.formula().as_str(), "{}", d.name);
    }
    for (field, c) in schema.fields().iter().zip(stored) {
        assert_eq!(field.name(), c.name);
        assert_eq!(
            field.metadata().get("unit").map(String::as_str),
            Some(c.unit)
        );
        assert_eq!(
            field.metadata().get("description").map(String::as_str),
            Some(c.description)
        );
        let want = match c.kind {
            ColumnKind::Number => arrow_schema::DataType::Float64,
            ColumnKind::Flag => arrow_schema::DataType::Boolean,
        };
        assert_eq!(field.data_type(), &want, "{}", c.name);
    }
}

/// The MCAP file has one JSON channel per signal group with a JSON-Schema schema that
/// gives each field's unit, one message per group and row, and every column of the
/// layout in exactly one group (time_s in all).
fn check_mcap_schema(dir: &std::path::Path, layout: Layout, rows: usize) {
    let data = std::fs::read(dir.join("timeseries.mcap")).unwrap();
    let mut per_channel: std::collections::BTreeMap<String, usize> = Default::default();
    let mut seen: std::collections::BTreeMap<String, String> = Default::default();
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        *per_channel.entry(m.channel.topic.clone()).or_default() += 1;
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        if !seen.contains_key(&m.channel.topic) {
            let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            for (name, p) in s["properties"].as_object().unwrap() {
                let c = &layout.columns()[layout.column(name).unwrap()];
                assert_eq!(p["unit"], c.unit, "{name}");
                if name != "time_s" {
                    assert!(
                        seen.insert(name.clone(), m.channel.topic.clone()).is_none(),
                        "{name} in two groups"
                    );
                }
            }
            seen.insert(m.channel.topic.clone(), String::new());
        }
    }
    for (topic, n) in &per_channel {
        assert!(topic.starts_with("/servolab/"), "{topic}");
        assert_eq!(*n, rows, "{topic}: one message per row");
    }
    for c in layout.columns() {
        assert!(
            c.name == "time_s" || seen.contains_key(c.name),
            "{} in no group",
            c.name
        );
    }
}

/// pyarrow reads the Parquet file with the CSV's column names and values (NaN where
/// the CSV has NaN), the derived columns computed from the formulas of its metadata. Skips, with a note, where Python or pyarrow is absent.
#[test]
fn python_reads_the_parquet() {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import pyarrow.parquet"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        println!(
            "note: python3 with pyarrow is not installed here; the Python round trip is skipped"
        );
        return;
    }
    let csv = run_with("circle-pi-friction-proposed", "py-csv", 0.3, |_| {});
    let pq = run_with("circle-pi-friction-proposed", "py-parquet", 0.3, |c| {
        c.output.format = OutputFormat::Parquet
    });
    let script = r#"
import sys, csv, math, json
import pyarrow.parquet as pq
t = pq.read_table(sys.argv[2])
rows = list(csv.reader(open(sys.argv[1])))
head, body = rows[0], rows[1:]
derived = json.loads(t.schema.metadata[b"servolab.derived"])
assert t.column_names == [h for h in head if h not in derived], (t.column_names, head)
assert t.num_rows == len(body), (t.num_rows, len(body))
def column(name):
    if name in derived:
        f = derived[name]
        a, b = f.split(" (")[0].split(" - ")
        d = [x - y for x, y in zip(column(a), column(b))]
        return [v if "NaN" not in f or math.isfinite(v) else math.nan for v in d]
    assert t.schema.field(name).metadata[b"unit"] is not None
    return [float(v) for v in t.column(name).to_pylist()]
for j, name in enumerate(head):
    col = column(name)
    for i, r in enumerate(body):
        a, b = float(r[j]), float(col[i])
        assert (math.isnan(a) and math.isnan(b)) or a == b, (name, i, a, b)
print("ok", t.num_rows)
"#;
    let out = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(csv.out_dir.join("timeseries.csv"))
        .arg(pq.out_dir.join("timeseries.parquet"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for r in [csv, pq] {
        let _ = std::fs::remove_dir_all(r.out_dir);
    }
}

/// Foxglove's own MCAP library for Python (`mcap`, the reader behind its tooling) opens the
/// MCAP file: the summary lists one channel per signal group, topic `/servolab/<group>`,
/// JSON messages with a `jsonschema` schema naming each field's unit; every message
/// holds the CSV's values at its tick (`null` where the CSV has NaN), logged at the
/// tick's time. Skips, with a note, where Python or its `mcap` package is absent.
#[test]
fn foxglove_mcap_library_reads_the_mcap() {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import mcap.reader, zstandard"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        println!(
            "note: python3 with the mcap package is not installed here; the MCAP read through Foxglove's library is skipped"
        );
        return;
    }
    let csv = run_with("circle-pi-friction-proposed", "py-mcap-csv", 0.3, |_| {});
    let mc = run_with("circle-pi-friction-proposed", "py-mcap", 0.3, |c| {
        c.output.format = OutputFormat::Mcap
    });
    let script = r#"
import sys, csv, json, math
from mcap.reader import make_reader
rows = list(csv.reader(open(sys.argv[1])))
head, body = rows[0], rows[1:]
index = {name: j for j, name in enumerate(head)}
with open(sys.argv[2], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    assert summary is not None, "no summary section"
    channels = summary.channels
    assert len(channels) >= 3, channels
    for ch in channels.values():
        assert ch.topic.startswith("/servolab/"), ch.topic
        assert ch.message_encoding == "json", ch.message_encoding
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "jsonschema", schema.encoding
        props = json.loads(schema.data)["properties"]
        assert "time_s" in props, props.keys()
    counts = {}
    seen = set()
    for schema, channel, message in reader.iter_messages():
        m = json.loads(message.data)
        i = counts.get(channel.topic, 0)
        counts[channel.topic] = i + 1
        row = body[i]
        t = float(row[index["time_s"]])
        assert m["time_s"] == t, (channel.topic, i, m["time_s"], t)
        assert message.log_time == round(t * 1e9), (message.log_time, t)
        for name, value in m.items():
            seen.add(name)
            if value is None:
                assert math.isnan(float(row[index[name]])), (name, i, row[index[name]])
            elif isinstance(value, bool):
                assert int(value) == int(row[index[name]]), (name, i, value)
            else:
                assert float(value) == float(row[index[name]]), (name, i, value, row[index[name]])
    assert all(n == len(body) for n in counts.values()), (counts, len(body))
    missing = [h for h in head if h not in seen]
    assert not missing, missing
print("ok", len(body), "rows,", len(counts), "channels")
"#;
    let out = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(csv.out_dir.join("timeseries.csv"))
        .arg(mc.out_dir.join("timeseries.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{}", String::from_utf8_lossy(&out.stdout).trim());
    for r in [csv, mc] {
        let _ = std::fs::remove_dir_all(r.out_dir);
    }
}

/// The output settings given at their defaults are accepted (not "ignored": they are
/// serialised only when they differ), and given otherwise they reach the config.
#[test]
fn output_settings_at_their_defaults_are_accepted() {
    let base = bundled::text("circle-pi-friction-proposed").unwrap();
    for (extra, every, format) in [
        ("record_every = 1\nformat = \"csv\"\n", 1, OutputFormat::Csv),
        (
            "record_every = 7\nformat = \"mcap\"\n",
            7,
            OutputFormat::Mcap,
        ),
    ] {
        let text = format!("{base}\n[output]\n{extra}");
        let cfg = servolab::config::parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cfg.output.record_every, every);
        assert_eq!(cfg.output.format, format);
    }
}

/// `RunOptions::keep_series` hands back the plot columns, gains included, holding the
/// very bits the time-series file gives when read back, for every recorded row (with
/// `record_every` too), also when no plots are drawn. `reproduce` relies on this to
/// take its figures' columns from memory instead of parsing the files again.
#[test]
fn kept_series_are_the_files_columns_bit_for_bit() {
    for (scenario, duration_s, every, columns) in [
        (
            "circle-pi-friction-proposed",
            0.3,
            1,
            &["time_s", "x_true_m", "contour_err_meas_um", "gamma_d2"][..],
        ),
        (
            "motor-pi-80hz",
            0.02,
            3,
            &["time_s", "vel_true_rad_s", "vel_err_true_rad_s", "gamma_p"][..],
        ),
    ] {
        let mut cfg = bundled::load(scenario).unwrap().unwrap();
        cfg.scenario.metrics_start_s = 0.0;
        cfg.output.plots = false;
        cfg.output.record_every = every;
        let o = RunOptions {
            duration_s: Some(duration_s),
            keep_series: true,
            ..RunOptions::new(tmp_dir(&format!("{scenario}-kept")))
        };
        let r = run(&cfg, scenario, &o, &|| false).unwrap();
        assert_eq!(r.summary.status, "completed", "{scenario}");
        let file = timeseries::read_columns(&r.out_dir, columns).unwrap();
        for (name, from_file) in columns.iter().zip(&file) {
            let kept = r
                .series
                .every_row(name)
                .unwrap_or_else(|| panic!("{scenario}: column {name} kept"));
            assert!(from_file.len() > 10, "{scenario}: {name} has rows");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(kept), bits(from_file), "{scenario}: {name}");
        }
        // Without keep_series (and no plots) nothing is kept.
        let o = RunOptions {
            duration_s: Some(duration_s),
            ..RunOptions::new(tmp_dir(&format!("{scenario}-not-kept")))
        };
        let r = run(&cfg, scenario, &o, &|| false).unwrap();
        assert!(r.series.every_row(columns[0]).is_none(), "{scenario}");
    }
}
