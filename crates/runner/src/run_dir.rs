//! Run output folders: exclusive, atomic, never mixed with an earlier run.
//!
//! A run into `DIR` (`--out DIR`, default `out/<scenario>`) goes through a [`RunDir`]:
//!
//! 1. **Exclusive.** An advisory lock (`flock`) on the sibling file `.DIR.lock` is held
//!    for the whole run; a second run into the same folder is refused at once (exit 2).
//!    The kernel drops the lock when the process ends, however it ends (SIGKILL too),
//!    so a stale lock never blocks a later run. The lock file itself stays (an empty
//!    hidden file): removing it would let two runs lock two different files.
//! 2. **Atomic.** Every file is written into the sibling `DIR~incomplete`. When the run
//!    is over, each file is flushed to disk (`fsync`), `summary.json` is written last,
//!    listing every file beside it with its byte size and row count
//!    ([`crate::summary::ManifestEntry`]), written as `summary.json~partial`, fsynced and
//!    renamed onto its name (so `DIR~incomplete` too holds no torn summary), and only then is the folder
//!    renamed into place (an earlier `DIR` is first renamed to `DIR~replaced` and
//!    removed after). So at any instant, a process killed included, `DIR` is absent or
//!    complete: either it has no `summary.json`, or the summary matches the files
//!    beside it ([`verify`]). A `DIR~incomplete` is visibly incomplete by its name.
//! 3. **Never mixed.** The new folder replaces the old one whole, so no file of an
//!    earlier run (a `gains.svg` of an observer run, the CSV of a run with `csv = true`)
//!    survives beside a new run's. Because of that, an existing `DIR` is only replaced
//!    when it holds nothing but files servolab writes ([`RUN_FILES`]): `--out .` or
//!    `--out ~/results` with other files in it is refused, not emptied.
//!
//! Leftovers of a killed run (`DIR~incomplete`, `DIR~replaced`) are removed by the
//! next run into `DIR`, under its lock.

use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};

use crate::summary::{ManifestEntry, Summary};

/// Every file name a run writes into its folder (the CSV, the summary, the plots of
/// both layouts). An earlier run's folder is also replaceable when its extra files are
/// listed in its own `summary.json`.
pub const RUN_FILES: &[&str] = &[
    "timeseries.csv",
    "timeseries.parquet",
    "timeseries.mcap",
    "summary.json",
    "config.toml",
    "velocity.svg",
    "velocity_error.svg",
    "compensation.svg",
    "path.svg",
    "contour_error.svg",
    "gains.svg",
    // written (and removed) by earlier versions' writability probe
    ".servolab-write-test",
];

/// The name `summary.json` is written under before it is renamed onto its own name.
const SUMMARY_PARTIAL: &str = "summary.json~partial";

/// The suffix of the folder a run is written into before it is renamed into place.
pub const INCOMPLETE_SUFFIX: &str = "~incomplete";
/// The suffix an earlier run's folder is renamed to while the new one takes its place.
pub const REPLACED_SUFFIX: &str = "~replaced";

/// `parent/.{name}{suffix}`, or `parent/{name}{suffix}` when `hidden` is false.
fn sibling(parent: &Path, name: &str, suffix: &str, hidden: bool) -> PathBuf {
    let dot = if hidden { "." } else { "" };
    parent.join(format!("{dot}{name}{suffix}"))
}

/// The parent folder and the last component of `dir`, refusing paths without one
/// (`.`, `..`, `/`, `a/..`): those name a folder servolab would have to replace whole.
fn split(dir: &Path) -> Result<(PathBuf, String), String> {
    let name = match dir.file_name().and_then(|n| n.to_str()) {
        Some(n) if !n.is_empty() => n.to_string(),
        _ => {
            return Err(
                "names no folder of its own (it ends in `.`, `..` or `/`): give a new or an earlier run's folder, e.g. out/NAME"
                    .into(),
            );
        }
    };
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((parent, name))
}

