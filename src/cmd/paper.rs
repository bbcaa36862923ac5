//! `b4c paper`: the RNN rows of the paper's Tables I-III on the published
//! folds under two protocols, and the same models on drive-grouped folds of
//! our own features; `paper.json` and `paper.md`.
//!
//! Other model families join by implementing
//! `anticipator::paper::Fitter` and adding a line to [`fitters`].

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anticipator::atomic_file::write_atomically;
use anticipator::features::episode_windows;
use anticipator::import::params_mat::{list_params_files, read_params_file};
use anticipator::model::ModelKind;
use super::paper_models::PaperModel;
use anticipator::paper::folds::{grouped_folds, published_folds};
use anticipator::paper::pretrain::{pretrain, pretrained_name, FineTuneFitter, PretrainInfo, PRETRAINED_SUFFIX};
use anticipator::paper::report::{markdown_table, paired_markdown, PairedDiff, PaperRow};
use anticipator::paper::rnn_fitter::RnnFitter;
use anticipator::paper::{evaluate, FoldData, Fitter, Protocol};
use anticipator::setting::Setting;
use anticipator::splits::{grouped_stratified_split, Split, SplitEvent};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use crate::cmd::features::{load_episodes, report_failures, SourceArgs};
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
    /// Models, comma-separated (also tcn, tcn+: the causal convolution)
    #[arg(long, value_delimiter = ',', default_value = "s-rnn,f-rnn-ul,f-rnn-el,f-rnn-el+")]
    pub models: Vec<PaperModel>,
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
    /// Baselines, comma-separated; by default the rows of Tables I-II
    #[arg(long, value_delimiter = ',', value_parser = crate::model_arg::baseline_parser(), default_values_t = anticipator::baselines::BaselineKind::ALL)]
    pub baselines: Vec<anticipator::baselines::BaselineKind>,
    /// Skip the baselines
    #[arg(long)]
    pub no_baselines: bool,
    /// Skip the deep models (--models): a report of the baselines only
    #[arg(long, conflicts_with = "no_baselines")]
    pub no_deep: bool,
    /// Published settings the baselines run on (the paper's Tables I-II
    /// have no baselines on all_new_features)
    #[arg(long, value_delimiter = ',', default_value = "lane,turns,all")]
    pub baseline_settings: Vec<Setting>,
    /// Also run the baselines on the drive-grouped table
    #[arg(long)]
    pub grouped_baselines: bool,
    /// Train nothing: merge the rows of earlier reports (folders holding a
    /// paper.json, e.g. a published and a grouped run made side by side)
    /// into one report in --out; repeatable
    #[arg(long = "from", conflicts_with_all = ["no_published", "no_grouped"])]
    pub from: Vec<PathBuf>,
    /// Keep the rows an interrupted run already saved in --out/paper.json
    /// (same seed and epochs) and train only the missing ones
    #[arg(long)]
    pub resume: bool,
    // --- synthetic pre-training (issue 18) ---
    /// Synthetic episodes (`b4c generate --out DIR`; .mcap searched
    /// recursively): pre-train each deep model on them once per grouped
    /// setting (checkpoint picked on held-out synthetic drives), fine-tune
    /// from those weights on every grouped fold with the usual schedule, and
    /// add the row "<model> (synthetic pre-trained)" and its paired
    /// per-fold difference from the real-only row
    #[arg(long, value_name = "DIR", conflicts_with_all = ["no_grouped", "no_deep"])]
    pub pretrain_synthetic: Option<PathBuf>,
    /// Epochs of the synthetic pre-training [default: --epochs, else each model's]
    #[arg(long, requires = "pretrain_synthetic")]
    pub pretrain_epochs: Option<usize>,
}

