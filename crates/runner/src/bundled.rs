//! The experiment configs shipped with servolab (the files in `configs/`, embedded in
//! the binary so that `servolab run NAME` and the default run work from any folder).

use crate::config::{Config, parse};

/// `(name, file text)` of every bundled config; `name` is the file stem under `configs/`.
pub const BUNDLED: &[(&str, &str)] = &[
    (
        "circle-pi-friction-proposed",
        include_str!("../../../configs/circle-pi-friction-proposed.toml"),
    ),
    ("circle-pi", include_str!("../../../configs/circle-pi.toml")),
    (
        "circle-pi-friction",
        include_str!("../../../configs/circle-pi-friction.toml"),
    ),
    (
        "circle-pi-friction-eso",
        include_str!("../../../configs/circle-pi-friction-eso.toml"),
    ),
    (
        "motor-pi-10hz",
        include_str!("../../../configs/motor-pi-10hz.toml"),
    ),
    (
        "motor-pi-80hz",
        include_str!("../../../configs/motor-pi-80hz.toml"),
    ),
    (
        "motor-pi-dob-10hz",
        include_str!("../../../configs/motor-pi-dob-10hz.toml"),
    ),
    (
        "motor-pi-dob-80hz",
        include_str!("../../../configs/motor-pi-dob-80hz.toml"),
    ),
    (
        "motor-pi-eso-10hz",
        include_str!("../../../configs/motor-pi-eso-10hz.toml"),
    ),
    (
        "motor-pi-eso-80hz",
        include_str!("../../../configs/motor-pi-eso-80hz.toml"),
    ),
    (
        "motor-pi-proposed-10hz",
        include_str!("../../../configs/motor-pi-proposed-10hz.toml"),
    ),
    (
        "motor-pi-proposed-80hz",
        include_str!("../../../configs/motor-pi-proposed-80hz.toml"),
    ),
    // Beyond the paper: other trajectories (docs/trajectories.md), each with the paper
    // rig and the proposed observer's scheme.
    ("square", include_str!("../../../configs/square.toml")),
    (
        "point-to-point",
        include_str!("../../../configs/point-to-point.toml"),
    ),
    ("waypoints", include_str!("../../../configs/waypoints.toml")),
    ("gcode", include_str!("../../../configs/gcode.toml")),
    ("chirp", include_str!("../../../configs/chirp.toml")),
    ("step", include_str!("../../../configs/step.toml")),
];

/// The data files the bundled configs name, embedded under the path they write
/// (relative to `configs/`): a bundled scenario run by name finds them in memory from
/// any folder ([`crate::config::ConfigOrigin::files`]); run as a file from `configs/`,
/// the same files are read from disk.
pub const BUNDLED_FILES: &[(&str, &str)] = &[
    (
        "../crates/reference/data/figure_eight.csv",
        include_str!("../../reference/data/figure_eight.csv"),
    ),
    (
        "../crates/reference/data/rounded_square.ngc",
        include_str!("../../reference/data/rounded_square.ngc"),
    ),
];

/// A bundled config's text for a standalone copy (`servolab init`): every bundled data
/// file it names is renamed to its bare file name, to be written beside the copy.
/// Returns the text and the `(file name, content)` of each data file it needs.
pub fn standalone(name: &str) -> Option<(String, Vec<(&'static str, &'static str)>)> {
    let mut text = text(name)?.to_string();
    let mut files = Vec::new();
    for (path, content) in BUNDLED_FILES {
        let quoted = format!("\"{path}\"");
        if text.contains(&quoted) {
            let base = path.rsplit('/').next().unwrap_or(path);
            text = text.replace(&quoted, &format!("\"{base}\""));
            files.push((base, *content));
        }
    }
    Some((text, files))
}

/// Name of the embedded default: the circle with PI + friction + the proposed observer.
pub const DEFAULT: &str = "circle-pi-friction-proposed";

/// The text of a bundled config by name.
pub fn text(name: &str) -> Option<&'static str> {
    BUNDLED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The file label used in errors and summaries for a bundled config.
pub fn label(name: &str) -> String {
    format!("configs/{name}.toml (bundled)")
}

/// Parse a bundled config by name, with the bundled data files attached.
pub fn load(name: &str) -> Option<Result<Config, crate::config::ConfigErrors>> {
    text(name).map(|t| parse(t, &label(name)).map(with_files))
}

/// `cfg` (parsed from a bundled config's text, e.g. with overrides) with the bundled
/// data files attached, so that its reference finds them from any folder.
pub fn with_files(mut cfg: Config) -> Config {
    cfg.origin.files = BUNDLED_FILES
        .iter()
        .map(|(p, t)| (p.to_string(), t.to_string()))
        .collect();
    cfg
}

/// The embedded default config and its label.
///
/// # Panics
/// Never for a released build: a test parses every bundled config.
pub fn default_config() -> (Config, String) {
    let label = label(DEFAULT);
    match load(DEFAULT) {
        Some(Ok(c)) => (c, label),
        Some(Err(e)) => panic!("bundled default config is invalid: {e}"),
        None => panic!("bundled default config missing"),
    }
}

/// The bundled name closest to `name` by edit distance, if close enough to be a typo
/// (at most 2 edits, or a quarter of the name's length for long names).
pub fn suggest(name: &str) -> Option<&'static str> {
    let limit = (name.chars().count() / 4).max(2);
    BUNDLED
        .iter()
        .map(|(n, _)| (edit_distance(name, n), *n))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, n)| n)
}

/// Levenshtein distance (insertions, deletions, substitutions), by characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let up = row[j + 1];
            row[j + 1] = (diag + usize::from(ca != *cb)).min(up + 1).min(row[j] + 1);
            diag = up;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod suggest_tests {
    use super::*;

    /// A typo of a bundled name suggests it; an unrelated word suggests nothing.
    #[test]
    fn typos_suggest_the_bundled_name() {
        assert_eq!(suggest("circle-pi-frction"), Some("circle-pi-friction"));
        assert_eq!(suggest("motor-pi-dob-80"), Some("motor-pi-dob-80hz"));
        assert_eq!(suggest("my-rig.toml"), None);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
    }
}
