//! Finding the project's Python environment (the venv that `make setup`
//! fills from `requirements.txt`), without starting Python.
//!
//! Order: `B4C_PYTHON_ENV` (strict: if set, it must be the environment),
//! else `VIRTUAL_ENV` (only if it has libsumo, so an unrelated activated venv
//! does not shadow the project's), else `.venv` beside the project: walking
//! up from the current directory and from the executable's directory, the
//! first directory holding a `.venv` next to a `Cargo.toml` or
//! `requirements.txt`.
//!
//! Discovery is a pure function of [`Lookup`], which the caller (the CLI)
//! fills from its process, so it can be tested without touching the
//! process environment or the embedded interpreter.

use std::ffi::OsString;
use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

/// Which rule found the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvSource {
    /// `B4C_PYTHON_ENV`.
    B4cPythonEnv,
    /// `VIRTUAL_ENV` (an activated venv).
    VirtualEnv,
    /// `.venv` in a project directory found by walking up.
    ProjectVenv,
}

/// A Python environment that has libsumo installed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PythonEnv {
    /// The venv's root (holds `pyvenv.cfg`, `bin/`, `lib/`).
    pub root: PathBuf,
    /// `<root>/lib/pythonX.Y/site-packages`, which the bridge puts first on
    /// `sys.path`.
    pub site_packages: PathBuf,
    /// `(major, minor)` of the interpreter the venv was made with, from
    /// `pyvenv.cfg` (or the `pythonX.Y` directory name); the embedded
    /// interpreter must match it, since the venv holds compiled extensions.
    pub python_version: Option<(u32, u32)>,
    /// `include-system-site-packages` from `pyvenv.cfg`.
    pub include_system_site_packages: bool,
    pub source: EnvSource,
}

impl PythonEnv {
    /// The venv's own interpreter, for running Python tools (randomTrips.py)
    /// as subprocesses.
    pub fn python_executable(&self) -> PathBuf {
        if cfg!(windows) {
            self.root.join("Scripts").join("python.exe")
        } else {
            self.root.join("bin").join("python")
        }
    }
}

/// What discovery looks at, as the caller read it from its process (the
/// library reads no environment variables): see [`Lookup::new`].
#[derive(Debug, Clone, Default)]
pub struct Lookup {
    /// Value of `B4C_PYTHON_ENV` (empty counts as unset).
    pub b4c_python_env: Option<PathBuf>,
    /// Value of `VIRTUAL_ENV` (empty counts as unset).
    pub virtual_env: Option<PathBuf>,
    /// Directories to walk up from, in order (the current directory, then
    /// the executable's directory).
    pub start_dirs: Vec<PathBuf>,
}

impl Lookup {
    /// The lookup from the values of `B4C_PYTHON_ENV` and `VIRTUAL_ENV` (an
    /// empty value counts as unset) and the directories to walk up from
    /// (see [`Lookup::process_dirs`]).
    pub fn new(b4c_python_env: Option<OsString>, virtual_env: Option<OsString>, start_dirs: Vec<PathBuf>) -> Lookup {
        let path = |v: Option<OsString>| v.filter(|v| !v.is_empty()).map(PathBuf::from);
        Lookup { b4c_python_env: path(b4c_python_env), virtual_env: path(virtual_env), start_dirs }
    }

    /// The process's current directory, then its executable's directory:
    /// the latter covers running target/debug/b4c from anywhere, as it
    /// sits inside the project.
    pub fn process_dirs() -> Vec<PathBuf> {
        let mut start_dirs = Vec::new();
        if let Ok(cwd) = std::env::current_dir() {
            start_dirs.push(cwd);
        }
        if let Some(dir) = std::env::current_exe()
            .ok()
            .and_then(|exe| exe.canonicalize().ok())
            .and_then(|exe| exe.parent().map(Path::to_path_buf))
        {
            start_dirs.push(dir);
        }
        start_dirs
    }
}

/// Why no environment was found. Displays as one line that says what to run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct EnvError {
    /// Each place looked at, with why it did not qualify.
    pub looked: Vec<String>,
}

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "no Python environment with libsumo found (looked in {}): run `make setup`",
            if self.looked.is_empty() {
                "no place".to_string()
            } else {
                self.looked.join("; ")
            }
        )
    }
}

