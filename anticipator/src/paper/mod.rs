//! The paper's tables from any [`SequenceModel`]: train per fold, pick a
//! candidate (checkpoint) and threshold under a [`Protocol`], score the test
//! fold with [`crate::scoring`], and summarise over folds as mean ±
//! standard error ([`report`]), beside the paper's own figures
//! ([`figures`]). The folds come from [`folds`]: the published ones, or
//! drive-grouped folds of our features.
//!
//! Any model family joins the report by implementing [`Fitter`]: given a
//! fold's training sequences it hands each candidate it wants considered
//! (checkpoints, hyper-parameter settings, or just its one model) to a sink.
//! [`evaluate`] does the rest, identically for every family:
//! - [`Protocol::Reference`]: candidate and threshold picked by F1 on the
//!   test fold itself, as the paper did (optimistic);
//! - [`Protocol::Validation`]: the fitter trains on the training fold minus
//!   a validation split ([`carve_validation`], whole events held out);
//!   candidate and threshold are picked on the validation events, and the
//!   test fold is scored once with them. The honest figure.

pub mod figures;
pub mod folds;
pub mod report;
pub mod pretrain;
pub mod rnn_fitter;

use serde::{Deserialize, Serialize};

use crate::scoring::{reference_threshold_grid, score, sweep_threshold, Report, ScoreError, SweepPoint};
use crate::sequence_model::SequenceModel;
use crate::setting::Setting;
use crate::train::data::{carve_validation, Event, LabelledSequence};
use report::{FoldScore, PaperRow};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    Reference,
    Validation,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Reference => "reference",
            Protocol::Validation => "validation",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error("scoring: {0}")]
    Score(#[from] ScoreError),
    #[error("{0}")]
    Fit(String),
    /// A model could not score an event: the error, never a guessed row.
    #[error("{set} event {event}: {source}")]
    Model { set: &'static str, event: usize, source: crate::sequence_model::StepError },
    #[error("fold {fold}: no candidate model was produced")]
    NoCandidate { fold: usize },
    #[error("no folds")]
    NoFolds,
    /// A candidate that could not run online (see [`crate::causality`]).
    #[error(transparent)]
    NotCausal(#[from] crate::causality::NotCausal),
}

/// One fold of data: training sequences (augmented or not, padded or not)
/// and test events.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldData {
    /// 1-based, for reports.
    pub fold: usize,
    pub train: Vec<LabelledSequence>,
    pub test: Vec<Event>,
}

/// Receives candidates: a label and the model.
pub type CandidateSink<'a> = dyn FnMut(&str, &dyn SequenceModel) -> Result<(), PaperError> + 'a;

/// A model family that can be trained on a fold.
pub trait Fitter {
    /// The row's model name.
    fn name(&self) -> String;
    /// Trains on `train` and hands every candidate to `sink`, in order
    /// (ties in selection go to the earlier candidate).
    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError>;
}

fn probs_of(model: &dyn SequenceModel, events: &[Event], set: &'static str) -> Result<Vec<(Vec<Vec<f32>>, crate::episode::Maneuver)>, PaperError> {
    events
        .iter()
        .enumerate()
        .map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).map_err(|source| PaperError::Model { set, event: i, source }))
        .collect()
}

struct Best {
    candidate: String,
    selection_f1: f64,
    threshold: f32,
    test: Report,
    test_curve: Vec<SweepPoint>,
}

/// Trains and scores `fitter` on each fold under `protocol`; one row.
/// `validation_fraction` and `seed` define the validation split.
pub fn evaluate(
    fitter: &dyn Fitter,
    setting: Setting,
    table: &str,
    folds: &[FoldData],
    protocol: Protocol,
    validation_fraction: f64,
    seed: u64,
) -> Result<PaperRow, PaperError> {
    if folds.is_empty() {
        return Err(PaperError::NoFolds);
    }
    let grid = reference_threshold_grid();
    let classes = setting.classes();
    let mut per_fold = Vec::with_capacity(folds.len());
    for fold in folds {
        let (train, selection): (Vec<LabelledSequence>, Option<Vec<Event>>) = match protocol {
            Protocol::Reference => (fold.train.clone(), None),
            Protocol::Validation => {
                let (rest, val) = carve_validation(&fold.train, setting, validation_fraction, seed.wrapping_add(fold.fold as u64));
                (rest, Some(val))
            }
        };
        let mut best: Option<Best> = None;
        let mut sink = |label: &str, model: &dyn SequenceModel| -> Result<(), PaperError> {
            // The anticipator runs online: a candidate that reads ahead is
            // refused, not scored on windows it would not have.
            match fold.test.first() {
                Some(probe) => crate::causality::verify_causal(model, &probe.features)?,
                None => crate::causality::require_causal(model)?,
            }
            let test_probs = probs_of(model, &fold.test, "test")?;
            let test_sweep = sweep_threshold(&test_probs, classes, &grid)?;
            let (sel_f1, threshold, test) = match &selection {
                None => (test_sweep.best.f1_macro, test_sweep.best.threshold, test_sweep.best),
                Some(val) => {
                    let s = sweep_threshold(&probs_of(model, val, "validation")?, classes, &grid)?;
                    let test = score(&test_probs, classes, s.best.threshold)?;
                    (s.best.f1_macro, s.best.threshold, test)
                }
            };
            if best.as_ref().is_none_or(|b| sel_f1 > b.selection_f1) {
                let test_curve = test_sweep.curve;
                best = Some(Best { candidate: label.to_string(), selection_f1: sel_f1, threshold, test, test_curve });
            }
            Ok(())
        };
        fitter.fit(setting, &train, fold.fold, &mut sink)?;
        let b = best.ok_or(PaperError::NoCandidate { fold: fold.fold })?;
        per_fold.push(FoldScore {
            fold: fold.fold,
            pr: b.test.pr_macro,
            re: b.test.re_macro,
            f1: b.test.f1_macro,
            ttm_s: b.test.ttm_s,
            fpp: b.test.fpp,
            pr_micro: b.test.pr_micro,
            re_micro: b.test.re_micro,
            threshold: b.threshold,
            candidate: b.candidate,
            selection_f1: b.selection_f1,
            test_events: b.test.events,
            test_curve: b.test_curve,
            confusion: Some(b.test.confusion),
        });
    }
    Ok(PaperRow::from_folds(table, setting.name(), &fitter.name(), protocol, per_fold))
}
