//! `b4c bench generate`: the throughput of `b4c generate` (JSON): episodes
//! per second with one and with two worker processes on the same episodes,
//! the speed-up, and the wall time of a data set the size of Brain4Cars
//! (700 events) with two workers.
//!
//! Every run writes into a fresh temporary directory, so nothing is
//! resumed; the network cache is warmed first (netconvert runs once per
//! network, and would otherwise be charged to the first run).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::Args;
use sim::generate::{Mix, Plan, DEFAULT_SHARD_SIZE};

use super::generate::{generate, work_dir, Request, Summary};

#[derive(Args)]
pub struct GenerateBench {
    /// Episodes of the J=1 and J=2 runs compared for the speed-up
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Episodes of the timed full-size run (Brain4Cars has 700 events)
    #[arg(long, default_value_t = 700)]
    full_episodes: usize,
    /// Workers of the full-size run
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Network cache [default: as `b4c generate`]
    #[arg(long)]
    work_dir: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

fn once(plan: &Plan, episodes: usize, jobs: usize, work: &std::path::Path) -> Result<Summary> {
    let dir = tempfile::tempdir()?;
    let req = Request {
        plan: plan.clone(),
        episodes,
        jobs,
        out: dir.path().join("ds"),
        work_dir: work.to_path_buf(),
        show_progress: false,
    };
    generate(&req)
}

pub fn run(a: GenerateBench) -> Result<ExitCode> {
    if a.episodes == 0 || a.full_episodes == 0 || a.jobs == 0 {
        bail!("--episodes, --full-episodes and --jobs must be positive");
    }
    let work = work_dir(a.work_dir);
    let plan = Plan::new(Plan::default_scenario(), a.seed, DEFAULT_SHARD_SIZE, Mix::Brain4cars, Vec::new())?;
    once(&plan, DEFAULT_SHARD_SIZE, 1, &work)?;
    let j1 = once(&plan, a.episodes, 1, &work)?;
    let j2 = once(&plan, a.episodes, 2, &work)?;
    let full = once(&plan, a.full_episodes, a.jobs, &work)?;
    let speedup = j2.episodes_per_s / j1.episodes_per_s.max(1e-9);
    let out = serde_json::json!({
        "bench": "generate",
        "scenario": plan.scenario.name,
        "shard_size": plan.shard_size,
        "episodes": a.episodes,
        "j1": {"wall_s": j1.wall_s, "episodes_per_s": j1.episodes_per_s},
        "j2": {"wall_s": j2.wall_s, "episodes_per_s": j2.episodes_per_s},
        "speedup_j2_over_j1": speedup,
        "full": {"episodes": a.full_episodes, "jobs": full.jobs, "wall_s": full.wall_s,
                  "episodes_per_s": full.episodes_per_s, "labels": full.labels},
        "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "load_average_1m": load_average(),
        "targets": {"speedup_min": 1.7, "full_700_wall_s_max": 120.0},
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}
