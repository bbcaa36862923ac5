//! Running a suite: one `b4c run` child process per (case, seed), `jobs` at
//! a time, then the anticipator (any model: `--model`) over each
//! recording's episodes in this process, and every bound checked.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::metrics::{self, anticipator_metrics};
use crate::model_arg::Anticipator;
use crate::parallel::map_jobs;
use super::spec::{Bound, ScenarioRef, Suite};

/// One child run to make.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// `<case>-s<seed>`: names the recording and the JUnit class.
    pub id: String,
    pub case: usize,
    pub seed: u64,
    /// Arguments after `b4c`, the recording's path last.
    pub args: Vec<String>,
    pub recording: PathBuf,
}

/// What one run measured (stored as `runs/<id>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    pub id: String,
    pub case: String,
    pub seed: u64,
    pub args: Vec<String>,
    /// The `b4c run` summary as printed; reused by `--reuse`.
    pub summary: Option<serde_json::Value>,
    pub metrics: BTreeMap<String, f64>,
    /// Why some metrics are missing (the run failed, or no episode could be
    /// scored).
    pub errors: Vec<String>,
    pub wall_s: f64,
    pub reused: bool,
}

pub fn plan(suite: &Suite, out_dir: &Path) -> Vec<RunPlan> {
    let mut plans = Vec::new();
    for (ci, case) in suite.cases.iter().enumerate() {
        for &seed in &case.seeds {
            let id = format!("{}-s{seed}", case.name);
            let recording = out_dir.join("runs").join(format!("{id}.mcap"));
            let mut args = vec!["run".to_string()];
            if let ScenarioRef::File(f) = &case.scenario {
                args.push(f.display().to_string());
            }
            args.extend(["--seed".into(), seed.to_string()]);
            if let Some(d) = case.duration_s {
                args.extend(["--duration-s".into(), d.to_string()]);
            }
            for k in &case.knobs {
                args.extend(["--set".into(), k.to_string()]);
            }
            args.extend(["--out".into(), recording.display().to_string()]);
            plans.push(RunPlan { id, case: ci, seed, args, recording });
        }
    }
    plans
}

fn result_path(p: &RunPlan) -> PathBuf {
    p.recording.with_extension("json")
}

/// A stored result for the same arguments whose recording is still there.
fn reusable(p: &RunPlan) -> Option<RunResult> {
    let text = std::fs::read_to_string(result_path(p)).ok()?;
    let r: RunResult = serde_json::from_str(&text).ok()?;
    (r.args == p.args && r.summary.is_some() && p.recording.is_file()).then_some(r)
}

/// The child's summary: `b4c run` prints one pretty JSON object.
fn child_summary(p: &RunPlan, jobs: usize) -> Result<serde_json::Value, String> {
    let mut cmd = crate::child::b4c(&p.args)?;
    // Parallel children fill the cores already; a polling physics thread
    // each would take turns with their SUMO. Not part of `args`: the run is
    // the same either way, so `--reuse` matches it.
    if jobs > 1 {
        cmd.args(["--threads", "1"]);
    }
    let stdout = crate::child::output(&mut cmd, "b4c run")?;
    let text = String::from_utf8_lossy(&stdout);
    let start = text.find('{').ok_or_else(|| "b4c run printed no JSON summary".to_string())?;
    serde_json::from_str(&text[start..]).map_err(|e| format!("b4c run printed an unreadable summary: {e}"))
}

/// The child run of one plan (or the stored one, with `reuse`), its
/// summary's metrics in, not yet scored.
fn run_one(suite: &Suite, p: &RunPlan, reuse: bool, jobs: usize) -> RunResult {
    let t0 = Instant::now();
    let mut r = RunResult {
        id: p.id.clone(),
        case: suite.cases[p.case].name.clone(),
        seed: p.seed,
        args: p.args.clone(),
        summary: None,
        metrics: BTreeMap::new(),
        errors: Vec::new(),
        wall_s: 0.0,
        reused: false,
    };
    let stored = if reuse { reusable(p) } else { None };
    let summary = match stored {
        Some(s) => {
            r.reused = true;
            s.summary.ok_or_else(String::new)
        }
        None => child_summary(p, jobs),
    };
    match summary {
        Ok(s) => {
            r.metrics = metrics::flatten_summary(&s);
            r.summary = Some(s);
        }
        Err(e) => r.errors.push(e),
    }
    r.wall_s = t0.elapsed().as_secs_f64();
    r
}

