//! `b4c train`: one recurrent model on one published fold, written as
//! safetensors + JSON card.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anticipator::model::io::sha256_hex;
use anticipator::model::{save, Model, ModelKind};
use anticipator::paper::folds::read_published_fold;
use anticipator::scoring::{reference_threshold_grid, score, sweep_threshold, Report};
use anticipator::setting::Setting;
use anticipator::sequence_model::SequenceModel;
use anticipator::train::data::{carve_validation, Event, LabelledSequence};
use anticipator::train::{train, Checkpoint, TrainConfig};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};

use crate::data_dir;
use crate::progress;

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Selection {
    /// Hold out whole events of the training fold; keep the checkpoint and
    /// threshold with the best F1 on them
    Validation,
    /// The last epoch; threshold by F1 on the held-out events
    Last,
}

#[derive(Args)]
pub struct TrainArgs {
    /// Published setting: all, all_new_features, lane or turns
    #[arg(long)]
    pub setting: Setting,
    /// Fold number (1-based)
    #[arg(long, default_value_t = 1)]
    pub fold: usize,
    /// s-rnn, f-rnn-ul, f-rnn-el or f-rnn-el+
    #[arg(long)]
    pub model: ModelKind,
    /// Weights file to write (.safetensors); the card goes beside it (.json)
    #[arg(long)]
    pub out: PathBuf,
    /// The published folds folder holding <setting>/fold_<k> [default: <data>/folds]
    #[arg(long)]
    pub folds: Option<PathBuf>,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub learning_rate: Option<f64>,
    /// Worker threads (results do not depend on it)
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[arg(long, value_enum, default_value = "validation")]
    pub select: Selection,
    /// Share of the training fold's events held out for selection (with
    /// --data: share of the data set's drives)
    #[arg(long, default_value_t = 0.2)]
    pub validation_fraction: f64,
    /// Train on a generated data set (`b4c generate --out DIR`) instead of a
    /// published fold: features from its episodes, read one at a time;
    /// drives held out for selection; --fold and --folds are not used
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
}

pub fn config(kind: ModelKind, setting: Setting, epochs: Option<usize>, lr: Option<f64>, seed: u64, threads: usize) -> TrainConfig {
    let mut cfg = TrainConfig::new(kind, setting);
    if let Some(e) = epochs {
        cfg.epochs = e;
    }
    if let Some(lr) = lr {
        cfg.learning_rate = lr;
    }
    cfg.seed = seed;
    cfg.threads = threads.max(1);
    cfg
}

/// The model's rows for each event; the first event it cannot score is the
/// error, named by its index.
pub(super) fn probs(model: &dyn SequenceModel, events: &[Event]) -> Result<Vec<(Vec<Vec<f32>>, anticipator::Maneuver)>> {
    events.iter().enumerate().map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).with_context(|| format!("event {i}"))).collect()
}

pub(super) fn put(metrics: &mut std::collections::BTreeMap<String, f64>, set: &str, r: &Report) {
    for (k, v) in [
        ("pr", r.pr_macro),
        ("re", r.re_macro),
        ("f1", r.f1_macro),
        ("ttm_s", r.ttm_s),
        ("fpp", r.fpp),
        ("pr_micro", r.pr_micro),
        ("re_micro", r.re_micro),
        ("events", r.events as f64),
    ] {
        metrics.insert(format!("{set}.{k}"), v);
    }
}

