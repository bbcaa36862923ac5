//! `b4c`: a thin command line over the `anticipator` and `sim` crates.

mod cmd;
mod data_dir;
mod parallel;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// b4c: a testbed for driver-maneuver anticipation.
///
/// Reproduces the Brain4Cars anticipator (Jain et al., ICCV 2015) on the real
/// data, and stress-tests it on synthetic drives from SUMO traffic.
/// The real data is read from --params/--reference paths, or from $B4C_DATA,
/// or from ../shared/data/brain4cars above the working directory.
#[derive(Parser)]
#[command(name = "b4c", version, propagate_version = true, max_term_width = 100)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Import a data set as episodes (one MCAP file per annotated event).
    #[command(subcommand)]
    Import(cmd::import::ImportCommand),
    /// Compute feature sequences, or check them against the published ones.
    #[command(subcommand)]
    Features(cmd::features::FeaturesCommand),
    /// Make cross-validation folds grouped by drive, and print them.
    Split(cmd::split::SplitArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Import(c) => cmd::import::run(c),
        Command::Features(c) => cmd::features::run(c),
        Command::Split(a) => cmd::split::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
