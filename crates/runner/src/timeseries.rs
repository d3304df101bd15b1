//! The time-series file of a run, in one of three formats (`output.format`): its
//! writers, used by the recorder's writer thread ([`crate::record`]), and its readers,
//! used by every reader in servolab (`reproduce`, `compare`).
//!
//! - `timeseries.csv`: a header of column names, one line per row ([`CsvWriter`]).
//! - `timeseries.parquet`: one Float64 column per number and one Boolean column per
//!   flag, named as in the CSV, each with its `unit` and `description` in the Arrow
//!   field metadata; numbers byte-stream-split encoded, zstd compressed
//!   ([`ParquetWriter`]).
//! - `timeseries.mcap`: one channel per signal group (`/servolab/<group>`, JSON
//!   messages with a JSON-Schema schema naming each field's unit), one message per
//!   group and row, logged at the tick's time; zstd-compressed chunks
//!   ([`McapWriter`]). Non-finite numbers are `null` (JSON has no NaN) and read back as
//!   NaN.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::config::OutputFormat;
use crate::record::{Column, ColumnKind, Derived, Group, Layout};

/// The file name of the CSV time series.
pub const CSV_FILE: &str = "timeseries.csv";

/// Every format, in the order a reader looks for the file.
pub const FORMATS: [OutputFormat; 3] =
    [OutputFormat::Csv, OutputFormat::Parquet, OutputFormat::Mcap];

/// Create the time-series file of `format` in `dir` for `layout`.
pub fn create(format: OutputFormat, dir: &Path, layout: Layout) -> io::Result<Box<dyn RowWriter>> {
    Ok(match format {
        OutputFormat::Csv => Box::new(CsvWriter::create(dir, layout)?),
        OutputFormat::Parquet => Box::new(ParquetWriter::create(dir, layout)?),
        OutputFormat::Mcap => Box::new(McapWriter::create(dir, layout)?),
    })
}

/// Widest a number is written in a CSV, bytes: the shortest round-trip form of an `f64`
/// is at most 24 characters (`-1.2345678901234567e-308`), plus its comma.
const MAX_NUMBER_BYTES: u64 = 25;

/// An upper bound on the size of the time-series file for `rows` rows, bytes. Parquet
/// stays below the CSV's bound (8 bytes a number before compression, page and footer
/// overhead well below the 17 bytes a number saved); MCAP adds each field's name, the
/// message and chunk framing per group and row.
pub fn bytes_bound(layout: Layout, rows: u64, format: OutputFormat) -> u64 {
    let cols = layout.columns();
    let header = cols.iter().map(|c| c.name.len() as u64 + 1).sum::<u64>();
    let csv_row: u64 = cols
        .iter()
        .map(|c| match c.kind {
            ColumnKind::Number => MAX_NUMBER_BYTES,
            ColumnKind::Flag => 2,
        })
        .sum();
    match format {
        OutputFormat::Csv => header.saturating_add(rows.saturating_mul(csv_row)),
        OutputFormat::Parquet => (header + (1 << 20)).saturating_add(rows.saturating_mul(csv_row)),
        OutputFormat::Mcap => {
            // per group: `{` `}` and the record framing (opcode, length, header: 31
            // bytes, message index 16); per field `"name":` and its number; time_s in
            // every group.
            let groups = Group::ALL.len() as u64;
            let per_field = |c: &Column| c.name.len() as u64 + 3 + MAX_NUMBER_BYTES;
            let fields: u64 = cols
                .iter()
                .filter(|c| c.group != Group::Time)
                .map(per_field)
                .sum();
            let time = cols
                .iter()
                .filter(|c| c.group == Group::Time)
                .map(per_field)
                .sum::<u64>();
            let row = fields + groups * (time + 2 + 31 + 16);
            (1u64 << 20).saturating_add(rows.saturating_mul(row))
        }
    }
}

/// Writes the rows of a run, a block at a time, on the recorder's writer thread.
pub trait RowWriter: Send {
    /// Write `rows` (row-major, [`Layout::columns`] values per row).
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()>;
    /// Flush and close the file (called once, at the end of the run).
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// `timeseries.csv`: a header of column names, then one line per row, every number in
/// its shortest round-trip form (formatted by `CsvText`).
pub struct CsvWriter {
    w: BufWriter<File>,
    text: CsvText,
}

/// Text of rows not yet handed to the file, in bytes: the writer formats rows into
/// one block and writes it whole (one `write_all` per block instead of two per value).
const CSV_BLOCK_BYTES: usize = 1 << 16;

impl CsvWriter {
    /// Create `dir/timeseries.csv` and write its header.
    pub fn create(dir: &Path, layout: Layout) -> io::Result<Self> {
        Self::from_file(File::create(dir.join(CSV_FILE))?, layout)
    }

