//! Output places made before the work that fills them: a command that
//! would train for minutes, fit a profile or score a data set finds out
//! first that it cannot write its result, and says where and why.

use std::io::ErrorKind;
use std::path::Path;

use anyhow::{bail, Result};

/// Creates `dir` (and its parents) or says why it cannot: a file in the
/// way is named as such, not as the OS's "File exists".
pub fn create(dir: &Path) -> Result<()> {
    if let Some(blocker) = dir.ancestors().find(|a| a.exists() && !a.is_dir()) {
        bail!("cannot create {}: {} is a file, not a directory", dir.display(), blocker.display());
    }
    match std::fs::create_dir_all(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == ErrorKind::AlreadyExists && dir.is_dir() => Ok(()),
        Err(e) => bail!("cannot create {}: {e}", dir.display()),
    }
}

/// Makes the directory `file` will be written into.
pub fn create_parent(file: &Path) -> Result<()> {
    match file.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => create(dir),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_in_the_way_is_named() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let file = tmp.path().join("f");
        std::fs::write(&file, "x").expect("write");
        let e = create(&file.join("a/b")).expect_err("refused").to_string();
        assert!(e.contains(&format!("{} is a file, not a directory", file.display())), "{e}");
        let e = create_parent(&file.join("m.safetensors")).expect_err("refused").to_string();
        assert!(e.contains("is a file"), "{e}");
        create(&tmp.path().join("new/dir")).expect("made");
        create(&tmp.path().join("new/dir")).expect("made again");
        assert!(tmp.path().join("new/dir").is_dir());
    }
}
