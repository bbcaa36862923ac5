//! `b4c run`: one simulated drive, SUMO traffic around a physical ego, and
//! its recording (continuous drive, intentions, ground truth, cut episodes).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use sim::run::{self, RunOptions};
use sim::Scenario;

use crate::data_dir::work_dir;

#[derive(Args)]
pub struct RunArgs {
    /// Scenario file (TOML); the embedded default scenario when omitted
    scenario: Option<PathBuf>,
    /// Where to write the recording (MCAP); written only if the run succeeds
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the scenario's seed
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scenario's duration (simulated seconds)
    #[arg(long)]
    duration_s: Option<f64>,
    /// Cache of generated networks and per-run SUMO inputs
    /// [default: $B4C_WORK_DIR, else $XDG_CACHE_HOME/b4c or ~/.cache/b4c]
    #[arg(long)]
    work_dir: Option<PathBuf>,
    /// Also time SUMO alone on the same scenario and print a benchmark JSON
    /// (real-time factor, full run / SUMO alone)
    #[arg(long)]
    bench: bool,
    /// With --bench: time this many rounds (SUMO alone, the full run, SUMO
    /// alone again) and report each and their medians; one round's figures
    /// drift by several per cent on a shared machine
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=50), requires = "bench")]
    repeat: u32,
    /// Override a value of the driver profile by its dotted key (TOML
    /// value), after the scenario's [driver] table; repeatable, e.g.
    /// --driver distraction.rate_per_min=4
    #[arg(long = "driver", value_name = "KEY=VALUE", value_parser = parse_override)]
    driver: Vec<(String, String)>,
    #[arg(long = "set", value_name = "KNOB=VALUE", help = format!("Set a stress knob ({}); repeatable, applied after --driver", crate::stress::grid::knob_names()))]
    set: Vec<sim::scenario::knobs::KnobSetting>,
    /// Keep the per-run SUMO inputs (route file, SUMO log) under
    /// WORK_DIR/runs for inspection instead of deleting them
    #[arg(long)]
    keep_inputs: bool,
    /// Also write the drive as a Rerun recording (.rrd, Rerun 0.36): roads,
    /// ego and traffic, the driver's head and face, features, the
    /// anticipator's (--model) probabilities and the ground truth on one
    /// timeline
    #[arg(long, value_name = "FILE")]
    rerun: Option<PathBuf>,
    /// The anticipator of the --rerun view
    #[command(flatten)]
    model: crate::model_arg::ModelArgs,
    /// Open the --rerun file in a Rerun viewer when one is installed
    #[arg(long, requires = "rerun")]
    spawn: bool,
    /// Threads for the drive: 1 runs everything on one; 2 steps the ego's
    /// physics on a second thread while SUMO steps (it polls, keeping that
    /// core busy). The recording is the same either way [default: 2 when
    /// the machine has two cores or more, else 1]
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=2))]
    threads: Option<u32>,
}

fn parse_override(s: &str) -> Result<(String, String), String> {
    let (k, v) = s.split_once('=').ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
    let (k, v) = (k.trim(), v.trim());
    if k.is_empty() || v.is_empty() {
        return Err(format!("`{s}`: expected KEY=VALUE"));
    }
    Ok((k.to_string(), v.to_string()))
}

