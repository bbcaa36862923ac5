//! `b4c suite run|bless SUITE`: regression suites over simulated drives
//! (see `crate::suite`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use crate::suite::bless::{bless, Margins};
use crate::suite::exec::{self, RunResult};
use crate::parallel::default_jobs;
use crate::suite::spec::Suite;
use crate::suite::{junit, table};

#[derive(Subcommand)]
pub enum SuiteCommand {
    /// Run every case of a suite, check its bounds, print a table; exit 1
    /// naming each metric that left its bound
    Run(RunArgs),
    /// Rewrite a suite file's bounds from measured runs, with a margin
    Bless(BlessArgs),
}

#[derive(Args)]
pub struct Common {
    /// Suite file (TOML), e.g. scenarios/suites/smoke.toml
    suite: PathBuf,
    /// Child `b4c run` processes at a time [default: the core count]
    #[arg(long)]
    jobs: Option<usize>,
    /// Where recordings and per-run results go (`runs/<case>-s<seed>.mcap`,
    /// `results.json`) [default: a temporary folder, removed afterwards]
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    model: crate::model_arg::ModelArgs,
    /// Reuse runs already in --out made with the same arguments (the
    /// anticipator is still rescored); for re-checking edited bounds
    #[arg(long, requires = "out")]
    reuse: bool,
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    common: Common,
    /// Write JUnit XML here (one test case per bound per run)
    #[arg(long)]
    junit: Option<PathBuf>,
}

#[derive(Args)]
pub struct BlessArgs {
    #[command(flatten)]
    common: Common,
    /// Take the values from a previous `suite run --out DIR` instead of
    /// running the suite
    #[arg(long, conflicts_with_all = ["jobs", "reuse"])]
    from: Option<PathBuf>,
    /// Relative margin on deterministic metrics
    #[arg(long, default_value_t = 0.1)]
    margin: f64,
    /// Relative margin on wall-clock metrics (wall_s, real_time_factor,
    /// stages_s.*): wide, since CI machines are slower and shared
    #[arg(long, default_value_t = 0.8)]
    wall_margin: f64,
    /// Print the rewritten file instead of writing it
    #[arg(long)]
    dry_run: bool,
}

pub fn run(c: SuiteCommand) -> Result<ExitCode> {
    match c {
        SuiteCommand::Run(a) => run_suite(a),
        SuiteCommand::Bless(a) => bless_suite(a),
    }
}

/// The output folder: the user's, or a temporary one that lives as long
/// as the guard.
fn out_dir(arg: &Option<PathBuf>) -> Result<(PathBuf, Option<tempfile::TempDir>)> {
    match arg {
        Some(d) => {
            crate::out_dir::create(d)?;
            Ok((d.clone(), None))
        }
        None => {
            let t = tempfile::Builder::new().prefix("b4c-suite-").tempdir()?;
            Ok((t.path().to_path_buf(), Some(t)))
        }
    }
}

fn jobs(arg: Option<usize>) -> Result<usize> {
    match arg {
        Some(0) => anyhow::bail!("--jobs must be at least 1"),
        Some(j) => Ok(j),
        None => Ok(default_jobs()),
    }
}

/// Runs (or reuses) every case; the results are also written to
/// `<out>/results.json`.
fn measure(c: &Common, suite: &Suite, out: &Path) -> Result<(Vec<exec::RunPlan>, Vec<RunResult>)> {
    let anticipator = c.model.load()?;
    let plans = exec::plan(suite, out);
    let results = exec::execute(suite, &plans, jobs(c.jobs)?, &anticipator, c.reuse)?;
    let file = out.join("results.json");
    std::fs::write(&file, serde_json::to_string_pretty(&results)?).with_context(|| format!("cannot write {}", file.display()))?;
    Ok((plans, results))
}

fn run_suite(a: RunArgs) -> Result<ExitCode> {
    let suite = Suite::load(&a.common.suite)?;
    let (out, _guard) = out_dir(&a.common.out)?;
    let (plans, results) = measure(&a.common, &suite, &out)?;
    let checks = exec::check(&suite, &plans, &results);
    print!("{}", table::render(&suite.name, &results, &checks));
    if let Some(path) = &a.junit {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(path, junit::render(&suite.name, &results, &checks)).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let failed: Vec<_> = checks.iter().filter(|c| !c.passed).collect();
    for c in &failed {
        eprintln!("FAIL {}", c.describe());
    }
    if failed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("suite {}: {} of {} checks failed", suite.name, failed.len(), checks.len());
        Ok(ExitCode::FAILURE)
    }
}

fn bless_suite(a: BlessArgs) -> Result<ExitCode> {
    for (name, m) in [("--margin", a.margin), ("--wall-margin", a.wall_margin)] {
        anyhow::ensure!(m.is_finite() && (0.0..1.0).contains(&m), "{name} must be in [0, 1), got {m}");
    }
    let path = &a.common.suite;
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let suite = Suite::parse(&text, path)?;
    let (plans, results) = match &a.from {
        Some(dir) => {
            let file = dir.join("results.json");
            let stored = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
            let results: Vec<RunResult> = serde_json::from_str(&stored).with_context(|| format!("{}: not suite results", file.display()))?;
            (exec::plan(&suite, dir), results)
        }
        None => {
            let (out, _guard) = out_dir(&a.common.out)?;
            measure(&a.common, &suite, &out)?
        }
    };
    let margins = Margins { relative: a.margin, wall_clock: a.wall_margin };
    let (new_text, changes) = bless(&text, &suite, &plans, &results, margins)?;
    for c in &changes {
        eprintln!("{} {}: {} -> {} (worst {})", c.scope, c.metric, c.old, c.new, exec::fmt_value(c.worst));
    }
    if a.dry_run {
        print!("{new_text}");
    } else {
        // Whole or not at all, so an interrupted bless leaves the suite
        // file whole.
        anticipator::atomic_file::write_atomically(path, new_text.as_bytes())?;
        eprintln!("blessed {} bounds in {}", changes.len(), path.display());
    }
    Ok(ExitCode::SUCCESS)
}
