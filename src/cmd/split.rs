//! `b4c split`: honest folds over the raw events, grouped by drive.

use std::path::PathBuf;
use std::process::ExitCode;

use anticipator::features::episode_windows;
use anticipator::splits::{grouped_stratified_split, Split, SplitEvent};
use anticipator::Maneuver;
use anyhow::{Context, Result};
use clap::Args;

use super::features::SourceArgs;

#[derive(Args)]
pub struct SplitArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Number of folds
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(2..=50))]
    folds: u16,
    /// Where to write the split (JSON); later runs reuse it with --split
    #[arg(long)]
    out: PathBuf,
}

/// Splits the events that yield at least one window (shorter ones are
/// skipped, as the reference skips them), then prints the class counts.
pub fn run(a: SplitArgs) -> Result<ExitCode> {
    let (episodes, failures) = super::features::load_episodes(&a.source)?;
    let usable: Vec<SplitEvent> = episodes
        .iter()
        .filter(|ep| !episode_windows(ep).is_empty())
        .map(|ep| SplitEvent::new(&ep.id, ep.maneuver))
        .collect();
    let skipped = episodes.len() - usable.len();
    let split = grouped_stratified_split(&usable, usize::from(a.folds))?;
    let json = split.to_json();
    std::fs::write(&a.out, json + "\n").with_context(|| format!("cannot write {}", a.out.display()))?;
    print_split(&split);
    println!("{} events split ({skipped} too short for a window), written to {}", usable.len(), a.out.display());
    for f in &failures {
        eprintln!("could not read {f}");
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

pub fn print_split(split: &Split) {
    print!("{:<6}", "fold");
    for m in Maneuver::ALL {
        print!(" {:>10}", m.name());
    }
    println!(" {:>8} {:>7}", "total", "drives");
    for (k, row) in split.class_counts().iter().enumerate() {
        let drives: std::collections::BTreeSet<&str> =
            split.assignments.iter().filter(|a| a.fold == k).map(|a| a.event.drive.as_str()).collect();
        print!("{:<6}", k + 1);
        for c in row {
            print!(" {c:>10}");
        }
        println!(" {:>8} {:>7}", row.iter().sum::<usize>(), drives.len());
    }
}
