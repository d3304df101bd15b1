//! The numeric CSV files references read: a header naming the columns (with their
//! units), then rows of finite numbers. `#` starts a comment line; blank lines are
//! skipped; fields are separated by commas and trimmed; no quoting.

/// A parse error, with the 1-based line it is on.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvError {
    /// 1-based line (`None`: the file as a whole).
    pub line: Option<u32>,
    /// What is wrong.
    pub problem: String,
}

impl core::fmt::Display for CsvError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.line {
            Some(l) => write!(f, "line {l}: {}", self.problem),
            None => f.write_str(&self.problem),
        }
    }
}

/// A parsed file: column names and rows (with their lines).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names from the header, trimmed.
    pub columns: Vec<String>,
    /// Line of the header.
    pub header_line: u32,
    /// Rows: 1-based line and values, one per column.
    pub rows: Vec<(u32, Vec<f64>)>,
}

impl Table {
    /// Index of the column named `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
}

/// At most this many errors are reported per file.
const MAX_ERRORS: usize = 20;

/// Parse `text`; every error names its line.
pub fn parse(text: &str) -> Result<Table, Vec<CsvError>> {
    let mut errors = Vec::new();
    let mut header: Option<(u32, Vec<String>)> = None;
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = (i + 1) as u32;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        match &header {
            None => {
                let cols: Vec<String> = fields.iter().map(|s| s.to_string()).collect();
                for (k, c) in cols.iter().enumerate() {
                    if c.is_empty() {
                        errors.push(CsvError {
                            line: Some(line),
                            problem: format!("header column {} has no name", k + 1),
                        });
                    } else if cols[..k].contains(c) {
                        errors.push(CsvError {
                            line: Some(line),
                            problem: format!("column `{c}` appears twice in the header"),
                        });
                    }
                }
                header = Some((line, cols));
            }
            Some((_, cols)) => {
                if fields.len() != cols.len() {
                    errors.push(CsvError {
                        line: Some(line),
                        problem: format!(
                            "has {} fields, the header has {} ({})",
                            fields.len(),
                            cols.len(),
                            cols.join(",")
                        ),
                    });
                } else {
                    let mut values = Vec::with_capacity(fields.len());
                    for (k, f) in fields.iter().enumerate() {
                        match f.parse::<f64>() {
                            Ok(v) if v.is_finite() => values.push(v),
                            Ok(v) => errors.push(CsvError {
                                line: Some(line),
                                problem: format!(
                                    "column `{}` is {v}, not a finite number",
                                    cols[k]
                                ),
                            }),
                            Err(_) => errors.push(CsvError {
                                line: Some(line),
                                problem: format!("column `{}`: `{f}` is not a number", cols[k]),
                            }),
                        }
                    }
                    if values.len() == cols.len() {
                        rows.push((line, values));
                    }
                }
            }
        }
        if errors.len() >= MAX_ERRORS {
            break;
        }
    }
    let Some((header_line, columns)) = header else {
        return Err(vec![CsvError {
            line: None,
            problem: "the file is empty (no header line)".into(),
        }]);
    };
    if errors.is_empty() && rows.is_empty() {
        errors.push(CsvError {
            line: Some(header_line),
            problem: "the file has a header but no data rows".into(),
        });
    }
    if errors.is_empty() {
        Ok(Table {
            columns,
            header_line,
            rows,
        })
    } else {
        Err(errors)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Comments and blank lines are skipped and rows keep their file lines; a NaN, a
    /// word, a short row, an empty file and a header without rows are errors naming the
    /// line.
    #[test]
    fn rows_and_errors_name_lines() {
        let t = parse("# comment\nt_s, x_m\n\n0, 1.5\n# c\n0.5,2\n").unwrap();
        assert_eq!(t.columns, ["t_s", "x_m"]);
        assert_eq!(t.rows, vec![(4, vec![0.0, 1.5]), (6, vec![0.5, 2.0])]);
        let e = parse("t_s,x_m\n0,1\n1,NaN\n2\n3,abc\n").unwrap_err();
        assert_eq!(
            e.iter().map(|e| e.line).collect::<Vec<_>>(),
            [Some(3), Some(4), Some(5)]
        );
        assert!(e[0].problem.contains("x_m"));
        assert_eq!(parse("# nothing\n\n").unwrap_err()[0].line, None);
        assert_eq!(parse("t_s,x_m\n").unwrap_err()[0].line, Some(1));
    }
}