/// Scores a run's recording with the anticipator given now (so a reused
/// run is rescored) and stores the result for `--reuse`.
fn score_one(p: &RunPlan, r: &mut RunResult, anticipator: &Anticipator) {
    let t0 = Instant::now();
    if r.summary.is_some() {
        match sim::record::read_run(&p.recording) {
            Ok(file) => {
                let (m, err) = anticipator_metrics(anticipator.model.as_ref(), anticipator.threshold, &file.episodes);
                r.metrics.extend(m);
                r.errors.extend(err);
            }
            Err(e) => r.errors.push(format!("cannot read the recording {}: {e}", p.recording.display())),
        }
    }
    r.wall_s += t0.elapsed().as_secs_f64();
    if !r.reused {
        if let Ok(text) = serde_json::to_string_pretty(&r) {
            // Best effort: only `--reuse` reads it back.
            let _ = std::fs::write(result_path(p), text);
        }
    }
}

/// Runs every plan, `jobs` child processes at a time, in plan order, then
/// scores each recording here, one after another: a model need not be
/// shareable across threads (smartcore's SVM is not), and scoring is
/// quick beside a drive.
pub fn execute(
    suite: &Suite,
    plans: &[RunPlan],
    jobs: usize,
    anticipator: &Anticipator,
    reuse: bool,
) -> anyhow::Result<Vec<RunResult>> {
    if let Some(dir) = plans.first().and_then(|p| p.recording.parent()) {
        std::fs::create_dir_all(dir)?;
    }
    let bar = crate::progress::bar(plans.len() as u64, "runs");
    let mut results = map_jobs(plans, jobs, |p| {
        let r = run_one(suite, p, reuse, jobs);
        bar.inc(1);
        r
    });
    bar.finish_and_clear();
    for (p, r) in plans.iter().zip(&mut results) {
        score_one(p, r, anticipator);
    }
    Ok(results)
}

/// One bound on one run.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub run: String,
    pub metric: String,
    pub bound: String,
    pub value: Option<f64>,
    pub passed: bool,
    /// Why there is no value, when there is none.
    pub missing: Option<String>,
}

impl Check {
    pub fn describe(&self) -> String {
        match (self.value, &self.missing) {
            (Some(v), _) => format!("{}: {} = {} violates {}", self.run, self.metric, fmt_value(v), self.bound),
            (None, why) => format!(
                "{}: {} has no value (bound {}): {}",
                self.run,
                self.metric,
                self.bound,
                why.as_deref().unwrap_or("not measured")
            ),
        }
    }
}

pub fn fmt_value(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e15 {
        format!("{v:.0}")
    } else {
        format!("{v:.4}")
    }
}

pub fn check(suite: &Suite, plans: &[RunPlan], results: &[RunResult]) -> Vec<Check> {
    let mut checks = Vec::new();
    for (p, r) in plans.iter().zip(results) {
        for b in suite.bounds_for(p.case) {
            let value = r.metrics.get(&b.metric).copied();
            let missing = value.is_none().then(|| {
                if r.errors.is_empty() {
                    format!("the run did not report `{}`", b.metric)
                } else {
                    r.errors.join("; ")
                }
            });
            let passed = value.is_some_and(|v| Bound::holds(b.bound, v));
            checks.push(Check { run: r.id.clone(), metric: b.metric.clone(), bound: b.bound.to_string(), value, passed, missing });
        }
    }
    checks
}
