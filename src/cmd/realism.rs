//! `b4c realism`: how close synthetic episodes are to the real ones:
//! per-feature distances per class, real-vs-synthetic classifiers
//! (logistic and random forest) and each summary feature alone, TSTR
//! (F-RNN-EL trained on synthetic only, scored on the real events) and TRTS
//! (the real-trained anticipator scored on synthetic episodes, beside its
//! score on the real events it was not trained on), each against the
//! targets of issue 18; and the calibration round trip
//! ([`super::realism_round_trip`]). Writes realism.json and realism.md.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anticipator::atomic_file::write_atomically;
use anticipator::episode_eval::evaluate_episodes;
use anticipator::features::{extract_f32, FeatureLayout};
use anticipator::import::fold_pickle::read_fold;
use anticipator::model::{load, Model, ModelKind};
use anticipator::paper::folds::events_from_split;
use anticipator::paper::report::PaperRow;
use anticipator::paper::rnn_fitter::RnnFitter;
use anticipator::paper::{evaluate, FoldData, Protocol};
use anticipator::realism::{
    feature_distances, forest_auc, logistic_auc, real_fold, single_feature_aucs, top_separating, unseen_drive_events, DomainAuc, FeatureDistance, ForestAuc,
    ForestConfig, RealFold, Sequences, SingleFeatureAuc, TrainingOverlap,
};
use anticipator::scoring::score;
use anticipator::sequence_model::SequenceModel;
use anticipator::setting::Setting;
use anticipator::train::data::{augmented_training_set, Event};
use anticipator::class_mix::at_mix;
use anticipator::{Episode, Maneuver};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;

use crate::cmd::features::{load_episodes, report_failures, SourceArgs};
use crate::data_dir::{self, default_model_path};
use crate::progress;

#[derive(Args)]
pub struct RealismArgs {
    /// Brain4Cars params/ folder: the real events [default: <data>/params]
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// A folder of synthetic episode MCAP files (`b4c generate`), searched recursively
    #[arg(long)]
    pub synthetic: Option<PathBuf>,
    /// Simulated runs (`b4c run --out`) whose cut episodes join the synthetic set; repeatable
    #[arg(long = "run")]
    pub runs: Vec<PathBuf>,
    /// Where to write realism.json and realism.md
    #[arg(long)]
    pub out: PathBuf,
    /// The real-trained anticipator for TRTS [default: the shipped one]
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Epochs of the TSTR training run
    #[arg(long, default_value_t = 300)]
    pub epochs: usize,
    /// Folds of the domain classifiers' cross-validation
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// Trees of the random-forest domain classifier
    #[arg(long, default_value_t = 100)]
    pub trees: u16,
    /// Compare against the real events of this drive-grouped fold only
    /// (1-based, 1 to --real-folds): the split `b4c split --folds N` makes
    /// and prints (fold K there is `"fold": K-1` in its JSON), over the real
    /// events with at least one window, as `b4c calibrate --holdout-fold K`
    /// holds it out. [default: every real event]
    #[arg(long)]
    pub real_fold: Option<usize>,
    /// Number of drive-grouped folds --real-fold picks from
    #[arg(long, default_value_t = 5, requires = "real_fold")]
    pub real_folds: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Skip TSTR (the one training run)
    #[arg(long)]
    pub no_tstr: bool,
}

/// Rows of the round trip in realism.md (all of them are in the JSON).
const ROUND_TRIP_ROWS: usize = 30;

/// The setting the report is about (the "realism on `all`").
const SETTING: Setting = Setting::All;

fn load_synthetic(a: &RealismArgs) -> Result<Vec<Episode>> {
    let mut episodes = Vec::new();
    if let Some(dir) = &a.synthetic {
        let (eps, failures) = load_episodes(&SourceArgs { params: None, episodes: Some(dir.clone()) })?;
        report_failures(&failures);
        if !failures.is_empty() {
            bail!("{} synthetic episode file(s) could not be read", failures.len());
        }
        episodes.extend(eps);
    }
    for run in &a.runs {
        let file = sim::record::read_run(run).with_context(|| format!("cannot read the run {}", run.display()))?;
        episodes.extend(file.episodes);
    }
    if episodes.is_empty() {
        bail!("no synthetic episodes: give --synthetic DIR (from `b4c generate`) or --run FILE (from `b4c run --out`)");
    }
    Ok(episodes)
}

