//! `--set key=value`: edit a config at a dotted key path before it is parsed, with the
//! same field paths and the same errors as the file itself.
//!
//! A key is the config's own path (`scenario.duration_s`,
//! `controller.feedback.cascade.velocity_bandwidth_hz[1]`, `card.sim.plant.arm.substeps`);
//! a value is a TOML value (`0.5`, `[30.0, 30.0]`, `true`, `"sim"`), and a bare word that
//! is not one (`sim`, `hm2eth://10.10.10.10`) is taken as a string. Missing tables on the
//! path are created, so a part can be chosen (`--set
//! controller.compensator.eso.observer_bandwidth_hz=300` on a config without one names the
//! ESO); a key that does not exist in the format is refused by the parser as an unknown
//! field, exactly as in a file.

use toml::{Table, Value};

use crate::config::{Config, ConfigError, ConfigErrors, parse};

/// One `key=value` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted path, as given (`a.b[1].c`).
    pub key: String,
    /// The value to put there.
    pub value: Value,
}

/// One step of a key path.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

impl std::str::FromStr for Override {
    type Err = String;

    /// `key=value`; the key must be a well-formed path, the value is parsed as TOML (a
    /// bare word that is not TOML is a string).
    fn from_str(s: &str) -> Result<Override, String> {
        let Some((key, value)) = s.split_once('=') else {
            return Err(format!("`{s}`: expected KEY=VALUE"));
        };
        let key = key.trim().to_string();
        steps(&key)?;
        let value = parse_value(value.trim());
        Ok(Override { key, value })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

/// A TOML value from its text; text that is no TOML value is a string.
fn parse_value(text: &str) -> Value {
    match format!("v = {text}").parse::<Table>() {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| Value::String(text.into())),
        Err(_) => Value::String(text.to_string()),
    }
}

/// The steps of `key` (`a.b[2].c` -> a, b, 2, c).
fn steps(key: &str) -> Result<Vec<Step>, String> {
    let bad = |why: &str| format!("`{key}`: {why}");
    if key.is_empty() {
        return Err(bad("empty key"));
    }
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        let valid = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
        if name.is_empty() || !name.chars().all(valid) {
            return Err(bad(&format!(
                "`{part}` is not a key (letters, digits, `_`, `-`, optionally `[index]`)"
            )));
        }
        out.push(Step::Key(name.to_string()));
        while !rest.is_empty() {
            let Some(close) = rest.find(']') else {
                return Err(bad("unclosed `[`"));
            };
            let idx: usize = rest[1..close]
                .parse()
                .map_err(|_| bad(&format!("`{}` is not an index", &rest[1..close])))?;
            out.push(Step::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(bad(&format!("unexpected `{rest}` after an index")));
            }
        }
    }
    Ok(out)
}

/// Put `value` at `path` inside `root`, creating missing tables (arrays are walked,
/// never created: a new array would need all its entries).
fn set(root: &mut Table, path: &[Step], value: Value) -> Result<(), String> {
    let mut node = Value::Table(std::mem::take(root));
    let r = set_in(&mut node, path, 0, value);
    if let Value::Table(t) = node {
        *root = t;
    }
    r
}

fn set_in(node: &mut Value, path: &[Step], at: usize, value: Value) -> Result<(), String> {
    let Some(step) = path.get(at) else {
        *node = value;
        return Ok(());
    };
    let here = || prefix(path, at.saturating_sub(1));
    match step {
        Step::Key(k) => {
            let Value::Table(t) = node else {
                return Err(format!(
                    "`{}` is a {}, not a table",
                    here(),
                    node.type_str()
                ));
            };
            if !t.contains_key(k) {
                if matches!(path.get(at + 1), Some(Step::Index(_))) {
                    return Err(format!(
                        "`{}` is not set, so it has no entries",
                        prefix(path, at)
                    ));
                }
                t.insert(k.clone(), Value::Table(Table::new()));
            }
            let next = t.get_mut(k).expect("inserted above");
            set_in(next, path, at + 1, value)
        }
        Step::Index(j) => {
            let Value::Array(a) = node else {
                return Err(format!(
                    "`{}` is a {}, not an array",
                    here(),
                    node.type_str()
                ));
            };
            let len = a.len();
            match a.get_mut(*j) {
                Some(next) => set_in(next, path, at + 1, value),
                None => Err(format!(
                    "`{}`: index {j} out of range (the array has {len} entries)",
                    prefix(path, at)
                )),
            }
        }
    }
}

/// The key text of `path[..=last]`.
fn prefix(path: &[Step], last: usize) -> String {
    let mut s = String::new();
    for step in &path[..=last.min(path.len().saturating_sub(1))] {
        match step {
            Step::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Index(n) => s.push_str(&format!("[{n}]")),
        }
    }
    s
}

