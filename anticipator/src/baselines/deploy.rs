//! One baseline fitted to run as the anticipator (`--model NAME` of
//! `b4c eval`, `b4c stress`, `b4c suite run`): a model and a threshold, as
//! the shipped RNN has.
//!
//! It is picked as `b4c paper`'s `validation` protocol picks it on fold 1:
//! the training fold minus a validation split of whole events
//! ([`carve_validation`], seeded by the config's seed + 1, as the harness
//! seeds fold 1), every candidate trained on the rest, and the candidate
//! and threshold of the best macro F1 on the validation events (ties go to
//! the earlier candidate and the lower threshold). Deterministic for the
//! config's seed.

use super::fitter::{BaselineConfig, BaselineFitter, BaselineKind};
use super::BaselineError;
use crate::train::data::LabelledSequence;
use crate::scoring::{reference_threshold_grid, sweep_threshold};
use crate::setting::Setting;
use crate::sequence_model::SequenceModel;
use crate::train::data::carve_validation;

/// The fraction of the training fold held out to pick the candidate and
/// threshold (`b4c paper --validation-fraction`'s default).
pub const VALIDATION_FRACTION: f64 = 0.2;

/// A fitted baseline and the threshold it runs at.
pub struct Deployed {
    pub model: Box<dyn SequenceModel>,
    pub threshold: f32,
    /// The candidate picked (`3 states`, `rbf C=10`).
    pub candidate: String,
    /// Its macro F1 on the validation events at `threshold`.
    pub validation_f1: f64,
}

/// Fits `kind` on one training fold of `setting` and picks its candidate
/// and threshold on held-out events (see the module).
pub fn fit_deployed(kind: BaselineKind, config: &BaselineConfig, setting: Setting, train: &[LabelledSequence]) -> Result<Deployed, BaselineError> {
    let fold = 1;
    let (rest, validation) = carve_validation(train, setting, VALIDATION_FRACTION, config.seed.wrapping_add(fold as u64));
    let fitter = BaselineFitter::new(kind, config.clone());
    let grid = reference_threshold_grid();
    let mut best: Option<Deployed> = None;
    for candidate in fitter.candidates() {
        let model = fitter.train(setting, &rest, &candidate, fold)?;
        let probs = validation
            .iter()
            .enumerate()
            .map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).map_err(|err| BaselineError::Score(format!("validation event {i}: {err}"))))
            .collect::<Result<Vec<_>, BaselineError>>()?;
        let sweep = sweep_threshold(&probs, setting.classes(), &grid).map_err(|e| BaselineError::Score(e.to_string()))?;
        if best.as_ref().is_none_or(|b| sweep.best.f1_macro > b.validation_f1) {
            best = Some(Deployed { model, threshold: sweep.best.threshold, candidate: candidate.label(), validation_f1: sweep.best.f1_macro });
        }
    }
    best.ok_or_else(|| BaselineError::Config(format!("{} has no candidate to fit", kind.name())))
}
