//! Errors of a simulated run; each displays as one line.

use crate::road::error::RoadError;
use crate::scenario::ScenarioError;
use crate::sumo::SumoError;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Sumo(#[from] SumoError),
    #[error(transparent)]
    Road(#[from] RoadError),
    /// SUMO removed the ego (or never let it in).
    #[error("SUMO removed the ego at {time_s:.2} s: {reason}")]
    EgoRemoved { time_s: f64, reason: String },
    /// The driver profile could not be found, read or overridden.
    #[error("driver profile: {0}")]
    Profile(String),
    /// A stress knob could not be applied.
    #[error("knob: {0}")]
    Knob(#[from] crate::scenario::knobs::KnobError),
    #[error("recording: {0}")]
    Record(String),
    /// The body's physics thread died (a bug: it panicked).
    #[error(transparent)]
    Physics(#[from] crate::ego::stepper::StepperStopped),
    #[error("{what}: {message}")]
    Io { what: String, message: String },
}

/// A whole-file write that failed: `Io`, naming the file, as every other
/// write error of the run reads.
impl From<anticipator::atomic_file::AtomicWriteError> for SimError {
    fn from(e: anticipator::atomic_file::AtomicWriteError) -> SimError {
        SimError::io(format!("cannot write {}", e.path.display()), e.source)
    }
}

impl SimError {
    pub(crate) fn io(what: impl Into<String>, e: std::io::Error) -> SimError {
        SimError::Io { what: what.into(), message: e.to_string() }
    }
}
