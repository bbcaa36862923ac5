//! `b4c features`: the extractor of PROTOCOL.md section 2 over real or
//! imported episodes, and its check against the published folds.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anticipator::atomic_file::write_atomically;
use anticipator::episode_mcap::read_episode;
use anticipator::features::{extract, FeatureLayout};
use anticipator::import::fold_pickle::{fold_dirs, read_fold};
use anticipator::import::params_mat::{list_params_files, read_params_file};
use anticipator::import::ImportError;
use anticipator::reference_check::{check, ReferenceIndex};
use anticipator::Episode;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};

use crate::data_dir;
use crate::parallel;
use crate::progress;

#[derive(Subcommand)]
pub enum FeaturesCommand {
    /// Compute the features of every event and compare them with the
    /// published fold sequences. Prints one JSON line
    /// {"events": N, "matched": M, "max_abs_diff": X, "exact_at_6_digits": E}
    /// and exits non-zero unless M >= --min-matched and X <= --max-diff.
    Check(CheckArgs),
    /// Compute the features of every event and write them as JSON Lines:
    /// {"event", "maneuver", "layout", "features": [[...], ...]} per event.
    Extract(ExtractArgs),
}

#[derive(Args)]
pub struct SourceArgs {
    /// Brain4Cars params/ folder to read events from [default: <data>/params]
    #[arg(long, conflicts_with = "episodes")]
    pub params: Option<PathBuf>,
    /// A folder of episodes written by `b4c import` (searched recursively for .mcap)
    #[arg(long)]
    pub episodes: Option<PathBuf>,
}

#[derive(Args)]
pub struct CheckArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// A published fold setting folder holding fold_<k>/ [default: <data>/folds/all_new_features]
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Fewest events that must match for success
    #[arg(long, default_value_t = 350)]
    min_matched: usize,
    /// Largest difference allowed over matched events
    #[arg(long, default_value_t = 1e-4)]
    max_diff: f64,
}

#[derive(Clone, Copy, ValueEnum)]
enum LayoutArg {
    /// 9 face + 4 outside dimensions (feature type 13)
    Face13,
    /// 3 head-pose + 9 face + 4 outside dimensions (feature type 15)
    HeadPose16,
}

impl From<LayoutArg> for FeatureLayout {
    fn from(l: LayoutArg) -> Self {
        match l {
            LayoutArg::Face13 => FeatureLayout::Face13,
            LayoutArg::HeadPose16 => FeatureLayout::HeadPose16,
        }
    }
}

#[derive(Args)]
pub struct ExtractArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Which features to compute
    #[arg(long, value_enum, default_value = "head-pose16")]
    layout: LayoutArg,
    /// Output file (JSON Lines); `-` for standard output
    #[arg(long, default_value = "-")]
    out: PathBuf,
}

pub fn run(c: FeaturesCommand) -> Result<ExitCode> {
    match c {
        FeaturesCommand::Check(a) => run_check(a),
        FeaturesCommand::Extract(a) => run_extract(a),
    }
}