/// Hold an exclusive lock on `path` (created if needed) or say who holds it.
pub fn lock_file(path: &Path, what: &str) -> Result<File, String> {
    let f = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| format!("cannot create the lock file {}: {e}", path.display()))?;
    match fs4::FileExt::try_lock(&f) {
        Ok(()) => Ok(f),
        Err(fs4::TryLockError::WouldBlock) => Err(format!(
            "is in use by another servolab {what} (it holds the lock {}): wait for it to finish or choose another folder",
            path.display()
        )),
        Err(fs4::TryLockError::Error(e)) => Err(format!("cannot lock {}: {e}", path.display())),
    }
}

/// Whether an existing `dir` may be replaced by a run: a folder (not a link) holding
/// only files a run writes ([`RUN_FILES`], or listed in its own `summary.json`).
fn check_replaceable(dir: &Path) -> Result<(), String> {
    let meta = match fs::symlink_metadata(dir) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("cannot inspect it: {e}")),
    };
    if meta.file_type().is_symlink() {
        return Err(
            "is a symbolic link: servolab replaces the output folder whole, give the folder itself"
                .into(),
        );
    }
    if !meta.is_dir() {
        return Err("exists and is not a folder".into());
    }
    // The files the earlier run's own summary lists are its (a newer version may write
    // files this one does not know).
    let listed: Vec<String> = fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            v.get("files")?.as_array().map(|a| {
                a.iter()
                    .filter_map(|f| f.as_str().map(str::to_string))
                    .collect()
            })
        })
        .unwrap_or_default();
    let entries = fs::read_dir(dir).map_err(|e| format!("cannot list it: {e}"))?;
    let mut foreign = Vec::new();
    for e in entries {
        let e = e.map_err(|e| format!("cannot list it: {e}"))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        let ours =
            RUN_FILES.contains(&name.as_str()) || (!name.contains('/') && listed.contains(&name));
        if !(is_file && ours) {
            foreign.push(name);
        }
    }
    if foreign.is_empty() {
        return Ok(());
    }
    foreign.sort();
    let shown: Vec<&str> = foreign.iter().take(5).map(String::as_str).collect();
    let (what, pronoun) = if foreign.len() == 1 {
        ("an entry", "it")
    } else {
        ("entries", "them")
    };
    let more = if foreign.len() > shown.len() {
        ", ..."
    } else {
        ""
    };
    Err(format!(
        "holds {what} that no servolab run writes ({}{more}): a run replaces its folder whole, so it will not replace this one (move {pronoun} away or choose another --out)",
        shown.join(", ")
    ))
}

fn remove_stale(path: &Path) -> Result<(), String> {
    match fs::symlink_metadata(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(format!("cannot inspect {}: {e}", path.display())),
        Ok(m) if m.is_dir() => fs::remove_dir_all(path)
            .map_err(|e| format!("cannot remove the leftover {}: {e}", path.display())),
        Ok(_) => fs::remove_file(path)
            .map_err(|e| format!("cannot remove the leftover {}: {e}", path.display())),
    }
}

/// Whether `name` is a run's time-series file (any format).
fn is_series(name: &str) -> bool {
    name.starts_with("timeseries.")
}

/// Flush a file or folder to disk.
fn fsync(path: &Path) -> io::Result<()> {
    File::open(path)?.sync_all()
}

/// The output folder of one run, locked, written beside its final place and renamed
/// into it by [`RunDir::commit`] (see the module docs).
#[derive(Debug)]
pub struct RunDir {
    dir: PathBuf,
    parent: PathBuf,
    work: PathBuf,
    replaced: PathBuf,
    _lock: File,
    committed: bool,
    keep: bool,
}

