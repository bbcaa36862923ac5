//! Files replaced whole or not at all: written to a temporary file in the
//! target's directory, synced, renamed over the target, and the directory
//! synced, so a reader (or an interrupted run, or a crash) never sees half a
//! file under the name asked for.
//!
//! Temporary files are named `.<name>.tmp-<random>`: whoever finds one
//! left by a killed process can tell it from a finished file by
//! [`TEMP_MARK`] (a generated data set's recovery removes them).
//!
//! The temporary file is created with mode 0666 less the umask, the mode
//! `File::create` gives, not the 0600 of a plain temporary file: the
//! renamed file is an ordinary output that others may read.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use tempfile::{NamedTempFile, TempPath};

/// In the name of every temporary file, and in no finished one's.
pub const TEMP_MARK: &str = ".tmp-";

/// A write that failed, and the file it was for.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct AtomicWriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

impl AtomicWriteError {
    fn at(path: &Path) -> impl FnOnce(io::Error) -> AtomicWriteError + '_ {
        move |source| AtomicWriteError { path: path.to_path_buf(), source }
    }
}

/// Replaces `path` with `bytes`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError> {
    write_atomically_with(path, |file| file.write_all(bytes).map_err(AtomicWriteError::at(path)))
}

/// Replaces `path` with what `write` writes to the open temporary file,
/// and returns what `write` returns. Nothing is renamed into place when
/// `write` fails; its error is returned.
pub fn write_atomically_with<T, E: From<AtomicWriteError>>(
    path: &Path,
    write: impl FnOnce(&mut File) -> Result<T, E>,
) -> Result<T, E> {
    let mut tmp = temp_file_beside(path)?;
    let made = write(tmp.as_file_mut())?;
    tmp.as_file().sync_all().map_err(AtomicWriteError::at(path))?;
    tmp.persist(path).map_err(|e| AtomicWriteError { path: path.to_path_buf(), source: e.error })?;
    sync_dir_of(path)?;
    Ok(made)
}

/// Replaces `path` with the file `write` writes at the temporary path it is
/// given, for writers that open their output by name (a Rerun file sink).
/// `write` must have closed the file when it returns.
pub fn write_atomically_at<T, E: From<AtomicWriteError>>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    let tmp: TempPath = temp_file_beside(path)?.into_temp_path();
    let made = write(&tmp)?;
    File::open(&tmp).and_then(|f| f.sync_all()).map_err(AtomicWriteError::at(path))?;
    tmp.persist(path).map_err(|e| AtomicWriteError { path: path.to_path_buf(), source: e.error })?;
    sync_dir_of(path)?;
    Ok(made)
}

fn dir_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Makes the rename itself durable: it lives in the directory.
fn sync_dir_of(path: &Path) -> Result<(), AtomicWriteError> {
    let dir = dir_of(path);
    File::open(dir).and_then(|d| d.sync_all()).map_err(AtomicWriteError::at(dir))
}

/// A new temporary file in `path`'s directory (the rename must not cross
/// file systems), named after `path` so a stray one says whose it was.
fn temp_file_beside(path: &Path) -> Result<NamedTempFile, AtomicWriteError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let prefix = format!(".{name}{TEMP_MARK}");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    builder.tempfile_in(dir_of(path)).map_err(AtomicWriteError::at(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("report.json");
        std::fs::write(&path, b"old").expect("seed file");
        write_atomically(&path, b"new contents").expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"new contents");
        let names: Vec<_> = std::fs::read_dir(dir.path()).expect("list").map(|e| e.expect("entry").file_name()).collect();
        assert_eq!(names, [std::ffi::OsString::from("report.json")]);
    }

    #[test]
    fn a_failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("out.txt");
        std::fs::write(&path, b"old").expect("seed file");
        let result: Result<(), _> = write_atomically_with(&path, |file| {
            file.write_all(b"half").map_err(AtomicWriteError::at(&path))?;
            Err(AtomicWriteError { path: path.clone(), source: io::Error::other("the writer gave up") })
        });
        assert!(result.is_err());
        assert_eq!(std::fs::read(&path).expect("read"), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).expect("list").count(), 1);
    }

    #[test]
    fn writes_through_a_path_for_writers_that_open_by_name() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("run.rrd");
        write_atomically_at(&path, |tmp| std::fs::write(tmp, b"rrd").map_err(AtomicWriteError::at(tmp))).expect("write");
        assert_eq!(std::fs::read(&path).expect("read"), b"rrd");
    }

    #[cfg(unix)]
    #[test]
    fn the_file_gets_the_mode_a_created_file_would() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().expect("temp dir");
        let plain = dir.path().join("plain");
        File::create(&plain).expect("create");
        let path = dir.path().join("atomic");
        write_atomically(&path, b"x").expect("write");
        let mode = |p: &Path| std::fs::metadata(p).expect("metadata").permissions().mode() & 0o777;
        assert_eq!(mode(&path), mode(&plain));
    }
}
