//! The one rule for what a test needs from outside the repository: the
//! Brain4Cars data, the project's SUMO `.venv` (`make setup`) and its Ray
//! `.venv-ray` (`make setup-ray`). Present: the test uses it. Absent: the
//! test fails when `B4C_REQUIRE_<NEED>=1` (CI sets all three, so nothing
//! skips there), and otherwise prints one line saying what it skipped and
//! why, and returns.
//!
//! Every test crate includes this file (the workspace's end-to-end tests
//! through `tests/common`, the crates' with `#[path]`), so the rule has one
//! definition.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};

/// Something a test needs that the repository does not hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// The Brain4Cars data (`params/`, `folds/`, `features/`).
    Data,
    /// The `.venv` from `requirements.txt`: libsumo, SUMO's programs, and
    /// the Python readers some tests check files with.
    Sumo,
    /// The `.venv-ray` from `requirements-ray.txt`.
    Ray,
}

impl Need {
    /// The variable that turns a skip into a failure.
    pub fn require_var(self) -> &'static str {
        match self {
            Need::Data => "B4C_REQUIRE_DATA",
            Need::Sumo => "B4C_REQUIRE_SUMO",
            Need::Ray => "B4C_REQUIRE_RAY",
        }
    }

    /// How to provide it.
    fn remedy(self) -> &'static str {
        match self {
            Need::Data => "set B4C_DATA to the folder holding params/, folds/ and features/",
            Need::Sumo => "run `make setup`",
            Need::Ray => "run `make setup-ray`",
        }
    }

    pub fn required(self) -> bool {
        std::env::var(self.require_var()).is_ok_and(|v| v == "1")
    }
}

/// The rule itself: `found`, or a failure when `need` is required, or a
/// skip notice and `None`.
pub fn or_skip<T>(need: Need, found: Result<T, String>) -> Option<T> {
    match found {
        Ok(v) => Some(v),
        Err(why) => {
            let test = std::thread::current().name().unwrap_or("a test").to_string();
            if need.required() {
                panic!("{}=1 but {why}; {}", need.require_var(), need.remedy());
            }
            // Straight to stderr: `eprintln!` is captured by the test
            // harness and shown only for failures, so the skip would be
            // silent.
            let _ = writeln!(std::io::stderr(), "skipped {test}: {why} ({})", need.remedy());
            None
        }
    }
}

/// The workspace root (the directory holding Cargo.lock), whichever crate's
/// test includes this file.
pub fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.ancestors().find(|d| d.join("Cargo.lock").is_file()).unwrap_or(manifest).to_path_buf()
}

/// The Brain4Cars data: `$B4C_DATA`, else `shared/data/brain4cars` beside
/// the workspace.
pub fn real_data() -> Option<PathBuf> {
    let dir = std::env::var_os("B4C_DATA")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data/brain4cars"));
    let missing: Vec<&str> = ["params", "folds", "features"].into_iter().filter(|sub| !dir.join(sub).is_dir()).collect();
    let found = if missing.is_empty() {
        Ok(dir)
    } else {
        Err(format!("the Brain4Cars data at {} has no {}", dir.display(), missing.join(", ")))
    };
    or_skip(Need::Data, found)
}

/// The project's `.venv` with libsumo in it, as its root: what `b4c run`
/// and the SUMO bridge find from the workspace, or `B4C_PYTHON_ENV`, which
/// they take first.
pub fn sumo() -> Option<PathBuf> {
    let venv = std::env::var_os("B4C_PYTHON_ENV").filter(|v| !v.is_empty()).map(PathBuf::from).unwrap_or_else(|| workspace_root().join(".venv"));
    let found = if site_packages(&venv).is_some_and(|s| s.join("libsumo").is_dir()) {
        Ok(venv)
    } else {
        Err(format!("{} has no libsumo", venv.display()))
    };
    or_skip(Need::Sumo, found)
}

/// The venv's Python when `.venv` has `package` at a version starting with
/// `version_prefix` (the readers some tests validate files with come from
/// requirements.txt, so they count as part of the SUMO environment).
pub fn sumo_python_with(package: &str, version_prefix: &str) -> Option<PathBuf> {
    let python = sumo()?.join("bin/python");
    let script = format!("import importlib.metadata as m; print(m.version({package:?}))");
    let version = std::process::Command::new(&python)
        .args(["-c", &script])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let found = match version {
        Some(v) if v.starts_with(version_prefix) => Ok(python),
        other => Err(format!("{package} {version_prefix}x is not in .venv (found {other:?})")),
    };
    or_skip(Need::Sumo, found)
}

/// The project's `.venv-ray` with Ray's command in it, as its root.
pub fn ray() -> Option<PathBuf> {
    let venv = workspace_root().join(".venv-ray");
    let found = if venv.join("bin/ray").is_file() { Ok(venv) } else { Err(format!("{} has no Ray", venv.display())) };
    or_skip(Need::Ray, found)
}

/// `<venv>/lib/pythonX.Y/site-packages`, if there is one.
fn site_packages(venv: &Path) -> Option<PathBuf> {
    std::fs::read_dir(venv.join("lib"))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path().join("site-packages")))
        .find(|p| p.is_dir())
}
