//! The time-series file of a run (`timeseries.csv`): its writers, used by the
//! recorder's writer thread ([`crate::record`]), and its readers, used by every reader
//! in servolab (`reproduce`, `compare`).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::record::{Column, ColumnKind, Layout};

/// The file name of the time series.
pub const CSV_FILE: &str = "timeseries.csv";

/// Writes the rows of a run, a block at a time, on the recorder's writer thread.
pub trait RowWriter: Send {
    /// Write `rows` (row-major, [`Layout::columns`] values per row).
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()>;
    /// Flush and close the file (called once, at the end of the run).
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// `timeseries.csv`: a header of column names, then one line per row, every number in
/// its shortest round-trip form (see [`csv_row`]).
pub struct CsvWriter {
    w: BufWriter<File>,
    columns: &'static [Column],
}

impl CsvWriter {
    /// Create `dir/timeseries.csv` and write its header.
    pub fn create(dir: &Path, layout: Layout) -> io::Result<Self> {
        Self::from_file(File::create(dir.join(CSV_FILE))?, layout)
    }

    /// A CSV on an open file (header written here).
    pub fn from_file(f: File, layout: Layout) -> io::Result<Self> {
        let mut w = BufWriter::with_capacity(1 << 16, f);
        writeln!(w, "{}", layout.header())?;
        Ok(CsvWriter {
            w,
            columns: layout.columns(),
        })
    }
}

impl RowWriter for CsvWriter {
    fn write_rows(&mut self, rows: &[f64]) -> io::Result<()> {
        for r in rows.chunks_exact(self.columns.len()) {
            csv_row(&mut self.w, self.columns, r)?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> io::Result<()> {
        self.w.flush()
    }
}

/// One CSV row: every value in its shortest round-trip form, flags as `0`/`1`.
///
/// `zmij` prints the same digits `core::fmt` would (shortest representation that parses
/// back to the same `f64`; `NaN`, `inf`, `-inf` alike) but switches to exponent notation
/// for very small/large magnitudes (`1e-7`, not `0.0000001`), which every CSV reader
/// parses. Formatting dominated a run's wall time with `write!("{v}")` (about 1000
/// instructions per value under callgrind, 38 values x 10 000 rows); this is several
/// times cheaper and writes straight into the `BufWriter`, allocation-free.
pub fn csv_row(w: &mut impl Write, columns: &[Column], vals: &[f64]) -> io::Result<()> {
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

/// The time-series file of the run folder `dir`, whichever format it was written in.
pub fn find(dir: &Path) -> Option<PathBuf> {
    [CSV_FILE].iter().map(|f| dir.join(f)).find(|p| p.is_file())
}

/// Read the named columns of the run folder `dir`'s time series, in the order asked.
pub fn read_columns(dir: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let Some(path) = find(dir) else {
        return Err(format!(
            "{} holds no time series ({CSV_FILE}): was the run made with output.csv = false?",
            dir.display()
        ));
    };
    read_csv_columns(&path, names)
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
        let mut cols = vec![
            Column {
                name: "x",
                unit: "",
                description: "",
                kind: ColumnKind::Number,
            };
            vals.len()
        ];
        cols[vals.len() - 1].kind = ColumnKind::Flag;
        let mut out = Vec::new();
        csv_row(&mut out, &cols, &vals).unwrap();
        let line = String::from_utf8(out).unwrap();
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
