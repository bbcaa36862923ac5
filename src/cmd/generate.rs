//! `b4c generate`: a synthetic data set of N episodes over J worker
//! processes, resumable; and `b4c generate-worker`, the hidden worker.
//!
//! libsumo is one simulation per process and not thread-safe, so the
//! parallel unit is a process: the coordinator re-executes this binary as
//! `generate-worker --stdin` J times and hands each worker one shard at a
//! time over its stdin (the next when it reports the last done), so the
//! two cores stay busy to the end whatever shards cost. A worker keeps its
//! Python and SUMO for every shard it is given. Workers write the episodes
//! and their manifest lines themselves (`anticipator::dataset` rules), so
//! the coordinator dying loses nothing written; a worker whose stdin closes
//! without a `quit` (the coordinator was killed) exits at once.
//!
//! Ray runs the same worker, one process per shard (`--shard K`), see
//! `scripts/ray_generate.py`.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::Instant;

use anticipator::dataset::{self, DatasetInfo};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use sim::run::generate::{Mix, Plan};
use sim::scenario::knobs::KnobSetting;
use sim::Scenario;

use crate::data_dir::work_dir;
use crate::progress;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum MixArg {
    /// Script every drive and keep episodes per shard in the Brain4Cars
    /// shares: 40 % end_action, 20 % lchange, 20 % rchange, 10 % lturn, 10 % rturn
    Brain4cars,
    /// The scenario's own policy and script (only the seed varies per drive);
    /// each shard keeps its drives' first episodes in time order
    Scenario,
}

/// Generate a synthetic data set: N episodes over J worker processes.
///
/// Episode i always has the same bytes whatever --jobs: shard k (episodes
/// k*S..(k+1)*S, S = --shard-size) comes from drives seeded by the base seed
/// and k alone. The output directory holds dataset.json, manifest.jsonl (one
/// JSON line per episode: index, id, file, scenario, seed, shard, label,
/// frames, tracked_frames, maneuver_start_frame, bytes, sha256) and
/// episodes/NNNNNN.mcap. Run it again with the same options to resume an
/// interrupted run: finished episodes are kept (after checking them), none is
/// made twice, and no half-written file is ever left. `b4c dataset verify DIR`
/// checks the result.
#[derive(Args)]
pub struct GenerateArgs {
    /// Scenario file (TOML) [default: the embedded scenarios/generate.toml,
    /// short drives on a 5x5 two-lane city grid]
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Episodes in the data set
    #[arg(long)]
    episodes: usize,
    /// Worker processes [default: the number of cores]
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory (created; an existing one is resumed)
    #[arg(long)]
    out: PathBuf,
    /// Base seed every drive's seed derives from [default: the scenario's seed]
    #[arg(long)]
    seed: Option<u64>,
    #[arg(long = "set", value_name = "KNOB=VALUE", help = format!("Stress knob KNOB=VALUE (repeatable), applied to every drive's scenario and driver profile: {}", crate::stress::grid::knob_names()))]
    set: Vec<KnobSetting>,
    /// Which maneuvers the drives make
    #[arg(long, value_enum, default_value = "brain4cars")]
    mix: MixArg,
    /// Episodes per shard (the unit of work and of determinism)
    #[arg(long, default_value_t = sim::run::generate::DEFAULT_SHARD_SIZE)]
    shard_size: usize,
    /// Cache of generated networks and per-run SUMO inputs
    /// [default: $B4C_WORK_DIR, else $XDG_CACHE_HOME/b4c or ~/.cache/b4c]
    #[arg(long)]
    work_dir: Option<PathBuf>,
    /// Only prepare the directory (write dataset.json, check and repair what
    /// is there) and print the shards still to make as JSON, for an external
    /// scheduler (scripts/ray_generate.py)
    #[arg(long)]
    plan_only: bool,
}