/// Find the environment from what the caller looked up (pure apart from
/// reading the file system).
pub fn find(lookup: &Lookup) -> Result<PythonEnv, EnvError> {
    let mut looked = Vec::new();

    // An explicit B4C_PYTHON_ENV is an instruction: falling back to another
    // environment would hide a typo.
    if let Some(dir) = &lookup.b4c_python_env {
        return inspect(dir, EnvSource::B4cPythonEnv).map_err(|why| EnvError {
            looked: vec![format!("B4C_PYTHON_ENV={} ({why})", dir.display())],
        });
    }

    if let Some(dir) = &lookup.virtual_env {
        match inspect(dir, EnvSource::VirtualEnv) {
            Ok(env) => return Ok(env),
            Err(why) => looked.push(format!("VIRTUAL_ENV={} ({why})", dir.display())),
        }
    }

    for start in &lookup.start_dirs {
        for dir in start.ancestors() {
            if !is_project_dir(dir) {
                continue;
            }
            let venv = dir.join(".venv");
            let note = |why: &str| format!("{} ({why})", venv.display());
            if !venv.exists() {
                // A project directory without a venv: the likely place for
                // one, so worth naming, but keep walking (sim/ has its own
                // Cargo.toml below the workspace root).
                let entry = note("missing");
                if !looked.contains(&entry) {
                    looked.push(entry);
                }
                continue;
            }
            match inspect(&venv, EnvSource::ProjectVenv) {
                Ok(env) => return Ok(env),
                Err(why) => {
                    let entry = note(&why);
                    if !looked.contains(&entry) {
                        looked.push(entry);
                    }
                }
            }
        }
    }
    if lookup.start_dirs.is_empty() {
        looked.push("no current or executable directory to search from".into());
    } else if looked.is_empty() {
        // Run from outside the checkout with the binary installed elsewhere:
        // say where the search went, and how to point at the venv.
        let dirs: Vec<String> = lookup.start_dirs.iter().map(|d| d.display().to_string()).collect();
        looked.push(format!(
            "no b4c checkout (a directory with Cargo.toml or requirements.txt) at or above {}; set B4C_PYTHON_ENV to the checkout's .venv",
            dirs.join(" or ")
        ));
    }
    Err(EnvError { looked })
}

/// A directory that can hold the project's `.venv`.
fn is_project_dir(dir: &Path) -> bool {
    dir.join("Cargo.toml").is_file() || dir.join("requirements.txt").is_file()
}

/// Check that `root` is a venv with libsumo; the error says why not.
fn inspect(root: &Path, source: EnvSource) -> Result<PythonEnv, String> {
    if !root.is_dir() {
        return Err("no such directory".into());
    }
    let cfg = read_pyvenv_cfg(root);
    let site_packages = find_site_packages(root, cfg.version)
        .ok_or_else(|| "no lib/python3.*/site-packages".to_string())?;
    if !site_packages.join("libsumo").join("__init__.py").is_file() {
        return Err("no libsumo installed".into());
    }
    let python_version = cfg
        .version
        .or_else(|| version_from_dir_name(&site_packages));
    Ok(PythonEnv {
        root: root.to_path_buf(),
        site_packages,
        python_version,
        include_system_site_packages: cfg.include_system_site_packages,
        source,
    })
}

struct PyvenvCfg {
    version: Option<(u32, u32)>,
    include_system_site_packages: bool,
}

/// `pyvenv.cfg` is `key = value` lines; a missing or odd file just means we
/// know less (a conda env or a bare prefix has none).
fn read_pyvenv_cfg(root: &Path) -> PyvenvCfg {
    let mut cfg = PyvenvCfg {
        version: None,
        include_system_site_packages: false,
    };
    let Ok(text) = fs::read_to_string(root.join("pyvenv.cfg")) else {
        return cfg;
    };
    for line in text.lines() {
        let Some((key, value)) = line.split_once('=') else {
            continue;
        };
        let (key, value) = (key.trim(), value.trim());
        match key {
            // `version` on CPython's venv, `version_info` on virtualenv's.
            "version" | "version_info" => cfg.version = parse_major_minor(value),
            "include-system-site-packages" => {
                cfg.include_system_site_packages = value.eq_ignore_ascii_case("true")
            }
            _ => {}
        }
    }
    cfg
}

fn parse_major_minor(text: &str) -> Option<(u32, u32)> {
    let mut parts = text.split('.');
    let major = parts.next()?.trim().parse().ok()?;
    let minor = parts.next()?.trim().parse().ok()?;
    Some((major, minor))
}

/// `lib/pythonX.Y/site-packages`; if several exist (a venv upgraded in
/// place), the one matching `pyvenv.cfg` wins.
fn find_site_packages(root: &Path, version: Option<(u32, u32)>) -> Option<PathBuf> {
    if let Some((major, minor)) = version {
        let exact = root
            .join("lib")
            .join(format!("python{major}.{minor}"))
            .join("site-packages");
        if exact.is_dir() {
            return Some(exact);
        }
    }
    let windows = root.join("Lib").join("site-packages");
    if windows.is_dir() {
        return Some(windows);
    }
    let mut found: Vec<PathBuf> = fs::read_dir(root.join("lib"))
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .map(|e| e.path().join("site-packages"))
        .filter(|p| p.is_dir())
        .collect();
    found.sort();
    found.pop()
}

