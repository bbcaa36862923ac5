//! `b4c train --data DIR`: train on a generated data set (`b4c generate`)
//! instead of a published fold.
//!
//! The episodes are read one at a time (checked against the manifest's
//! checksums) and only their window features are kept, so a data set far
//! larger than memory trains as well as a small one. Drives, not episodes,
//! are held out for selection (the episodes of one drive share traffic and
//! road, and would leak across a split by episode). Training sequences are
//! each event and its prefixes of at least 4 windows, maneuver classes
//! repeated to about the end_action count: the augmentation of the
//! drive-grouped folds (`anticipator::paper::folds::grouped_folds`).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::ExitCode;

use anticipator::dataset::{feature_events, Dataset, FeatureEvent};
use anticipator::train::data::LabelledSequence;
use anticipator::model::io::sha256_hex;
use anticipator::model::save;
use anticipator::rng::SplitMix64;
use anticipator::scoring::score;
use anticipator::train::data::{augmented_training_set, Event};
use anyhow::{bail, Context, Result};

use super::train::{command_line, config, probs, put, train_selected, Selection, TrainArgs};
use crate::progress;

/// Splits events by drive: about `fraction` of the drives (at least one,
/// never all) go to validation, chosen by a seeded shuffle.
fn split_by_drive(events: Vec<FeatureEvent>, fraction: f64, seed: u64) -> (Vec<FeatureEvent>, Vec<FeatureEvent>) {
    let drives: BTreeSet<String> = events.iter().map(|e| e.drive.clone()).collect();
    let mut drives: Vec<String> = drives.into_iter().collect();
    SplitMix64::new(seed ^ 0xDA7A_5E7).shuffle(&mut drives);
    let take = ((drives.len() as f64 * fraction).round() as usize).clamp(1, drives.len().saturating_sub(1).max(1));
    let held: BTreeSet<&String> = drives.iter().take(take).collect();
    let (val, train): (Vec<_>, Vec<_>) = events.into_iter().partition(|e| held.contains(&e.drive));
    (train, val)
}

/// Training sequences: each event and its prefixes, classes balanced by
/// repetition (see the module doc); events of other classes are left out.
fn augment(events: &[FeatureEvent], classes: &[anticipator::Maneuver]) -> Vec<LabelledSequence> {
    let labelled: Vec<(u8, &[Vec<f32>])> = events
        .iter()
        .filter_map(|e| classes.iter().position(|&c| c == e.maneuver).map(|k| ((k + 1) as u8, e.features.as_slice())))
        .collect();
    augmented_training_set(&labelled)
}

pub fn run(a: &TrainArgs, dir: &Path) -> Result<ExitCode> {
    if !(0.0..1.0).contains(&a.validation_fraction) || a.validation_fraction == 0.0 {
        bail!("--validation-fraction must be in (0, 1) with --data");
    }
    let ds = Dataset::open(dir).with_context(|| format!("cannot open the data set {}", dir.display()))?;
    let setting = a.setting;
    let layout = setting.feature_layout();
    let classes = setting.classes();
    let pb = progress::bar(ds.entries.len() as u64, "episodes");
    let (events, short) = feature_events(&ds, layout, classes, &mut || pb.inc(1))?;
    pb.finish_and_clear();
    if events.is_empty() {
        bail!(
            "{}: no episode of the {} classes has a 0.8 s window of tracked face frames ({short} too short); \
             the features need the episodes' inside stream",
            dir.display(),
            setting
        );
    }
    let n_events = events.len();
    let (train_events, val_events) = split_by_drive(events, a.validation_fraction, a.seed);
    if train_events.is_empty() || val_events.is_empty() {
        bail!("{}: the events come from a single drive; holding out drives needs at least two", dir.display());
    }
    let sequences = augment(&train_events, classes);
    let validation: Vec<Event> = val_events.iter().map(|e| Event { features: e.features.clone(), actual: e.maneuver }).collect();
    let cfg = config(a.model, setting, a.epochs, a.learning_rate, a.seed, a.threads);
    let (threshold, mut model) = train_selected(&cfg, &sequences, &validation, classes, a.select)?;
    let val_report = score(&probs(&model, &validation).context("validation")?, classes, threshold)?;
    let card = model.card_mut();
    card.threshold = threshold;
    card.training.selection = match a.select {
        Selection::Validation => "validation: checkpoint and threshold by macro F1 on held-out drives of the data set",
        Selection::Last => "last-epoch: threshold by macro F1 on held-out drives of the data set",
    }
    .into();
    card.training.validation_events = validation.len();
    put(&mut card.metrics, "validation", &val_report);
    card.provenance.data = format!("generated data set {} ({} episodes)", dir.display(), ds.entries.len());
    let manifest = dir.join(anticipator::dataset::MANIFEST_FILE);
    let bytes = std::fs::read(&manifest).with_context(|| format!("cannot read {}", manifest.display()))?;
    card.provenance.files.insert(anticipator::dataset::MANIFEST_FILE.into(), sha256_hex(&bytes));
    card.provenance.command = command_line();
    save(&mut model, &a.out)?;
    let summary = serde_json::json!({
        "model": a.model.name(),
        "setting": setting.name(),
        "data": dir.display().to_string(),
        "events": n_events,
        "episodes_without_windows": short,
        "train_events": train_events.len(),
        "train_sequences": sequences.len(),
        "validation_events": validation.len(),
        "out": a.out.display().to_string(),
        "threshold": threshold,
        "validation": {"f1": val_report.f1_macro, "pr": val_report.pr_macro, "re": val_report.re_macro,
                        "ttm_s": val_report.ttm_s, "fpp": val_report.fpp},
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}