impl RunDir {
    /// Lock `dir`, check that it may be replaced, clear what a killed run left, and
    /// create the folder the run writes into. Nothing of an earlier run is touched
    /// until [`RunDir::commit`]. Errors say what is wrong with `dir` (exit 2).
    pub fn create(dir: &Path) -> Result<RunDir, String> {
        let (parent, name) = split(dir)?;
        fs::create_dir_all(&parent)
            .map_err(|e| format!("cannot create its parent {}: {e}", parent.display()))?;
        let lock = lock_file(&sibling(&parent, &name, ".lock", true), "run")?;
        check_replaceable(dir)?;
        let work = sibling(&parent, &name, INCOMPLETE_SUFFIX, false);
        let replaced = sibling(&parent, &name, REPLACED_SUFFIX, false);
        remove_stale(&work)?;
        remove_stale(&replaced)?;
        fs::create_dir(&work).map_err(|e| format!("not writable: {e}"))?;
        Ok(RunDir {
            dir: dir.to_path_buf(),
            parent,
            work,
            replaced,
            _lock: lock,
            committed: false,
            keep: false,
        })
    }

    /// Where the run writes its files until the commit.
    pub fn work(&self) -> &Path {
        &self.work
    }

    /// The folder the run ends up in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The loop has run: if the run cannot be committed, leave the incomplete folder
    /// (the evidence of what ran) rather than removing it.
    pub fn keep_on_failure(&mut self) {
        self.keep = true;
    }

    /// Finish the folder: fsync every file of `summary.files` (in that order) and list it
    /// in `summary.manifest` with its size and, for the time-series file, `series`' row
    /// count and decimation (`(rows, every_ticks)`), add `summary.json` to
    /// `summary.files`, write and fsync it, then rename the folder into place (see the
    /// module docs).
    pub fn commit(mut self, summary: &mut Summary, series: Option<(u64, u64)>) -> io::Result<()> {
        let mut manifest = Vec::with_capacity(summary.files.len());
        for name in &summary.files {
            let path = self.work.join(name);
            let f = File::open(&path)?;
            f.sync_all()?;
            manifest.push(ManifestEntry {
                file: name.clone(),
                bytes: f.metadata()?.len(),
                rows: series.filter(|_| is_series(name)).map(|s| s.0),
                every_ticks: series.filter(|_| is_series(name)).map(|s| s.1),
            });
        }
        summary.manifest = manifest;
        summary.files.push("summary.json".into());
        let mut text = serde_json::to_string_pretty(summary).map_err(io::Error::other)?;
        text.push('\n');
        // Written beside its name and renamed onto it: a kill between the file's creation
        // and its last byte must not leave an empty or torn `summary.json` (the folder
        // would then contradict its summary); the partial file has a name no reader
        // takes for a summary, in a folder that is incomplete by its name.
        let partial = self.work.join(SUMMARY_PARTIAL);
        {
            use std::io::Write as _;
            let mut f = File::create(&partial)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
        }
        fs::rename(&partial, self.work.join("summary.json"))?;
        fsync(&self.work)?;
        let had_old = fs::symlink_metadata(&self.dir).is_ok();
        if had_old {
            fs::rename(&self.dir, &self.replaced)?;
        }
        fs::rename(&self.work, &self.dir)?;
        self.committed = true;
        fsync(&self.parent)?;
        if had_old && let Err(e) = fs::remove_dir_all(&self.replaced) {
            tracing::warn!(
                "cannot remove the earlier run's folder {}: {e}",
                self.replaced.display()
            );
        }
        Ok(())
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if !self.committed && !self.keep {
            let _ = fs::remove_dir_all(&self.work);
        }
    }
}

