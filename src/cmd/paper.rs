//! `b4c paper`: the RNN rows of the paper's Tables I-III on the published
//! folds under two protocols, and the same models on drive-grouped folds of
//! our own features; `paper.json` and `paper.md`.
//!
//! Other model families join by implementing
//! `anticipator::paper::Fitter` and adding a line to [`fitters`].

use std::cell::Cell;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anticipator::atomic_file::write_atomically;
use anticipator::features::episode_windows;
use anticipator::import::params_mat::{list_params_files, read_params_file};
use anticipator::model::ModelKind;
use super::paper_models::PaperModel;
use anticipator::paper::folds::{grouped_folds, published_folds, random_event_split};
use anticipator::paper::pretrain::{pretrain, pretrained_baseline, pretrained_name, FineTuneFitter, PretrainInfo, PRETRAINED_SUFFIX};
use anticipator::paper::report::{horizon_markdown, markdown_table, paired_markdown, PairedDiff, PaperRow};
use anticipator::paper::rnn_fitter::RnnFitter;
use anticipator::paper::nested::{evaluate_nested, nested_row_name};
use anticipator::paper::{evaluate_shared, row_model_name, EvalOptions, FoldData, Fitter, Protocol};
use anticipator::setting::Setting;
use anticipator::splits::{grouped_stratified_split, Split, SplitEvent};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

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
    /// Models, comma-separated (also tcn, tcn+: the causal convolution;
    /// blend: f-rnn-el and tcn+ averaged; blend+: the same with f-rnn-el
    /// at 3 seeds)
    #[arg(long, value_delimiter = ',', default_value = "s-rnn,f-rnn-ul,f-rnn-el,f-rnn-el+")]
    pub models: Vec<PaperModel>,
    /// Models of the drive-grouped table only, beside --models (those
    /// already in --models are not repeated): the best honest rows found
    /// beyond the paper, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "blend")]
    pub grouped_models: Vec<PaperModel>,
    /// Skip --grouped-models
    #[arg(long)]
    pub no_grouped_models: bool,
    /// Settings, comma-separated: of the published table (those with
    /// published folds) and of the drive-grouped table (all)
    #[arg(long, value_delimiter = ',', default_value = "lane,turns,all,all_new_features,lane_motion")]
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
    /// Stop a fold's training after N checkpoints in a row without a gain
    /// in validation F1 (0: never); the validation events decide, never
    /// the test fold
    #[arg(long, default_value_t = 3)]
    pub patience: usize,
    /// Under the validation protocol, pick each candidate's threshold as
    /// the best F1 among those with fpp <= BOUND on the validation events
    /// (the lowest fpp if none); the rows are named "<model> (val fpp <=
    /// BOUND)"
    #[arg(long, value_name = "BOUND", value_parser = parse_max_fpp)]
    pub max_fpp: Option<f64>,
    /// Under the validation protocol, also keep only thresholds whose TTM
    /// on the validation events is at least SECONDS (with --max-fpp: when
    /// no threshold meets both, the fpp bound alone decides); the rows are
    /// named "<model> (val ... ttm >= SECONDS s)"
    #[arg(long, value_name = "SECONDS", value_parser = parse_min_ttm)]
    pub min_ttm: Option<f64>,
    /// On the drive-grouped table, pick each candidate and threshold by an
    /// inner K-fold cross-validation by drive of the training fold (every
    /// training event a validation event once; K + 1 trainings a fold)
    /// instead of one validation carve; the rows are named "<model>
    /// (inner K-fold, ...)"
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(2..=10))]
    pub inner_folds: Option<u32>,
    /// With --inner-folds: score the K inner models of the picked
    /// checkpoint averaged, instead of training once more on the whole
    /// training fold
    #[arg(long, requires = "inner_folds")]
    pub inner_ensemble: bool,
    /// Settings of the random event-level split's table (fixed-horizon
    /// metrics beside the later works', which split this way; it leaks
    /// drives), comma-separated
    #[arg(long, value_delimiter = ',', default_value = "all_new_features")]
    pub random_settings: Vec<Setting>,
    /// Deep models of the random event-level table, comma-separated
    #[arg(long, value_delimiter = ',', default_value = "f-rnn-el")]
    pub random_models: Vec<ModelKind>,
    /// Skip the random event-level table
    #[arg(long)]
    pub no_random: bool,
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

