//! `b4c import`: real data in, one MCAP episode per event out.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::episode_mcap::write_episode;
use anticipator::import::params_mat::{list_params_files, read_params_file};
use anticipator::import::ImportError;
use anticipator::Maneuver;
use anyhow::Result;
use clap::{Args, Subcommand};

use crate::data_dir;
use crate::parallel;
use crate::progress;

#[derive(Subcommand)]
pub enum ImportCommand {
    /// Brain4Cars raw tracks (params/<maneuver>/<event>/new_param_<event>.mat)
    /// to episodes, written as <out>/<maneuver>/<event>.mcap. Files that fail
    /// are listed at the end; the rest are imported.
    Brain4cars(Brain4carsArgs),
}

#[derive(Args)]
pub struct Brain4carsArgs {
    /// The params/ folder [default: <data>/params]
    #[arg(long)]
    params: Option<PathBuf>,
    /// Where to write the episodes (created if missing)
    #[arg(long)]
    out: PathBuf,
}

pub fn run(c: ImportCommand) -> Result<ExitCode> {
    match c {
        ImportCommand::Brain4cars(a) => brain4cars(a),
    }
}

fn brain4cars(a: Brain4carsArgs) -> Result<ExitCode> {
    let params = data_dir::or_default(a.params, "params")?;
    data_dir::require_dir(&params, "--params")?;
    let (files, mut failures) = list_params_files(&params)?;
    crate::out_dir::create(&a.out)?;
    let pb = progress::bar(files.len() as u64, "importing");
    let results = parallel::map(&files, |file| {
        let class_dir = a.out.join(file.maneuver.name());
        let written = read_params_file(file).and_then(|ep| {
            std::fs::create_dir_all(&class_dir).map_err(|e| ImportError::new(&class_dir, e.to_string()))?;
            let path = class_dir.join(format!("{}.mcap", ep.id));
            write_episode(&path, &ep).map_err(|e| ImportError::new(&path, e.to_string()))
        });
        pb.inc(1);
        written.map(|()| file.maneuver)
    });
    pb.finish_and_clear();
    let mut counts: BTreeMap<Maneuver, usize> = BTreeMap::new();
    for r in results {
        match r {
            Ok(m) => *counts.entry(m).or_default() += 1,
            Err(e) => failures.push(e),
        }
    }
    let total: usize = counts.values().sum();
    println!("imported {total} episodes into {}", a.out.display());
    for m in Maneuver::ALL {
        println!("  {:<11} {}", m.name(), counts.get(&m).copied().unwrap_or(0));
    }
    if failures.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!("{} file(s) failed:", failures.len());
    for f in &failures {
        eprintln!("  {f}");
    }
    Ok(ExitCode::FAILURE)
}
