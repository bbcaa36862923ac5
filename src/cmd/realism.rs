//! `b4c realism`: how close synthetic episodes are to the real ones:
//! per-feature distances per class, the cross-validated AUC of a
//! real-vs-synthetic classifier, TSTR (F-RNN-EL trained on synthetic only,
//! scored on the real events) and TRTS (the real-trained anticipator scored
//! on synthetic episodes). Writes realism.json and realism.md.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::atomic_file::write_atomically;
use anticipator::episode_eval::evaluate_episodes;
use anticipator::features::{extract_f32, FeatureLayout};
use anticipator::model::{load, ModelKind};
use anticipator::paper::report::PaperRow;
use anticipator::paper::rnn_fitter::RnnFitter;
use anticipator::paper::{evaluate, FoldData, Protocol};
use anticipator::realism::{domain_auc, feature_distances, DomainAuc, FeatureDistance};
use anticipator::setting::Setting;
use anticipator::train::data::{augmented_training_set, Event};
use anticipator::Episode;
use anyhow::{bail, Context, Result};
use clap::Args;

use crate::cmd::features::{load_episodes, report_failures, SourceArgs};
use crate::data_dir::default_model_path;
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
    /// Folds of the domain classifier's cross-validation
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Skip TSTR (the one training run)
    #[arg(long)]
    pub no_tstr: bool,
}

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
    let fold = FoldData { fold: 1, train: augmented_training_set(&borrowed), test };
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

fn auc_line(name: &str, a: &DomainAuc) -> String {
    format!(
        "| {name} | {:.3} ± {:.3} | {} | {} | {} |\n",
        a.auc_mean, a.auc_se, a.folds, a.real_sequences, a.synthetic_sequences
    )
}

pub fn run(a: RealismArgs) -> Result<ExitCode> {
    anyhow::ensure!(a.epochs >= 1, "--epochs must be at least 1");
    let synthetic = load_synthetic(&a)?;
    let (real, failures) = load_episodes(&SourceArgs { params: a.params.clone(), episodes: None })?;
    report_failures(&failures);
    let model_path = a.model.clone().unwrap_or_else(default_model_path);
    let model = load(&model_path).with_context(|| format!("cannot load the model {}", model_path.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;

    // Distances over the widest layout (head pose and the face-13 dims).
    let distances = feature_distances(&real, &synthetic, FeatureLayout::HeadPose16)?;
    let auc_face13 = domain_auc(&real, &synthetic, FeatureLayout::Face13, a.folds, a.seed)?;
    let auc_head16 = domain_auc(&real, &synthetic, FeatureLayout::HeadPose16, a.folds, a.seed)?;
    let trts = evaluate_episodes(&model, &synthetic, model.threshold())?;
    let tstr_row = if a.no_tstr { None } else { Some(tstr(&a, &real, &synthetic)?) };

    let count = |eps: &[Episode]| {
        let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
        for e in eps {
            *by.entry(e.maneuver.name()).or_default() += 1;
        }
        by
    };
    let json = serde_json::json!({
        "command": super::train::command_line(),
        "setting": SETTING.name(),
        "real_episodes": count(&real),
        "synthetic_episodes": count(&synthetic),
        "auc": {"face13": auc_face13, "head_pose16": auc_head16},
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
    });

    let mut md = String::from("# b4c realism: synthetic against real episodes\n\n");
    let _ = writeln!(md, "Command: `{}`.\n", super::train::command_line());
    let _ = writeln!(md, "Real episodes: {:?}. Synthetic episodes: {:?}.\n", count(&real), count(&synthetic));
    md.push_str("## Summary\n\n| measure | value | target |\n|---|---|---|\n");
    if let Some(r) = &tstr_row {
        let _ = writeln!(md, "| TSTR F1 (F-RNN-EL trained on synthetic, `{}`, real events) | {:.3} (Pr {:.3}, Re {:.3}, TTM {:.2} s, fpp {:.3}) | ≥ 0.55 |", SETTING.name(), r.f1.mean, r.pr.mean, r.re.mean, r.ttm_s.mean, r.fpp.mean);
    }
    let t = &trts.report;
    let _ = writeln!(md, "| TRTS F1 (shipped `{}` model on synthetic) | {:.3} (Pr {:.3}, Re {:.3}, TTM {:.2} s, fpp {:.3}) | ≥ 0.60 |", model.card().setting.name(), t.f1_macro, t.pr_macro, t.re_macro, t.ttm_s, t.fpp);
    let _ = writeln!(md, "| real-vs-synthetic AUC, face13 | {:.3} ± {:.3} | ≤ 0.75 |", auc_face13.auc_mean, auc_face13.auc_se);
    let _ = writeln!(md, "| real-vs-synthetic AUC, head_pose16 | {:.3} ± {:.3} | ≤ 0.75 |", auc_head16.auc_mean, auc_head16.auc_se);
    let _ = writeln!(md, "\n## Domain classifier\n\n{}; {}-fold stratified cross-validation, synthetic as the positive class.\n", auc_face13.classifier, auc_face13.folds);
    md.push_str("| layout | AUC | folds | real | synthetic |\n|---|---|---|---|---|\n");
    md.push_str(&auc_line("face13", &auc_face13));
    md.push_str(&auc_line("head_pose16", &auc_head16));
    distances_md(&mut md, &distances);

    write_atomically(&a.out.join("realism.json"), (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    write_atomically(&a.out.join("realism.md"), md.as_bytes())?;
    let summary = serde_json::json!({
        "tstr_f1": tstr_row.as_ref().map(|r| r.f1.mean),
        "trts_f1": trts.report.f1_macro,
        "auc_face13": auc_face13.auc_mean,
        "auc_head_pose16": auc_head16.auc_mean,
        "out": a.out.display().to_string(),
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}
