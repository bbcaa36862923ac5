//! The TCN as a [`Fitter`] of the paper's harness: every checkpoint is a
//! candidate, picked (under the validation protocol) on held-out events.

use super::train::{train_tcn, TcnConfig, TcnTrainError};
use crate::paper::{CandidateSink, Fitter, PaperError};
use crate::setting::Setting;
use crate::train::data::LabelledSequence;

pub struct TcnFitter {
    /// The row's name (`tcn`, `tcn+` for the ensemble).
    pub name: String,
    pub cfg: TcnConfig,
}

impl Fitter for TcnFitter {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn fit(&self, setting: Setting, train_set: &[LabelledSequence], _fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        let cfg = TcnConfig { setting, ..self.cfg.clone() };
        let mut hook = |c: super::train::TcnCheckpoint| {
            sink(&format!("epoch {}", c.epoch), c.model).map_err(|e| TcnTrainError::Callback(e.to_string()))
        };
        train_tcn(&cfg, &self.name, train_set, &mut hook).map_err(|e| PaperError::Fit(e.to_string()))?;
        Ok(())
    }
}