/// The worker: makes shards of the data set in --out (hidden; run by
/// `b4c generate` and by scripts/ray_generate.py).
#[derive(Args)]
pub struct WorkerArgs {
    /// The data set directory (prepared by `b4c generate`, which wrote its dataset.json)
    #[arg(long)]
    out: PathBuf,
    /// Make this one shard, then exit
    #[arg(long, conflicts_with = "stdin")]
    shard: Option<usize>,
    /// Read shard numbers from stdin, one per line, until `quit`
    #[arg(long)]
    stdin: bool,
    #[arg(long)]
    work_dir: Option<PathBuf>,
}

/// What a generation did (printed as JSON; the benchmark reads it).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub out: String,
    pub episodes: usize,
    pub jobs: usize,
    pub shards: usize,
    /// Episodes already on disk and verified when the run started.
    pub resumed: usize,
    /// Episodes made by this run.
    pub made: usize,
    pub wall_s: f64,
    pub episodes_per_s: f64,
    pub labels: std::collections::BTreeMap<String, usize>,
    /// The ground-truth check (`sim::truth::detect`) summed over the drives this
    /// run made (resumed shards' drives are not run again).
    pub ground_truth: sim::truth::detect::Check,
    pub repair: dataset::RepairReport,
}

/// Options of one generation (the CLI's, parsed and checked).
pub struct Request {
    pub plan: Plan,
    pub episodes: usize,
    pub jobs: usize,
    pub out: PathBuf,
    pub work_dir: PathBuf,
    pub show_progress: bool,
}

fn build_plan(a: &GenerateArgs) -> Result<Plan> {
    let scenario = match &a.scenario {
        Some(p) => Scenario::load(p)?,
        None => Plan::default_scenario(),
    };
    let seed = a.seed.unwrap_or(scenario.seed);
    let mix = match a.mix {
        MixArg::Brain4cars => Mix::Brain4cars,
        MixArg::Scenario => Mix::Scenario,
    };
    Ok(Plan::new(scenario, seed, a.shard_size, mix, a.set.clone())?)
}

pub fn run(a: GenerateArgs) -> Result<ExitCode> {
    if a.episodes == 0 || a.episodes > 10_000_000 {
        bail!("--episodes must be between 1 and 10000000");
    }
    let jobs = a.jobs.unwrap_or_else(crate::parallel::default_jobs);
    if jobs == 0 || jobs > 256 {
        bail!("--jobs must be between 1 and 256");
    }
    let plan = build_plan(&a)?;
    let req = Request { plan, episodes: a.episodes, jobs, out: a.out.clone(), work_dir: work_dir(a.work_dir.clone()), show_progress: true };
    if a.plan_only {
        let prepared = prepare(&req)?;
        let todo: Vec<usize> = prepared.todo_shards();
        let out = serde_json::json!({
            "out": req.out.display().to_string(),
            "episodes": req.episodes,
            "shard_size": prepared.info.shard_size,
            "shards": prepared.info.shard_count(),
            "done": prepared.done.len(),
            "todo_shards": todo,
            "work_dir": req.work_dir.display().to_string(),
        });
        println!("{out}");
        return Ok(ExitCode::SUCCESS);
    }
    let summary = generate(&req)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(ExitCode::SUCCESS)
}

/// A prepared data set directory: its description, the verified episodes,
/// and the coordinator lock (held while the value lives).
pub struct Prepared {
    pub info: DatasetInfo,
    pub done: std::collections::BTreeMap<usize, dataset::ManifestEntry>,
    pub repair: dataset::RepairReport,
    _coordinator: std::fs::File,
}

impl Prepared {
    pub fn todo_shards(&self) -> Vec<usize> {
        (0..self.info.shard_count()).filter(|&k| self.info.shard_indices(k).any(|i| !self.done.contains_key(&i))).collect()
    }
}

