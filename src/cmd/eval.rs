//! `b4c eval`: a saved model or a baseline (`--model`, see
//! [`crate::model_arg`]) on a published test fold, at its own threshold (and
//! the best threshold of the reference grid, for reference); or on episodes
//! (imported, generated, or cut from a simulated run), run online window by
//! window and scored against their labels.

use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::import::fold_pickle::read_fold;
use anticipator::paper::folds::events_from_split;
use anticipator::scoring::{reference_threshold_grid, score, sweep_threshold};
use anyhow::{bail, Context, Result};
use clap::Args;

use crate::cmd::features::{load_episodes, report_failures, SourceArgs};
use crate::data_dir;
use crate::model_arg::{Anticipator, ModelArgs};
use anticipator::atomic_file::write_atomically;
use anticipator::class_mix::{at_mix, BRAIN4CARS_EVENTS};
use anticipator::episode::Maneuver;
use anticipator::episode_eval::{evaluate_episodes, EpisodeProbs};
use anticipator::scoring::predict_event;

#[derive(Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Fold number (1-based) of the model's setting
    #[arg(long, default_value_t = 1)]
    pub fold: usize,
    /// The published folds folder [default: <data>/folds]
    #[arg(long)]
    pub folds: Option<PathBuf>,
    /// Score episodes instead of a published fold: a folder of episode
    /// MCAP files (`b4c import`, `b4c generate`), searched recursively
    #[arg(long, conflicts_with_all = ["run", "params"])]
    pub episodes: Option<PathBuf>,
    /// Score the real events of a Brain4Cars params/ folder, through the
    /// extractor (the same path as synthetic episodes)
    #[arg(long, conflicts_with = "run")]
    pub params: Option<PathBuf>,
    /// Score the episodes cut from a simulated run (`b4c run --out`)
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Threshold for episode scoring [default: the model's own]
    #[arg(long)]
    pub threshold: Option<f32>,
    /// With --episodes, --params or --run: write one JSON line per scored
    /// episode (its id, actual and predicted class, TTM, the step that
    /// decided, and each step's probabilities) to FILE
    #[arg(long, value_name = "FILE")]
    pub events_out: Option<PathBuf>,
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let anticipator = a.model.load()?;
    if a.events_out.is_some() && a.episodes.is_none() && a.params.is_none() && a.run.is_none() {
        bail!("--events-out needs --episodes, --params or --run (a published fold is scored as a whole)");
    }
    if a.episodes.is_some() || a.params.is_some() || a.run.is_some() {
        return eval_episodes(&a, &anticipator);
    }
    let Anticipator { model, threshold, source, .. } = &anticipator;
    let setting = model.setting();
    let folds = data_dir::or_default(a.folds.clone(), "folds")?;
    let dir = folds.join(setting.name()).join(format!("fold_{}", a.fold));
    data_dir::require_dir(&dir, "fold")?;
    let fold = read_fold(&dir)?;
    let dims = model.layout().dims();
    if fold.test.feature_dim() != Some(dims) {
        bail!(
            "{}: test features have {:?} dimensions but the model {source} takes {dims} ({})",
            dir.display(),
            fold.test.feature_dim(),
            model.layout().name()
        );
    }
    let events = events_from_split(&fold.test, setting).map_err(anyhow::Error::msg)?;
    let probs = events
        .iter()
        .enumerate()
        .map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).with_context(|| format!("{}: test event {i}", dir.display())))
        .collect::<Result<Vec<_>>>()?;
    let classes = setting.classes();
    let at_own = score(&probs, classes, *threshold)?;
    let best = sweep_threshold(&probs, classes, &reference_threshold_grid())?.best;
    let mut out = serde_json::json!({
        "model": source,
        "name": model.name(),
        "setting": setting.name(),
        "fold": a.fold,
        "events": at_own.events,
        "threshold": threshold,
        "pr": at_own.pr_macro, "re": at_own.re_macro, "f1": at_own.f1_macro,
        "ttm_s": at_own.ttm_s, "fpp": at_own.fpp,
        "pr_micro": at_own.pr_micro, "re_micro": at_own.re_micro,
        "best_on_test": {"threshold": best.threshold, "f1": best.f1_macro, "pr": best.pr_macro, "re": best.re_macro},
        "confusion": confusion_json(&at_own.confusion),
    });
    if let Some(fit) = &anticipator.fit {
        out["fit"] = serde_json::to_value(fit)?;
        out["fit"]["fit_s"] = serde_json::json!(fit.fit_s);
    }
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

