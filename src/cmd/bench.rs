//! `b4c bench`: timings as JSON lines.
//! - `train`: milliseconds per full-batch epoch of F-RNN-EL on `all` fold 1
//!   (1888 sequences of 7 steps), and the process's peak memory.
//! - `infer`: microseconds per incremental 0.8 s update of one stream.
//! - `generate`, `memory`: their own modules (bench_generate, bench_memory).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anticipator::import::fold_pickle::read_fold;
use anticipator::model::{load, ModelKind};
use anticipator::setting::Setting;
use anticipator::sequence_model::SequenceModel;
use anticipator::train::{train, TrainConfig};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use crate::data_dir::{self, default_model_path};

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Milliseconds per training epoch of F-RNN-EL on all fold 1, and peak memory
    Train(TrainBench),
    /// Microseconds per streaming update of the anticipator
    Infer(InferBench),
    /// Seconds to train each baseline (every candidate it cross-validates over) on all fold 1
    Baselines(BaselinesBench),
    /// Synthetic data generation: episodes/s with 1 and 2 worker processes, and the time for 700 episodes
    Generate(super::bench_generate::GenerateBench),
    /// Resident memory over a long drive (default 1 h simulated) and a large generate (default 7000 episodes): peak, at each tenth, growth
    Memory(super::bench_memory::MemoryBench),
}

#[derive(Args)]
pub struct TrainBench {
    /// The published folds folder [default: <data>/folds]
    #[arg(long)]
    folds: Option<PathBuf>,
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

#[derive(Args)]
pub struct InferBench {
    /// Weights file [default: the shipped anticipator]
    #[arg(long)]
    model: Option<PathBuf>,
    /// Updates to time
    #[arg(long, default_value_t = 20000)]
    updates: usize,
}

pub fn run(c: BenchCommand) -> Result<ExitCode> {
    match c {
        BenchCommand::Train(a) => bench_train(a),
        BenchCommand::Infer(a) => bench_infer(a),
        BenchCommand::Baselines(a) => bench_baselines(a),
        BenchCommand::Generate(a) => super::bench_generate::run(a),
        BenchCommand::Memory(a) => super::bench_memory::run(a),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v.get(i).copied().unwrap_or(0.0)
}

/// Peak resident memory of this process (VmHWM), MiB; Linux only.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// CPU time (user + system) of this process so far, milliseconds; Linux.
fn cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields overall, in clock ticks (100 Hz on Linux).
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0)
}

fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

fn bench_train(a: TrainBench) -> Result<ExitCode> {
    if a.epochs == 0 {
        bail!("--epochs must be positive");
    }
    let folds = data_dir::or_default(a.folds, "folds")?;
    let dir = folds.join("all").join("fold_1");
    let fold = read_fold(&dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let mut cfg = TrainConfig::new(ModelKind::FRnnEl, Setting::All);
    cfg.epochs = a.epochs;
    cfg.threads = a.threads.max(1);
    cfg.checkpoint_every = usize::MAX;
    let mut times_ms = Vec::with_capacity(a.epochs);
    let cpu_start = cpu_ms();
    let mut last = Instant::now();
    let start = last;
    let mut on_epoch = |_e: usize, _l: f64| {
        let now = Instant::now();
        times_ms.push((now - last).as_secs_f64() * 1e3);
        last = now;
    };
    train(&cfg, &fold.train.sequences, &mut on_epoch, &mut |_| Ok(()))?;
    let total_s = start.elapsed().as_secs_f64();
    // CPU per epoch does not grow when other work shares the cores (wall
    // time does), so it is printed too.
    let cpu_ms_per_epoch = cpu_start.zip(cpu_ms()).map(|(a0, a1)| (a1 - a0) / a.epochs as f64);
    // The first epoch also packs the data set; report it apart.
    let first = times_ms.first().copied().unwrap_or(0.0);
    let steady: Vec<f64> = times_ms.iter().skip(1).copied().collect();
    let out = serde_json::json!({
        "bench": "train",
        "model": "f-rnn-el",
        "setting": "all",
        "fold": 1,
        "sequences": fold.train.sequences.len(),
        "steps": 7,
        "epochs": a.epochs,
        "threads": cfg.threads,
        "epoch_ms_median": median(steady.clone()),
        "epoch_ms_min": steady.iter().copied().fold(f64::INFINITY, f64::min),
        "epoch_ms_first": first,
        "train_s_total": total_s,
        "cpu_ms_per_epoch": cpu_ms_per_epoch,
        "peak_rss_mib": peak_rss_mib(),
        "load_average_1m": load_average(),
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

fn bench_infer(a: InferBench) -> Result<ExitCode> {
    let path = a.model.unwrap_or_else(default_model_path);
    let model = load(&path).with_context(|| format!("cannot load the model {}", path.display()))?;
    let d = model.card().shape.input_dims;
    // Inputs in the features' range; the cost does not depend on the values.
    let inputs: Vec<Vec<f32>> = (0..64).map(|i| (0..d).map(|k| (((i * 31 + k * 7) % 17) as f32) / 17.0).collect()).collect();
    let mut state = model.zero_state();
    let mut times_us = Vec::with_capacity(a.updates);
    let mut sink = 0.0f32;
    for i in 0..a.updates.max(1) {
        // A drive is many updates long; restart every 64 so the state stays
        // in the range real drives give.
        if i % 64 == 0 {
            state = model.zero_state();
        }
        let t = Instant::now();
        let p = model.step(&mut state, &inputs[i % inputs.len()])?;
        sink += p[1];
        times_us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let mean = times_us.iter().sum::<f64>() / times_us.len() as f64;
    let out = serde_json::json!({
        "bench": "infer",
        "model": path.display().to_string(),
        "members": model.members().len(),
        "updates": times_us.len(),
        "update_us_median": median(times_us.clone()),
        "update_us_p90": percentile(times_us.clone(), 0.9),
        "update_us_mean": mean,
        "load_average_1m": load_average(),
        "checksum": sink,
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

// --- baselines (issue 4) ---

#[derive(Args)]
pub struct BaselinesBench {
    /// The published folds folder [default: <data>/folds]
    #[arg(long)]
    folds: Option<PathBuf>,
    /// Baselines, comma-separated
    #[arg(long, value_delimiter = ',', value_parser = crate::model_arg::baseline_parser(), default_values_t = anticipator::baselines::BaselineKind::ALL)]
    baselines: Vec<anticipator::baselines::BaselineKind>,
}

/// One JSON line per baseline: its training time on `all` fold 1.
fn bench_baselines(a: BaselinesBench) -> Result<ExitCode> {
    let folds = data_dir::or_default(a.folds, "folds")?;
    let dir = folds.join("all").join("fold_1");
    let fold = read_fold(&dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let config = anticipator::baselines::BaselineConfig::default();
    for kind in a.baselines {
        let times = anticipator::baselines::bench::training_times(Setting::All, &fold.train.sequences, &[kind], &config)?;
        for t in times {
            let mut line = serde_json::to_value(&t)?;
            if let Some(obj) = line.as_object_mut() {
                obj.insert("bench".into(), "baseline_train".into());
                obj.insert("fold".into(), 1.into());
            }
            println!("{line}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