    /// A CSV on an open file (header written here).
    pub fn from_file(f: File, layout: Layout) -> io::Result<Self> {
        let mut w = BufWriter::with_capacity(CSV_BLOCK_BYTES, f);
        writeln!(w, "{}", layout.header())?;
        Ok(CsvWriter {
            w,
            text: CsvText::new(layout.columns()),
        })
    }
}

impl RowWriter for CsvWriter {
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()> {
        let width = self.text.columns.len();
        for r in rows.chunks_exact(width) {
            self.text.row(r);
            if self.text.len >= CSV_BLOCK_BYTES {
                self.w.write_all(self.text.text())?;
                self.text.len = 0;
            }
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> io::Result<()> {
        self.w.write_all(self.text.text())?;
        self.text.len = 0;
        self.w.flush()
    }
}

/// The longest shortest-round-trip form of an `f64` (`-2.2250738585072014e-308`).
const F64_TEXT_MAX: usize = 24;

/// A column's last value and its text.
#[derive(Clone, Copy)]
struct LastValue {
    bits: u64,
    len: usize,
    text: [u8; F64_TEXT_MAX],
}

/// `src` (at most [`F64_TEXT_MAX`] bytes) into the front of `dst` by two overlapping
/// fixed-size copies, which compile to a few moves where a copy of a run-time length
/// is a call to `memcpy` (a quarter of the writer's instructions at ~20 bytes a value).
#[inline(always)]
fn copy_short(dst: &mut [u8; F64_TEXT_MAX], src: &[u8]) {
    let n = src.len();
    if n >= 16 {
        dst[..16].copy_from_slice(&src[..16]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&src[..8]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else if n >= 4 {
        dst[..4].copy_from_slice(&src[..4]);
        dst[n - 4..n].copy_from_slice(&src[n - 4..]);
    } else {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = *s;
        }
    }
}

/// Formats rows into CSV text: every value in its shortest round-trip form, flags as
/// `0`/`1`. `zmij` prints the same digits `core::fmt` would (the shortest representation
/// that parses back to the same `f64`; `NaN`, `inf`, `-inf` alike) but switches to
/// exponent notation for very small/large magnitudes (`1e-7`, not `0.0000001`), which
/// every CSV reader parses. With `write!("{v}")` formatting dominated a run's wall time
/// (about 1000 instructions per value under callgrind); `zmij` is several times cheaper.
///
/// Each column remembers its last value: a value bit-for-bit equal to the one above it
/// in its column (a constant set-point, a gain at its bound) reuses that text instead of
/// being formatted again. The text goes into a fixed block (`out[..len]`) by fixed-size
/// copies; the caller empties it once it holds [`CSV_BLOCK_BYTES`]
/// (docs/performance.md, "The CSV writer").
struct CsvText {
    columns: &'static [Column],
    last: Vec<LastValue>,
    out: Vec<u8>,
    len: usize,
    buf: zmij::Buffer,
}

impl CsvText {
    fn new(columns: &'static [Column]) -> Self {
        // A NaN payload no computation produces: the first value of every column is
        // formatted (and a real NaN of this payload would still print "NaN").
        let unset = LastValue {
            bits: 0x7ff8_dead_beef_0001,
            len: 3,
            text: *b"NaN\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0",
        };
        CsvText {
            columns,
            last: vec![unset; columns.len()],
            out: vec![0; CSV_BLOCK_BYTES + Self::row_max(columns.len())],
            len: 0,
            buf: zmij::Buffer::new(),
        }
    }

    /// The most bytes a row of `width` values takes, with room for the last
    /// fixed-size copy past its end.
    const fn row_max(width: usize) -> usize {
        width * (F64_TEXT_MAX + 1) + 1
    }

    /// The text so far.
    fn text(&self) -> &[u8] {
        &self.out[..self.len]
    }

    /// Append one row (its [`Self::columns`] values) and its newline. The text must
    /// hold less than [`CSV_BLOCK_BYTES`] before.
    fn row(&mut self, vals: &[f64]) {
        let mut pos = self.len;
        debug_assert!(pos + Self::row_max(self.columns.len()) <= self.out.len());
        for (k, ((c, v), last)) in self
            .columns
            .iter()
            .zip(vals)
            .zip(&mut self.last)
            .enumerate()
        {
            if k > 0 {
                self.out[pos] = b',';
                pos += 1;
            }
            if c.kind == ColumnKind::Flag {
                self.out[pos] = if *v != 0.0 { b'1' } else { b'0' };
                pos += 1;
                continue;
            }
            let bits = v.to_bits();
            if last.bits != bits {
                let s = self.buf.format(*v).as_bytes();
                last.bits = bits;
                last.len = s.len();
                copy_short(&mut last.text, s);
            }
            // All 24 bytes (one fixed-size copy); only `len` of them count.
            self.out[pos..pos + F64_TEXT_MAX].copy_from_slice(&last.text);
            pos += last.len;
        }
        self.out[pos] = b'\n';
        self.len = pos + 1;
    }
}

/// The time-series file of the run folder `dir` and its format, whichever it was
/// written in.
pub fn find(dir: &Path) -> Option<(PathBuf, OutputFormat)> {
    FORMATS
        .iter()
        .map(|f| (dir.join(f.file_name()), *f))
        .find(|(p, _)| p.is_file())
}

/// Read the named columns of the run folder `dir`'s time series (any format), in the
/// order asked.
pub fn read_columns(dir: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let Some((path, format)) = find(dir) else {
        return Err(format!(
            "{} holds no time series (timeseries.csv, .parquet or .mcap): was the run made with output.csv = false?",
            dir.display()
        ));
    };
    match format {
        OutputFormat::Csv => read_csv_columns(&path, names),
        OutputFormat::Parquet => read_parquet_columns(&path, names),
        OutputFormat::Mcap => read_mcap_columns(&path, names),
    }
}

// ---- Parquet ----

/// `timeseries.parquet` (see the module docs).
pub struct ParquetWriter {
    w: parquet::arrow::ArrowWriter<BufWriter<File>>,
    schema: arrow_schema::SchemaRef,
    columns: &'static [Column],
    /// Indices (in the layout) of the columns the file stores, in file order.
    stored: Vec<usize>,
    /// Per derived column: its index and its operands' indices (in the layout).
    derived: Vec<(usize, usize, usize, &'static Derived)>,
    /// Rows written so far (to name a row in an error).
    rows: u64,
}

/// Rows per Parquet row group, and per data page: one page per column chunk, so that
/// zstd sees 131 072 values of a column at once (20 000-row pages, the crate's default,
/// compress 8 % worse). The writer holds about a row group in memory: 1 MB a column,
/// about 40 MB for the arm's stored columns.
const PARQUET_ROW_GROUP_ROWS: usize = 131_072;

fn pq_err(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("parquet: {e}"))
}

/// The columns of a layout that Parquet stores: all but the derived ones.
fn parquet_stored(layout: Layout) -> impl Iterator<Item = &'static Column> {
    layout
        .columns()
        .iter()
        .filter(move |c| layout.derived_column(c.name).is_none())
}

/// The Arrow schema of a layout's Parquet file: one field per stored column (every
/// column but the derived ones), its unit and description as field metadata; the
/// layout's name, the servolab version and the derived columns' formulas (a JSON
/// object, name to `a - b`) in the schema metadata.
pub fn arrow_schema(layout: Layout) -> arrow_schema::Schema {
    use arrow_schema::{DataType, Field, Schema};
    let fields: Vec<Field> = parquet_stored(layout)
        .map(|c| {
            let t = match c.kind {
                ColumnKind::Number => DataType::Float64,
                ColumnKind::Flag => DataType::Boolean,
            };
            Field::new(c.name, t, false).with_metadata([
                ("unit".to_string(), c.unit.to_string()),
                ("description".to_string(), c.description.to_string()),
            ])
        })
        .collect();
    let derived: serde_json::Map<String, serde_json::Value> = layout
        .derived()
        .iter()
        .map(|d| (d.name.to_string(), serde_json::Value::from(d.formula())))
        .collect();
    Schema::new(fields).with_metadata([
        ("servolab.layout".to_string(), layout.name().to_string()),
        (
            "servolab.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        (
            "servolab.derived".to_string(),
            serde_json::Value::Object(derived).to_string(),
        ),
    ])
}

impl ParquetWriter {
    /// Create `dir/timeseries.parquet`.
    pub fn create(dir: &Path, layout: Layout) -> io::Result<Self> {
        use parquet::basic::{Compression, Encoding, ZstdLevel};
        use parquet::file::properties::WriterProperties;
        let f = File::create(dir.join(OutputFormat::Parquet.file_name()))?;
        let schema = Arc::new(arrow_schema(layout));
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).map_err(pq_err)?))
            .set_max_row_group_row_count(Some(PARQUET_ROW_GROUP_ROWS))
            .set_data_page_row_count_limit(PARQUET_ROW_GROUP_ROWS)
            .set_data_page_size_limit(2 * 8 * PARQUET_ROW_GROUP_ROWS)
            .set_created_by(format!("servolab {}", env!("CARGO_PKG_VERSION")))
            // A dictionary of up to a row group's distinct floats costs more than it
            // saves (measured on the 80 Hz motor run: 2.6x smaller than the CSV with
            // dictionaries, 4.3x without); zstd squeezes a constant column anyway.
            .set_dictionary_enabled(false);
        // Numbers byte-stream-split: zstd then sees the slowly changing sign/exponent
        // bytes apart from the noisy mantissas (3.4x -> 4.3x on the same run).
        for c in parquet_stored(layout) {
            if c.kind == ColumnKind::Number {
                props = props.set_column_encoding(
                    parquet::schema::types::ColumnPath::from(c.name),
                    Encoding::BYTE_STREAM_SPLIT,
                );
            }
        }
        let props = props.build();
        let w = parquet::arrow::ArrowWriter::try_new(
            BufWriter::with_capacity(1 << 20, f),
            schema.clone(),
            Some(props),
        )
        .map_err(pq_err)?;
        let index = |name: &str| {
            layout
                .column(name)
                .ok_or_else(|| pq_err(format!("the {} layout has no column {name}", layout.name())))
        };
        let stored = parquet_stored(layout)
            .map(|c| index(c.name))
            .collect::<io::Result<Vec<_>>>()?;
        let derived = layout
            .derived()
            .iter()
            .map(|d| Ok((index(d.name)?, index(d.minuend)?, index(d.subtrahend)?, d)))
            .collect::<io::Result<Vec<_>>>()?;
        Ok(ParquetWriter {
            w,
            schema,
            columns: layout.columns(),
            stored,
            derived,
            rows: 0,
        })
    }
}

