//! Selection by an inner cross-validation: the validation protocol with
//! every training event a validation event once.
//!
//! [`super::evaluate_shared`] picks a candidate and threshold on one carve
//! of the training fold, about a hundred events on the drive-grouped lane
//! folds; the candidate that fits those few best is picked partly by
//! chance (picking on the test fold itself gave 3 to 6 points more, on
//! the same candidates). Here the training fold is cut by drive into `k`
//! parts; the fitter trains on each k-1 and hands its candidates over, and
//! each candidate's out-of-part probabilities are pooled over the parts,
//! so candidate and threshold are picked on every event of the training
//! fold. The fitter then trains once more on the whole training fold, and
//! the picked candidate of that run (same label: the same epoch) scores
//! the test fold once at the picked threshold. Costs k + 1 trainings a
//! fold; the test fold is never seen before the one score.

use std::collections::BTreeMap;

use super::report::{FoldScore, PaperRow};
use super::{probs_of, validation_pick, Scored, CandidateScore, EvalOptions, Evaluated, Fitter, Flow, FoldData, PaperError, Patience, Protocol, Verdict};
use crate::horizon_metrics::{horizon_scores, HORIZONS_S};
use crate::scoring::{reference_threshold_grid, score, sweep_threshold};
use crate::sequence_model::SequenceModel;
use crate::setting::Setting;
use crate::train::data::partition_by_drive;

/// A candidate's pooled out-of-part scores.
struct Pooled {
    /// Order of first appearance, for ties.
    order: usize,
    parts: usize,
    events: Scored,
    /// The parts' models of this candidate (kept for an ensemble only).
    models: Vec<Box<dyn SequenceModel>>,
}

/// The row name under an inner cross-validation of `k` parts.
pub fn nested_row_name(fitter_name: &str, k: usize, ensemble: bool, opts: &EvalOptions) -> String {
    let mut bounds = vec![format!("inner {k}-fold{}", if ensemble { " ensemble" } else { "" })];
    if let Some(bound) = opts.max_fpp {
        bounds.push(format!("val fpp <= {bound:.2}"));
    }
    if let Some(bound) = opts.min_ttm_s {
        bounds.push(format!("ttm >= {bound:.1} s"));
    }
    format!("{fitter_name} ({})", bounds.join(", "))
}

