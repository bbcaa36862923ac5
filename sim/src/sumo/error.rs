//! Errors of the SUMO bridge. Every variant displays as one line, so the CLI
//! can print it as is; SUMO's own messages are kept (newlines folded).

use std::path::PathBuf;

use pyo3::prelude::*;

use crate::sumo::python_env::EnvError;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SumoError {
    /// No environment: the message says to run `make setup`.
    #[error(transparent)]
    Env(#[from] EnvError),

    /// The venv holds extensions compiled for another CPython than the one
    /// this binary embeds (pyo3 links one libpython at build time).
    #[error(
        "the Python environment {} was made with Python {venv} but b4c embeds Python {embedded}: \
         recreate it with that Python (`rm -rf .venv && make setup`) or rebuild b4c against the venv's Python (PYO3_PYTHON)",
        root.display()
    )]
    PythonMismatch {
        root: PathBuf,
        venv: String,
        embedded: String,
    },

    /// A second environment after one was already loaded: the embedded
    /// interpreter's `sys.path` and imported libsumo are per process.
    #[error(
        "libsumo was already loaded from {} in this process; cannot switch to {}",
        loaded.display(),
        requested.display()
    )]
    EnvConflict { loaded: PathBuf, requested: PathBuf },

    #[error("cannot import libsumo from {}: {message}: run `make setup`", site_packages.display())]
    Import {
        site_packages: PathBuf,
        message: String,
    },

    #[error("libsumo {found} found in {}, but b4c needs {expected}: run `make setup`", site_packages.display())]
    VersionMismatch {
        site_packages: PathBuf,
        found: String,
        expected: String,
    },

    /// The eclipse-sumo package (binaries, tools) is not where expected.
    #[error("SUMO tool {} not found (is eclipse-sumo installed in the environment?): run `make setup`", path.display())]
    ToolMissing { path: PathBuf },

    #[error(
        "a SUMO instance is already running in this process (libsumo allows one per process \
         and is not thread-safe): close it first, or run parallel simulations as separate processes"
    )]
    AlreadyRunning,

    /// SUMO, run as a subprocess on the same arguments before the in-process
    /// start, refused them or crashed (see `preflight`).
    #[error("SUMO cannot start with these arguments ({status}): {message}")]
    Rejected { status: String, message: String },

    /// `libsumo.TraCIException`: a command failed (unknown vehicle, bad
    /// lane...); the simulation goes on.
    #[error("SUMO: {message}")]
    TraCI { message: String },

    /// `libsumo.FatalTraCIError`: the simulation is unusable (e.g. no
    /// network loaded); close it.
    #[error("SUMO (fatal): {message}")]
    Fatal { message: String },

    /// Any other Python exception raised inside the bridge.
    #[error("Python {kind}: {message}")]
    Python { kind: String, message: String },

    #[error("{what}: {message}")]
    Io { what: String, message: String },
}

impl SumoError {
    /// Classify a Python exception. `classes` are libsumo's
    /// `(FatalTraCIError, TraCIException)` when libsumo is loaded.
    pub(crate) fn from_py(
        py: Python<'_>,
        err: &PyErr,
        classes: Option<(&Bound<'_, PyAny>, &Bound<'_, PyAny>)>,
    ) -> SumoError {
        let message = one_line(&exception_message(py, err));
        if let Some((fatal, traci)) = classes {
            // Fatal first: check both, since a future libsumo could make one
            // a subclass of the other.
            if err.is_instance(py, fatal) {
                return SumoError::Fatal { message };
            }
            if err.is_instance(py, traci) {
                return SumoError::TraCI { message };
            }
        }
        let kind = err
            .get_type(py)
            .name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|_| "exception".into());
        SumoError::Python { kind, message }
    }
}

/// `str(exc)`, which for libsumo's exceptions is SUMO's message.
fn exception_message(py: Python<'_>, err: &PyErr) -> String {
    match err.value(py).str() {
        Ok(s) => s.to_string_lossy().into_owned(),
        Err(_) => "(unprintable exception)".into(),
    }
}

/// SUMO's messages span lines ("Error: ...\n The route can not be build.");
/// errors here are one line.
pub(crate) fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_folds_sumo_messages() {
        assert_eq!(
            one_line("The edge 'nope' within the route 'r' is not known.\n The route can not be build.\n"),
            "The edge 'nope' within the route 'r' is not known. The route can not be build."
        );
    }
}