/// The same `f64` (bit for bit, any NaN alike).
fn same_value(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

impl RowWriter for ParquetWriter {
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()> {
        use arrow_array::{ArrayRef, BooleanArray, Float64Array, RecordBatch};
        let width = self.columns.len();
        // A derived column is left out of the file only because it is its formula:
        // check so every row (a cheap subtraction), so that reading it back stays exact.
        for (i, r) in rows.chunks_exact(width).enumerate() {
            for (k, a, b, d) in &self.derived {
                if !same_value(r[*k], d.value(r[*a], r[*b])) {
                    return Err(pq_err(format!(
                        "row {}: {} = {} is not {} = {}: the column cannot be left out",
                        self.rows + i as u64 + 1,
                        d.name,
                        r[*k],
                        d.formula(),
                        d.value(r[*a], r[*b])
                    )));
                }
            }
        }
        let arrays: Vec<ArrayRef> = self
            .stored
            .iter()
            .map(|&k| {
                let vals = rows.chunks_exact(width).map(|r| r[k]);
                match self.columns[k].kind {
                    ColumnKind::Number => {
                        Arc::new(Float64Array::from_iter_values(vals)) as ArrayRef
                    }
                    ColumnKind::Flag => Arc::new(BooleanArray::from(
                        vals.map(|v| v != 0.0).collect::<Vec<bool>>(),
                    )) as ArrayRef,
                }
            })
            .collect();
        let batch = RecordBatch::try_new(self.schema.clone(), arrays).map_err(pq_err)?;
        self.rows += (rows.len() / width) as u64;
        self.w.write(&batch).map_err(pq_err)
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        let mut inner = self.w.into_inner().map_err(pq_err)?;
        inner.flush()
    }
}

/// Read the named columns of a Parquet file (Float64 columns as they are, Boolean ones
/// as 0 / 1; a derived column, which the file leaves out, computed from its operands
/// bit for bit).
pub fn read_parquet_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    use arrow_array::{Array, BooleanArray, Float64Array};
    use parquet::arrow::ProjectionMask;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let f = File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| at(&e))?;
    let layout = b
        .schema()
        .metadata()
        .get("servolab.layout")
        .and_then(|n| Layout::from_name(n));
    // What to read: each stored column asked for, and each derived one's operands.
    fn slot<'a>(read: &mut Vec<&'a str>, n: &'a str) -> usize {
        read.iter().position(|r| *r == n).unwrap_or_else(|| {
            read.push(n);
            read.len() - 1
        })
    }
    let mut read: Vec<&str> = Vec::new();
    let mut plan: Vec<Result<usize, (&'static Derived, usize, usize)>> = Vec::new();
    for n in names {
        if b.schema().column_with_name(n).is_some() {
            plan.push(Ok(slot(&mut read, n)));
        } else if let Some(d) = layout.and_then(|l| l.derived_column(n)) {
            let (a, s) = (slot(&mut read, d.minuend), slot(&mut read, d.subtrahend));
            plan.push(Err((d, a, s)));
        } else {
            return Err(format!("{} has no column {n:?}", path.display()));
        }
    }
    for n in &read {
        if b.schema().field_with_name(n).is_err() {
            return Err(format!("{} has no column {n:?}", path.display()));
        }
    }
    let mask = ProjectionMask::columns(b.parquet_schema(), read.iter().copied());
    let reader = b
        .with_projection(mask)
        .with_batch_size(65_536)
        .build()
        .map_err(|e| at(&e))?;
    let mut cols: Vec<Vec<f64>> = read.iter().map(|_| Vec::new()).collect();
    for batch in reader {
        let batch = batch.map_err(|e| at(&e))?;
        for (k, n) in read.iter().enumerate() {
            let col = batch
                .column_by_name(n)
                .ok_or_else(|| format!("{} has no column {n:?}", path.display()))?;
            if let Some(a) = col.as_any().downcast_ref::<Float64Array>() {
                cols[k].extend(a.values().iter().copied());
            } else if let Some(a) = col.as_any().downcast_ref::<BooleanArray>() {
                cols[k].extend((0..a.len()).map(|i| if a.value(i) { 1.0 } else { 0.0 }));
            } else {
                return Err(format!(
                    "{}: column {n:?} is {}, not a number",
                    path.display(),
                    col.data_type()
                ));
            }
        }
    }
    Ok(plan
        .iter()
        .map(|p| match p {
            Ok(k) => cols[*k].clone(),
            Err((d, a, b)) => cols[*a]
                .iter()
                .zip(&cols[*b])
                .map(|(x, y)| d.value(*x, *y))
                .collect(),
        })
        .collect())
}

