//! Training time of each baseline on one fold, for the benchmark JSON.

use std::time::Instant;

use serde::Serialize;

use super::fitter::{BaselineConfig, BaselineFitter, BaselineKind};
use super::BaselineError;
use crate::train::data::LabelledSequence;
use crate::setting::Setting;

/// One baseline's training on one fold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainTime {
    pub model: String,
    pub setting: String,
    pub train_sequences: usize,
    /// Every candidate the model cross-validates over, trained once each.
    pub candidates: Vec<CandidateTime>,
    /// Their sum: what one fold of the `reference` protocol costs.
    pub total_train_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateTime {
    pub candidate: String,
    pub train_s: f64,
}

/// Trains every baseline's every candidate once on `train` and times it.
pub fn training_times(setting: Setting, train: &[LabelledSequence], kinds: &[BaselineKind], config: &BaselineConfig) -> Result<Vec<TrainTime>, BaselineError> {
    kinds
        .iter()
        .map(|&kind| {
            let fitter = BaselineFitter::new(kind, config.clone());
            let candidates = fitter
                .candidates()
                .iter()
                .map(|c| {
                    let start = Instant::now();
                    fitter.train(setting, train, c, 1)?;
                    Ok(CandidateTime { candidate: c.label(), train_s: start.elapsed().as_secs_f64() })
                })
                .collect::<Result<Vec<_>, BaselineError>>()?;
            Ok(TrainTime {
                model: kind.name().to_string(),
                setting: setting.name().to_string(),
                train_sequences: train.len(),
                total_train_s: candidates.iter().map(|c| c.train_s).sum(),
                candidates,
            })
        })
        .collect()
}