/// Creates or checks the directory and rebuilds its manifest from what is
/// on disk (waiting for writers of a killed run to exit first).
pub fn prepare(req: &Request) -> Result<Prepared> {
    let dir = &req.out;
    let info_path = dir.join(dataset::INFO_FILE);
    if dir.exists() && !dir.is_dir() {
        bail!("{} exists and is not a directory", dir.display());
    }
    if dir.is_dir() && !info_path.exists() {
        let foreign = std::fs::read_dir(dir)?.filter_map(|e| e.ok()).any(|e| !e.file_name().to_string_lossy().starts_with('.'));
        if foreign {
            bail!("{} is not empty and holds no dataset.json: not a b4c data set, refusing to write into it", dir.display());
        }
    }
    crate::out_dir::create(dir)?;
    let coordinator = dataset::lock_file(dir, dataset::COORDINATOR_LOCK)?;
    if coordinator.try_lock().is_err() {
        bail!("another b4c generate is running in {}", dir.display());
    }
    let want = DatasetInfo {
        format_version: dataset::FORMAT_VERSION,
        episodes: req.episodes,
        shard_size: req.plan.shard_size,
        generator: req.plan.to_json(),
    };
    let info = if info_path.exists() {
        let have = dataset::read_info(dir)?;
        if have.generator != want.generator || have.shard_size != want.shard_size {
            bail!(
                "{} holds a data set made with other options (scenario, seed, mix, knobs or shard size differ); \
                 resume it with the options it was made with, or use another --out",
                dir.display()
            );
        }
        if req.episodes < have.episodes {
            bail!("{} holds a data set of {} episodes; --episodes {} would shrink it", dir.display(), have.episodes, req.episodes);
        }
        want
    } else {
        want
    };
    // Wait until no writer of an earlier (killed) run is left, then repair.
    let writers = dataset::lock_file(dir, dataset::WRITERS_LOCK)?;
    writers.lock()?;
    dataset::write_info(dir, &info)?;
    let (done, repair) = dataset::repair(dir, &info)?;
    writers.unlock()?;
    Ok(Prepared { info, done, repair, _coordinator: coordinator })
}

/// What a worker says on stdout, one JSON line each after [`PROTOCOL_TAG`]
/// (anything else on stdout, e.g. from SUMO, is not the protocol).
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
enum WorkerEvent {
    Written { index: usize },
    ShardDone {
        shard: usize,
        #[serde(default)]
        check: sim::truth::detect::Check,
    },
    Failed { shard: usize, error: String },
}

const PROTOCOL_TAG: &str = "b4c-worker ";

fn say(e: &WorkerEvent) {
    if let Ok(line) = serde_json::to_string(e) {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{PROTOCOL_TAG}{line}");
        let _ = out.flush();
    }
}

/// Runs the worker (`b4c generate-worker`).
pub fn worker(a: WorkerArgs) -> Result<ExitCode> {
    let dir = &a.out;
    let info = dataset::read_info(dir).with_context(|| format!("{} is not a prepared data set (run b4c generate --plan-only first)", dir.display()))?;
    let plan = Plan::from_info(&info)?;
    let work = work_dir(a.work_dir);
    // Shared: a repair (exclusive) waits until this process has exited.
    let writers = dataset::lock_file(dir, dataset::WRITERS_LOCK)?;
    writers.lock_shared()?;
    let env = crate::python_env::find()?;
    let run_one = |shard: usize| -> Result<sim::truth::detect::Check, String> {
        if shard >= info.shard_count() {
            return Err(format!("shard {shard} does not exist (the data set has {})", info.shard_count()));
        }
        sim::run::generate::write_shard(&env, &plan, dir, &info, shard, &work, &mut |e| say(&WorkerEvent::Written { index: e.index }))
            .map(|(_, check)| check)
            .map_err(|e| e.to_string())
    };
    if let Some(shard) = a.shard {
        return match run_one(shard) {
            Ok(check) => {
                say(&WorkerEvent::ShardDone { shard, check });
                Ok(ExitCode::SUCCESS)
            }
            Err(error) => {
                say(&WorkerEvent::Failed { shard, error: error.clone() });
                bail!("shard {shard}: {error}")
            }
        };
    }
    if !a.stdin {
        bail!("give --shard K or --stdin");
    }
    // Stdin is read on its own thread so that the coordinator's death (EOF
    // with no `quit`) ends this process even in the middle of a drive.
    let (tx, rx) = mpsc::channel::<usize>();
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        for line in stdin.lock().lines() {
            let Ok(line) = line else { break };
            let line = line.trim();
            if line == "quit" {
                return; // drops tx: the main loop ends after its shard
            }
            match line.parse::<usize>() {
                Ok(k) => {
                    if tx.send(k).is_err() {
                        return;
                    }
                }
                Err(_) => {
                    eprintln!("generate-worker: not a shard number: {line:?}");
                    std::process::exit(2);
                }
            }
        }
        // EOF without `quit`: the coordinator is gone; what is written is
        // durable, what is not will be made again on resume.
        std::process::exit(3);
    });
    for shard in rx {
        match run_one(shard) {
            Ok(check) => say(&WorkerEvent::ShardDone { shard, check }),
            Err(error) => say(&WorkerEvent::Failed { shard, error }),
        }
    }
    Ok(ExitCode::SUCCESS)
}