pub fn run(a: RunArgs) -> Result<ExitCode> {
    // Parse and validate everything before starting anything.
    let mut sc = match &a.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default_scenario(),
    };
    if let Some(seed) = a.seed {
        sc.seed = seed;
    }
    if let Some(d) = a.duration_s {
        anyhow::ensure!(d.is_finite() && (1.0..=86_400.0).contains(&d), "--duration-s must be between 1 and 86400");
        sc.duration_s = d;
    }
    // The anticipator and camera the Rerun view needs, before the drive.
    let rerun_inputs = match &a.rerun {
        Some(path) => {
            crate::rerun_view::check_target(path)?;
            Some(crate::rerun_view::inputs(&a.model)?)
        }
        None => None,
    };
    if let Some(out) = &a.out {
        crate::out_dir::create_parent(out)?;
    }
    let env = crate::python_env::find()?;
    let mut opts = RunOptions::new(work_dir(a.work_dir));
    opts.out = a.out;
    opts.driver_overrides = a.driver;
    opts.knobs = a.set;
    opts.keep_inputs = a.keep_inputs;
    opts.body_thread = a.threads.map_or(true, |n| n > 1);
    // Only the Rerun view reads the whole inside stream back.
    opts.keep_streams = rerun_inputs.is_some();
    opts.keep_episodes = rerun_inputs.is_some();
    // The bench times SUMO alone, the full run and SUMO alone again in
    // this process; the later ones would skip the interpreter start and
    // libsumo import the first pays, so all come after it.
    let interpreter_start_s = if a.bench { Some(sim::sumo::preload(&env)?) } else { None };
    // SUMO alone is timed first, in a process the full run has not yet
    // touched (the ratio's reference), and again after it.
    let alone_first_s = if a.bench {
        Some(run::sumo_alone(&env, &run::as_run(&sc, &opts)?.0, &opts.work_dir).context("timing SUMO alone")?)
    } else {
        None
    };
    let output = run::run(&env, &sc, &opts)?;
    let summary = &output.summary;
    // Written before the summary is printed, so a failure to write it fails
    // the command rather than leaving a summary that names a missing file.
    let rrd = match (&a.rerun, &rerun_inputs) {
        (Some(path), Some((anticipator, camera))) => {
            let params = sim::ego::body::CarParams::default();
            let inputs = crate::rerun_view::RerunInputs {
                model: anticipator.model.as_ref(),
                threshold: anticipator.threshold,
                camera,
                car_length_m: params.length_m,
                car_width_m: params.width_m,
            };
            Some(crate::rerun_view::write_rrd(path, &output, &inputs)?)
        }
        _ => None,
    };
    if a.bench {
        // SUMO alone on the scenario as run (traffic-density applied).
        let alone = |what: &str| run::sumo_alone(&env, &output.scenario, &opts.work_dir).with_context(|| format!("timing SUMO alone {what}"));
        let first_s = alone_first_s.context("SUMO alone was not timed before the run")?;
        let mut rounds = vec![BenchRound::of(summary, first_s, alone("after the run")?)?];
        for _ in 1..a.repeat {
            let before_s = alone("before the run")?;
            let again = run::run(&env, &sc, &opts)?;
            rounds.push(BenchRound::of(&again.summary, before_s, alone("after the run")?)?);
        }
        let median = |f: fn(&BenchRound) -> f64| {
            let mut v: Vec<f64> = rounds.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let ratio = median(|r| r.full_over_sumo_alone);
        let wall_s = median(|r| r.wall_s);
        let alone_s = median(|r| r.sumo_alone_wall_s);
        // The stages of the round whose ratio is the median.
        let stages = rounds.iter().find(|r| r.full_over_sumo_alone == ratio).map(|r| r.stages_s.clone());
        let bench = serde_json::json!({
            "scenario": sc.name,
            "simulated_s": summary.simulated_s,
            "rounds": rounds.len(),
            "wall_s": wall_s,
            "real_time_factor": summary.simulated_s / wall_s.max(1e-9),
            "sumo_alone_wall_s": alone_s,
            "sumo_alone_after_run_wall_s": median(|r| r.sumo_alone_after_run_wall_s),
            "sumo_alone_real_time_factor": summary.simulated_s / alone_s.max(1e-9),
            "full_over_sumo_alone": ratio,
            // Excluded from every wall time here.
            "interpreter_start_s": interpreter_start_s,
            "stages_s": stages,
            "each_round": rounds,
            "targets": {"real_time_factor_min": 40.0, "full_over_sumo_alone_max": 1.5},
        });
        println!("{}", serde_json::to_string_pretty(&bench)?);
    } else {
        let mut v = serde_json::to_value(summary)?;
        if let Some(rrd) = &rrd {
            v["rerun"] = serde_json::to_value(rrd)?;
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    if let (true, Some(path)) = (a.spawn, &a.rerun) {
        eprintln!("{}", crate::rerun_view::spawn_viewer(path));
    }
    Ok(ExitCode::SUCCESS)
}

/// One bench round: SUMO alone, the full run, SUMO alone again (wall s).
#[derive(serde::Serialize)]
struct BenchRound {
    wall_s: f64,
    sumo_alone_wall_s: f64,
    sumo_alone_after_run_wall_s: f64,
    /// The full run over the SUMO-alone timing before it.
    full_over_sumo_alone: f64,
    stages_s: serde_json::Value,
}

impl BenchRound {
    fn of(summary: &run::Summary, before_s: f64, after_s: f64) -> Result<BenchRound> {
        Ok(BenchRound {
            wall_s: summary.wall_s,
            sumo_alone_wall_s: before_s,
            sumo_alone_after_run_wall_s: after_s,
            full_over_sumo_alone: summary.wall_s / before_s.max(1e-9),
            stages_s: serde_json::to_value(&summary.stages_s)?,
        })
    }
}
