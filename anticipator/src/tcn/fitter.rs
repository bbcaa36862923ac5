//! The TCN as a [`Fitter`] of the paper's harness: every checkpoint is a
//! candidate, picked (under the validation protocol) on held-out events.

use super::train::{train_tcn, TcnConfig, TcnTrainError};
use crate::paper::{CandidateSink, Fitter, PaperError};
use crate::setting::Setting;
use crate::train::data::LabelledSequence;

pub struct TcnFitter {
    /// The row's name (`tcn`, `tcn+` for the ensemble).
    pub name: String,
    /// One training run per configuration (a hyper-parameter grid); every
    /// checkpoint of every run is a candidate, so the grid point is picked
    /// on the validation events like the epoch, never on the test fold.
    pub grid: Vec<TcnConfig>,
}

/// A candidate's label: the grid point and the epoch.
fn label(cfg: &TcnConfig, epoch: usize) -> String {
    format!("hidden {} lr {} epoch {epoch}", cfg.hidden, cfg.learning_rate)
}

impl Fitter for TcnFitter {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn fit(&self, setting: Setting, train_set: &[LabelledSequence], _fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        if self.grid.is_empty() {
            return Err(PaperError::Fit(format!("{}: an empty hyper-parameter grid", self.name)));
        }
        for point in &self.grid {
            let cfg = TcnConfig { setting, ..point.clone() };
            let mut hook = |c: super::train::TcnCheckpoint| {
                // Each grid point trains its full schedule: the sink's early
                // stop counts candidates across the grid, not one point's.
                sink(&label(&cfg, c.epoch), c.model).map(|_| ()).map_err(|e| TcnTrainError::Callback(e.to_string()))
            };
            train_tcn(&cfg, &self.name, train_set, &mut hook).map_err(|e| PaperError::Fit(e.to_string()))?;
        }
        Ok(())
    }
}