// ---- MCAP ----

/// The topic of a signal group's channel.
pub fn mcap_topic(g: Group) -> String {
    format!("/servolab/{}", g.name())
}

/// `timeseries.mcap` (see the module docs).
pub struct McapWriter {
    w: mcap::Writer<BufWriter<File>>,
    columns: &'static [Column],
    /// Per group with columns: its channel and the indices of its columns (time first).
    channels: Vec<(u16, Vec<usize>)>,
    sequence: u32,
    message: Vec<u8>,
}

fn mcap_err(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("mcap: {e}"))
}

/// The JSON Schema of a group's messages: each field a number (or `null` for a
/// non-finite value) with its unit (`unit` and in the description).
fn mcap_schema(layout: Layout, g: Group, idx: &[usize]) -> String {
    let cols = layout.columns();
    let props: serde_json::Map<String, serde_json::Value> = idx
        .iter()
        .map(|&i| {
            let c = &cols[i];
            let unit = if c.unit.is_empty() { "-" } else { c.unit };
            (
                c.name.to_string(),
                serde_json::json!({
                    "type": ["number", "null"],
                    "unit": c.unit,
                    "description": format!("{} ({unit})", c.description),
                }),
            )
        })
        .collect();
    let required: Vec<&str> = idx.iter().map(|&i| cols[i].name).collect();
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": format!("servolab.{}.{}", layout.name(), g.name()),
        "type": "object",
        "properties": props,
        "required": required,
    })
    .to_string()
}

