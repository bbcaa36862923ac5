//! `b4c dataset`: check a generated data set, or finish one made by an
//! external scheduler.

use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::dataset;
use anyhow::{bail, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Check every episode of a data set against its manifest checksum.
    ///
    /// Prints a JSON report (verified, missing, corrupt, extra, bad_lines,
    /// labels) and one line per problem on stderr; exits 1 when anything is
    /// missing, corrupt, unlisted or the manifest has bad lines.
    Verify {
        /// The data set directory (holds dataset.json and manifest.jsonl)
        dir: PathBuf,
    },
    /// Rebuild the manifest from the verified files on disk, sorted by index
    /// (what `b4c generate` does at its end; for runs scheduled elsewhere,
    /// e.g. scripts/ray_generate.py). Exits 1 when episodes are missing.
    Finalize {
        /// The data set directory
        dir: PathBuf,
    },
}

pub fn run(c: DatasetCommand) -> Result<ExitCode> {
    match c {
        DatasetCommand::Verify { dir } => verify(dir),
        DatasetCommand::Finalize { dir } => finalize(dir),
    }
}

fn verify(dir: PathBuf) -> Result<ExitCode> {
    if !dir.join(dataset::INFO_FILE).is_file() {
        bail!("{}: no {} here; not a b4c data set", dir.display(), dataset::INFO_FILE);
    }
    let r = dataset::verify(&dir)?;
    for i in &r.missing {
        eprintln!("missing: {}", dataset::episode_file(*i));
    }
    for (f, why) in &r.corrupt {
        eprintln!("corrupt: {f}: {why}");
    }
    for f in &r.extra {
        eprintln!("extra: {f} (no manifest line names it)");
    }
    if r.bad_lines > 0 {
        eprintln!("manifest: {} bad lines (cut short, duplicated, or out of range)", r.bad_lines);
    }
    let mut out = serde_json::to_value(&r)?;
    if let Some(o) = out.as_object_mut() {
        o.insert("ok".into(), r.ok().into());
    }
    println!("{out}");
    Ok(if r.ok() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

fn finalize(dir: PathBuf) -> Result<ExitCode> {
    let info = dataset::read_info(&dir)?;
    let coordinator = dataset::lock_file(&dir, dataset::COORDINATOR_LOCK)?;
    if coordinator.try_lock().is_err() {
        bail!("a b4c generate is running in {}", dir.display());
    }
    let writers = dataset::lock_file(&dir, dataset::WRITERS_LOCK)?;
    writers.lock()?;
    let (done, repair) = dataset::repair(&dir, &info)?;
    writers.unlock()?;
    let complete = done.len() == info.episodes;
    let out = serde_json::json!({
        "dir": dir.display().to_string(),
        "episodes": info.episodes,
        "present": done.len(),
        "complete": complete,
        "repair": repair,
    });
    println!("{out}");
    Ok(if complete { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
