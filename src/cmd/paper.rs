//! `b4c paper`: the RNN rows of the paper's Tables I-III on the published
//! folds under two protocols, and the same models on drive-grouped folds of
//! our own features; `paper.json` and `paper.md`.
//!
//! Other model families join by implementing
//! `anticipator::train::paper::Fitter` and adding a line to [`fitters`].

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anticipator::features::episode_windows;
use anticipator::import::fold_pickle::{fold_dirs, read_fold};
use anticipator::import::params_mat::{list_params_files, read_params_file};
use anticipator::model::ModelKind;
use anticipator::scoring::Setting;
use anticipator::splits::{grouped_stratified_split, Split, SplitEvent};
use anticipator::train::paper::{evaluate, grouped_folds, markdown_table, FoldData, Fitter, PaperRow, Protocol};
use anticipator::train::{events_from_split, RnnFitter};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::data_dir;

#[derive(Args)]
pub struct PaperArgs {
    /// The Brain4Cars folder holding folds/ and params/ [default: $B4C_DATA or ../shared/data/brain4cars]
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Where to write paper.json, paper.md and the figures (PNG)
    #[arg(long, required_unless_present = "plots_from")]
    pub out: Option<PathBuf>,
    /// Redraw the figures (and paper.md) from DIR/paper.json, without training
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub plots_from: Option<PathBuf>,
    /// Models, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "s-rnn,f-rnn-ul,f-rnn-el,f-rnn-el+")]
    pub models: Vec<ModelKind>,
    /// Published settings, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "lane,turns,all,all_new_features")]
    pub settings: Vec<Setting>,
    /// Protocols on the published folds, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "reference,validation")]
    pub protocols: Vec<ProtocolArg>,
    /// Epochs per training run [default: each model's]
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Use only the first N folds
    #[arg(long)]
    pub max_folds: Option<usize>,
    /// Skip the drive-grouped table
    #[arg(long)]
    pub no_grouped: bool,
    /// Skip the published-folds table
    #[arg(long)]
    pub no_published: bool,
    /// A split written by `b4c split` for the grouped table [default: a fresh 5-fold split]
    #[arg(long)]
    pub split: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 0.2)]
    pub validation_fraction: f64,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    // --- baselines (issue 4) ---
    /// Baselines of Tables I-II, comma-separated (chance, svm, random-forest, hmm-e, hmm-f, hmm-e+f, iohmm, aio-hmm; also iohmm+px, aio-hmm+px)
    #[arg(long, value_delimiter = ',', default_value = "chance,svm,random-forest,hmm-e,hmm-f,hmm-e+f,iohmm,aio-hmm")]
    pub baselines: Vec<anticipator::baselines::BaselineKind>,
    /// Skip the baselines
    #[arg(long)]
    pub no_baselines: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ProtocolArg {
    Reference,
    Validation,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Self {
        match p {
            ProtocolArg::Reference => Protocol::Reference,
            ProtocolArg::Validation => Protocol::Validation,
        }
    }
}

/// Every model family of the report, given the epoch hook.
fn fitters<'a>(a: &PaperArgs, on_epoch: &'a dyn Fn(usize, usize, f64)) -> Vec<Box<dyn Fitter + 'a>> {
    let mut out: Vec<Box<dyn Fitter + 'a>> = Vec::new();
    for &kind in &a.models {
        let cfg = super::train::config(kind, Setting::All, a.epochs, None, a.seed, a.threads);
        out.push(Box::new(RnnFitter { cfg, on_epoch }));
    }
    // Baselines: push their Fitter here, one line each.
    // --- baselines (issue 4) ---
    if !a.no_baselines {
        let config = anticipator::baselines::BaselineConfig { seed: a.seed, ..Default::default() };
        for &kind in &a.baselines {
            out.push(Box::new(anticipator::baselines::BaselineFitter::new(kind, config.clone())));
        }
    }
    out
}

fn published_folds(root: &std::path::Path, setting: Setting, max: usize) -> Result<Vec<FoldData>> {
    let dirs = fold_dirs(&root.join("folds").join(setting.name()))?;
    if dirs.is_empty() {
        bail!("no folds for {setting} under {}", root.display());
    }
    dirs.iter()
        .take(max)
        .enumerate()
        .map(|(i, d)| {
            let f = read_fold(d)?;
            let test = events_from_split(&f.test, setting).map_err(anyhow::Error::msg)?;
            Ok(FoldData { fold: i + 1, train: f.train.sequences, test })
        })
        .collect()
}

