//! `b4c stress`: how an anticipator (the shipped one, a weights file or a
//! baseline: `--model`) holds up as cues come later, go missing or compete
//! with distraction. Per grid point it runs
//! `b4c generate --set KNOB=VALUE` as a child process (resumable and
//! parallel by itself), scores the data set online with the model, and
//! writes stress.json, stress.md and one PNG per knob (see `crate::stress`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anticipator::dataset::Dataset;
use anticipator::episode_eval::evaluate_episodes;
use anyhow::{bail, Context, Result};
use clap::Args;

use crate::model_arg::ModelArgs;
use crate::stress::grid::{points, Point, Sweep};
use crate::stress::monotone::{assess, expectations};
use crate::stress::report::{markdown, PointReport, StressReport, SweepReport, FORMAT_VERSION};
use crate::stress::stats::{point_scores, Bootstrap};

/// Sweep stress knobs one at a time and score the anticipator at each value.
///
/// Each --sweep moves one knob (the others stay at the driver profile's and
/// scenario's values); every point generates --episodes episodes with the
/// same --seed, so points differ by the knob only. Writes DIR/stress.json,
/// DIR/stress.md, DIR/<knob>.png and the data sets under DIR/points/
/// (kept: a second run with the same options resumes and reuses them).
#[derive(Args)]
pub struct StressArgs {
    #[command(flatten)]
    model: ModelArgs,
    #[arg(long = "sweep", required = true, value_name = "KNOB=LO:HI:STEP", help = sweep_help())]
    sweeps: Vec<Sweep>,
    /// Episodes generated per grid point
    #[arg(long)]
    episodes: usize,
    /// Worker processes of each generation [default: the core count]
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory
    #[arg(long)]
    out: PathBuf,
    /// Scenario file for the generator [default: b4c generate's own]
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Base seed of every point's drives (and of the bootstrap)
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bootstrap resamples per point
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
    /// Decision threshold [default: the model's own]
    #[arg(long)]
    threshold: Option<f32>,
    /// Passed to `b4c generate --mix` (brain4cars: scripted drives in the
    /// Brain4Cars class shares; scenario: the scenario's own policy)
    #[arg(long, value_enum, default_value = "brain4cars")]
    mix: Mix,
}

fn sweep_help() -> String {
    format!("KNOB=LO:HI:STEP or KNOB=V1,V2,... (repeatable, one knob each): {}", crate::stress::grid::knob_names())
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mix {
    Brain4cars,
    Scenario,
}

impl Mix {
    fn name(self) -> &'static str {
        match self {
            Mix::Brain4cars => "brain4cars",
            Mix::Scenario => "scenario",
        }
    }
}

/// Generates (or resumes) one point's data set.
fn generate(a: &StressArgs, p: &Point, dir: &Path) -> Result<()> {
    let mut cmd = crate::child::b4c(["generate"]).map_err(anyhow::Error::msg)?;
    cmd.arg("--episodes").arg(a.episodes.to_string()).arg("--out").arg(dir);
    cmd.arg("--seed").arg(a.seed.to_string()).arg("--set").arg(p.setting.to_string()).arg("--mix").arg(a.mix.name());
    if let Some(j) = a.jobs {
        cmd.arg("--jobs").arg(j.to_string());
    }
    if let Some(s) = &a.scenario {
        cmd.arg("--scenario").arg(s);
    }
    crate::child::output(&mut cmd, &format!("b4c generate for {}", p.setting)).map_err(anyhow::Error::msg)?;
    Ok(())
}

/// The point's episodes and a digest of their checksums: equal digests
/// across a sweep mean the knob did not change the data at all.
fn episodes_of(dir: &Path) -> Result<(Vec<anticipator::Episode>, String)> {
    let ds = Dataset::open(dir).with_context(|| format!("cannot open the data set {}", dir.display()))?;
    let digest = fnv(ds.entries.iter().flat_map(|e| e.sha256.bytes()), 0);
    let eps = ds.episodes().map(|r| r.map(|(_, ep)| ep).map_err(anyhow::Error::from)).collect::<Result<Vec<_>>>()?;
    Ok((eps, format!("{digest:016x}")))
}