struct Worker {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Worker {
    fn send(&mut self, line: &str) -> Result<()> {
        let stdin = self.stdin.as_mut().context("worker stdin closed")?;
        writeln!(stdin, "{line}").and_then(|()| stdin.flush()).context("a worker exited early")
    }
}

/// Messages from the threads reading the workers' stdout.
enum FromWorker {
    Event(usize, WorkerEvent),
    Exited(usize),
}

/// Generates (or resumes) the data set of `req`; returns when every episode
/// is on disk, verified and listed in the canonical manifest.
pub fn generate(req: &Request) -> Result<Summary> {
    let wall = Instant::now();
    let prepared = prepare(req)?;
    let info = prepared.info.clone();
    let resumed = prepared.done.len();
    let todo = prepared.todo_shards();
    let missing = info.episodes - resumed;
    let jobs = req.jobs.min(todo.len()).max(1);
    let pb = if req.show_progress { progress::bar(missing as u64, "episodes") } else { indicatif::ProgressBar::hidden() };
    let mut made = 0usize;
    let mut ground_truth = sim::truth::detect::Check::default();
    if !todo.is_empty() {
        (made, ground_truth) = run_workers(req, &todo, jobs, &pb)?;
    }
    pb.finish_and_clear();
    // Every writer has exited: check everything and write the manifest in
    // index order, so datasets compare byte for byte whatever --jobs.
    let writers = dataset::lock_file(&req.out, dataset::WRITERS_LOCK)?;
    writers.lock()?;
    let (done, _) = dataset::repair(&req.out, &info)?;
    writers.unlock()?;
    if done.len() != info.episodes {
        bail!("{} of {} episodes made; run the same command again to resume", done.len(), info.episodes);
    }
    let mut labels = std::collections::BTreeMap::new();
    for e in done.values() {
        *labels.entry(e.label.clone()).or_insert(0) += 1;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    Ok(Summary {
        out: req.out.display().to_string(),
        episodes: info.episodes,
        jobs,
        shards: info.shard_count(),
        resumed,
        made,
        wall_s,
        episodes_per_s: made as f64 / wall_s.max(1e-9),
        labels,
        ground_truth,
        repair: prepared.repair,
    })
}

fn spawn_worker(req: &Request) -> Result<Worker> {
    let mut child = crate::child::b4c(["generate-worker"])
        .map_err(anyhow::Error::msg)?
        .arg("--stdin")
        .arg("--out")
        .arg(&req.out)
        .arg("--work-dir")
        .arg(&req.work_dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("cannot start a worker process")?;
    let stdin = child.stdin.take();
    Ok(Worker { child, stdin })
}

/// Hands out `todo` one shard at a time to `jobs` workers; returns the
/// episodes they wrote and their drives' ground-truth check.
fn run_workers(req: &Request, todo: &[usize], jobs: usize, pb: &indicatif::ProgressBar) -> Result<(usize, sim::truth::detect::Check)> {
    let (tx, rx) = mpsc::channel::<FromWorker>();
    let mut workers = Vec::with_capacity(jobs);
    for w in 0..jobs {
        let mut worker = spawn_worker(req)?;
        let stdout = worker.child.stdout.take().context("worker stdout")?;
        let tx = tx.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(json) = line.strip_prefix(PROTOCOL_TAG) {
                    if let Ok(e) = serde_json::from_str::<WorkerEvent>(json) {
                        if tx.send(FromWorker::Event(w, e)).is_err() {
                            return;
                        }
                    }
                }
            }
            let _ = tx.send(FromWorker::Exited(w));
        });
        workers.push(worker);
    }
    drop(tx);
    let mut next = todo.iter().copied();
    let mut busy = vec![false; jobs];
    let mut on_shard: Vec<Option<usize>> = vec![None; jobs];
    for (w, worker) in workers.iter_mut().enumerate() {
        if let Some(k) = next.next() {
            worker.send(&k.to_string())?;
            busy[w] = true;
            on_shard[w] = Some(k);
        }
    }
    let mut made = 0;
    let mut check = sim::truth::detect::Check::default();
    let mut failure: Option<String> = None;
    let quit = |worker: &mut Worker| {
        let _ = worker.send("quit");
        worker.stdin = None;
    };
    for w in 0..jobs {
        if !busy[w] {
            quit(&mut workers[w]);
        }
    }
    let mut alive = jobs;
    while alive > 0 {
        let Ok(msg) = rx.recv() else { break };
        match msg {
            FromWorker::Event(_, WorkerEvent::Written { .. }) => {
                made += 1;
                pb.inc(1);
            }
            FromWorker::Event(w, WorkerEvent::ShardDone { check: c, .. }) => {
                check += c;
                busy[w] = false;
                match next.next().filter(|_| failure.is_none()) {
                    Some(k) => {
                        workers[w].send(&k.to_string())?;
                        busy[w] = true;
                        on_shard[w] = Some(k);
                    }
                    None => quit(&mut workers[w]),
                }
            }
            FromWorker::Event(w, WorkerEvent::Failed { shard, error }) => {
                busy[w] = false;
                failure.get_or_insert(format!("shard {shard}: {error}"));
                // Let the others finish their shard (it is durable work),
                // but start no new one.
                for worker in workers.iter_mut() {
                    quit(worker);
                }
            }
            FromWorker::Exited(w) => {
                alive -= 1;
                if busy[w] {
                    // Its stdout closed: the process is gone or going, so
                    // the wait is short and says how it ended.
                    let how = workers[w].child.wait().map_or_else(|e| format!("(its status is unknown: {e})"), |s| exit_status_text(&s));
                    let shard = on_shard[w].map_or_else(String::new, |k| format!(" {k}"));
                    failure.get_or_insert(format!("worker {w} (pid {}) {how} in the middle of shard{shard}", workers[w].child.id()));
                    for worker in workers.iter_mut() {
                        quit(worker);
                    }
                }
            }
        }
    }
    for worker in workers.iter_mut() {
        let _ = worker.child.wait();
    }
    if let Some(f) = failure {
        bail!("{f} (the episodes written so far are kept: run the same command again to resume)");
    }
    Ok((made, check))
}

/// How a worker ended, as a user reads it: "exited with status 3" or
/// "was killed by signal 9 (SIGKILL)".
fn exit_status_text(status: &std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with status {code}"),
        (None, Some(sig)) => format!("was killed by signal {sig}{}", signal_name(sig).map_or_else(String::new, |n| format!(" ({n})"))),
        (None, None) => "ended for an unknown reason".into(),
    }
}

fn signal_name(sig: i32) -> Option<&'static str> {
    Some(match sig {
        1 => "SIGHUP",
        2 => "SIGINT",
        6 => "SIGABRT",
        9 => "SIGKILL",
        11 => "SIGSEGV",
        15 => "SIGTERM",
        _ => return None,
    })
}
