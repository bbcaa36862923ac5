//! Importers: real data in, episodes and feature sequences out.

use std::path::{Path, PathBuf};

mod mat_access;
mod mat_guard;
pub mod features_mat;
pub mod fold_pickle;
pub mod params_mat;
pub mod pickle;

pub use mat_access::catching_parser_panic;

/// A file that could not be imported, and why. Imports collect these and go
/// on with the rest.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {what}", path.display())]
pub struct ImportError {
    pub path: PathBuf,
    pub what: String,
}

impl ImportError {
    pub fn new(path: &Path, what: impl Into<String>) -> Self {
        ImportError { path: path.to_path_buf(), what: what.into() }
    }
}
