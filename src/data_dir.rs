//! Where the real Brain4Cars data lives when no path is given.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

/// `$B4C_DATA`, else the first `shared/data/brain4cars` found beside the
/// working directory or one of its ancestors (the project's checkout sits
/// next to `shared/`).
pub fn brain4cars_root() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("B4C_DATA") {
        let dir = PathBuf::from(dir);
        if !dir.is_dir() {
            bail!("B4C_DATA is {}, which is not a directory", dir.display());
        }
        return Ok(dir);
    }
    let cwd = std::env::current_dir()?;
    for ancestor in cwd.ancestors() {
        let candidate = ancestor.join("shared/data/brain4cars");
        if candidate.is_dir() {
            return Ok(candidate);
        }
    }
    bail!(
        "the Brain4Cars data was not found: pass its path, or set B4C_DATA to the folder \
         holding params/, features/ and folds/"
    )
}

/// `given`, or `sub` below the default data root.
pub fn or_default(given: Option<PathBuf>, sub: &str) -> Result<PathBuf> {
    match given {
        Some(p) => Ok(p),
        None => Ok(brain4cars_root()?.join(sub)),
    }
}

pub fn require_dir(p: &Path, what: &str) -> Result<()> {
    if !p.is_dir() {
        bail!("{what} {} is not a directory", p.display());
    }
    Ok(())
}
