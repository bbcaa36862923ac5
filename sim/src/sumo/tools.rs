//! SUMO's programs and scripts, as shipped by the eclipse-sumo wheel in the
//! project's environment (`<site-packages>/sumo` is its `SUMO_HOME`). Found
//! on the file system, so scenario generation needs no embedded Python.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::error::SumoError;
use crate::sumo::python_env::PythonEnv;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SumoTools {
    home: PathBuf,
    python: PathBuf,
}

impl SumoTools {
    /// Locate eclipse-sumo in `env`; fails if the `sumo` binary is missing.
    pub fn locate(env: &PythonEnv) -> Result<SumoTools, SumoError> {
        let tools = SumoTools {
            home: env.site_packages.join("sumo"),
            python: env.python_executable(),
        };
        let sumo = tools.sumo();
        if !sumo.is_file() {
            return Err(SumoError::ToolMissing { path: sumo });
        }
        Ok(tools)
    }

    /// `SUMO_HOME`: holds `bin/`, `tools/` and `data/` (XML schemas).
    pub fn home(&self) -> &Path {
        &self.home
    }

    /// A program in `SUMO_HOME/bin` (`sumo`, `netgenerate`, ...).
    pub fn bin(&self, name: &str) -> PathBuf {
        let file = if cfg!(windows) {
            format!("{name}.exe")
        } else {
            name.to_string()
        };
        self.home.join("bin").join(file)
    }

    pub fn sumo(&self) -> PathBuf {
        self.bin("sumo")
    }

    pub fn netgenerate(&self) -> PathBuf {
        self.bin("netgenerate")
    }

    pub fn netconvert(&self) -> PathBuf {
        self.bin("netconvert")
    }

    pub fn duarouter(&self) -> PathBuf {
        self.bin("duarouter")
    }

    /// A script under `SUMO_HOME/tools`, e.g. `randomTrips.py`.
    pub fn script(&self, relative: &str) -> PathBuf {
        self.home.join("tools").join(relative)
    }

    pub fn random_trips(&self) -> PathBuf {
        self.script("randomTrips.py")
    }

    /// The environment's Python, which has sumolib for the tools' scripts.
    pub fn python(&self) -> &Path {
        &self.python
    }

    /// A command for a SUMO program with `SUMO_HOME` set, so it finds its
    /// XML schemas (without it SUMO warns and skips validation).
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
        let mut cmd = Command::new(program);
        cmd.env("SUMO_HOME", &self.home);
        cmd
    }

}
