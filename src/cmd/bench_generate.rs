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
use sim::run::generate::{Mix, Plan, DEFAULT_SHARD_SIZE};

use super::generate::{generate, Request, Summary};
use crate::data_dir::work_dir;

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

/// CPU seconds (user + system) of this process's waited-for children: the
/// worker processes. /proc reports them in USER_HZ ticks, 100 per second on
/// Linux whatever the kernel's own tick rate.
fn children_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; cutime and cstime are
    // fields 16 and 17 of the whole line.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(13)?.parse::<f64>().ok()? + f.get(14)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// A run and the CPU time its workers used.
fn timed(plan: &Plan, episodes: usize, jobs: usize, work: &std::path::Path) -> Result<(Summary, Option<f64>)> {
    let before = children_cpu_s();
    let s = once(plan, episodes, jobs, work)?;
    let cpu = children_cpu_s().zip(before).map(|(a, b)| a - b);
    Ok((s, cpu))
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
    let (j1, cpu1) = timed(&plan, a.episodes, 1, &work)?;
    let (j2, cpu2) = timed(&plan, a.episodes, 2, &work)?;
    let full = once(&plan, a.full_episodes, a.jobs, &work)?;
    let speedup = j2.episodes_per_s / j1.episodes_per_s.max(1e-9);
    // The same episodes cost more CPU when two workers share the machine
    // (caches, memory bandwidth): the speed-up a perfectly balanced J=2 run
    // could reach is 2 x cpu(J=1) / cpu(J=2).
    let ceiling = cpu1.zip(cpu2).map(|(c1, c2)| 2.0 * c1 / c2.max(1e-9));
    let out = serde_json::json!({
        "bench": "generate",
        "scenario": plan.scenario.name,
        "shard_size": plan.shard_size,
        "episodes": a.episodes,
        "j1": {"wall_s": j1.wall_s, "episodes_per_s": j1.episodes_per_s, "worker_cpu_s": cpu1},
        "j2": {"wall_s": j2.wall_s, "episodes_per_s": j2.episodes_per_s, "worker_cpu_s": cpu2},
        "speedup_j2_over_j1": speedup,
        "speedup_ceiling_from_cpu": ceiling,
        "full": {"episodes": a.full_episodes, "jobs": full.jobs, "wall_s": full.wall_s,
                  "episodes_per_s": full.episodes_per_s, "labels": full.labels},
        "cores": crate::parallel::default_jobs(),
        "load_average_1m": load_average(),
        "targets": {"speedup_min": 1.7, "full_700_wall_s_max": 120.0},
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}
