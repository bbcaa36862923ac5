//! Pre-training on synthetic episodes, then fine-tuning on each real fold:
//! does generated data help the anticipator on real drives?
//!
//! The synthetic set is split like the real one, by drive
//! ([`crate::splits::grouped_stratified_split`] on the episode ids), and
//! one fold of its drives is held out to pick the pre-trained checkpoint,
//! so the pre-training never looks at a real event. The fine-tuning is the
//! usual real-only schedule ([`RnnFitter`]) started from those weights, so
//! its row differs from the real-only row in the starting weights alone.

use serde::{Deserialize, Serialize};

use super::folds::grouped_folds;
use super::rnn_fitter::RnnFitter;
use super::{probs_of, CandidateSink, Fitter, PaperError};
use crate::episode::Episode;
use crate::features::episode_windows;
use crate::model::Model;
use crate::scoring::{reference_threshold_grid, sweep_threshold};
use crate::setting::Setting;
use crate::splits::{grouped_stratified_split, SplitEvent};
use crate::train::data::LabelledSequence;
use crate::train::{train, Checkpoint, TrainConfig, TrainError};

/// What the name of a fine-tuned row adds to its model's.
pub const PRETRAINED_SUFFIX: &str = " (synthetic pre-trained)";

/// The row name of `model` fine-tuned from synthetic pre-training.
pub fn pretrained_name(model: &str) -> String {
    format!("{model}{PRETRAINED_SUFFIX}")
}

/// The real-only row a fine-tuned row `name` pairs with: its name without
/// [`PRETRAINED_SUFFIX`], wherever a selection bound's suffix put it (the
/// row of `--max-fpp` is "<model> (synthetic pre-trained) (val fpp <=
/// 0.20)", its baseline "<model> (val fpp <= 0.20)"); `None` for a row
/// that is not fine-tuned.
pub fn pretrained_baseline(name: &str) -> Option<String> {
    let i = name.find(PRETRAINED_SUFFIX)?;
    Some(format!("{}{}", &name[..i], &name[i + PRETRAINED_SUFFIX.len()..]))
}

/// How one pre-training run went, for the report's meta.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PretrainInfo {
    pub setting: String,
    pub model: String,
    /// Synthetic events of the setting's classes with at least one window.
    pub events: usize,
    /// Distinct synthetic drives among them.
    pub drives: usize,
    pub train_sequences: usize,
    /// Events of the held-out synthetic drives.
    pub validation_events: usize,
    pub epochs: usize,
    pub selected_epoch: usize,
    /// Macro F1 of the picked checkpoint on the held-out synthetic drives
    /// (at its best threshold there).
    pub validation_f1: f64,
}

/// A pre-trained model and how it was chosen.
pub struct Pretrained {
    pub model: Model,
    pub info: PretrainInfo,
}

/// Trains `cfg` (its setting, kind, epochs and seed) on synthetic
/// `episodes` and keeps the checkpoint with the best macro F1 on the
/// events of held-out synthetic drives: about `validation_fraction` of the
/// drives, one fold of a drive-grouped, class-stratified split.
pub fn pretrain(
    cfg: &TrainConfig,
    episodes: &[Episode],
    validation_fraction: f64,
    on_epoch: &mut dyn FnMut(usize, f64),
) -> Result<Pretrained, PaperError> {
    let setting = cfg.setting;
    let classes = setting.classes();
    let usable: Vec<SplitEvent> = episodes
        .iter()
        .filter(|ep| classes.contains(&ep.maneuver) && !episode_windows(ep).is_empty())
        .map(|ep| SplitEvent::new(&ep.id, ep.maneuver))
        .collect();
    let drives = usable.iter().map(|e| e.drive.as_str()).collect::<std::collections::BTreeSet<_>>().len();
    if !(validation_fraction > 0.0 && validation_fraction < 1.0) {
        return Err(PaperError::Fit(format!("the validation fraction must be in (0, 1), not {validation_fraction}")));
    }
    let folds = ((1.0 / validation_fraction).round() as usize).max(2);
    let split = grouped_stratified_split(&usable, folds)
        .map_err(|e| PaperError::Fit(format!("synthetic set ({} {setting} events): {e}", usable.len())))?;
    let Some(held) = grouped_folds(episodes, setting, &split).into_iter().next() else {
        return Err(PaperError::Fit("the synthetic split has no fold".into()));
    };
    let grid = reference_threshold_grid();
    let mut best: Option<(f64, Model)> = None;
    let mut on_checkpoint = |c: Checkpoint| -> Result<(), TrainError> {
        let rows = probs_of(c.model, &held.test, "synthetic validation").map_err(|e| TrainError::Callback(e.to_string()))?;
        let s = sweep_threshold(&rows, classes, &grid).map_err(|e| TrainError::Callback(e.to_string()))?;
        if best.as_ref().is_none_or(|b| s.best.f1_macro > b.0) {
            best = Some((s.best.f1_macro, c.model.clone()));
        }
        Ok(())
    };
    train(cfg, &held.train, on_epoch, &mut on_checkpoint).map_err(|e| PaperError::Fit(format!("pre-training: {e}")))?;
    let Some((validation_f1, model)) = best else {
        return Err(PaperError::Fit("pre-training produced no checkpoint (0 epochs?)".into()));
    };
    let info = PretrainInfo {
        setting: setting.name().into(),
        model: cfg.kind.name().into(),
        events: usable.len(),
        drives,
        train_sequences: held.train.len(),
        validation_events: held.test.len(),
        epochs: cfg.epochs,
        selected_epoch: model.card().training.selected_epoch,
        validation_f1,
    };
    Ok(Pretrained { model, info })
}

/// [`RnnFitter`] started from pre-trained weights (its `cfg.init`), under
/// the row name [`pretrained_name`].
pub struct FineTuneFitter<'a> {
    pub rnn: RnnFitter<'a>,
}

impl Fitter for FineTuneFitter<'_> {
    fn name(&self) -> String {
        pretrained_name(&self.rnn.name())
    }

    fn fit(&self, setting: Setting, train_set: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        if self.rnn.cfg.init.is_none() {
            return Err(PaperError::Fit(format!("{}: no pre-trained weights to start from", self.name())));
        }
        self.rnn.fit(setting, train_set, fold, sink)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fine_tuned_row_pairs_with_its_real_only_row_under_a_selection_bound() {
        assert_eq!(pretrained_baseline(&pretrained_name("f-rnn-el")).as_deref(), Some("f-rnn-el"));
        let bounded = format!("{} (val fpp <= 0.20)", pretrained_name("f-rnn-el"));
        assert_eq!(pretrained_baseline(&bounded).as_deref(), Some("f-rnn-el (val fpp <= 0.20)"));
        assert_eq!(pretrained_baseline("f-rnn-el (val fpp <= 0.20)"), None);
    }
}
