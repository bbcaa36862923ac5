//! `b4c eval`: a saved model on a published test fold, at its own
//! threshold (and the best threshold of the reference grid, for reference).

use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::import::fold_pickle::read_fold;
use anticipator::model::{default_model_path, load};
use anticipator::scoring::{reference_threshold_grid, score, sweep_threshold};
use anticipator::train::events_from_split;
use anyhow::{bail, Context, Result};
use clap::Args;

use crate::data_dir;

#[derive(Args)]
pub struct EvalArgs {
    /// Weights file (its .json card beside it) [default: the shipped anticipator]
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Fold number (1-based) of the model's setting
    #[arg(long, default_value_t = 1)]
    pub fold: usize,
    /// The published folds folder [default: <data>/folds]
    #[arg(long)]
    pub folds: Option<PathBuf>,
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let path = a.model.unwrap_or_else(default_model_path);
    let model = load(&path).with_context(|| format!("cannot load the model {}", path.display()))?;
    let setting = model.card().setting;
    let folds = data_dir::or_default(a.folds, "folds")?;
    let dir = folds.join(setting.name()).join(format!("fold_{}", a.fold));
    data_dir::require_dir(&dir, "fold")?;
    let fold = read_fold(&dir)?;
    let dims = model.card().shape.input_dims;
    if fold.test.feature_dim() != Some(dims) {
        bail!(
            "{}: test features have {:?} dimensions but the model {} takes {dims} ({})",
            dir.display(),
            fold.test.feature_dim(),
            path.display(),
            model.layout().name()
        );
    }
    let events = events_from_split(&fold.test, setting).map_err(anyhow::Error::msg)?;
    let probs = events
        .iter()
        .enumerate()
        .map(|(i, e)| model.sequence_probs(&e.features).map(|p| (p, e.actual)).with_context(|| format!("test event {i}")))
        .collect::<Result<Vec<_>>>()?;
    let classes = setting.classes();
    let at_own = score(&probs, classes, model.threshold())?;
    let best = sweep_threshold(&probs, classes, &reference_threshold_grid())?.best;
    let out = serde_json::json!({
        "model": path.display().to_string(),
        "name": model.card().name,
        "setting": setting.name(),
        "fold": a.fold,
        "events": at_own.events,
        "threshold": model.threshold(),
        "pr": at_own.pr_macro, "re": at_own.re_macro, "f1": at_own.f1_macro,
        "ttm_s": at_own.ttm_s, "fpp": at_own.fpp,
        "pr_micro": at_own.pr_micro, "re_micro": at_own.re_micro,
        "best_on_test": {"threshold": best.threshold, "f1": best.f1_macro, "pr": best.pr_macro, "re": best.re_macro},
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}
