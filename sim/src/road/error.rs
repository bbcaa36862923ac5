//! Errors of reading, generating or routing on a road network; each
//! displays as one line. Its own type so the road room needs nothing of
//! the run's ([`crate::error::RoadError`] wraps it).

#[derive(Debug, thiserror::Error)]
pub enum RoadError {
    /// The network could not be made or read.
    #[error("network: {0}")]
    Network(String),
    /// A route (the ego's, or a flow's) is not drivable on the network.
    #[error("ego route: {0}")]
    Route(String),
    #[error("{what}: {message}")]
    Io { what: String, message: String },
}

impl RoadError {
    pub(crate) fn io(what: impl Into<String>, e: std::io::Error) -> RoadError {
        RoadError::Io { what: what.into(), message: e.to_string() }
    }
}