/// Every real event, or the ones of `--real-fold`.
fn load_real(a: &RealismArgs) -> Result<(Vec<Episode>, Option<RealFold>)> {
    let (real, failures) = load_episodes(&SourceArgs { params: a.params.clone(), episodes: None })?;
    report_failures(&failures);
    match a.real_fold {
        None => Ok((real, None)),
        Some(k) => {
            let (kept, info) = real_fold(real, a.real_folds, k)?;
            Ok((kept, Some(info)))
        }
    }
}

/// TSTR: one training run on every synthetic episode (checkpoint and
/// threshold picked on synthetic events held out of it), then the real
/// events scored once: the validation protocol with synthetic training.
fn tstr(a: &RealismArgs, real: &[Episode], synthetic: &[Episode]) -> Result<PaperRow> {
    let classes = SETTING.classes();
    let layout = SETTING.feature_layout();
    let train_events: Vec<(u8, Vec<Vec<f32>>)> = synthetic
        .iter()
        .filter_map(|ep| {
            let k = classes.iter().position(|&c| c == ep.maneuver)?;
            let f = extract_f32(ep, layout);
            (!f.is_empty()).then_some(((k + 1) as u8, f))
        })
        .collect();
    let borrowed: Vec<(u8, &[Vec<f32>])> = train_events.iter().map(|(l, f)| (*l, f.as_slice())).collect();
    let test: Vec<Event> = real
        .iter()
        .filter(|ep| classes.contains(&ep.maneuver))
        .filter_map(|ep| {
            let f = extract_f32(ep, layout);
            (!f.is_empty()).then_some(Event { features: f, actual: ep.maneuver })
        })
        .collect();
    let fold = FoldData { fold: 1, train: augmented_training_set(&borrowed), test, train_drives: None };
    let pb = progress::bar(a.epochs as u64, "TSTR");
    let on_epoch = |_fold: usize, epoch: usize, loss: f64| {
        pb.set_position(epoch as u64);
        pb.set_message(format!("loss {loss:.4}"));
    };
    let cfg = super::train::config(ModelKind::FRnnEl, SETTING, Some(a.epochs), None, a.seed, a.threads);
    let fitter = RnnFitter { cfg, on_epoch: &on_epoch };
    let row = evaluate(&fitter, SETTING, "tstr", &[fold], Protocol::Validation, 0.2, a.seed)?;
    pb.finish_and_clear();
    Ok(row)
}

/// The anticipator on real events it was not trained on, the yardstick of
/// TRTS: the test side of the published fold its card names (the shipped
/// model: `folds/all_new_features/fold_1`, the "real test fold 1"),
/// at its own threshold, as `b4c eval` scores it.
#[derive(Debug, Clone, Serialize)]
struct RealReference {
    source: String,
    events: u64,
    pr: f64,
    re: f64,
    f1: f64,
    ttm_s: f64,
    fpp: f64,
}

/// `<setting>/fold_<k>` from a card's `brain4cars folds/<setting>/fold_<k>`.
fn published_fold_of(data: &str) -> Option<&str> {
    let rest = data.strip_prefix("brain4cars folds/")?;
    let (setting, fold) = rest.split_once('/')?;
    let is_name = !setting.is_empty() && setting.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_');
    (is_name && fold.strip_prefix("fold_").is_some_and(|k| k.parse::<usize>().is_ok())).then_some(rest)
}

/// The card's own test figures, if it has them; `why` says why these.
fn card_reference(card: &anticipator::model::ModelCard, why: &str) -> Option<RealReference> {
    let get = |k: &str| card.metrics.get(&format!("test.{k}")).copied();
    let (f1, fpp) = (get("f1")?, get("fpp")?);
    Some(RealReference {
        source: format!("model card test.* ({why})"),
        events: get("events").unwrap_or(0.0) as u64,
        pr: get("pr").unwrap_or(f64::NAN),
        re: get("re").unwrap_or(f64::NAN),
        f1,
        ttm_s: get("ttm_s").unwrap_or(f64::NAN),
        fpp,
    })
}