fn run_check(a: CheckArgs) -> Result<ExitCode> {
    let reference_dir = data_dir::or_default(a.reference, "folds/all_new_features")?;
    data_dir::require_dir(&reference_dir, "--reference")?;
    let (index, dims) = load_reference(&reference_dir)?;
    let layout = match dims {
        16 => FeatureLayout::HeadPose16,
        13 => FeatureLayout::Face13,
        d => bail!("{}: sequences of {d} dimensions; expected 13 or 16", reference_dir.display()),
    };
    let (episodes, failures) = load_episodes(&a.source)?;
    report_failures(&failures);
    let computed: Vec<Vec<Vec<f64>>> = episodes.iter().map(|ep| extract(ep, layout)).collect();
    let report = check(&computed, &index);
    println!("{}", serde_json::to_string(&report)?);
    let ok = report.matched >= a.min_matched && report.max_abs_diff <= a.max_diff;
    if !ok {
        eprintln!(
            "check failed: {} matched (need {}), max_abs_diff {} (allowed {})",
            report.matched, a.min_matched, report.max_abs_diff, a.max_diff
        );
    }
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

fn run_extract(a: ExtractArgs) -> Result<ExitCode> {
    let layout = FeatureLayout::from(a.layout);
    let (episodes, failures) = load_episodes(&a.source)?;
    report_failures(&failures);
    let mut lines = String::new();
    for ep in &episodes {
        let line = serde_json::json!({
            "event": ep.id,
            "maneuver": ep.maneuver,
            "layout": layout,
            "features": extract(ep, layout),
        });
        lines.push_str(&line.to_string());
        lines.push('\n');
    }
    if a.out.as_os_str() == "-" {
        std::io::stdout().write_all(lines.as_bytes())?;
    } else {
        write_atomically(&a.out, lines.as_bytes())?;
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// Every published sequence of every fold, train and test, without padding.
fn load_reference(dir: &Path) -> Result<(ReferenceIndex, usize)> {
    let folds = fold_dirs(dir)?;
    if folds.is_empty() {
        bail!("{}: no fold_<k> folders", dir.display());
    }
    let mut sequences = Vec::new();
    let pb = progress::bar(folds.len() as u64, "folds");
    for f in &folds {
        let fold = read_fold(f)?;
        for s in fold.train.sequences.iter().chain(&fold.test.sequences) {
            sequences.push(s.unpadded().features);
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    let dims = sequences.iter().find_map(|s| s.first().map(Vec::len)).unwrap_or(0);
    Ok((ReferenceIndex::new(sequences), dims))
}

/// The episodes of the source, with the files that could not be read.
pub fn load_episodes(src: &SourceArgs) -> Result<(Vec<Episode>, Vec<ImportError>)> {
    if let Some(dir) = &src.episodes {
        data_dir::require_dir(dir, "--episodes")?;
        return load_mcap_episodes(dir);
    }
    let params = data_dir::or_default(src.params.clone(), "params")?;
    data_dir::require_dir(&params, "--params")?;
    let (files, mut failures) = list_params_files(&params)?;
    let pb = progress::bar(files.len() as u64, "reading");
    let read = parallel::map(&files, |f| {
        let r = read_params_file(f);
        pb.inc(1);
        r
    });
    pb.finish_and_clear();
    let mut episodes = Vec::with_capacity(files.len());
    for r in read {
        match r {
            Ok(ep) => episodes.push(ep),
            Err(e) => failures.push(e),
        }
    }
    Ok((episodes, failures))
}

fn load_mcap_episodes(dir: &Path) -> Result<(Vec<Episode>, Vec<ImportError>)> {
    let mut paths = Vec::new();
    collect_mcap(dir, &mut paths)?;
    paths.sort();
    if paths.is_empty() {
        bail!("{}: no .mcap episodes below it", dir.display());
    }
    let pb = progress::bar(paths.len() as u64, "reading");
    let read = parallel::map(&paths, |p| {
        let r = read_episode(p).map_err(|e| ImportError::new(p, e.to_string()));
        pb.inc(1);
        r
    });
    pb.finish_and_clear();
    let mut episodes = Vec::with_capacity(paths.len());
    let mut failures = Vec::new();
    for r in read {
        match r {
            Ok(ep) => episodes.push(ep),
            Err(e) => failures.push(e),
        }
    }
    Ok((episodes, failures))
}

fn collect_mcap(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            collect_mcap(&path, out)?;
        } else if path.extension().is_some_and(|e| e == "mcap") {
            out.push(path);
        }
    }
    Ok(())
}

pub fn report_failures(failures: &[ImportError]) {
    if failures.is_empty() {
        return;
    }
    eprintln!("{} file(s) could not be read:", failures.len());
    for f in failures {
        eprintln!("  {f}");
    }
}