fn parse_max_fpp(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("expected a false-positive rate in [0, 1], got {text:?}")),
    }
}

fn parse_min_ttm(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("expected a time-to-maneuver in seconds, at least 0, got {text:?}")),
    }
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
    if a.pretrain_synthetic.is_some() && rows.iter().any(|r| r.model.contains(PRETRAINED_SUFFIX)) {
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
        let Some(base) = pretrained_baseline(&r.model) else { continue };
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
    /// Runs on the drive-grouped table only (`--grouped-models`).
    grouped_only: bool,
    /// Expected epochs per fold (deep models; 1 for baselines), for the bar.
    epochs: usize,
    /// Estimated milliseconds per training step (window) of a fold.
    cost_ms_per_step: f64,
}

impl Family<'_> {
    fn runs_on(&self, a: &PaperArgs, table: &str, setting: Setting) -> bool {
        if self.grouped_only {
            return table == "grouped";
        }
        if !self.baseline {
            return table != "random" || a.random_models.iter().any(|k| k.name() == self.fitter.name());
        }
        match table {
            "grouped" => a.grouped_baselines,
            "random" => false,
            _ => a.baseline_settings.contains(&setting),
        }
    }
}

/// Measured cost of one epoch of one member, per training window, ms
/// (F-RNN-EL on a published `all` fold, `--max-folds 1`).
const DEEP_MS_PER_STEP_EPOCH: f64 = 6.0e-3;

/// Measured cost of a baseline's whole candidate grid per training
/// window, ms (published `all` fold, `--max-folds 1`).
fn baseline_ms_per_step(kind: anticipator::baselines::BaselineKind) -> f64 {
    use anticipator::baselines::BaselineKind as K;
    match kind {
        K::Chance => 0.001,
        K::Svm => 1.5,
        K::RandomForest => 0.2,
        K::HmmE => 0.02,
        K::HmmF => 0.12,
        K::HmmEF => 0.18,
        K::Iohmm | K::IohmmCond => 0.65,
        K::AioHmm | K::AioHmmCond => 0.8,
    }
}