/// The model scored on the test side of published fold `rel`.
fn fold_reference(model: &Model, rel: &str) -> Result<RealReference> {
    let setting = model.card().setting;
    let dir = data_dir::or_default(None, "folds")?.join(rel);
    data_dir::require_dir(&dir, "the model's published fold")?;
    let fold = read_fold(&dir)?;
    let events = events_from_split(&fold.test, setting).map_err(anyhow::Error::msg)?;
    let probs = events
        .iter()
        .enumerate()
        .map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).with_context(|| format!("{}: test event {i}", dir.display())))
        .collect::<Result<Vec<_>>>()?;
    let r = score(&probs, setting.classes(), model.threshold())?;
    Ok(RealReference { source: format!("folds/{rel} test side"), events: r.events, pr: r.pr_macro, re: r.re_macro, f1: r.f1_macro, ttm_s: r.ttm_s, fpp: r.fpp })
}

fn real_reference(model: &Model) -> Option<RealReference> {
    let card = model.card();
    let Some(rel) = published_fold_of(&card.provenance.data) else {
        return card_reference(card, &format!("trained on {}", card.provenance.data));
    };
    match fold_reference(model, rel) {
        Ok(r) => Some(r),
        Err(e) => {
            // The report is still worth writing; the source says which figure it holds.
            eprintln!("warning: cannot score the model on folds/{rel}: {e:#}; using its card's test figures");
            card_reference(card, &format!("folds/{rel} not scored: {e:#}"))
        }
    }
}

/// The model on the real events of drives its training fold holds none of
/// (`anticipator::realism::unseen_drive_events`): drives as new to it as
/// every synthetic one, where the published test side shares drives with
/// the training side. Scored as TRTS is, at the model's threshold, beside
/// TRTS itself, in all and by how much of the 6 s was tracked: the
/// published folds hold hardly any late-tracked event, so the model never
/// trained on one, and a fifth of the real events are late-tracked.
#[derive(Debug, Clone, Serialize)]
struct UnseenReference {
    source: String,
    overlap: TrainingOverlap,
    strata: Vec<Stratum>,
}

/// One group of events, real (unseen drives) and synthetic.
#[derive(Debug, Clone, Serialize)]
struct Stratum {
    events: &'static str,
    real: Option<Scores>,
    synthetic: Option<Scores>,
}

#[derive(Debug, Clone, Serialize)]
struct Scores {
    events: u64,
    pr: f64,
    re: f64,
    f1: f64,
    ttm_s: f64,
    fpp: f64,
    /// The real events' F1 with their classes weighted to the synthetic
    /// group's shares (the paper's precision falls with the share of
    /// straight events); `None` on the synthetic side.
    f1_at_synthetic_mix: Option<f64>,
    /// Each maneuver's recall, and its events.
    per_class: Vec<ClassRecall>,
}

#[derive(Debug, Clone, Serialize)]
struct ClassRecall {
    maneuver: Maneuver,
    events: u64,
    recall: f64,
}

/// Windows of an event tracked from at least 6 s before its maneuver.
const FULL_WINDOWS: usize = 7;

type Scored = (Vec<Vec<f32>>, Maneuver);

