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

/// Writes `path` through a temporary file in the same directory (its own
/// unique name, from `tempfile`) and a rename: readers see the whole file or
/// none, and two outputs written at once never share a temporary file.
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>) -> Result<(), OutputError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let mut builder = tempfile::Builder::new();
    let prefix = format!(".{name}.");
    builder.prefix(&prefix).suffix(".partial");
    // tempfile makes private (0600) files; an output is an ordinary file
    // (0644, less what the umask takes away).
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o644));
    let tmp = builder.tempfile_in(dir).map_err(|e| err(path, format!("cannot create a temporary file in {}: {e}", dir.display())))?;
    let (file, tmp_path) = tmp.into_parts();
    let mut w = std::io::BufWriter::new(file);
    // On an error the TempPath is dropped: the temporary file is removed.
    f(&mut w).and_then(|_| w.flush()).map_err(|e| err(&tmp_path, format!("cannot write: {e}")))?;
    drop(w);
    tmp_path.persist(path).map_err(|e| err(path, format!("cannot rename the temporary file here: {}", e.error)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Guards the writer that gave bench.csv and bench.md one temporary name,
    /// and one that left a half-written file behind on an error.
    #[test]
    fn outputs_are_whole_or_absent_and_never_share_a_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("bench.csv"), dir.path().join("bench.md"));
        // Both written while the other's temporary file is open.
        write_atomic(&a, |wa| {
            write_atomic(&b, |wb| wb.write_all(b"md")).unwrap();
            wa.write_all(b"csv")
        })
        .unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), b"csv");
        assert_eq!(std::fs::read(&b).unwrap(), b"md");
        let failed = dir.path().join("failed.csv");
        let e = write_atomic(&failed, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(e.is_err());
        assert!(!failed.exists());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "no temporary file left behind: {left:?}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(&a).unwrap().permissions().mode() & 0o777, 0o644, "an output is readable by others, as any file");
        }
    }
}