impl McapWriter {
    /// Create `dir/timeseries.mcap` with one schema and channel per signal group.
    pub fn create(dir: &Path, layout: Layout) -> io::Result<Self> {
        let f = File::create(dir.join(OutputFormat::Mcap.file_name()))?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("servolab {}", env!("CARGO_PKG_VERSION")));
        let mut w = opts
            .create(BufWriter::with_capacity(1 << 20, f))
            .map_err(mcap_err)?;
        let cols = layout.columns();
        let mut channels = Vec::new();
        for g in Group::ALL {
            let idx: Vec<usize> = (0..cols.len())
                .filter(|&i| cols[i].group == Group::Time || cols[i].group == g)
                .collect();
            if idx.iter().all(|&i| cols[i].group == Group::Time) {
                continue;
            }
            let schema = mcap_schema(layout, g, &idx);
            let sid = w
                .add_schema(
                    &format!("servolab.{}.{}", layout.name(), g.name()),
                    "jsonschema",
                    schema.as_bytes(),
                )
                .map_err(mcap_err)?;
            let units: BTreeMap<String, String> = idx
                .iter()
                .map(|&i| (format!("unit.{}", cols[i].name), cols[i].unit.to_string()))
                .collect();
            let cid = w
                .add_channel(sid, &mcap_topic(g), "json", &units)
                .map_err(mcap_err)?;
            channels.push((cid, idx));
        }
        Ok(McapWriter {
            w,
            columns: cols,
            channels,
            sequence: 0,
            message: Vec::with_capacity(4096),
        })
    }
}