fn strata_of(scored: &[Scored]) -> [(&'static str, Vec<Scored>); 3] {
    let pick = |keep: &dyn Fn(usize) -> bool| scored.iter().filter(|(p, _)| keep(p.len())).cloned().collect::<Vec<_>>();
    [
        ("all", scored.to_vec()),
        ("tracked 6 s (7 windows)", pick(&|n| n >= FULL_WINDOWS)),
        ("tracked late (fewer windows)", pick(&|n| n < FULL_WINDOWS)),
    ]
}

fn scores(set: &[Scored], classes: &[Maneuver], threshold: f32, mix_of: Option<&[Scored]>) -> Result<Option<Scores>> {
    if set.is_empty() {
        return Ok(None);
    }
    let r = score(set, classes, threshold)?;
    let f1_at_synthetic_mix = mix_of.and_then(|other| {
        let mix: Vec<(Maneuver, u64)> = classes.iter().map(|&c| (c, other.iter().filter(|(_, m)| *m == c).count() as u64)).collect();
        at_mix(&r.confusion, &mix).map(|m| m.f1_macro)
    });
    let per_class = r.per_class.iter().map(|c| ClassRecall { maneuver: c.maneuver, events: c.actual, recall: c.recall }).collect();
    Ok(Some(Scores { events: r.events, pr: r.pr_macro, re: r.re_macro, f1: r.f1_macro, ttm_s: r.ttm_s, fpp: r.fpp, f1_at_synthetic_mix, per_class }))
}

fn unseen_reference(
    model: &Model,
    real: &[Episode],
    on_real: &[anticipator::episode_eval::EpisodeProbs],
    trts: &[anticipator::episode_eval::EpisodeProbs],
) -> Result<Option<UnseenReference>> {
    let card = model.card();
    let Some(rel) = published_fold_of(&card.provenance.data) else { return Ok(None) };
    let dir = data_dir::or_default(None, "folds")?.join(rel);
    data_dir::require_dir(&dir, "the model's published fold")?;
    let fold = read_fold(&dir)?;
    let classes = card.setting.classes();
    let layout = model.layout();
    // The events the model was scored on (`on_real`), by their first window.
    let scored_ids: std::collections::BTreeSet<&str> = on_real.iter().map(|e| e.id.as_str()).collect();
    let firsts: Vec<(&str, Vec<f32>)> = real
        .iter()
        .filter(|ep| scored_ids.contains(ep.id.as_str()))
        .filter_map(|ep| extract_f32(ep, layout).into_iter().next().map(|w| (ep.id.as_str(), w)))
        .collect();
    let borrowed: Vec<(&str, &[f32])> = firsts.iter().map(|(id, w)| (*id, w.as_slice())).collect();
    let (unseen, overlap) = unseen_drive_events(&borrowed, &fold.train.sequences);
    let unseen: std::collections::BTreeSet<&str> = unseen.into_iter().collect();
    let real_scored: Vec<Scored> = on_real.iter().filter(|e| unseen.contains(e.id.as_str())).map(|e| (e.step_probs.clone(), e.actual)).collect();
    if real_scored.is_empty() {
        return Ok(None);
    }
    let syn_scored: Vec<Scored> = trts.iter().map(|e| (e.step_probs.clone(), e.actual)).collect();
    let threshold = model.threshold();
    let strata = strata_of(&real_scored)
        .into_iter()
        .zip(strata_of(&syn_scored))
        .map(|((events, r), (_, s))| {
            Ok(Stratum { events, real: scores(&r, classes, threshold, Some(&s))?, synthetic: scores(&s, classes, threshold, None)? })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Some(UnseenReference { source: format!("real events of the drives folds/{rel} does not train on"), overlap, strata }))
}

/// The domain classifiers and single-feature figures.
struct Domain {
    logistic: [DomainAuc; 2],
    forest: [ForestAuc; 2],
    single: Vec<SingleFeatureAuc>,
    forest_s: f64,
}

const LAYOUTS: [FeatureLayout; 2] = [FeatureLayout::Face13, FeatureLayout::HeadPose16];

fn domain(a: &RealismArgs, real: &[Episode], synthetic: &[Episode]) -> Result<Domain> {
    let seqs = [Sequences::new(real, synthetic, LAYOUTS[0])?, Sequences::new(real, synthetic, LAYOUTS[1])?];
    let logistic = [logistic_auc(&seqs[0], a.folds, a.seed)?, logistic_auc(&seqs[1], a.folds, a.seed)?];
    let cfg = ForestConfig { trees: a.trees, max_depth: None, seed: a.seed };
    let t = Instant::now();
    let forest = [forest_auc(&seqs[0], a.folds, a.seed, &cfg)?, forest_auc(&seqs[1], a.folds, a.seed, &cfg)?];
    let forest_s = t.elapsed().as_secs_f64();
    // head_pose16's summaries hold every feature of face13 too.
    let single = single_feature_aucs(&seqs[1]);
    Ok(Domain { logistic, forest, single, forest_s })
}

/// One row of the summary table: a measure, its figure and the target.
#[derive(Debug, Clone, Serialize)]
struct Target {
    measure: String,
    value: Option<f64>,
    target: String,
    /// `None`: not measured (TSTR skipped, no real reference).
    pass: Option<bool>,
}

fn at_most(measure: String, value: Option<f64>, limit: f64) -> Target {
    Target { measure, value, target: format!("≤ {limit:.2}"), pass: value.map(|v| v <= limit) }
}

fn at_least(measure: String, value: Option<f64>, limit: f64) -> Target {
    Target { measure, value, target: format!("≥ {limit:.2}"), pass: value.map(|v| v >= limit) }
}

/// Issue 18's targets, keyed as realism.json's `targets`.
fn targets(d: &Domain, tstr: Option<&PaperRow>, trts: &anticipator::scoring::Report, real: Option<&RealReference>) -> Vec<(&'static str, Target)> {
    let top = top_separating(&d.single, 1);
    let single_name = top.first().map_or("none".to_string(), |s| s.feature.clone());
    vec![
        ("logistic_auc_face13", at_most("real-vs-synthetic AUC, logistic, face13".into(), Some(d.logistic[0].auc_mean), 0.70)),
        ("logistic_auc_head_pose16", at_most("real-vs-synthetic AUC, logistic, head_pose16".into(), Some(d.logistic[1].auc_mean), 0.70)),
        ("forest_auc_face13", at_most("real-vs-synthetic AUC, random forest, face13".into(), Some(d.forest[0].auc.auc_mean), 0.80)),
        ("forest_auc_head_pose16", at_most("real-vs-synthetic AUC, random forest, head_pose16".into(), Some(d.forest[1].auc.auc_mean), 0.80)),
        ("max_single_feature_auc", at_most(format!("largest single-feature AUC, max(AUC, 1-AUC) (`{single_name}`)"), top.first().map(|s| s.separation), 0.65)),
        ("tstr_f1", at_least(format!("TSTR F1 (F-RNN-EL trained on synthetic, `{}`, real events)", SETTING.name()), tstr.map(|r| r.f1.mean), 0.70)),
        ("trts_f1", at_least("TRTS F1 (the real-trained model on synthetic)".into(), Some(trts.f1_macro), 0.78)),
        (
            "trts_fpp_gap",
            at_most(
                format!("TRTS fpp {:.3} against the model's real fpp {}: absolute difference", trts.fpp, real.map_or("(none)".to_string(), |r| format!("{:.3}", r.fpp))),
                real.map(|r| (trts.fpp - r.fpp).abs()),
                0.05,
            ),
        ),
    ]
}

fn verdict(p: Option<bool>) -> &'static str {
    match p {
        Some(true) => "pass",
        Some(false) => "**fail**",
        None => "not measured",
    }
}

fn summary_md(md: &mut String, targets: &[(&str, Target)]) {
    md.push_str("## Summary (issue 18's targets)\n\n| measure | value | target | verdict |\n|---|---|---|---|\n");
    for (_, t) in targets {
        let v = t.value.map_or("-".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(md, "| {} | {v} | {} | {} |", t.measure, t.target, verdict(t.pass));
    }
}

/// The anticipator's runs the report sets side by side.
struct Runs<'a> {
    model: &'a Model,
    tstr: Option<&'a PaperRow>,
    trts: &'a anticipator::scoring::Report,
    real: Option<&'a RealReference>,
    /// The model on the real events through our extractor, its training
    /// events among them.
    real_extractor: &'a anticipator::scoring::Report,
}

fn anticipator_md(md: &mut String, r: &Runs<'_>) {
    md.push_str("\n## The anticipator, real against synthetic\n\n| run | events | F1 | Pr | Re | TTM (s) | fpp |\n|---|---|---|---|---|---|---|\n");
    let mut row = |name: &str, n: u64, f1: f64, pr: f64, re: f64, ttm: f64, fpp: f64| {
        let _ = writeln!(md, "| {name} | {n} | {f1:.3} | {pr:.3} | {re:.3} | {ttm:.2} | {fpp:.3} |");
    };
    if let Some(x) = r.real {
        row(&format!("model on real events it was not trained on ({})", x.source), x.events, x.f1, x.pr, x.re, x.ttm_s, x.fpp);
    }
    let x = r.real_extractor;
    row("model on the real events through our extractor (its training events among them: optimistic)", x.events, x.f1_macro, x.pr_macro, x.re_macro, x.ttm_s, x.fpp);
    let x = r.trts;
    row(&format!("TRTS: the `{}` model on synthetic, threshold {}", r.model.card().setting.name(), r.model.threshold()), x.events, x.f1_macro, x.pr_macro, x.re_macro, x.ttm_s, x.fpp);
    if let Some(x) = r.tstr {
        let n = x.per_fold.first().map_or(0, |f| f.test_events as u64);
        row("TSTR: F-RNN-EL trained on synthetic, on the real events", n, x.f1.mean, x.pr.mean, x.re.mean, x.ttm_s.mean, x.fpp.mean);
    }
}

/// TRTS beside the model on unseen real drives: what "behaves as on real
/// data" compares when neither side was trained on.
fn unseen_md(md: &mut String, u: Option<&UnseenReference>) {
    let Some(u) = u else { return };
    let o = &u.overlap;
    let _ = writeln!(
        md,
        "\n## The model on real drives it was never trained on\n\n{}: {} of the real events open one of its training sequences, and their {} drives are half seen (the published folds were cut by event); {} events of {} other drives remain, none trained on. Every synthetic drive is new to the model: these are its real counterpart. Real F1 is read at the synthetic group's class mix; TRTS columns are the synthetic episodes.\n",
        u.source, o.trained_events, o.seen_drives, o.unseen_events, o.unseen_drives
    );
    md.push_str("| events | real: n | real Re | real fpp | real F1 | synthetic: n | synthetic Re | synthetic fpp | synthetic F1 |\n|---|---|---|---|---|---|---|---|---|\n");
    let cells = |s: Option<&Scores>, real: bool| match s {
        None => "- | - | - | -".to_string(),
        Some(s) => {
            let f1 = if real { s.f1_at_synthetic_mix.unwrap_or(s.f1) } else { s.f1 };
            format!("{} | {:.3} | {:.3} | {f1:.3}", s.events, s.re, s.fpp)
        }
    };
    for st in &u.strata {
        let _ = writeln!(md, "| {} | {} | {} |", st.events, cells(st.real.as_ref(), true), cells(st.synthetic.as_ref(), false));
    }
    md.push_str("\nRecall by maneuver (events), real unseen drives against synthetic:\n\n| events | maneuver | real | synthetic |\n|---|---|---|---|\n");
    for st in &u.strata {
        let (Some(r), Some(s)) = (&st.real, &st.synthetic) else { continue };
        for (a, b) in r.per_class.iter().zip(&s.per_class) {
            let _ = writeln!(md, "| {} | {} | {:.2} ({}) | {:.2} ({}) |", st.events, a.maneuver.name(), a.recall, a.events, b.recall, b.events);
        }
    }
}

fn auc_line(name: &str, a: &DomainAuc) -> String {
    format!("| {name} | {:.3} ± {:.3} | {} | {} | {} |\n", a.auc_mean, a.auc_se, a.folds, a.real_sequences, a.synthetic_sequences)
}

fn classifiers_md(md: &mut String, d: &Domain) {
    let s = &d.logistic[0];
    let _ = writeln!(
        md,
        "\n## Domain classifiers\n\nSynthetic is the positive class; {}-fold cross-validation, each drive on one side (real: the `<date>_<time>` prefix; generated: seed and scenario), the same folds for both; each sequence summarised as the mean, sd and last window of each feature and its number of windows.\n",
        s.folds
    );
    md.push_str("| classifier, layout | AUC ± se | folds | real | synthetic |\n|---|---|---|---|---|\n");
    for (k, layout) in LAYOUTS.iter().enumerate() {
        md.push_str(&auc_line(&format!("logistic, {}", layout.name()), &d.logistic[k]));
        md.push_str(&auc_line(&format!("random forest, {}", layout.name()), &d.forest[k].auc));
    }
    let _ = writeln!(md, "\nLogistic: {}. Forest: {}.", d.logistic[0].classifier, d.forest[0].auc.classifier);
}

fn separating_md(md: &mut String, d: &Domain) {
    md.push_str("\n## The five features that separate best\n\nBy single-feature AUC (each summary entry alone as the score, over every sequence; AUC > 0.5: synthetic higher), head_pose16 summaries:\n\n");
    md.push_str("| summary feature | AUC | max(AUC, 1-AUC) | real mean ± sd | synthetic mean ± sd |\n|---|---|---|---|---|\n");
    for s in top_separating(&d.single, 5) {
        let _ = writeln!(md, "| {} | {:.3} | {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} |", s.feature, s.auc, s.separation, s.real_mean, s.real_sd, s.synthetic_mean, s.synthetic_sd);
    }
    md.push_str("\nBy the random forest's permutation importance (fall of its held-out AUC when the entry is shuffled among the held-out sequences, mean over folds), head_pose16:\n\n| summary feature | AUC drop |\n|---|---|\n");
    for i in d.forest[1].permutation_importance.iter().take(5) {
        let _ = writeln!(md, "| {} | {:.4} |", i.feature, i.auc_drop);
    }
    md.push_str("\nEvery summary feature alone (head_pose16), in order:\n\n| summary feature | AUC | max(AUC, 1-AUC) |\n|---|---|---|\n");
    for s in &d.single {
        let _ = writeln!(md, "| {} | {:.3} | {:.3} |", s.feature, s.auc, s.separation);
    }
}

fn distances_md(md: &mut String, distances: &[FeatureDistance]) {
    md.push_str("\n## Per-feature distances (real vs synthetic, per class)\n\n");
    md.push_str("W1/sd: Wasserstein-1 distance over windows divided by the real standard deviation; KS: Kolmogorov-Smirnov statistic.\n\n");
    md.push_str("| class | feature | real mean ± sd | synthetic mean ± sd | W1/sd | KS |\n|---|---|---|---|---|---|\n");
    for d in distances {
        let _ = writeln!(
            md,
            "| {} | {} | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.2} | {:.2} |",
            d.class.name(),
            d.feature,
            d.real_mean,
            d.real_sd,
            d.synthetic_mean,
            d.synthetic_sd,
            d.wasserstein_per_sd,
            d.ks
        );
    }
}

fn count(eps: &[Episode]) -> std::collections::BTreeMap<&str, usize> {
    let mut by = std::collections::BTreeMap::new();
    for e in eps {
        *by.entry(e.maneuver.name()).or_default() += 1;
    }
    by
}

fn real_scope(fold: Option<&RealFold>) -> String {
    match fold {
        None => "every real event".into(),
        Some(f) => format!("the real events of drive-grouped fold {} of {} ({} events, {} drives; as `b4c split --folds {}` prints it)", f.fold, f.folds, f.events, f.drives, f.folds),
    }
}

pub fn run(a: RealismArgs) -> Result<ExitCode> {
    anyhow::ensure!(a.epochs >= 1, "--epochs must be at least 1");
    anyhow::ensure!(a.trees >= 1, "--trees must be at least 1");
    if let Some(k) = a.real_fold {
        // Before the slow loading: the same check real_fold makes.
        anyhow::ensure!((1..=a.real_folds).contains(&k), "--real-fold {k}: folds are numbered 1 to {}", a.real_folds);
    }
    crate::out_dir::create(&a.out)?;
    let synthetic = load_synthetic(&a)?;
    let (real, fold) = load_real(&a)?;
    let model_path = a.model.clone().unwrap_or_else(default_model_path);
    let model = load(&model_path).with_context(|| format!("cannot load the model {}", model_path.display()))?;

    // Distances over the widest layout (head pose and the face-13 dims).
    let distances = feature_distances(&real, &synthetic, FeatureLayout::HeadPose16)?;
    let d = domain(&a, &real, &synthetic)?;
    eprintln!("random forests: {:.1} s", d.forest_s);
    let trts = evaluate_episodes(&model, &synthetic, model.threshold())?;
    let real_ref = real_reference(&model);
    let real_extractor = evaluate_episodes(&model, &real, model.threshold())?;
    let unseen = unseen_reference(&model, &real, &real_extractor.scored, &trts.scored).unwrap_or_else(|e| {
        // The report is still worth writing without this row.
        eprintln!("warning: the model on unseen real drives not measured: {e:#}");
        None
    });
    let tstr_row = if a.no_tstr { None } else { Some(tstr(&a, &real, &synthetic)?) };
    // A set too small or one-sided for calibrate's reading (no straight
    // episode, too few frames) still gets the rest of the report.
    let round_trip = super::realism_round_trip::round_trip(&real, &synthetic).map_err(|e| format!("{e:#}"));
    if let Err(why) = &round_trip {
        eprintln!("calibration round trip not measured: {why}");
    }
    let targets = targets(&d, tstr_row.as_ref(), &trts.report, real_ref.as_ref());

    let json = serde_json::json!({
        "command": super::train::command_line(),
        "setting": SETTING.name(),
        "real_fold": fold,
        "real_episodes": count(&real),
        "synthetic_episodes": count(&synthetic),
        "targets": targets.iter().map(|(k, t)| (k.to_string(), serde_json::to_value(t).unwrap_or_default())).collect::<serde_json::Map<_, _>>(),
        "auc": {"face13": d.logistic[0], "head_pose16": d.logistic[1]},
        "forest_auc": {"face13": d.forest[0], "head_pose16": d.forest[1]},
        "single_feature_auc": d.single,
        "top_separating": top_separating(&d.single, 5),
        "real_reference": real_ref,
        "real_extractor": {
            "note": "the model on the real events through our extractor, its training events among them (optimistic)",
            "pr": real_extractor.report.pr_macro, "re": real_extractor.report.re_macro, "f1": real_extractor.report.f1_macro,
            "ttm_s": real_extractor.report.ttm_s, "fpp": real_extractor.report.fpp, "events": real_extractor.report.events,
        },
        "real_unseen_drives": unseen,
        "tstr": tstr_row.as_ref().map(|r| serde_json::json!({
            "model": "f-rnn-el", "protocol": "validation (selection on held-out synthetic events)",
            "pr": r.pr.mean, "re": r.re.mean, "f1": r.f1.mean, "ttm_s": r.ttm_s.mean, "fpp": r.fpp.mean,
            "threshold": r.per_fold.first().map(|f| f.threshold), "candidate": r.per_fold.first().map(|f| f.candidate.clone()),
            "test_events": r.per_fold.first().map(|f| f.test_events),
        })),
        "trts": {
            "model": model_path.display().to_string(), "model_setting": model.card().setting.name(),
            "protocol": "validation (the model's own threshold, picked on real held-out events)",
            "pr": trts.report.pr_macro, "re": trts.report.re_macro, "f1": trts.report.f1_macro,
            "ttm_s": trts.report.ttm_s, "fpp": trts.report.fpp, "events": trts.report.events,
            "too_short": trts.too_short, "per_class": trts.report.per_class,
        },
        "distances": distances,
        "round_trip": match &round_trip {
            Ok(rows) => serde_json::to_value(rows)?,
            Err(why) => serde_json::json!({"not_measured": why}),
        },
    });

    let mut md = String::from("# b4c realism: synthetic against real episodes\n\n");
    let _ = writeln!(md, "Command: `{}`.\n", super::train::command_line());
    let _ = writeln!(md, "Real: {}: {:?}. Synthetic episodes: {:?}.\n", real_scope(fold.as_ref()), count(&real), count(&synthetic));
    summary_md(&mut md, &targets);
    let runs = Runs { model: &model, tstr: tstr_row.as_ref(), trts: &trts.report, real: real_ref.as_ref(), real_extractor: &real_extractor.report };
    anticipator_md(&mut md, &runs);
    unseen_md(&mut md, unseen.as_ref());
    classifiers_md(&mut md, &d);
    separating_md(&mut md, &d);
    distances_md(&mut md, &distances);
    match &round_trip {
        Ok(rows) => super::realism_round_trip::round_trip_md(&mut md, rows, ROUND_TRIP_ROWS),
        Err(why) => {
            let _ = writeln!(md, "## Calibration round trip\n\nNot measured: {why}.\n");
        }
    }

    write_atomically(&a.out.join("realism.json"), (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    write_atomically(&a.out.join("realism.md"), md.as_bytes())?;
    let passed = targets.iter().filter(|(_, t)| t.pass == Some(true)).count();
    let summary = serde_json::json!({
        "tstr_f1": tstr_row.as_ref().map(|r| r.f1.mean),
        "trts_f1": trts.report.f1_macro,
        "trts_fpp": trts.report.fpp,
        "real_fpp": real_ref.as_ref().map(|r| r.fpp),
        "unseen_drives": unseen.as_ref().and_then(|u| u.strata.first()).and_then(|s| s.real.as_ref()).map(|r| serde_json::json!({
            "re": r.re, "fpp": r.fpp, "f1_at_synthetic_mix": r.f1_at_synthetic_mix, "events": r.events,
        })),
        "auc_face13": d.logistic[0].auc_mean,
        "auc_head_pose16": d.logistic[1].auc_mean,
        "forest_auc_face13": d.forest[0].auc.auc_mean,
        "forest_auc_head_pose16": d.forest[1].auc.auc_mean,
        "max_single_feature_auc": top_separating(&d.single, 1).first().map(|s| s.separation),
        "targets_passed": passed,
        "targets": targets.len(),
        "out": a.out.display().to_string(),
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::published_fold_of;

    #[test]
    fn the_published_fold_a_card_names() {
        assert_eq!(published_fold_of("brain4cars folds/all_new_features/fold_1"), Some("all_new_features/fold_1"));
        assert_eq!(published_fold_of("brain4cars params, drive-grouped"), None);
        assert_eq!(published_fold_of("brain4cars folds/all/fold_x"), None);
        assert_eq!(published_fold_of("brain4cars folds//fold_1"), None);
        assert_eq!(published_fold_of("brain4cars folds/../fold_1"), None);
    }
}