/// FNV-1a: a stable (not cryptographic) 64-bit hash.
fn fnv(bytes: impl Iterator<Item = u8>, seed: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
    for b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A per-point bootstrap seed: the base seed and the point's name, so a
/// point's interval does not change when other points are added.
fn point_seed(base: u64, p: &Point) -> u64 {
    fnv(p.dir_name().bytes(), base)
}

pub fn run(a: StressArgs) -> Result<ExitCode> {
    if a.episodes == 0 || a.episodes > 1_000_000 {
        bail!("--episodes must be between 1 and 1000000");
    }
    if a.jobs == Some(0) {
        bail!("--jobs must be at least 1");
    }
    if let Some(t) = a.threshold {
        anyhow::ensure!(t.is_finite() && (0.0..=1.0).contains(&t), "--threshold must be in [0, 1], got {t}");
    }
    for (i, s) in a.sweeps.iter().enumerate() {
        if a.sweeps[..i].iter().any(|o| o.knob == s.knob) {
            bail!("--sweep {} is given twice; give all its values in one --sweep", s.knob);
        }
    }
    let anticipator = a.model.load()?;
    let model = anticipator.model.as_ref();
    let threshold = a.threshold.unwrap_or(anticipator.threshold);
    crate::out_dir::create(&a.out.join("points"))?;
    let grid = points(&a.sweeps);
    let bar = crate::progress::bar(grid.len() as u64, "points");
    let mut scored = Vec::with_capacity(grid.len());
    for p in &grid {
        bar.set_message(p.dir_name());
        let dir = a.out.join("points").join(p.dir_name());
        generate(&a, p, &dir)?;
        let (episodes, digest) = episodes_of(&dir)?;
        let eval = evaluate_episodes(model, &episodes, threshold).with_context(|| format!("scoring {}", p.setting))?;
        let b = Bootstrap { resamples: a.bootstrap, level: 0.95, seed: point_seed(a.seed, p) };
        scored.push((point_scores(&eval, model.setting().classes(), b).with_context(|| format!("bootstrap at {}", p.setting))?, digest));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut sweeps = Vec::new();
    for (si, s) in a.sweeps.iter().enumerate() {
        let pts: Vec<PointReport> = grid
            .iter()
            .zip(&scored)
            .filter(|(p, _)| p.sweep == si)
            .map(|(p, (sc, digest))| PointReport { value: p.setting.value, data_digest: digest.clone(), scores: sc.clone() })
            .collect();
        let knob_changed_data = pts.windows(2).any(|w| w[0].data_digest != w[1].data_digest) || pts.len() < 2;
        let mut sw = SweepReport { knob: s.knob.name().into(), unit: s.knob.unit().into(), plot: format!("{}.png", s.knob), points: pts, knob_changed_data, expectations: vec![] };
        sw.expectations = expectations(s.knob).into_iter().map(|e| assess(e, &sw.curve(e.metric))).collect();
        sweeps.push(sw);
    }
    let report = StressReport {
        format_version: FORMAT_VERSION,
        model: anticipator.source.clone(),
        model_name: model.name().to_string(),
        fit: anticipator.fit.clone(),
        threshold,
        scenario: a.scenario.as_ref().map_or_else(|| "generate-default".to_string(), |s| s.display().to_string()),
        seed: a.seed,
        episodes_per_point: a.episodes,
        mix: a.mix.name(),
        mode: "one-at-a-time",
        bootstrap_resamples: a.bootstrap,
        confidence_level: 0.95,
        sweeps,
    };
    for sw in &report.sweeps {
        crate::stress_plots::plot_sweep(sw, &a.out.join(&sw.plot))?;
    }
    let json = a.out.join("stress.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("cannot write {}", json.display()))?;
    let md = markdown(&report);
    std::fs::write(a.out.join("stress.md"), &md).with_context(|| format!("cannot write {}/stress.md", a.out.display()))?;
    print!("{md}");
    Ok(ExitCode::SUCCESS)
}