/// One validation-protocol row of `fitter` on drive-grouped `folds`, each
/// candidate and threshold picked by an inner `k`-part cross-validation by
/// drive of the training fold (see the module's text). The options'
/// bounds and patience apply to the inner parts as to the validation
/// carve; `validation_fraction` is not used. `ensemble`: score the
/// parts' models of the picked candidate averaged, in place of the run on
/// the whole fold.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_nested(
    fitter: &dyn Fitter,
    setting: Setting,
    table: &str,
    folds: &[FoldData],
    k: usize,
    ensemble: bool,
    opts: &EvalOptions,
    on_fold: &mut dyn FnMut(usize),
) -> Result<Evaluated, PaperError> {
    if folds.is_empty() {
        return Err(PaperError::NoFolds);
    }
    let started = std::time::Instant::now();
    let grid = reference_threshold_grid();
    let classes = setting.classes();
    let mut scores = Vec::with_capacity(folds.len());
    let mut curves = Vec::with_capacity(folds.len());
    for fold in folds {
        let drives = fold.train_drives.as_ref().ok_or_else(|| {
            PaperError::Fit(format!("fold {}: an inner cross-validation needs folds that know each event's drive", fold.fold))
        })?;
        let seed = opts.seed.wrapping_add(fold.fold as u64);
        let parts = partition_by_drive(&fold.train, drives, setting, k, seed)
            .map_err(|e| PaperError::Fit(format!("fold {}: inner folds: {e}", fold.fold)))?;
        let mut pooled: BTreeMap<String, Pooled> = BTreeMap::new();
        for (inner_train, inner_val) in &parts {
            let mut patience = Patience::new(opts.patience);
            let mut sink = |label: &str, model: &dyn SequenceModel| -> Result<Verdict, PaperError> {
                match inner_val.first() {
                    Some(probe) => crate::causality::verify_causal(model, &probe.features)?,
                    None => crate::causality::require_causal(model)?,
                }
                let probs = probs_of(model, inner_val, "validation")?;
                let (f1, _) = validation_pick(&sweep_threshold(&probs, classes, &grid)?, opts);
                let next = pooled.len();
                let slot = pooled.entry(label.to_string()).or_insert_with(|| Pooled { order: next, parts: 0, events: Vec::new(), models: Vec::new() });
                slot.parts += 1;
                slot.events.extend(probs);
                if ensemble {
                    slot.models.push(model.boxed_clone().ok_or_else(|| PaperError::Fit(format!("{label}: the model cannot be copied into an ensemble")))?);
                }
                Ok(Verdict { flow: patience.observe(f1), validation_f1: Some(f1) })
            };
            fitter.fit(setting, inner_train, fold.fold, &mut sink)?;
        }
        // Only a candidate every part trained to can be picked: one that a
        // part's early stop never reached is scored on fewer events.
        let mut choice: Option<(usize, String, f64, f32)> = None;
        let mut pooled_f1: BTreeMap<String, f64> = BTreeMap::new();
        for (label, p) in &pooled {
            if p.parts < parts.len() || !fitter.may_pick(label) {
                continue;
            }
            let (f1, threshold) = validation_pick(&sweep_threshold(&p.events, classes, &grid)?, opts);
            pooled_f1.insert(label.clone(), f1);
            let better = match &choice {
                None => true,
                Some((order, _, best, _)) => f1 > *best || (f1 == *best && p.order < *order),
            };
            if better {
                choice = Some((p.order, label.clone(), f1, threshold));
            }
        }
        let (_, picked, selection_f1, threshold) = choice.ok_or(PaperError::NoCandidate { fold: fold.fold })?;
        let mut curve: Vec<CandidateScore> = Vec::new();
        let mut result: Option<FoldScore> = None;
        let mut sink = |label: &str, model: &dyn SequenceModel| -> Result<Verdict, PaperError> {
            match fold.test.first() {
                Some(probe) => crate::causality::verify_causal(model, &probe.features)?,
                None => crate::causality::require_causal(model)?,
            }
            let validation_f1 = pooled_f1.get(label).copied();
            if label != picked {
                return Ok(Verdict { flow: Flow::Continue, validation_f1 });
            }
            let test_probs = probs_of(model, &fold.test, "test")?;
            let test_sweep = sweep_threshold(&test_probs, classes, &grid)?;
            curve.push(CandidateScore { candidate: label.to_string(), validation_f1, test_f1: test_sweep.best.f1_macro });
            let test = score(&test_probs, classes, threshold)?;
            result = Some(FoldScore {
                fold: fold.fold,
                pr: test.pr_macro,
                re: test.re_macro,
                f1: test.f1_macro,
                ttm_s: test.ttm_s,
                fpp: test.fpp,
                pr_micro: test.pr_micro,
                re_micro: test.re_micro,
                threshold,
                candidate: label.to_string(),
                selection_f1,
                test_events: test.events,
                test_curve: test_sweep.curve,
                confusion: Some(test.confusion),
                horizons: horizon_scores(&test_probs, classes, &HORIZONS_S),
            });
            Ok(Verdict { flow: Flow::Stop, validation_f1 })
        };
        if ensemble {
            // The parts' models of the picked candidate, averaged: no
            // training on the whole fold.
            let members = pooled.remove(&picked).map(|p| p.models).unwrap_or_default();
            let blend = crate::blend::Blend::new(&fitter.name(), members.into_iter().map(|m| (1.0, m)).collect())
                .map_err(|e| PaperError::Fit(format!("fold {}: ensemble: {e}", fold.fold)))?;
            sink(&picked, &blend)?;
        } else {
            // The whole fold trains with no patience: there is no held-out
            // event left to stop on, and the picked label ends the run.
            fitter.fit(setting, &fold.train, fold.fold, &mut sink)?;
        }
        scores.push(result.ok_or_else(|| PaperError::Fit(format!("fold {}: the run on the whole fold never reached {picked}", fold.fold)))?);
        curves.push(curve);
        on_fold(fold.fold);
    }
    let row = PaperRow::from_folds(table, setting.name(), &nested_row_name(&fitter.name(), k, ensemble, opts), Protocol::Validation, scores);
    Ok(Evaluated { rows: vec![row], curves, elapsed_s: started.elapsed().as_secs_f64(), shared: false })
}