impl RowWriter for McapWriter {
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()> {
        let width = self.columns.len();
        let mut buf = zmij::Buffer::new();
        for r in rows.chunks_exact(width) {
            // the tick's time (time_s is the first column), ns
            let log_time = (r[0] * 1e9).round().max(0.0) as u64;
            for (cid, idx) in &self.channels {
                let m = &mut self.message;
                m.clear();
                m.push(b'{');
                for (k, &i) in idx.iter().enumerate() {
                    if k > 0 {
                        m.push(b',');
                    }
                    m.push(b'"');
                    m.extend_from_slice(self.columns[i].name.as_bytes());
                    m.extend_from_slice(b"\":");
                    let v = r[i];
                    if v.is_finite() {
                        m.extend_from_slice(buf.format(v).as_bytes());
                    } else {
                        m.extend_from_slice(b"null");
                    }
                }
                m.push(b'}');
                self.w
                    .write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: *cid,
                            sequence: self.sequence,
                            log_time,
                            publish_time: log_time,
                        },
                        m,
                    )
                    .map_err(mcap_err)?;
            }
            self.sequence = self.sequence.wrapping_add(1);
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        let mut w = self.w;
        // the summary section and the footer, then the buffered bytes
        w.finish().map_err(mcap_err)?;
        w.into_inner().flush()
    }
}

/// The fields of one flat JSON object of numbers as servolab writes it
/// (`{"a":1.5,"b":null}`), `null` as NaN; numbers are parsed exactly (`str::parse`).
fn json_fields(data: &[u8]) -> Option<Vec<(&str, f64)>> {
    let text = std::str::from_utf8(data).ok()?.trim();
    let body = text.strip_prefix('{')?.strip_suffix('}')?;
    body.split(',')
        .filter(|f| !f.trim().is_empty())
        .map(|f| {
            let (k, v) = f.split_once(':')?;
            let k = k.trim().strip_prefix('"')?.strip_suffix('"')?;
            let v = v.trim();
            let v = if v == "null" {
                f64::NAN
            } else {
                v.parse().ok()?
            };
            Some((k, v))
        })
        .collect()
}

/// Read the named columns of an MCAP file servolab wrote: each column from the first
/// channel whose messages hold it, in log order.
pub fn read_mcap_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let data = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let stream = mcap::MessageStream::new(&data).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out: Vec<Vec<f64>> = names.iter().map(|_| Vec::new()).collect();
    let mut owner: Vec<Option<u16>> = vec![None; names.len()];
    for msg in stream {
        let msg = msg.map_err(|e| format!("{}: {e}", path.display()))?;
        let fields = json_fields(&msg.data).ok_or_else(|| {
            format!(
                "{}: a message on {} is not a flat JSON object of numbers",
                path.display(),
                msg.channel.topic
            )
        })?;
        for (k, n) in names.iter().enumerate() {
            if owner[k].is_some_and(|c| c != msg.channel.id) {
                continue;
            }
            if let Some((_, v)) = fields.iter().find(|(f, _)| f == n) {
                owner[k] = Some(msg.channel.id);
                out[k].push(*v);
            }
        }
    }
    if let Some(k) = owner.iter().position(Option::is_none) {
        return Err(format!("{} has no column {:?}", path.display(), names[k]));
    }
    Ok(out)
}

