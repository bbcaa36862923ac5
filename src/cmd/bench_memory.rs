//! `b4c bench memory`: resident memory over a long drive and a large
//! generate, sampled from outside. Each job runs as a `b4c` child process;
//! a sampler reads the resident set (VmRSS) of the child and of every
//! process under it (generate's workers) twice a second. Per job it
//! prints the peak, the memory at each tenth of the run, and the growth
//! from the second fifth to the last: a flat run has none beyond noise,
//! one that keeps what it makes grows with the work.

use std::path::{Path, PathBuf};
use std::process::{Child, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::json;

use crate::child::b4c;

#[derive(Args)]
pub struct MemoryBench {
    /// Simulated seconds of the drive (`b4c run` on the embedded default scenario); 0 skips it
    #[arg(long, default_value_t = 3600.0)]
    drive_s: f64,
    /// Episodes of the `b4c generate` job; 0 skips it
    #[arg(long, default_value_t = 7000)]
    episodes: usize,
    /// Worker processes of the generate job
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Where the jobs write (a temporary directory under it, removed after)
    #[arg(long, default_value = "out")]
    scratch: PathBuf,
}

/// Growth beyond this share of the peak, plus a fixed allowance for the
/// allocator's noise, is not flat.
const FLAT_SHARE: f64 = 0.05;
const FLAT_ALLOWANCE_MIB: f64 = 16.0;
const SAMPLE_EVERY: Duration = Duration::from_millis(500);

pub fn run(a: MemoryBench) -> Result<ExitCode> {
    if a.drive_s < 0.0 || !a.drive_s.is_finite() || a.jobs == 0 {
        bail!("--drive-s must be 0 or more and --jobs positive");
    }
    crate::out_dir::create(&a.scratch)?;
    let tmp = tempfile::tempdir_in(&a.scratch).with_context(|| format!("cannot make a scratch directory in {}", a.scratch.display()))?;
    let mut jobs = Vec::new();
    if a.drive_s > 0.0 {
        let out = tmp.path().join("drive.mcap");
        let args = ["run".to_string(), "--duration-s".into(), a.drive_s.to_string(), "--out".into(), out.display().to_string()];
        jobs.push(json!({"job": "drive", "simulated_s": a.drive_s, "memory": sample(&args, tmp.path())?}));
    }
    if a.episodes > 0 {
        let out = tmp.path().join("dataset");
        let args = ["generate".to_string(), "--episodes".into(), a.episodes.to_string(), "--jobs".into(), a.jobs.to_string(), "--out".into(), out.display().to_string()];
        jobs.push(json!({"job": "generate", "episodes": a.episodes, "jobs": a.jobs, "memory": sample(&args, tmp.path())?}));
    }
    println!("{}", json!({"bench": "memory", "flat_rule": format!("growth <= {FLAT_SHARE} x peak + {FLAT_ALLOWANCE_MIB} MiB"), "jobs": jobs}));
    Ok(ExitCode::SUCCESS)
}

/// Runs `b4c ARGS`, sampling the memory of its process tree until it
/// exits; fails if it does.
fn sample(args: &[String], dir: &Path) -> Result<serde_json::Value> {
    let log = dir.join(format!("{}.log", args[0]));
    let stderr = std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
    let mut child: Child = b4c(args).map_err(anyhow::Error::msg)?.stdin(Stdio::null()).stdout(Stdio::null()).stderr(stderr).spawn().context("cannot start b4c")?;
    let t0 = Instant::now();
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut peak_process_mib: f64 = 0.0;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        let tree = tree_rss_kib(child.id());
        peak_process_mib = peak_process_mib.max(tree.iter().copied().fold(0.0, f64::max) / 1024.0);
        samples.push((t0.elapsed().as_secs_f64(), tree.iter().sum::<f64>() / 1024.0));
        std::thread::sleep(SAMPLE_EVERY);
    };
    if !status.success() {
        let tail = std::fs::read_to_string(&log).unwrap_or_default();
        bail!("b4c {} failed ({status}): {}", args.join(" "), tail.lines().last().unwrap_or(""));
    }
    Ok(summarise(&samples, peak_process_mib, t0.elapsed().as_secs_f64()))
}

fn summarise(samples: &[(f64, f64)], peak_process_mib: f64, wall_s: f64) -> serde_json::Value {
    let total: Vec<f64> = samples.iter().map(|s| s.1).collect();
    let peak = total.iter().copied().fold(0.0, f64::max);
    let tenth = |k: usize| {
        let t = wall_s * k as f64 / 10.0;
        samples.iter().rev().find(|s| s.0 <= t).map_or(0.0, |s| s.1)
    };
    let fifth_mean = |k: usize| {
        let (lo, hi) = (wall_s * k as f64 / 5.0, wall_s * (k + 1) as f64 / 5.0);
        let v: Vec<f64> = samples.iter().filter(|s| (lo..hi).contains(&s.0)).map(|s| s.1).collect();
        if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
    };
    let growth = fifth_mean(4) - fifth_mean(1);
    json!({
        "wall_s": wall_s,
        "samples": samples.len(),
        "peak_total_rss_mib": peak,
        "peak_process_rss_mib": peak_process_mib,
        "total_rss_mib_at_tenths": (1..=10).map(tenth).collect::<Vec<_>>(),
        "growth_mib_second_to_last_fifth": growth,
        "flat": growth <= FLAT_SHARE * peak + FLAT_ALLOWANCE_MIB,
    })
}

/// Resident set (KiB) of `pid` and of every process under it.
fn tree_rss_kib(pid: u32) -> Vec<f64> {
    let mut out = Vec::new();
    let mut stack = vec![pid];
    while let Some(p) = stack.pop() {
        if let Some(kib) = rss_kib(p) {
            out.push(kib);
        }
        let children = std::fs::read_to_string(format!("/proc/{p}/task/{p}/children")).unwrap_or_default();
        stack.extend(children.split_whitespace().filter_map(|c| c.parse::<u32>().ok()));
    }
    out
}

fn rss_kib(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growth_and_flatness_come_from_the_samples() {
        let flat: Vec<(f64, f64)> = (0..100).map(|i| (i as f64, 200.0 + (i % 3) as f64)).collect();
        let s = summarise(&flat, 120.0, 100.0);
        assert_eq!(s["flat"], true, "{s}");
        let growing: Vec<(f64, f64)> = (0..100).map(|i| (i as f64, 200.0 + 5.0 * i as f64)).collect();
        let s = summarise(&growing, 120.0, 100.0);
        assert_eq!(s["flat"], false, "{s}");
        assert!((s["growth_mib_second_to_last_fifth"].as_f64().unwrap_or(0.0) - 300.0).abs() < 1e-9, "{s}");
        assert_eq!(s["total_rss_mib_at_tenths"][9], 695.0);
    }

    #[test]
    fn the_tree_includes_this_process() {
        let tree = tree_rss_kib(std::process::id());
        assert!(tree.first().is_some_and(|k| *k > 0.0), "{tree:?}");
    }
}
