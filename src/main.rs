//! `b4c`: a thin command line over the `anticipator` and `sim` crates.

mod child;
mod cmd;
mod data_dir;
mod model_arg;
mod out_dir;
mod paper_plots;
mod parallel;
mod progress;
mod python_env;
mod rerun_view;
mod stress;
mod stress_plots;
mod suite;

use std::process::ExitCode;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
    /// Simulate a drive in SUMO traffic and record it (drive, intentions, ground truth, episodes).
    Run(cmd::run::RunArgs),
    /// Train a recurrent anticipator on a published fold (safetensors + JSON card).
    Train(cmd::train::TrainArgs),
    /// Score a saved model on a published test fold, or on episodes (imported, generated, or cut
    /// from a run).
    ///
    /// On episodes the JSON also holds `at_real_mix`: the macro scores with each class weighted to
    /// its share of the real Brain4Cars events. Precision counts straight events predicted as a
    /// maneuver, so it falls with their share; a run cuts one every 10 s of straight driving, many
    /// more than the real data holds beside its maneuvers. Recall and fpp do not move; the means
    /// are over the maneuver classes the episodes hold (`classes_scored`).
    Eval(cmd::eval::EvalArgs),
    /// Reproduce the paper's RNN rows (Tables I-III) and the drive-grouped table.
    Paper(cmd::paper::PaperArgs),
    /// Time training and streaming inference (JSON).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Fit a driver profile (head, cues, camera, tracker) to the real params events.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Compare synthetic episodes with the real ones: feature distances,
    /// logistic and random-forest real-vs-synthetic AUCs, each feature's AUC
    /// alone, TSTR and TRTS, against issue 18's targets (JSON + Markdown).
    Realism(cmd::realism::RealismArgs),
    /// Regression suites: run scenario cases against metric bounds (table, JUnit XML), or bless the bounds.
    #[command(subcommand)]
    Suite(cmd::suite::SuiteCommand),
    /// Sweep stress knobs one at a time and score the anticipator at each value (JSON, Markdown, PNG).
    Stress(cmd::stress::StressArgs),
    /// Generate a synthetic data set of N episodes over J processes (resumable, shard-deterministic).
    Generate(cmd::generate::GenerateArgs),
    /// The worker of `generate` (runs shards of a prepared data set).
    #[command(hide = true)]
    GenerateWorker(cmd::generate::WorkerArgs),
    /// Check a generated data set's checksums, or finalise its manifest.
    #[command(subcommand)]
    Dataset(cmd::dataset::DatasetCommand),
}

/// Keeps the message of a panic the MAT reader catches (`matrw` unwraps on
/// some malformed files; the importers report those files as errors) off
/// stderr; every other panic prints as before.
fn quiet_caught_parser_panics() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !anticipator::import::catching_parser_panic() {
            previous(info);
        }
    }));
}

fn main() -> ExitCode {
    quiet_caught_parser_panics();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Import(c) => cmd::import::run(c),
        Command::Features(c) => cmd::features::run(c),
        Command::Split(a) => cmd::split::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Train(a) => match a.data.clone() {
            // A generated data set instead of a published fold.
            Some(dir) => cmd::train_data::run(&a, &dir),
            None => cmd::train::run(a),
        },
        Command::Eval(a) => cmd::eval::run(a),
        Command::Paper(a) => cmd::paper::run(a),
        Command::Bench(c) => cmd::bench::run(c),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Realism(a) => cmd::realism::run(a),
        Command::Suite(c) => cmd::suite::run(c),
        Command::Stress(a) => cmd::stress::run(a),
        Command::Generate(a) => cmd::generate::run(a),
        Command::GenerateWorker(a) => cmd::generate::worker(a),
        Command::Dataset(c) => cmd::dataset::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