/// Trains `cfg` on `sequences` with a progress bar and keeps the checkpoint
/// (every epoch, or the last with `Selection::Last`) and threshold of the
/// best macro F1 on `validation`. Shared by fold and data-set training.
pub(super) fn train_selected(
    cfg: &TrainConfig,
    sequences: &[LabelledSequence],
    validation: &[Event],
    classes: &[anticipator::Maneuver],
    select: Selection,
) -> Result<(f32, Model)> {
    let grid = reference_threshold_grid();
    let pb = progress::bar(cfg.epochs as u64, "epochs");
    let mut best: Option<(f64, f32, Model)> = None;
    let mut on_epoch = |_e: usize, loss: f64| {
        pb.inc(1);
        pb.set_message(format!("loss {loss:.4}"));
    };
    let epochs = cfg.epochs;
    let mut on_checkpoint = |c: Checkpoint| {
        if select == Selection::Last && c.epoch != epochs {
            return Ok(());
        }
        let callback = |e: &dyn std::fmt::Display| anticipator::train::TrainError::Callback(e.to_string());
        let rows = probs(c.model, validation).map_err(|e| callback(&format!("validation {e:#}")))?;
        let s = sweep_threshold(&rows, classes, &grid).map_err(|e| callback(&e))?;
        if best.as_ref().is_none_or(|b| s.best.f1_macro > b.0) {
            best = Some((s.best.f1_macro, s.best.threshold, c.model.clone()));
        }
        Ok(())
    };
    train(cfg, sequences, &mut on_epoch, &mut on_checkpoint)?;
    pb.finish_and_clear();
    let Some((_, threshold, model)) = best else { bail!("no checkpoint was scored") };
    Ok((threshold, model))
}

/// `b4c train` on a published fold (`--data` is [`super::train_data`]'s).
pub fn run(a: TrainArgs) -> Result<ExitCode> {
    let folds = data_dir::or_default(a.folds.clone(), "folds")?;
    let dir = folds.join(a.setting.name()).join(format!("fold_{}", a.fold));
    data_dir::require_dir(&dir, "fold")?;
    if !(0.0..1.0).contains(&a.validation_fraction) {
        bail!("--validation-fraction must be in [0, 1)");
    }
    crate::out_dir::create_parent(&a.out)?;
    let fold = read_published_fold(&dir, a.setting, a.fold)?;
    let test = fold.test;
    let (train_set, validation) = carve_validation(&fold.train, a.setting, a.validation_fraction, a.seed);
    let cfg = config(a.model, a.setting, a.epochs, a.learning_rate, a.seed, a.threads);
    let classes = a.setting.classes();
    let (threshold, mut model) = train_selected(&cfg, &train_set, &validation, classes, a.select)?;
    let val_report = score(&probs(&model, &validation).context("validation")?, classes, threshold)?;
    let test_report = score(&probs(&model, &test).context("test")?, classes, threshold)?;
    let card = model.card_mut();
    card.threshold = threshold;
    card.training.selection = match a.select {
        Selection::Validation => "validation: checkpoint and threshold by macro F1 on held-out training events",
        Selection::Last => "last-epoch: threshold by macro F1 on held-out training events",
    }
    .into();
    card.training.validation_events = validation.len();
    put(&mut card.metrics, "validation", &val_report);
    put(&mut card.metrics, "test", &test_report);
    card.provenance.data = format!("brain4cars folds/{}/fold_{}", a.setting.name(), a.fold);
    for entry in std::fs::read_dir(&dir)? {
        let p = entry?.path();
        if p.extension().is_some_and(|e| e == "pik") {
            let bytes = std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))?;
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            card.provenance.files.insert(format!("folds/{}/fold_{}/{name}", a.setting.name(), a.fold), sha256_hex(&bytes));
        }
    }
    card.provenance.command = command_line();
    save(&mut model, &a.out)?;
    let summary = serde_json::json!({
        "model": a.model.name(),
        "setting": a.setting.name(),
        "fold": a.fold,
        "out": a.out.display().to_string(),
        "selected_epoch": model.card().training.selected_epoch,
        "threshold": threshold,
        "validation": {"f1": val_report.f1_macro, "pr": val_report.pr_macro, "re": val_report.re_macro},
        "test": {"f1": test_report.f1_macro, "pr": test_report.pr_macro, "re": test_report.re_macro,
                  "ttm_s": test_report.ttm_s, "fpp": test_report.fpp},
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

/// The command as typed, minus the program's directory, for the card.
pub fn command_line() -> String {
    let mut args: Vec<String> = std::env::args().collect();
    if let Some(first) = args.first_mut() {
        *first = Path::new(first.as_str()).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    }
    args.join(" ")
}