/// Check a finished run folder against its `summary.json`: every file the manifest
/// lists exists with its byte size, `timeseries.csv` has the listed number of data
/// rows (every line complete), and nothing else is in the folder. `Ok(None)` for a
/// folder without `summary.json` (incomplete by the contract), `Ok(Some(summary))` when
/// it is consistent, `Err` naming the first disagreement.
pub fn verify(dir: &Path) -> Result<Option<Summary>, String> {
    let text = match fs::read_to_string(dir.join("summary.json")) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("cannot read summary.json: {e}")),
    };
    let s: Summary =
        serde_json::from_str(&text).map_err(|e| format!("summary.json does not parse: {e}"))?;
    let mut listed: Vec<&str> = s.manifest.iter().map(|m| m.file.as_str()).collect();
    listed.push("summary.json");
    let mut names: Vec<&str> = s.files.iter().map(String::as_str).collect();
    names.sort_unstable();
    let mut sorted = listed.clone();
    sorted.sort_unstable();
    if names != sorted {
        return Err(format!(
            "summary.json lists files {:?} but its manifest {:?}",
            s.files, listed
        ));
    }
    for m in &s.manifest {
        let path = dir.join(&m.file);
        let bytes = fs::metadata(&path)
            .map_err(|e| format!("{}: listed but not readable: {e}", m.file))?
            .len();
        if bytes != m.bytes {
            return Err(format!(
                "{}: {bytes} bytes, the summary says {}",
                m.file, m.bytes
            ));
        }
        if let Some(rows) = m.rows.filter(|_| m.file.ends_with(".csv")) {
            let data = fs::read(&path).map_err(|e| format!("{}: {e}", m.file))?;
            if data.last().is_some_and(|b| *b != b'\n') {
                return Err(format!("{}: the last line is torn", m.file));
            }
            let lines = data.iter().filter(|b| **b == b'\n').count() as u64;
            if lines != rows + 1 {
                return Err(format!(
                    "{}: {} data rows, the summary says {rows}",
                    m.file,
                    lines.saturating_sub(1)
                ));
            }
        }
    }
    for e in fs::read_dir(dir).map_err(|e| format!("cannot list the folder: {e}"))? {
        let name = e
            .map_err(|e| format!("cannot list the folder: {e}"))?
            .file_name()
            .to_string_lossy()
            .into_owned();
        if !listed.contains(&name.as_str()) {
            return Err(format!("{name} is not listed in summary.json"));
        }
    }
    Ok(Some(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir()
            .join("servolab-run-dir")
            .join(format!("{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    /// A folder is locked while a run holds it: a second `create` is refused naming the
    /// lock, and once the first ends the folder is free again.
    #[test]
    fn a_busy_folder_is_refused_and_freed_at_the_end() {
        let base = scratch("busy");
        let dir = base.join("r");
        let first = RunDir::create(&dir).unwrap();
        let e = RunDir::create(&dir).unwrap_err();
        assert!(e.contains("in use by another servolab run"), "{e}");
        assert!(e.contains(".r.lock"), "{e}");
        drop(first);
        assert!(
            !base.join("r~incomplete").exists(),
            "an empty work folder is removed"
        );
        RunDir::create(&dir).unwrap();
    }

    /// Folders that are not a run's, or would be the caller's own, are never replaced.
    #[test]
    fn foreign_folders_are_not_replaced() {
        let base = scratch("foreign");
        let dir = base.join("mine");
        fs::create_dir_all(dir.join("sub")).unwrap();
        let e = RunDir::create(&dir).unwrap_err();
        assert!(e.contains("sub"), "{e}");
        fs::remove_dir(dir.join("sub")).unwrap();
        fs::write(dir.join("notes.txt"), "x").unwrap();
        fs::write(dir.join("summary.json"), "{}").unwrap();
        let e = RunDir::create(&dir).unwrap_err();
        assert!(
            e.contains("notes.txt") && !e.contains("summary.json"),
            "{e}"
        );
        fs::remove_file(dir.join("notes.txt")).unwrap();
        RunDir::create(&dir).unwrap();
        // a file the earlier run's own summary lists is the run's
        fs::write(dir.join("segments.svg"), "x").unwrap();
        assert!(RunDir::create(&dir).unwrap_err().contains("segments.svg"));
        fs::write(
            dir.join("summary.json"),
            r#"{"files": ["segments.svg", "summary.json"]}"#,
        )
        .unwrap();
        RunDir::create(&dir).unwrap();
        for p in [".", "..", "/", "a/.."] {
            let e = RunDir::create(Path::new(p)).unwrap_err();
            assert!(e.contains("no folder of its own"), "{p}: {e}");
        }
        let file = base.join("a-file");
        fs::write(&file, "x").unwrap();
        assert!(RunDir::create(&file).unwrap_err().contains("not a folder"));
    }
}