/// Rows saved by an earlier run of the same report, when resuming.
fn saved_rows(a: &PaperArgs, out: &std::path::Path, epochs: usize) -> Result<Vec<PaperRow>> {
    let path = out.join("paper.json");
    if !a.resume || !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    if v["meta"]["seed"] != serde_json::json!(a.seed) || v["meta"]["epochs"] != serde_json::json!(epochs) {
        bail!("{}: saved with seed {} and {} epochs; this run has seed {} and {epochs} epochs, so it cannot resume it", path.display(), v["meta"]["seed"], v["meta"]["epochs"], a.seed);
    }
    let rows: Vec<PaperRow> =
        serde_json::from_value(v["rows"].clone()).with_context(|| format!("{}: `rows` is not a list of paper rows", path.display()))?;
    if a.pretrain_synthetic.is_some() && rows.iter().any(|r| r.model.ends_with(PRETRAINED_SUFFIX)) {
        let (saved, want) = (&v["meta"]["pretrain"], pretrain_key(a, epochs));
        if saved["synthetic"] != want["synthetic"] || saved["epochs"] != want["epochs"] {
            bail!("{}: its pre-trained rows come from {} ({} epochs); this run pre-trains on {} ({} epochs), so it cannot resume it", path.display(), saved["synthetic"], saved["epochs"], want["synthetic"], want["epochs"]);
        }
    }
    Ok(rows)
}

/// What identifies a pre-training run: the synthetic folder and epochs.
fn pretrain_key(a: &PaperArgs, epochs: usize) -> serde_json::Value {
    let dir = a.pretrain_synthetic.as_ref().map(|d| d.display().to_string());
    serde_json::json!({"synthetic": dir, "epochs": a.pretrain_epochs.unwrap_or(epochs)})
}

/// The synthetic episodes of `--pretrain-synthetic`, read as `b4c realism`
/// reads them; none may share an id with a real event, so the
/// pre-training cannot see real data under another folder's name.
fn synthetic_episodes(dir: &std::path::Path, real: &[anticipator::Episode]) -> Result<Vec<anticipator::Episode>> {
    let (episodes, failures) = load_episodes(&SourceArgs { params: None, episodes: Some(dir.to_path_buf()) })?;
    report_failures(&failures);
    if !failures.is_empty() {
        bail!("{} synthetic episode file(s) under {} could not be read", failures.len(), dir.display());
    }
    let real_ids: std::collections::BTreeSet<&str> = real.iter().map(|e| e.id.as_str()).collect();
    if let Some(ep) = episodes.iter().find(|e| real_ids.contains(e.id.as_str())) {
        bail!("{}: episode {} is a real event's id; the synthetic set must hold generated episodes only", dir.display(), ep.id);
    }
    Ok(episodes)
}

/// Each fine-tuned row beside its real-only row: the paired difference.
fn paired_differences(rows: &[PaperRow]) -> Result<Vec<PairedDiff>> {
    let mut out = Vec::new();
    for r in rows {
        let Some(base) = r.model.strip_suffix(PRETRAINED_SUFFIX) else { continue };
        let baseline = rows.iter().find(|b| b.model == base && b.table == r.table && b.setting == r.setting && b.protocol == r.protocol);
        if let Some(b) = baseline {
            out.push(PairedDiff::of(b, r).map_err(anyhow::Error::msg)?);
        }
    }
    Ok(out)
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

/// A model family of the report, and whether it is a baseline (which
/// runs on fewer settings, see `--baseline-settings`).
struct Family<'a> {
    fitter: Box<dyn Fitter + 'a>,
    baseline: bool,
}

impl Family<'_> {
    fn runs_on(&self, a: &PaperArgs, table: &str, setting: Setting) -> bool {
        if !self.baseline {
            return true;
        }
        match table {
            "grouped" => a.grouped_baselines,
            _ => a.baseline_settings.contains(&setting),
        }
    }
}

/// Every model family of the report, given the epoch hook.
fn fitters<'a>(a: &PaperArgs, on_epoch: &'a dyn Fn(usize, usize, f64)) -> Vec<Family<'a>> {
    let mut out: Vec<Family<'a>> = Vec::new();
    let deep = if a.no_deep { &[][..] } else { &a.models[..] };
    for &model in deep {
        out.push(Family { fitter: model.fitter(a.epochs, a.seed, a.threads, on_epoch), baseline: false });
    }
    if !a.no_baselines {
        let config = anticipator::baselines::BaselineConfig { seed: a.seed, ..Default::default() };
        for &kind in &a.baselines {
            let fitter = Box::new(anticipator::baselines::BaselineFitter::new(kind, config.clone()));
            out.push(Family { fitter, baseline: true });
        }
    }
    out
}