fn version_from_dir_name(site_packages: &Path) -> Option<(u32, u32)> {
    let name = site_packages.parent()?.file_name()?.to_str()?;
    parse_major_minor(name.strip_prefix("python")?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake venv: just the files discovery looks at.
    fn fake_venv(root: &Path, with_libsumo: bool) {
        let sp = root.join("lib/python3.11/site-packages");
        fs::create_dir_all(&sp).unwrap();
        fs::write(
            root.join("pyvenv.cfg"),
            "home = /usr/bin\ninclude-system-site-packages = false\nversion = 3.11.7\n",
        )
        .unwrap();
        if with_libsumo {
            fs::create_dir_all(sp.join("libsumo")).unwrap();
            fs::write(sp.join("libsumo/__init__.py"), "").unwrap();
        }
    }

    #[test]
    fn missing_b4c_python_env_is_one_line_that_says_what_to_run() {
        let lookup = Lookup {
            b4c_python_env: Some("/nonexistent/b4c-env".into()),
            // Would succeed, but B4C_PYTHON_ENV is strict.
            virtual_env: None,
            start_dirs: vec![std::env::current_dir().unwrap()],
        };
        let err = find(&lookup).unwrap_err();
        let msg = err.to_string();
        assert!(!msg.contains('\n'), "{msg}");
        assert!(msg.contains("/nonexistent/b4c-env"), "{msg}");
        assert!(msg.contains("run `make setup`"), "{msg}");
        assert!(
            msg.starts_with("no Python environment with libsumo found"),
            "{msg}"
        );
    }

    #[test]
    fn walks_up_to_the_project_venv_and_skips_a_venv_without_libsumo() {
        let tmp = tempfile::tempdir().unwrap();
        let project = tmp.path().join("proj");
        let deep = project.join("sim/src");
        fs::create_dir_all(&deep).unwrap();
        fs::write(project.join("Cargo.toml"), "").unwrap();
        fs::write(project.join("sim/Cargo.toml"), "").unwrap();
        fake_venv(&project.join(".venv"), true);
        let other = tmp.path().join("other-venv");
        fake_venv(&other, false);

        let env = find(&Lookup {
            b4c_python_env: None,
            virtual_env: Some(other.clone()),
            start_dirs: vec![deep],
        })
        .unwrap();
        assert_eq!(env.source, EnvSource::ProjectVenv);
        assert_eq!(env.root, project.join(".venv"));
        assert_eq!(env.python_version, Some((3, 11)));
        assert!(!env.include_system_site_packages);
        assert!(env.site_packages.ends_with("lib/python3.11/site-packages"));

        // An explicit B4C_PYTHON_ENV wins over both.
        let chosen = tmp.path().join("chosen");
        fake_venv(&chosen, true);
        let env = find(&Lookup {
            b4c_python_env: Some(chosen.clone()),
            virtual_env: Some(project.join(".venv")),
            start_dirs: vec![],
        })
        .unwrap();
        assert_eq!((env.source, env.root), (EnvSource::B4cPythonEnv, chosen));
    }

    #[test]
    fn nothing_found_lists_where_it_looked() {
        let tmp = tempfile::tempdir().unwrap();
        let project = tmp.path().join("proj");
        fs::create_dir_all(&project).unwrap();
        fs::write(project.join("requirements.txt"), "").unwrap();
        let err = find(&Lookup {
            b4c_python_env: None,
            virtual_env: Some(tmp.path().join("gone")),
            start_dirs: vec![project.clone()],
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("VIRTUAL_ENV="), "{msg}");
        assert!(
            msg.contains(&format!("{}/.venv (missing)", project.display())),
            "{msg}"
        );
        assert!(!msg.contains('\n'));
    }

    #[test]
    fn outside_any_checkout_the_error_says_where_it_searched_and_what_to_set() {
        let tmp = tempfile::tempdir().unwrap();
        let err = find(&Lookup { b4c_python_env: None, virtual_env: None, start_dirs: vec![tmp.path().to_path_buf()] }).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(&format!("no b4c checkout (a directory with Cargo.toml or requirements.txt) at or above {}", tmp.path().display())), "{msg}");
        assert!(msg.contains("B4C_PYTHON_ENV") && msg.contains("make setup"), "{msg}");
    }
}