pub fn run(a: PaperArgs) -> Result<ExitCode> {
    if let Some(dir) = &a.plots_from {
        return plots_from(dir);
    }
    let out = a.out.clone().context("--out is required")?;
    let root = match &a.data {
        Some(d) => d.clone(),
        None => data_dir::brain4cars_root()?,
    };
    data_dir::require_dir(&root, "--data")?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let started = Instant::now();
    let max_folds = a.max_folds.unwrap_or(usize::MAX);
    let multi = MultiProgress::new();
    let style = ProgressStyle::with_template("{prefix:>8} [{bar:30}] {pos}/{len} {wide_msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    let rows_bar = multi.add(ProgressBar::new(0));
    rows_bar.set_style(style.clone());
    rows_bar.set_prefix("rows");
    let epoch_bar = multi.add(ProgressBar::new(0));
    epoch_bar.set_style(style);
    epoch_bar.set_prefix("epochs");
    let on_epoch = |fold: usize, epoch: usize, loss: f64| {
        if epoch == 1 {
            epoch_bar.reset();
        }
        epoch_bar.set_position(epoch as u64);
        epoch_bar.set_message(format!("fold {fold} loss {loss:.4}"));
    };
    let epochs_per_run = a.epochs.unwrap_or(TrainConfigDefaults::epochs());
    epoch_bar.set_length(epochs_per_run as u64);
    let fitters = fitters(&a, &on_epoch);
    let protocols: Vec<Protocol> = a.protocols.iter().map(|&p| p.into()).collect();
    let grouped_settings: Vec<Setting> = if a.no_grouped { Vec::new() } else { a.settings.clone() };
    let published_settings: Vec<Setting> = if a.no_published { Vec::new() } else { a.settings.clone() };
    rows_bar.set_length((fitters.len() * (published_settings.len() * protocols.len() + grouped_settings.len())) as u64);
    let mut rows: Vec<PaperRow> = Vec::new();
    for &setting in &published_settings {
        let folds = published_folds(&root, setting, max_folds)?;
        for f in &fitters {
            for &protocol in &protocols {
                rows_bar.set_message(format!("published {setting} {} {}", f.name(), protocol.name()));
                let row = evaluate(f.as_ref(), setting, "published", &folds, protocol, a.validation_fraction, a.seed)?;
                rows_bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                rows_bar.inc(1);
            }
        }
    }
    let mut split_note = String::new();
    if !grouped_settings.is_empty() {
        let (episodes, split, note) = grouped_inputs(&root, a.split.as_deref())?;
        split_note = note;
        for &setting in &grouped_settings {
            let folds: Vec<FoldData> = grouped_folds(&episodes, setting, &split).into_iter().take(max_folds).collect();
            for f in &fitters {
                rows_bar.set_message(format!("grouped {setting} {}", f.name()));
                let row = evaluate(f.as_ref(), setting, "grouped", &folds, Protocol::Validation, a.validation_fraction, a.seed)?;
                rows_bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                rows_bar.inc(1);
            }
        }
    }
    epoch_bar.finish_and_clear();
    rows_bar.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();
    let meta = serde_json::json!({
        "command": super::train::command_line(),
        "data": root.display().to_string(),
        "seed": a.seed,
        "epochs": epochs_per_run,
        "validation_fraction": a.validation_fraction,
        "threads": a.threads,
        "elapsed_s": elapsed_s,
        "b4c_version": env!("CARGO_PKG_VERSION"),
        "grouped_split": split_note,
    });
    let json = serde_json::json!({"meta": meta, "rows": rows});
    std::fs::write(out.join("paper.json"), serde_json::to_string_pretty(&json)? + "\n")?;
    let figures = crate::paper_plots::write_figures(&rows, &out)?;
    std::fs::write(out.join("paper.md"), render(&rows, &meta) + &crate::paper_plots::markdown(&figures))?;
    println!("{} rows in {elapsed_s:.0} s; wrote {}/paper.json, paper.md and {} figures", rows.len(), out.display(), figures.len());
    Ok(ExitCode::SUCCESS)
}

/// `--plots-from DIR`: the figures and paper.md again from DIR/paper.json.
fn plots_from(dir: &std::path::Path) -> Result<ExitCode> {
    let path = dir.join("paper.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let rows: Vec<PaperRow> = serde_json::from_value(json.get("rows").cloned().unwrap_or_default())
        .with_context(|| format!("{}: `rows` is not a list of paper rows", path.display()))?;
    let meta = json.get("meta").cloned().unwrap_or_default();
    let figures = crate::paper_plots::write_figures(&rows, dir)?;
    std::fs::write(dir.join("paper.md"), render(&rows, &meta) + &crate::paper_plots::markdown(&figures))?;
    println!("{} rows; wrote {} figures and paper.md to {}", rows.len(), figures.len(), dir.display());
    Ok(ExitCode::SUCCESS)
}

/// Default epochs of the RNN models (for the progress bar).
struct TrainConfigDefaults;
impl TrainConfigDefaults {
    fn epochs() -> usize {
        anticipator::train::TrainConfig::new(ModelKind::FRnnEl, Setting::All).epochs
    }
}

fn summary(r: &PaperRow) -> String {
    format!(
        "{:<9} {:<17} {:<9} {:<10} F1 {:.1} ± {:.1}  Pr {:.1}  Re {:.1}  TTM {:.2}  fpp {:.1}",
        r.table,
        r.setting,
        r.model,
        r.protocol.name(),
        100.0 * r.f1.mean,
        100.0 * r.f1.se,
        100.0 * r.pr.mean,
        100.0 * r.re.mean,
        r.ttm_s.mean,
        100.0 * r.fpp.mean
    )
}

/// Episodes from params/ and the grouped split (given or made).
fn grouped_inputs(root: &std::path::Path, split: Option<&std::path::Path>) -> Result<(Vec<anticipator::Episode>, Split, String)> {
    let (files, failures) = list_params_files(&root.join("params"))?;
    if !failures.is_empty() {
        bail!("{} params files could not be listed: {}", failures.len(), failures[0]);
    }
    let episodes = files.iter().map(read_params_file).collect::<Result<Vec<_>, _>>()?;
    let (split, note) = match split {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            (Split::from_json(&text)?, format!("from {}", p.display()))
        }
        None => {
            let usable: Vec<SplitEvent> = episodes
                .iter()
                .filter(|ep| !episode_windows(ep).is_empty())
                .map(|ep| SplitEvent::new(&ep.id, ep.maneuver))
                .collect();
            (grouped_stratified_split(&usable, 5)?, "fresh 5-fold drive-grouped split (as `b4c split`)".into())
        }
    };
    Ok((episodes, split, note))
}

fn render(rows: &[PaperRow], meta: &serde_json::Value) -> String {
    let published: Vec<PaperRow> = rows.iter().filter(|r| r.table == "published").cloned().collect();
    let grouped: Vec<PaperRow> = rows.iter().filter(|r| r.table == "grouped").cloned().collect();
    let mut md = String::from("# b4c paper: the recurrent anticipators on the Brain4Cars data\n\n");
    md.push_str(&format!(
        "Command: `{}`; seed {}; {} epochs per run; {:.0} s.\n\
         Pr, Re and F1 are macro averages over the maneuver classes (as the paper's tables), \
         mean ± standard error over folds; fpp is the fraction of driving-straight events \
         predicted as a maneuver (Table II). Threshold grid 0.15..0.95.\n",
        meta["command"].as_str().unwrap_or(""),
        meta["seed"],
        meta["epochs"],
        meta["elapsed_s"].as_f64().unwrap_or(0.0)
    ));
    if !published.is_empty() {
        md.push_str(
            "\n## Table 1: published folds (Tables I, II and III of the paper)\n\n\
             `reference`: checkpoint and threshold picked on the test fold, as the paper did. \
             `validation`: picked on events held out of the training fold (whole events, their \
             augmented copies with them); the test fold is scored once.\n",
        );
        md.push_str(&markdown_table(&published, true));
    }
    if !grouped.is_empty() {
        md.push_str(&format!(
            "\n## Table 2: drive-grouped 5-fold CV on our features (validation protocol)\n\n\
             Features from our extractor on `params/`; folds grouped by drive ({}), so no drive \
             is on both sides, and every fold has its own test events (the published five folds \
             share one test set). The honest headline.\n",
            meta["grouped_split"].as_str().unwrap_or("")
        ));
        md.push_str(&markdown_table(&grouped, false));
    }
    md
}