/// `--from`: the rows of earlier reports, in the order given, as one.
fn merge(a: &PaperArgs, out: &std::path::Path) -> Result<ExitCode> {
    let mut rows: Vec<PaperRow> = Vec::new();
    let mut commands = Vec::new();
    let mut elapsed_s = 0.0;
    let mut first_meta: Option<serde_json::Value> = None;
    for dir in &a.from {
        let path = dir.join("paper.json");
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        let part: Vec<PaperRow> = serde_json::from_value(v["rows"].clone())
            .with_context(|| format!("{}: `rows` is not a list of paper rows", path.display()))?;
        rows.extend(part);
        commands.push(v["meta"]["command"].as_str().unwrap_or("").to_string());
        elapsed_s += v["meta"]["elapsed_s"].as_f64().unwrap_or(0.0);
        first_meta.get_or_insert(v["meta"].clone());
    }
    let mut meta = first_meta.unwrap_or_else(|| serde_json::json!({}));
    meta["command"] = serde_json::Value::String(commands.join("` + `"));
    meta["elapsed_s"] = serde_json::json!(elapsed_s);
    meta["merged_from"] = serde_json::json!(a.from.iter().map(|d| d.display().to_string()).collect::<Vec<_>>());
    write_report(out, &rows, &meta)
}

/// The finished report: paper.json, the figures, and paper.md linking them.
fn write_report(out: &std::path::Path, rows: &[PaperRow], meta: &serde_json::Value) -> Result<ExitCode> {
    save_report(out, rows, meta)?;
    let figures = crate::paper_plots::write_figures(rows, out)?;
    save_text(out, "paper.md", &(render(rows, meta) + &crate::paper_plots::markdown(&figures)))?;
    println!("{} rows; wrote {}/paper.json, paper.md and {} figures", rows.len(), out.display(), figures.len());
    Ok(ExitCode::SUCCESS)
}

/// `text` as `dir/name`, whole or not at all.
fn save_text(dir: &std::path::Path, name: &str, text: &str) -> Result<()> {
    Ok(write_atomically(&dir.join(name), text.as_bytes())?)
}

/// Writes paper.json and paper.md, each through a temporary file renamed
/// over the old one: called after every row, so an interrupted run keeps
/// every finished row and never leaves a half-written file.
fn save_report(out: &std::path::Path, rows: &[PaperRow], meta: &serde_json::Value) -> Result<()> {
    crate::out_dir::create(out)?;
    let mut json = serde_json::json!({"meta": meta, "rows": rows});
    let paired = paired_differences(rows)?;
    if !paired.is_empty() {
        json["paired"] = serde_json::to_value(&paired)?;
    }
    save_text(out, "paper.json", &(serde_json::to_string_pretty(&json)? + "\n"))?;
    save_text(out, "paper.md", &render(rows, meta))
}

