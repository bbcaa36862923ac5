//! The paper's tables from any [`SequenceModel`]: train per fold, pick a
//! candidate (checkpoint) and threshold under a [`Protocol`], score the test
//! fold with [`crate::scoring`], and summarise over folds as mean ±
//! standard error.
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

use serde::{Deserialize, Serialize};

use super::data::{carve_validation, Event};
use crate::import::fold_pickle::LabelledSequence;
use crate::scoring::{reference_threshold_grid, score, sweep_threshold, ConfusionMatrix, Report, ScoreError, Setting, SweepPoint};
use crate::sequence_model::SequenceModel;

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
}

/// Mean and standard error (sample std / sqrt(n); 0 for one fold).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    pub mean: f64,
    pub se: f64,
}

impl MeanSe {
    pub fn of(values: &[f64]) -> MeanSe {
        let n = values.len();
        if n == 0 {
            return MeanSe { mean: 0.0, se: 0.0 };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let se = if n < 2 {
            0.0
        } else {
            let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        };
        MeanSe { mean, se }
    }
}

/// One fold's test scores (macro Pr/Re/F1 as the paper's tables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldScore {
    pub fold: usize,
    pub pr: f64,
    pub re: f64,
    pub f1: f64,
    pub ttm_s: f64,
    pub fpp: f64,
    pub pr_micro: f64,
    pub re_micro: f64,
    pub threshold: f32,
    /// Which candidate was picked (e.g. `epoch 150`).
    pub candidate: String,
    /// The F1 that picked it, on the selection set.
    pub selection_f1: f64,
    pub test_events: u64,
    /// The picked candidate's macro F1 on the test fold at every threshold
    /// of the grid (the paper's F1-threshold figure).
    #[serde(default)]
    pub test_curve: Vec<SweepPoint>,
    /// The test fold's confusion matrix at the picked threshold.
    #[serde(default)]
    pub confusion: Option<ConfusionMatrix>,
}

/// One row of a table: a model, a setting, a protocol, over folds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperRow {
    /// `published` (the paper's folds) or `grouped` (drive-grouped CV).
    pub table: String,
    pub setting: String,
    pub model: String,
    pub protocol: Protocol,
    pub pr: MeanSe,
    pub re: MeanSe,
    pub f1: MeanSe,
    pub ttm_s: MeanSe,
    pub fpp: MeanSe,
    pub folds: usize,
    pub per_fold: Vec<FoldScore>,
}

impl PaperRow {
    pub fn from_folds(table: &str, setting: &str, model: &str, protocol: Protocol, per_fold: Vec<FoldScore>) -> PaperRow {
        let col = |f: fn(&FoldScore) -> f64| MeanSe::of(&per_fold.iter().map(f).collect::<Vec<_>>());
        PaperRow {
            table: table.into(),
            setting: setting.into(),
            model: model.into(),
            protocol,
            pr: col(|s| s.pr),
            re: col(|s| s.re),
            f1: col(|s| s.f1),
            ttm_s: col(|s| s.ttm_s),
            fpp: col(|s| s.fpp),
            folds: per_fold.len(),
            per_fold,
        }
    }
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

/// The paper's figures for a (setting, model): `(Pr, Re, TTM, fpp)` in
/// percent and seconds (Tables I-III); `None` where the paper has none.
pub fn paper_figures(setting: &str, model: &str) -> Option<(f64, f64, f64, Option<f64>)> {
    Some(match (setting, model) {
        ("lane", "s-rnn") => (85.4, 86.0, 3.53, Some(16.2)),
        ("lane", "f-rnn-ul") => (92.7, 84.4, 3.46, Some(19.2)),
        ("lane", "f-rnn-el") => (88.2, 86.0, 3.42, Some(10.8)),
        ("turns", "s-rnn") => (75.2, 75.3, 3.68, Some(16.7)),
        ("turns", "f-rnn-ul") => (81.2, 78.6, 3.94, Some(25.0)),
        ("turns", "f-rnn-el") => (83.8, 79.9, 3.78, Some(23.3)),
        ("all", "s-rnn") => (78.0, 71.1, 3.15, Some(19.2)),
        ("all", "f-rnn-ul") => (82.2, 75.9, 3.75, Some(21.5)),
        ("all", "f-rnn-el") => (84.5, 77.1, 3.58, Some(27.7)),
        ("all_new_features", "f-rnn-el") => (90.5, 87.4, 3.16, None),
        // The baselines' rows (issue 4) keep their figures beside them.
        _ => return crate::baselines::paper_figures(setting, model),
    })
}

fn pct(m: &MeanSe) -> String {
    format!("{:.1} ± {:.1}", 100.0 * m.mean, 100.0 * m.se)
}

/// A markdown table of rows (one table name), grouped by protocol.
pub fn markdown_table(rows: &[PaperRow], with_paper: bool) -> String {
    let mut out = String::new();
    for protocol in [Protocol::Reference, Protocol::Validation] {
        let mine: Vec<&PaperRow> = rows.iter().filter(|r| r.protocol == protocol).collect();
        if mine.is_empty() {
            continue;
        }
        out.push_str(&format!("\n**Protocol `{}`**\n\n", protocol.name()));
        out.push_str("| setting | model | Pr (%) | Re (%) | F1 (%) | TTM (s) | fpp (%) | folds |");
        if with_paper {
            out.push_str(" paper Pr / Re / F1 / TTM / fpp |");
        }
        out.push('\n');
        out.push_str("|---|---|---|---|---|---|---|---|");
        if with_paper {
            out.push_str("---|");
        }
        out.push('\n');
        for r in mine {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {} | {} |",
                r.setting,
                r.model,
                pct(&r.pr),
                pct(&r.re),
                pct(&r.f1),
                r.ttm_s.mean,
                r.ttm_s.se,
                pct(&r.fpp),
                r.folds
            ));
            if with_paper {
                match paper_figures(&r.setting, &r.model) {
                    Some((p, q, t, fpp)) => {
                        let f1 = 2.0 * p * q / (p + q);
                        let fpp = fpp.map_or("-".to_string(), |v| format!("{v:.1}"));
                        out.push_str(&format!(" {p:.1} / {q:.1} / {f1:.1} / {t:.2} / {fpp} |"));
                    }
                    None => out.push_str(" - |"),
                }
            }
            out.push('\n');
        }
    }
    out
}