/// Every model family of the report, given the epoch hook.
fn fitters<'a>(a: &PaperArgs, on_epoch: &'a dyn Fn(usize, usize, f64)) -> Vec<Family<'a>> {
    let mut out: Vec<Family<'a>> = Vec::new();
    let deep = if a.no_deep { &[][..] } else { &a.models[..] };
    let grouped_only: Vec<PaperModel> = if a.no_deep || a.no_grouped || a.no_grouped_models {
        Vec::new()
    } else {
        a.grouped_models.iter().copied().filter(|m| !deep.contains(m)).collect()
    };
    let tagged = deep.iter().map(|&m| (m, false)).chain(grouped_only.into_iter().map(|m| (m, true)));
    for (model, grouped_only) in tagged {
        let (epochs, members) = model.cost_epochs(a.epochs, a.seed, a.threads);
        // With early stopping the folds measured stopped near half the epochs.
        let epochs = if a.patience > 0 { epochs.div_ceil(2) } else { epochs };
        let cost_ms_per_step = DEEP_MS_PER_STEP_EPOCH * (epochs * members.max(1)) as f64;
        let fitter = model.fitter(a.epochs, a.seed, a.threads, (a.patience > 0).then_some(a.patience), on_epoch);
        out.push(Family { fitter, baseline: false, grouped_only, epochs, cost_ms_per_step });
    }
    if !a.no_baselines {
        let config = anticipator::baselines::BaselineConfig { seed: a.seed, ..Default::default() };
        for &kind in &a.baselines {
            let fitter = Box::new(anticipator::baselines::BaselineFitter::new(kind, config.clone()));
            out.push(Family { fitter, baseline: true, grouped_only: false, epochs: 1, cost_ms_per_step: baseline_ms_per_step(kind) });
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

/// One unit of work of the report: a family on one table and setting,
/// trained once per fold for every protocol it reports there.
struct Unit<'f, 'a> {
    table: &'static str,
    setting: Setting,
    family: &'f Family<'a>,
    protocols: Vec<Protocol>,
    /// Estimated cost of one fold, progress units (ms).
    fold_cost: u64,
}

/// Training steps (real windows) of a fold's training set.
fn train_steps(fold: &FoldData) -> f64 {
    fold.train.iter().map(|s| s.labels.iter().filter(|&&l| l != 0).count()).sum::<usize>() as f64
}

/// The estimated milliseconds of one fold of `family` (on 2 cores of
/// this machine, measured with `--max-folds 1`): only the progress bar's
/// weights and ETA depend on it.
fn fold_cost_ms(family: &Family, fold: &FoldData, validating: bool) -> u64 {
    let steps = train_steps(fold) * if validating { 0.8 } else { 1.0 };
    (steps * family.cost_ms_per_step).max(1.0) as u64
}

/// One line of the timing table: where the run's time went.
#[derive(serde::Serialize, serde::Deserialize, Clone)]
struct Timing {
    table: String,
    setting: String,
    model: String,
    /// The protocols the one training run per fold served.
    protocols: String,
    folds: usize,
    /// Epochs trained, summed over folds (deep models; early stopping).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    epochs_trained: Option<usize>,
    elapsed_s: f64,
    estimated_s: f64,
    /// Per fold, every checkpoint's best F1 on the validation events and
    /// on the test fold: the selection curves early stopping cut.
    #[serde(default)]
    curves: Vec<Vec<anticipator::paper::CandidateScore>>,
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
    // One bar over the whole run, in estimated milliseconds of work, so
    // its ETA weighs a fold of the 3-member ensemble above one of chance.
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% ETA {eta_precise} {wide_msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    // Where the current unit's folds start on the bar, and their cost.
    let unit_base = Cell::new(0u64);
    let unit_fold_cost = Cell::new(0u64);
    let unit_epochs = Cell::new(1usize);
    let epochs_trained = Cell::new(0usize);
    // Epochs trained in the current fold: several trainings of one fold
    // (an inner cross-validation) move the bar on, not back.
    let fold_epochs = Cell::new((0usize, 0usize));
    // Fold 0 is the synthetic pre-training, which the bar does not weigh.
    let on_epoch = |fold: usize, epoch: usize, loss: f64| {
        if fold == 0 {
            bar.set_message(format!("synthetic pre-training epoch {epoch} loss {loss:.4}"));
            return;
        }
        epochs_trained.set(epochs_trained.get() + 1);
        let (last_fold, done) = fold_epochs.get();
        let done = if last_fold == fold { done + 1 } else { 1 };
        fold_epochs.set((fold, done));
        let within = unit_fold_cost.get() * done.min(unit_epochs.get()) as u64 / unit_epochs.get().max(1) as u64;
        bar.set_position(unit_base.get() + (fold as u64 - 1) * unit_fold_cost.get() + within);
    };
    let epochs_per_run = a.epochs.unwrap_or(TrainConfigDefaults::epochs());
    let fitters = fitters(&a, &on_epoch);
    let mut pretrain_runs: Vec<PretrainInfo> = Vec::new();
    let mut timings: Vec<Timing> = Vec::new();
    let meta = |split_note: &str, random_note: &str, complete: bool, runs: &[PretrainInfo], timings: &[Timing]| {
        let mut m = serde_json::json!({
            "command": super::train::command_line(),
            "data": root.display().to_string(),
            "seed": a.seed,
            "epochs": epochs_per_run,
            "patience": a.patience,
            "max_fpp": a.max_fpp,
            "min_ttm_s": a.min_ttm,
            "validation_fraction": a.validation_fraction,
            "threads": a.threads,
            "elapsed_s": started.elapsed().as_secs_f64(),
            "b4c_version": env!("CARGO_PKG_VERSION"),
            "grouped_split": split_note,
            "random_split": random_note,
            "complete": complete,
            "timing": timings,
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
    // Our own settings have no published folds: they join the grouped table only.
    let published_settings: Vec<Setting> = if a.no_published { Vec::new() } else { a.settings.iter().copied().filter(|s| s.has_published_folds()).collect() };
    let random_settings: Vec<Setting> = if a.no_random || a.no_deep { Vec::new() } else { a.random_settings.clone() };
    let saved = saved_rows(&a, &out, epochs_per_run)?;
    if a.resume {
        let text = std::fs::read_to_string(out.join("paper.json")).unwrap_or_default();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        if a.pretrain_synthetic.is_some() {
            // The pre-training behind resumed rows stays on record.
            pretrain_runs = serde_json::from_value(v["meta"]["pretrain"]["runs"].clone()).unwrap_or_default();
        }
        timings = serde_json::from_value(v["meta"]["timing"].clone()).unwrap_or_default();
    }
    let saved_row = |table: &str, setting: Setting, model: &str, protocol: Protocol| {
        saved.iter().find(|r| r.table == table && r.setting == setting.name() && r.model == model && r.protocol == protocol).cloned()
    };

    // Every fold set up front, so the bar knows the whole run's cost.
    let mut fold_sets: Vec<(&'static str, Setting, Vec<FoldData>)> = Vec::new();
    for &setting in &published_settings {
        fold_sets.push(("published", setting, published_folds(&root, setting, max_folds)?));
    }
    let (mut split_note, mut random_note) = (String::new(), String::new());
    let mut episodes = Vec::new();
    if !grouped_settings.is_empty() || !random_settings.is_empty() {
        let (eps, split, note) = grouped_inputs(&root, a.split.as_deref())?;
        for &setting in &grouped_settings {
            fold_sets.push(("grouped", setting, grouped_folds(&eps, setting, &split).into_iter().take(max_folds).collect()));
        }
        if !random_settings.is_empty() {
            let usable: Vec<SplitEvent> =
                eps.iter().filter(|ep| !episode_windows(ep).is_empty()).map(|ep| SplitEvent::new(&ep.id, ep.maneuver)).collect();
            let random = random_event_split(&usable, 5, a.seed)?;
            random_note = format!("random event-level 5-fold split, seed {} (drives leak across folds)", a.seed);
            for &setting in &random_settings {
                fold_sets.push(("random", setting, grouped_folds(&eps, setting, &random).into_iter().take(max_folds).collect()));
            }
        }
        if !grouped_settings.is_empty() {
            split_note = note;
        }
        episodes = eps;
    }
    let mut units: Vec<(Unit, &[FoldData])> = Vec::new();
    for (table, setting, folds) in &fold_sets {
        for family in fitters.iter().filter(|f| f.runs_on(&a, table, *setting)) {
            let protocols = if *table == "published" { protocols.clone() } else { vec![Protocol::Validation] };
            let validating = protocols.contains(&Protocol::Validation);
            // An inner cross-validation of k parts trains k - 1 times on
            // (k - 1) / k of the fold, then once on all of it.
            let trainings = a.inner_folds.filter(|_| *table == "grouped").map_or(1, u64::from);
            let fold_cost = folds.first().map_or(1, |f| fold_cost_ms(family, f, validating && trainings == 1) * trainings);
            units.push((Unit { table, setting: *setting, family, protocols, fold_cost }, folds));
        }
    }
    let pretrain_units = if a.pretrain_synthetic.is_some() && !a.no_deep { grouped_settings.len() * a.models.iter().filter_map(|m| m.rnn()).count() } else { 0 };
    bar.set_length(units.iter().map(|(u, f)| u.fold_cost * f.len() as u64).sum::<u64>().max(1));

    let opts = EvalOptions { validation_fraction: a.validation_fraction, seed: a.seed, patience: (a.patience > 0).then_some(a.patience), max_fpp: a.max_fpp, min_ttm_s: a.min_ttm };
    let mut rows: Vec<PaperRow> = Vec::new();
    let mut done = 0u64;
    for (unit, folds) in &units {
        let f = &unit.family.fitter;
        let name = f.name();
        let nested = a.inner_folds.filter(|_| unit.table == "grouped").map(|k| k as usize);
        let row_name = |p: Protocol| match nested {
            Some(k) => nested_row_name(&name, k, a.inner_ensemble, &opts),
            None => row_model_name(&name, p, &opts),
        };
        let saved: Option<Vec<PaperRow>> = unit.protocols.iter().map(|&p| saved_row(unit.table, unit.setting, &row_name(p), p)).collect();
        unit_base.set(done);
        unit_fold_cost.set(unit.fold_cost);
        unit_epochs.set(unit.family.epochs.max(1) * nested.unwrap_or(1));
        epochs_trained.set(0);
        fold_epochs.set((0, 0));
        let label: Vec<&str> = unit.protocols.iter().map(|p| p.name()).collect();
        bar.set_message(format!("{} {} {} ({})", unit.table, unit.setting, name, label.join("+")));
        let new_rows = match saved {
            Some(rows) => rows,
            None => {
                let base = done;
                let cost = unit.fold_cost;
                let mut on_fold = |fold: usize| bar.set_position(base + fold as u64 * cost);
                let e = match nested {
                    Some(k) => evaluate_nested(f.as_ref(), unit.setting, unit.table, folds, k, a.inner_ensemble, &opts, &mut on_fold)?,
                    None => evaluate_shared(f.as_ref(), unit.setting, unit.table, folds, &unit.protocols, &opts, &mut on_fold)?,
                };
                timings.retain(|t| !(t.table == unit.table && t.setting == unit.setting.name() && t.model == name));
                timings.push(Timing {
                    table: unit.table.into(),
                    setting: unit.setting.name().into(),
                    model: name.clone(),
                    protocols: label.join("+"),
                    folds: folds.len(),
                    epochs_trained: (!unit.family.baseline).then(|| epochs_trained.get()),
                    elapsed_s: e.elapsed_s,
                    estimated_s: (unit.fold_cost * folds.len() as u64) as f64 / 1000.0,
                    curves: e.curves,
                });
                e.rows
            }
        };
        for row in new_rows {
            bar.suspend(|| eprintln!("{}", summary(&row)));
            rows.push(row);
        }
        done += unit.fold_cost * folds.len() as u64;
        bar.set_position(done);
        save_report(&out, &rows, &meta(&split_note, &random_note, false, &pretrain_runs, &timings))?;
    }
    if pretrain_units > 0 {
        let dir = a.pretrain_synthetic.as_deref().context("--pretrain-synthetic")?;
        let synthetic = synthetic_episodes(dir, &episodes)?;
        for (table, setting, folds) in fold_sets.iter().filter(|(t, _, _)| *t == "grouped") {
            for kind in a.models.iter().filter_map(|m| m.rnn()) {
                let name = pretrained_name(kind.name());
                bar.set_message(format!("{table} {setting} {name}"));
                let row = match saved_row(table, *setting, &row_model_name(&name, Protocol::Validation, &opts), Protocol::Validation) {
                    Some(row) => row,
                    None => {
                        let pretrain_epochs = a.pretrain_epochs.or(a.epochs);
                        let cfg = super::train::config(kind, *setting, pretrain_epochs, None, a.seed, a.threads);
                        let p = pretrain(&cfg, &synthetic, a.validation_fraction, &mut |e, l| on_epoch(0, e, l))?;
                        bar.suspend(|| eprintln!("pre-trained {kind} on {} synthetic {setting} events: epoch {} picked, F1 {:.1} on held-out synthetic drives", p.info.events, p.info.selected_epoch, 100.0 * p.info.validation_f1));
                        pretrain_runs.retain(|r| !(r.setting == setting.name() && r.model == kind.name()));
                        pretrain_runs.push(p.info);
                        let mut cfg = super::train::config(kind, *setting, a.epochs, None, a.seed, a.threads);
                        cfg.init = Some(p.model);
                        // The fine-tuning is not on the bar; keep it still.
                        unit_fold_cost.set(0);
                        let fitter = FineTuneFitter { rnn: RnnFitter { cfg, on_epoch: &on_epoch } };
                        // Selected and stopped as the real-only rows, so the pair differs in the start only.
                        let e = evaluate_shared(&fitter, *setting, table, folds, &[Protocol::Validation], &opts, &mut |_| {})?;
                        e.rows.into_iter().next().context("no row")?
                    }
                };
                bar.suspend(|| eprintln!("{}", summary(&row)));
                rows.push(row);
                save_report(&out, &rows, &meta(&split_note, &random_note, false, &pretrain_runs, &timings))?;
            }
        }
    }
    bar.finish_and_clear();
    write_report(&out, &rows, &meta(&split_note, &random_note, true, &pretrain_runs, &timings))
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
        "Command: `{}`; seed {}; up to {} epochs per run; {:.0} s.\n\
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
    let random: Vec<PaperRow> = rows.iter().filter(|r| r.table == "random").cloned().collect();
    if !random.is_empty() {
        md.push_str(&format!(
            "\n## Table 3: random event-level 5-fold CV (validation protocol; leaks drives)\n\n\
             The split the later works use ({}): events dealt to folds at random within each class, \
             so a drive's events sit on both sides. Optimistic next to Table 2; for comparison with \
             those works only.\n",
            meta["random_split"].as_str().unwrap_or("")
        ));
        md.push_str(&markdown_table(&random, false));
    }
    let horizon_rows: Vec<PaperRow> = grouped.iter().chain(&random).cloned().collect();
    let horizons = horizon_markdown(&horizon_rows);
    if !horizons.is_empty() {
        md.push_str(
            "\n## Fixed-horizon accuracy and macro F1 (the later works' metrics)\n\n\
             The K-class decision (argmax of the output, padding as end_action, no threshold) of each \
             fold's validation-picked checkpoint, at the window ending `ceil(h / 0.8 s)` windows before \
             the maneuver starts: 0, 1, 2, 3, 4 s read windows ending 0, 1.6, 2.4, 3.2, 4.0 s before, \
             so no decision sees later data than its horizon. Events too short for a horizon are left \
             out of it. Macro F1 over all K classes, end_action included; mean over folds. \
             `grouped` folds keep drives apart; `random` folds leak them.\n\n",
        );
        md.push_str(&horizons);
    }
    if let Some(t) = meta["timing"].as_array().filter(|t| !t.is_empty()) {
        md.push_str(
            "\n## Where the time went\n\n\
             One training run per fold serves every protocol listed; epochs trained are summed over \
             folds (training stops after `patience` checkpoints without a validation gain). \
             Estimated: the progress bar's weight.\n\n\
             | table | setting | model | protocols | folds | epochs trained | time (s) | estimated (s) |\n\
             |---|---|---|---|---|---|---|---|\n",
        );
        let mut total = 0.0;
        for u in t {
            let elapsed = u["elapsed_s"].as_f64().unwrap_or(0.0);
            total += elapsed;
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.1} | {:.1} |\n",
                u["table"].as_str().unwrap_or(""),
                u["setting"].as_str().unwrap_or(""),
                u["model"].as_str().unwrap_or(""),
                u["protocols"].as_str().unwrap_or(""),
                u["folds"],
                u["epochs_trained"].as_u64().map_or("-".to_string(), |e| e.to_string()),
                elapsed,
                u["estimated_s"].as_f64().unwrap_or(0.0)
            ));
        }
        md.push_str(&format!("| all | | | | | | {total:.1} | |\n"));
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