pub fn run(a: PaperArgs) -> Result<ExitCode> {
    if let Some(dir) = &a.plots_from {
        return plots_from(dir);
    }
    let out = a.out.clone().context("--out is required")?;
    if !a.from.is_empty() {
        return merge(&a, &out);
    }
    let root = match &a.data {
        Some(d) => d.clone(),
        None => data_dir::brain4cars_root()?,
    };
    data_dir::require_dir(&root, "--data")?;
    crate::out_dir::create(&out)?;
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
    // Fold 0 is the synthetic pre-training.
    let on_epoch = |fold: usize, epoch: usize, loss: f64| {
        if epoch == 1 {
            epoch_bar.reset();
        }
        epoch_bar.set_position(epoch as u64);
        match fold {
            0 => epoch_bar.set_message(format!("synthetic pre-training loss {loss:.4}")),
            _ => epoch_bar.set_message(format!("fold {fold} loss {loss:.4}")),
        }
    };
    let epochs_per_run = a.epochs.unwrap_or(TrainConfigDefaults::epochs());
    epoch_bar.set_length(epochs_per_run as u64);
    let fitters = fitters(&a, &on_epoch);
    let mut pretrain_runs: Vec<PretrainInfo> = Vec::new();
    let meta = |split_note: &str, complete: bool, runs: &[PretrainInfo]| {
        let mut m = serde_json::json!({
            "command": super::train::command_line(),
            "data": root.display().to_string(),
            "seed": a.seed,
            "epochs": epochs_per_run,
            "validation_fraction": a.validation_fraction,
            "threads": a.threads,
            "elapsed_s": started.elapsed().as_secs_f64(),
            "b4c_version": env!("CARGO_PKG_VERSION"),
            "grouped_split": split_note,
            "complete": complete,
        });
        if a.pretrain_synthetic.is_some() {
            let mut p = pretrain_key(&a, epochs_per_run);
            p["runs"] = serde_json::to_value(runs).unwrap_or_default();
            m["pretrain"] = p;
        }
        m
    };
    let protocols: Vec<Protocol> = a.protocols.iter().map(|&p| p.into()).collect();
    let grouped_settings: Vec<Setting> = if a.no_grouped { Vec::new() } else { a.settings.clone() };
    let published_settings: Vec<Setting> = if a.no_published { Vec::new() } else { a.settings.clone() };
    let row_count: usize = fitters
        .iter()
        .map(|f| {
            let published = published_settings.iter().filter(|&&s| f.runs_on(&a, "published", s)).count();
            let grouped = grouped_settings.iter().filter(|&&s| f.runs_on(&a, "grouped", s)).count();
            published * protocols.len() + grouped
        })
        .sum::<usize>()
        + if a.pretrain_synthetic.is_some() && !a.no_deep { grouped_settings.len() * a.models.iter().filter_map(|m| m.rnn()).count() } else { 0 };
    rows_bar.set_length(row_count as u64);
    let saved = saved_rows(&a, &out, epochs_per_run)?;
    if a.resume && a.pretrain_synthetic.is_some() {
        // The pre-training behind resumed rows stays on record.
        let text = std::fs::read_to_string(out.join("paper.json")).unwrap_or_default();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        pretrain_runs = serde_json::from_value(v["meta"]["pretrain"]["runs"].clone()).unwrap_or_default();
    }
    let saved_row = |table: &str, setting: Setting, model: &str, protocol: Protocol| {
        saved.iter().find(|r| r.table == table && r.setting == setting.name() && r.model == model && r.protocol == protocol).cloned()
    };
    let mut rows: Vec<PaperRow> = Vec::new();
    for &setting in &published_settings {
        let folds = published_folds(&root, setting, max_folds)?;
        for family in fitters.iter().filter(|f| f.runs_on(&a, "published", setting)) {
            let f = &family.fitter;
            for &protocol in &protocols {
                rows_bar.set_message(format!("published {setting} {} {}", f.name(), protocol.name()));
                let row = match saved_row("published", setting, &f.name(), protocol) {
                    Some(row) => row,
                    None => evaluate(f.as_ref(), setting, "published", &folds, protocol, a.validation_fraction, a.seed)?,
                };
                rows_bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                save_report(&out, &rows, &meta("", false, &[]))?;
                rows_bar.inc(1);
            }
        }
    }
    let mut split_note = String::new();
    if !grouped_settings.is_empty() {
        let (episodes, split, note) = grouped_inputs(&root, a.split.as_deref())?;
        split_note = note;
        let synthetic = match &a.pretrain_synthetic {
            Some(dir) if !a.no_deep => Some(synthetic_episodes(dir, &episodes)?),
            _ => None,
        };
        for &setting in &grouped_settings {
            let folds: Vec<FoldData> = grouped_folds(&episodes, setting, &split).into_iter().take(max_folds).collect();
            for family in fitters.iter().filter(|f| f.runs_on(&a, "grouped", setting)) {
                let f = &family.fitter;
                rows_bar.set_message(format!("grouped {setting} {}", f.name()));
                let row = match saved_row("grouped", setting, &f.name(), Protocol::Validation) {
                    Some(row) => row,
                    None => evaluate(f.as_ref(), setting, "grouped", &folds, Protocol::Validation, a.validation_fraction, a.seed)?,
                };
                rows_bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                save_report(&out, &rows, &meta(&split_note, false, &pretrain_runs))?;
                rows_bar.inc(1);
            }
            let pretrainable: Vec<ModelKind> = a.models.iter().filter_map(|m| m.rnn()).collect();
            for &kind in synthetic.as_ref().map_or(&[][..], |_| &pretrainable[..]) {
                let name = pretrained_name(kind.name());
                rows_bar.set_message(format!("grouped {setting} {name}"));
                let row = match saved_row("grouped", setting, &name, Protocol::Validation) {
                    Some(row) => row,
                    None => {
                        let episodes = synthetic.as_deref().unwrap_or_default();
                        let pretrain_epochs = a.pretrain_epochs.or(a.epochs);
                        let cfg = super::train::config(kind, setting, pretrain_epochs, None, a.seed, a.threads);
                        epoch_bar.set_length(cfg.epochs as u64);
                        let p = pretrain(&cfg, episodes, a.validation_fraction, &mut |e, l| on_epoch(0, e, l))?;
                        epoch_bar.set_length(epochs_per_run as u64);
                        rows_bar.suspend(|| eprintln!("pre-trained {kind} on {} synthetic {setting} events: epoch {} picked, F1 {:.1} on held-out synthetic drives", p.info.events, p.info.selected_epoch, 100.0 * p.info.validation_f1));
                        pretrain_runs.retain(|r| !(r.setting == setting.name() && r.model == kind.name()));
                        pretrain_runs.push(p.info);
                        let mut cfg = super::train::config(kind, setting, a.epochs, None, a.seed, a.threads);
                        cfg.init = Some(p.model);
                        let fitter = FineTuneFitter { rnn: RnnFitter { cfg, on_epoch: &on_epoch } };
                        evaluate(&fitter, setting, "grouped", &folds, Protocol::Validation, a.validation_fraction, a.seed)?
                    }
                };
                rows_bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                save_report(&out, &rows, &meta(&split_note, false, &pretrain_runs))?;
                rows_bar.inc(1);
            }
        }
    }
    epoch_bar.finish_and_clear();
    rows_bar.finish_and_clear();
    write_report(&out, &rows, &meta(&split_note, true, &pretrain_runs))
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
    save_text(dir, "paper.md", &(render(&rows, &meta) + &crate::paper_plots::markdown(&figures)))?;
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
    let paired = paired_differences(rows).unwrap_or_default();
    if !paired.is_empty() {
        let p = &meta["pretrain"];
        md.push_str(&format!(
            "\n## Does synthetic pre-training help?\n\n\
             `(synthetic pre-trained)` rows: pre-trained once per setting on the synthetic episodes of `{}` \
             ({} epochs; checkpoint picked by macro F1 on held-out synthetic drives), then fine-tuned on \
             each grouped fold exactly as the real-only row is trained (same folds, seeds, epochs and \
             validation protocol). Paired differences over folds, pre-trained minus real-only, in points \
             of percent: mean ± half-width of the 95 % t-interval over folds.\n\n",
            p["synthetic"].as_str().unwrap_or("?"),
            p["epochs"]
        ));
        md.push_str(&paired_markdown(&paired));
        if let Some(runs) = p["runs"].as_array() {
            md.push('\n');
            for r in runs {
                md.push_str(&format!(
                    "- pre-training {} on {}: {} events of {} drives, {} sequences, {} held-out events; epoch {} picked, F1 {:.1} % on them\n",
                    r["model"].as_str().unwrap_or(""),
                    r["setting"].as_str().unwrap_or(""),
                    r["events"],
                    r["drives"],
                    r["train_sequences"],
                    r["validation_events"],
                    r["selected_epoch"],
                    100.0 * r["validation_f1"].as_f64().unwrap_or(f64::NAN)
                ));
            }
        }
    }
    md
}