/// The drive-grouped folds of [`crate::splits`] for one setting, from our
/// extractor's features: test events are whole event sequences; training
/// sequences are each event plus its prefixes of at least
/// `MIN_PREFIX_WINDOWS` windows (the reference's augmentation keeps the
/// first window too), with the maneuver classes repeated to about the
/// end_action count (the reference balances classes the same way).
/// Events of classes outside the setting are left out.
pub fn grouped_folds(
    episodes: &[crate::Episode],
    setting: Setting,
    split: &crate::splits::Split,
) -> Vec<FoldData> {
    use std::collections::BTreeMap;
    let layout = crate::model::layout_of(setting);
    let classes = setting.classes();
    let fold_of: BTreeMap<&str, usize> =
        split.assignments.iter().map(|a| (a.event.event.as_str(), a.fold)).collect();
    // (fold, class output index, features) per usable event.
    let mut events: Vec<(usize, u8, Vec<Vec<f32>>)> = Vec::new();
    for ep in episodes {
        let Some(k) = classes.iter().position(|&c| c == ep.maneuver) else { continue };
        let Some(&fold) = fold_of.get(ep.id.as_str()) else { continue };
        let feats = crate::features::extract_f32(ep, layout);
        if !feats.is_empty() {
            events.push((fold, (k + 1) as u8, feats));
        }
    }
    (0..split.folds)
        .map(|fold| {
            let mut train_events: Vec<(u8, &[Vec<f32>])> = Vec::new();
            let mut test = Vec::new();
            for (f, label, feats) in &events {
                if *f == fold {
                    test.push(Event { features: feats.clone(), actual: classes[usize::from(*label) - 1] });
                } else {
                    train_events.push((*label, feats));
                }
            }
            FoldData { fold: fold + 1, train: augmented_training_set(&train_events), test }
        })
        .collect()
}

/// Training sequences from whole events `(output index, windows)`: each
/// event plus its prefixes of at least `MIN_PREFIX_WINDOWS` windows (the
/// reference's augmentation keeps the first window too), the maneuver
/// classes repeated to about the end_action count (output 1), as the
/// reference balances them. Shared by the grouped folds and by training on
/// synthetic episodes, so both domains are trained alike.
pub fn augmented_training_set(events: &[(u8, &[Vec<f32>])]) -> Vec<LabelledSequence> {
    let count = |label: u8| events.iter().filter(|e| e.0 == label).count();
    let straight = count(1).max(1);
    let mut train = Vec::new();
    for &(label, feats) in events {
        let repeat = ((straight as f64 / count(label).max(1) as f64).round() as usize).max(1);
        for _ in 0..repeat {
            let min = MIN_PREFIX_WINDOWS.min(feats.len());
            for len in (min..=feats.len()).rev() {
                train.push(LabelledSequence { features: feats[..len].to_vec(), labels: vec![label; len] });
            }
        }
    }
    train
}

pub const MIN_PREFIX_WINDOWS: usize = 4;
