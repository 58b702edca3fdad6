//! Output files, for every command that writes one: a check before the run
//! starts, and writes through a temporary sibling and a rename, so a failure
//! leaves nothing half-written.

use std::io::Write;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct OutputError {
    pub path: String,
    pub message: String,
    /// The path itself cannot be written (found before the run): bad input,
    /// not a failure of the run.
    pub bad_path: bool,
}

fn err(path: &Path, message: impl std::fmt::Display) -> OutputError {
    OutputError { path: path.display().to_string(), message: message.to_string(), bad_path: false }
}

fn bad_path(path: &Path, message: impl std::fmt::Display) -> OutputError {
    OutputError { bad_path: true, ..err(path, message) }
}

/// Fails early for a path that cannot be written: a missing or read-only
/// directory, or a committed golden recording (unless regenerating).
pub fn check_path(path: &Path) -> Result<(), OutputError> {
    let golden_dir = crate::scene::project_root().join("recordings");
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    if abs.exists() && abs.starts_with(&golden_dir) && std::env::var_os("CLOTHBENCH_REGENERATE_GOLDEN").is_none() {
        return Err(bad_path(path, "refusing to overwrite a golden recording (set CLOTHBENCH_REGENERATE_GOLDEN=1 to regenerate)"));
    }
    let dir = abs.parent().unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(bad_path(path, format!("cannot write here: directory {} does not exist", dir.display())));
    }
    let probe = dir.join(format!(".clothbench-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| bad_path(path, format!("directory {} is not writable: {e}", dir.display())))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// The temporary sibling `path` is written through: its whole name plus
/// `.partial` (`bench.csv.partial`, `bench.md.partial`: never shared).
pub fn partial_path(path: &Path) -> std::path::PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Writes `path` through `partial_path(path)` and a rename.
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>) -> Result<(), OutputError> {
    let tmp = partial_path(path);
    let file = std::fs::File::create(&tmp).map_err(|e| err(&tmp, format!("cannot create: {e}")))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w).and_then(|_| w.flush()).map_err(|e| err(&tmp, format!("cannot write: {e}")))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|e| err(path, format!("cannot rename {} here: {e}", tmp.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Guards the writer that gave bench.csv and bench.md one temporary name.
    #[test]
    fn two_outputs_of_one_stem_never_share_a_temporary_file() {
        let (a, b) = (partial_path(Path::new("out/bench.csv")), partial_path(Path::new("out/bench.md")));
        assert_ne!(a, b);
        assert_eq!(a, Path::new("out/bench.csv.partial"));
    }
}
