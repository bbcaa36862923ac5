//! Where things live when no path is given: the real Brain4Cars data, the
//! shipped anticipator, the work dir. The CLI's one reader of the
//! environment variables that say so (`B4C_DATA`, `B4C_MODEL`,
//! `B4C_WORK_DIR`); the libraries are handed the paths.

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

/// The anticipator to use when no `--model` is given: `$B4C_MODEL`, else
/// the shipped one.
pub fn default_model_path() -> PathBuf {
    match std::env::var_os("B4C_MODEL") {
        Some(p) => PathBuf::from(p),
        None => anticipator::model::shipped_model_path(),
    }
}

/// The work dir (SUMO networks, caches) of `b4c run` and `b4c generate`:
/// `arg`, else `$B4C_WORK_DIR`, else `$XDG_CACHE_HOME/b4c`, else
/// `~/.cache/b4c`, else `b4c` in the temporary directory. Empty variables
/// count as unset.
pub fn work_dir(arg: Option<PathBuf>) -> PathBuf {
    let var = |n: &str| std::env::var_os(n).filter(|v| !v.is_empty()).map(PathBuf::from);
    arg.or_else(|| var("B4C_WORK_DIR"))
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("b4c")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("b4c")))
        .unwrap_or_else(|| std::env::temp_dir().join("b4c"))
}