fn eval_episodes(a: &EvalArgs, anticipator: &Anticipator) -> Result<ExitCode> {
    if let Some(t) = a.threshold {
        anyhow::ensure!(t.is_finite() && (0.0..=1.0).contains(&t), "--threshold must be in [0, 1], got {t}");
    }
    let (episodes, source) = if let Some(run) = &a.run {
        let file = sim::record::read_run(run).with_context(|| format!("cannot read the run {}", run.display()))?;
        (file.episodes, run.display().to_string())
    } else {
        let src = SourceArgs { params: a.params.clone(), episodes: a.episodes.clone() };
        let (episodes, failures) = load_episodes(&src)?;
        report_failures(&failures);
        if !failures.is_empty() {
            bail!("{} episode file(s) could not be read", failures.len());
        }
        let shown = a.episodes.as_ref().or(a.params.as_ref()).map(|p| p.display().to_string()).unwrap_or_default();
        (episodes, shown)
    };
    let model = anticipator.model.as_ref();
    let eval = evaluate_episodes(model, &episodes, a.threshold.unwrap_or(anticipator.threshold)).with_context(|| format!("scoring {source}"))?;
    if let Some(path) = &a.events_out {
        write_events(path, &eval.scored, model.setting().classes(), eval.report.threshold)?;
    }
    let r = &eval.report;
    let mut out = serde_json::json!({
        "model": anticipator.source,
        "name": model.name(),
        "source": source,
        "episodes": episodes.len(),
        "events": r.events,
        "too_short": eval.too_short,
        "other_class": eval.other_class,
        "threshold": r.threshold,
        "pr": r.pr_macro, "re": r.re_macro, "f1": r.f1_macro,
        "ttm_s": r.ttm_s, "fpp": r.fpp,
        "pr_micro": r.pr_micro, "re_micro": r.re_micro,
        "per_class": r.per_class,
        "confusion": confusion_json(&r.confusion),
    });
    // A run cuts a straight event every 10 s of straight driving, far more
    // than the real data holds beside its maneuvers: the same scores at
    // the real class mix are the ones to set beside the real figures.
    if let Some(m) = at_mix(&r.confusion, &BRAIN4CARS_EVENTS) {
        let weights: serde_json::Map<String, serde_json::Value> = m.weights.iter().map(|(c, w)| (c.name().to_string(), serde_json::json!(w))).collect();
        out["at_real_mix"] = serde_json::json!({"pr": m.pr_macro, "re": m.re_macro, "f1": m.f1_macro, "fpp": r.fpp, "classes_scored": m.classes_scored, "weights": weights});
    }
    if let Some(fit) = &anticipator.fit {
        out["fit"] = serde_json::to_value(fit)?;
        out["fit"]["fit_s"] = serde_json::json!(fit.fit_s);
    }
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// The confusion matrix keyed by name, `{actual: {predicted: events}}`:
/// where a class's misses go (straight driving read as a left change, a
/// right change as straight) is what the per-class figures cannot show.
fn confusion_json(c: &anticipator::scoring::ConfusionMatrix) -> serde_json::Value {
    let mut by_actual = serde_json::Map::new();
    for &actual in &c.classes {
        let row: serde_json::Map<String, serde_json::Value> =
            c.classes.iter().map(|&p| (p.name().to_string(), serde_json::json!(c.count(p, actual)))).collect();
        by_actual.insert(actual.name().to_string(), serde_json::Value::Object(row));
    }
    serde_json::Value::Object(by_actual)
}

/// One line per scored episode, written whole or not at all.
fn write_events(path: &std::path::Path, scored: &[EpisodeProbs], classes: &[Maneuver], threshold: f32) -> Result<()> {
    let mut lines = String::new();
    for e in scored {
        let event = predict_event(&e.step_probs, classes, threshold).with_context(|| format!("episode {}", e.id))?;
        let line = serde_json::json!({
            "id": e.id,
            "actual": e.actual.name(),
            "predicted": event.predicted.name(),
            "ttm_s": event.time_to_maneuver_s,
            "decided_at_step": event.decided_at_step,
            "step_probs": e.step_probs,
        });
        lines.push_str(&line.to_string());
        lines.push('\n');
    }
    write_atomically(path, lines.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