/// Read the named columns of a CSV file with a header row (values as `f64`; `NaN`
/// and `inf` as Rust prints them).
pub fn read_csv_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    use std::io::BufRead;
    let f = File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut lines = std::io::BufReader::with_capacity(1 << 20, f).lines();
    let header = match lines.next() {
        Some(Ok(h)) => h,
        Some(Err(e)) => return Err(format!("cannot read {}: {e}", path.display())),
        None => return Err(format!("{} is empty", path.display())),
    };
    let head: Vec<&str> = header.split(',').collect();
    let mut idx = Vec::with_capacity(names.len());
    for n in names {
        match head.iter().position(|h| h == n) {
            Some(i) => idx.push(i),
            None => return Err(format!("{} has no column {n:?}", path.display())),
        }
    }
    let mut out: Vec<Vec<f64>> = names.iter().map(|_| Vec::new()).collect();
    for (row, line) in lines.enumerate() {
        let line = line.map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let fields: Vec<&str> = line.split(',').collect();
        for (k, &i) in idx.iter().enumerate() {
            let v = fields
                .get(i)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| {
                    format!(
                        "{} row {}: column {:?} is missing or not a number",
                        path.display(),
                        row + 2,
                        names[k]
                    )
                })?;
            out[k].push(v);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain formatter the writer must agree with byte for byte: each value of a
    /// row formatted on its own by `zmij` (flags `0`/`1`), comma-separated.
    fn csv_row(w: &mut impl Write, columns: &[Column], vals: &[f64]) -> io::Result<()> {
        let mut buf = zmij::Buffer::new();
        for (k, (c, v)) in columns.iter().zip(vals).enumerate() {
            if k > 0 {
                w.write_all(b",")?;
            }
            match c.kind {
                ColumnKind::Number => w.write_all(buf.format(*v).as_bytes())?,
                ColumnKind::Flag => w.write_all(if *v != 0.0 { b"1" } else { b"0" })?,
            }
        }
        w.write_all(b"\n")
    }

    /// `n` columns: numbers, the last a flag.
    fn numbers_then_a_flag(n: usize) -> Vec<Column> {
        let mut cols = vec![
            Column {
                name: "x",
                unit: "",
                description: "",
                kind: ColumnKind::Number,
                group: Group::Time,
            };
            n
        ];
        cols[n - 1].kind = ColumnKind::Flag;
        cols
    }

    /// The writer's per-column memory changes no byte: rows with runs of repeated
    /// values, signed zeros, NaN, infinities, subnormals and flags come out exactly as
    /// `csv_row` formats them one by one (20 000 rows, several blocks).
    #[test]
    fn remembered_values_give_the_same_bytes_as_formatting_each() {
        let cols: &'static [Column] = Box::leak(numbers_then_a_flag(6).into_boxed_slice());
        let specials = [
            0.0,
            -0.0,
            f64::NAN,
            f64::from_bits(0x7ff8_dead_beef_0001), // the "not yet seen" mark
            f64::INFINITY,
            f64::NEG_INFINITY,
            5e-324,
            -2.2250738585072014e-308,
            1.4999900000000002,
            100.0,
        ];
        // xorshift: deterministic, no dependency
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut text = CsvText::new(cols);
        let mut expected = Vec::new();
        let mut got = Vec::new();
        let mut row = [0.0; 6];
        for _ in 0..20_000 {
            for v in row.iter_mut() {
                let r = next();
                match r % 4 {
                    0 => {} // repeat the value above
                    1 => *v = specials[(r >> 8) as usize % specials.len()],
                    2 => *v = f64::from_bits(next()),
                    _ => *v = (r >> 11) as f64 * 1e-9 - 4.0e6,
                }
            }
            csv_row(&mut expected, cols, &row).unwrap();
            text.row(&row);
            if text.len >= CSV_BLOCK_BYTES {
                got.extend_from_slice(text.text());
                text.len = 0;
            }
        }
        got.extend_from_slice(text.text());
        assert!(expected.len() > 3 * CSV_BLOCK_BYTES, "several blocks");
        assert_eq!(got, expected);
    }

    /// A CSV row parses back to exactly the values written (shortest round-trip
    /// formatting loses nothing), non-finite values included, and a flag column is
    /// written `0`/`1`.
    #[test]
    fn row_round_trips_every_value() {
        let vals = [
            0.0,
            -0.0,
            1.0,
            0.1,
            -2.5e-7,
            1e-300,
            6.02214076e23,
            std::f64::consts::PI,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.0,
        ];
        let cols: &'static [Column] = Box::leak(numbers_then_a_flag(vals.len()).into_boxed_slice());
        let mut text = CsvText::new(cols);
        text.row(&vals);
        let line = String::from_utf8(text.text().to_vec()).unwrap();
        let line = line.strip_suffix('\n').unwrap();
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), vals.len());
        for (f, v) in fields.iter().zip(&vals[..vals.len() - 1]) {
            let back: f64 = f.parse().unwrap();
            if v.is_nan() {
                assert!(back.is_nan(), "{f}");
            } else {
                assert_eq!(back.to_bits(), v.to_bits(), "{f} vs {v:e}");
            }
        }
        assert_eq!(fields[vals.len() - 1], "1");
    }

    /// The CSV reader returns the named columns, in the requested order, and names a
    /// missing column.
    #[test]
    fn csv_columns() {
        let dir = std::env::temp_dir().join(format!("servolab-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.csv");
        std::fs::write(&p, "a,b,c\n1,2,3\n4,NaN,6\n").unwrap();
        let c = read_csv_columns(&p, &["c", "a"]).unwrap();
        assert_eq!(c, vec![vec![3.0, 6.0], vec![1.0, 4.0]]);
        let b = read_csv_columns(&p, &["b"]).unwrap();
        assert!(b[0][1].is_nan());
        let e = read_csv_columns(&p, &["z"]).unwrap_err();
        assert!(e.contains("\"z\""), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[cfg(test)]
mod parquet_tests {
    use super::*;

    /// A derived column is left out of the Parquet file only when every row holds its
    /// formula: a row where it does not is refused with the column named, and a file
    /// of consistent rows reads the derived column back bit for bit (inf and NaN
    /// included).
    #[test]
    fn derived_columns_are_checked_and_read_back() {
        let dir = std::env::temp_dir().join(format!("servolab-pq-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let layout = Layout::Motor;
        let cols = layout.columns();
        let at = |n: &str| layout.column(n).unwrap();
        let mut rows = Vec::new();
        for (i, (r, m)) in [(1.0, 0.25), (f64::INFINITY, 1.0), (0.5, f64::NAN)]
            .iter()
            .enumerate()
        {
            let mut row = vec![i as f64; cols.len()];
            for d in layout.derived() {
                row[at(d.minuend)] = *r;
                row[at(d.subtrahend)] = *m;
            }
            for d in layout.derived() {
                row[at(d.name)] = d.value(*r, *m);
            }
            rows.extend(row);
        }
        let mut w = Box::new(ParquetWriter::create(&dir, layout).unwrap());
        w.write_rows(&rows).unwrap();
        w.finish().unwrap();
        let path = dir.join(OutputFormat::Parquet.file_name());
        for d in layout.derived() {
            let got = read_parquet_columns(&path, &[d.name]).unwrap();
            let want: Vec<f64> = rows.chunks(cols.len()).map(|r| r[at(d.name)]).collect();
            assert_eq!(got[0].len(), 3);
            for (a, b) in got[0].iter().zip(&want) {
                assert!(same_value(*a, *b), "{}: {a} vs {b}", d.name);
            }
        }
        // the inf difference stays inf where the formula keeps it, NaN where not finite
        let v =
            read_parquet_columns(&path, &["vel_err_meas_rad_s", "following_err_meas_rad"]).unwrap();
        assert_eq!(v[0][1], f64::INFINITY);
        assert!(v[1][1].is_nan());
        // a row whose derived column is not its formula
        let mut bad = rows[..cols.len()].to_vec();
        bad[at("vel_err_meas_rad_s")] += 1e-9;
        let mut w = Box::new(ParquetWriter::create(&dir, layout).unwrap());
        let e = w.write_rows(&bad).unwrap_err().to_string();
        assert!(e.contains("vel_err_meas_rad_s"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