/// The config text `src` (from `file`) with `overrides` applied, as TOML text: what the
/// run actually uses (kept beside the outputs for provenance). The base text is checked
/// first, so its errors keep their lines and columns.
pub fn apply_text(src: &str, file: &str, overrides: &[Override]) -> Result<String, ConfigErrors> {
    parse(src, file)?;
    if overrides.is_empty() {
        return Ok(src.to_string());
    }
    let err = |field: &str, problem: String| {
        ConfigErrors(vec![ConfigError {
            file: file.to_string(),
            field: field.to_string(),
            problem,
            line_col: None,
        }])
    };
    let mut table: Table = src
        .parse()
        .map_err(|e: toml::de::Error| err("", e.to_string()))?;
    for o in overrides {
        let path = steps(&o.key).map_err(|e| err(&o.key, e))?;
        set(&mut table, &path, o.value.clone())
            .map_err(|e| err(&o.key, format!("--set {o}: {e}")))?;
    }
    toml::to_string(&table).map_err(|e| err("", format!("cannot write the edited config: {e}")))
}

/// Parse `src` (from `file`) with `overrides` applied. Errors name `file` and the field
/// (an error in an overridden field says `--set`).
pub fn parse_with(src: &str, file: &str, overrides: &[Override]) -> Result<Config, ConfigErrors> {
    let text = apply_text(src, file, overrides)?;
    if overrides.is_empty() {
        return parse(&text, file);
    }
    parse(&text, file).map_err(|mut e| {
        for x in &mut e.0 {
            // lines and columns of the re-written text would mislead
            x.line_col = None;
            if let Some(o) = overrides
                .iter()
                .find(|o| x.field == o.key || x.field.starts_with(&format!("{}.", o.key)))
            {
                x.problem = format!("{} (set by --set {o})", x.problem);
            }
        }
        e
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(s: &str) -> Override {
        s.parse().unwrap()
    }

    const BASE: &str = "[a]\nx = 1.0\nlist = [1.0, 2.0]\n[[a.rows]]\ny = 3\n";

    fn edited(sets: &[&str]) -> Result<Table, String> {
        let sets: Vec<Override> = sets.iter().map(|s| o(s)).collect();
        let mut t: Table = BASE.parse().unwrap();
        for s in &sets {
            set(&mut t, &steps(&s.key)?, s.value.clone())?;
        }
        Ok(t)
    }

    /// Values parse as TOML; a bare word that is not TOML is a string.
    #[test]
    fn values_are_toml_or_strings() {
        assert_eq!(o("k=0.5").value, Value::Float(0.5));
        assert_eq!(o("k=3").value, Value::Integer(3));
        assert_eq!(o("k=true").value, Value::Boolean(true));
        assert_eq!(o("k=sim").value, Value::String("sim".into()));
        assert_eq!(o("k=\"a b\"").value, Value::String("a b".into()));
        assert_eq!(
            o("k=hm2eth://10.0.0.1?pacing=wallclock").value,
            Value::String("hm2eth://10.0.0.1?pacing=wallclock".into())
        );
        assert_eq!(
            o("k=[1.0, 2.0]").value,
            Value::Array(vec![Value::Float(1.0), Value::Float(2.0)])
        );
    }

    /// Malformed keys are refused with the key named.
    #[test]
    fn malformed_keys_are_refused() {
        for bad in [
            "=1", "a..b=1", "a[x]=1", "a[1=1", "a b=1", "a[0]x=1", "novalue",
        ] {
            let e = bad.parse::<Override>().unwrap_err();
            assert!(e.contains('`'), "{bad}: {e}");
        }
    }

    /// A set replaces a leaf, an array entry, an entry inside an array of tables, and
    /// creates missing tables; walking through a leaf or past an array's end is an
    /// error naming the key.
    #[test]
    fn sets_reach_every_kind_of_node() {
        let t = edited(&["a.x=2.5", "a.list[1]=7.0", "a.rows[0].y=9", "b.c.d=1"]).unwrap();
        assert_eq!(t["a"]["x"], Value::Float(2.5));
        assert_eq!(t["a"]["list"][1], Value::Float(7.0));
        assert_eq!(t["a"]["rows"][0]["y"], Value::Integer(9));
        assert_eq!(t["b"]["c"]["d"], Value::Integer(1));
        let e = edited(&["a.x.y=1"]).unwrap_err();
        assert!(e.contains("`a.x` is a float, not a table"), "{e}");
        let e = edited(&["a.list[5]=1"]).unwrap_err();
        assert!(
            e.contains("index 5 out of range (the array has 2 entries)"),
            "{e}"
        );
        let e = edited(&["a.nope[0]=1"]).unwrap_err();
        assert!(e.contains("`a.nope` is not set"), "{e}");
    }
}
