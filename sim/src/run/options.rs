//! What a run is asked for beyond its scenario ([`RunOptions`]), and the
//! scenario and driver profile those options make ([`as_run`]).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::SimError;
use crate::driver::{DriverPopulation, DriverProfile};
use crate::scenario::knobs::{self, KnobSetting};
use crate::scenario::Scenario;
use crate::sumo::Preflight;

/// Options of a run beyond the scenario. Build with [`RunOptions::new`]
/// (then `..RunOptions::new(dir)`) so fields added later keep callers
/// compiling.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Generated networks and per-run SUMO inputs go here.
    pub work_dir: PathBuf,
    /// Where the recording goes (written only on success).
    pub out: Option<PathBuf>,
    /// The driver profile of the head model; `None`: the scenario's
    /// `driver_profile` (see [`resolve_profile`]) with its `[driver]`
    /// overrides.
    pub profile: Option<DriverProfile>,
    /// Dotted-key profile overrides applied after the scenario's
    /// (`b4c run --driver KEY=VALUE`).
    pub driver_overrides: Vec<(String, String)>,
    /// Stress knobs (`b4c run --set KNOB=VALUE`), applied last to the
    /// scenario and the profile.
    pub knobs: Vec<KnobSetting>,
    /// Leave the per-run SUMO inputs (route file, SUMO log) in
    /// `work_dir/runs` instead of deleting them (`b4c run --keep-inputs`).
    pub keep_inputs: bool,
    /// When SUMO's arguments are dry-run in a child `sumo` first (see
    /// `sumo::preflight`).
    pub preflight: PreflightPolicy,
    /// Step the body on a thread of its own while SUMO steps (see
    /// [`crate::ego::stepper`]); the same bytes either way. Off for runs that
    /// fill every core already (`b4c generate`'s workers).
    pub body_thread: bool,
    /// Keep the whole drive's inside stream and true head poses in the
    /// returned [`RunOutput`](super::RunOutput) (the Rerun view and tests
    /// read them). Off, they are made twice instead, once for the episodes'
    /// windows and once as the run file is written, and never held whole:
    /// a long drive's memory then stays flat.
    pub keep_streams: bool,
    /// Cut the episodes' frames for [`RunOutput::episodes`](super::RunOutput)
    /// (`b4c generate` keeps only them). The run file references episodes
    /// by their frames, so `b4c run` needs none of them held.
    pub keep_episodes: bool,
}

impl RunOptions {
    pub fn new(work_dir: impl Into<PathBuf>) -> RunOptions {
        RunOptions {
            work_dir: work_dir.into(),
            out: None,
            profile: None,
            driver_overrides: Vec::new(),
            knobs: Vec::new(),
            keep_inputs: false,
            preflight: PreflightPolicy::Always,
            body_thread: true,
            keep_streams: true,
            keep_episodes: true,
        }
    }
}

/// When a run dry-runs SUMO's arguments in a child process before starting
/// it in-process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PreflightPolicy {
    /// Every run: a network or input that crashes SUMO is an error, not the
    /// end of the process.
    #[default]
    Always,
    /// Once per network file per process: for many drives of one plan on
    /// inputs b4c wrote itself (`b4c generate`'s workers), where the dry run
    /// was a fifth of the CPU. Later runs on a network that passed skip it.
    OncePerNetwork,
}

/// Network files that passed a preflight in this process.
static VETTED_NETWORKS: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

/// The dry run this start of SUMO on `net_file` needs under `policy`.
pub(super) fn preflight_for(policy: PreflightPolicy, net_file: &Path) -> Preflight {
    let vetted = || VETTED_NETWORKS.lock().map(|set| set.contains(net_file)).unwrap_or(false);
    match policy {
        PreflightPolicy::OncePerNetwork if vetted() => Preflight::Skip,
        _ => Preflight::Subprocess,
    }
}

/// Notes that SUMO started on `net_file`, so later runs under
/// [`PreflightPolicy::OncePerNetwork`] skip its dry run.
pub(super) fn vetted(policy: PreflightPolicy, net_file: &Path) {
    if policy == PreflightPolicy::OncePerNetwork {
        if let Ok(mut set) = VETTED_NETWORKS.lock() {
            set.insert(net_file.to_path_buf());
        }
    }
}

/// `drivers/<file>` beside the scenario file, else
/// `scenarios/drivers/<file>` under the working directory: the first that
/// exists, and the places tried.
fn driver_file(sc: &Scenario, file: &str) -> (Option<PathBuf>, Vec<PathBuf>) {
    let candidates: Vec<PathBuf> = sc
        .dir
        .iter()
        .map(|d| d.join("drivers").join(file))
        .chain(std::iter::once(Path::new("scenarios").join("drivers").join(file)))
        .collect();
    (candidates.iter().find(|p| p.is_file()).cloned(), candidates)
}

fn tried(candidates: &[PathBuf]) -> String {
    candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
}

/// The scenario's driver profile ([`driver_file`] `<name>.toml`; `default`
/// falls back to the committed fitted profile, as the embedded scenario
/// has no file); with a `driver_population`, the driver drawn from it
/// around that profile for the scenario's seed. Then the scenario's
/// `[driver]` overrides.
pub fn resolve_profile(sc: &Scenario) -> Result<DriverProfile, SimError> {
    let name = &sc.driver_profile;
    let (found, candidates) = driver_file(sc, &format!("{name}.toml"));
    let base = match found {
        Some(path) => DriverProfile::load(&path).map_err(|e| SimError::Profile(e.to_string()))?,
        None if name == "default" => DriverProfile::fitted_default().map_err(|e| SimError::Profile(e.to_string()))?,
        None => return Err(SimError::Profile(format!("no profile {name:?} (looked for {})", tried(&candidates)))),
    };
    let driver = match resolve_population(sc)? {
        Some(population) => population.draw(&base, sc.seed).map_err(SimError::Profile)?,
        None => base,
    };
    driver.with_overrides(&sc.driver_overrides()).map_err(|e| SimError::Profile(e.to_string()))
}

/// The scenario's driver population ([`driver_file`]
/// `<name>.population.toml`; `default` falls back to the committed one),
/// `None` when the scenario pins its profile.
pub fn resolve_population(sc: &Scenario) -> Result<Option<DriverPopulation>, SimError> {
    let Some(name) = &sc.driver_population else { return Ok(None) };
    let (found, candidates) = driver_file(sc, &format!("{name}.population.toml"));
    let population = match found {
        Some(path) => DriverPopulation::load(&path),
        None if name == "default" => DriverPopulation::fitted_default(),
        None => return Err(SimError::Profile(format!("no population {name:?} (looked for {})", tried(&candidates)))),
    };
    population.map(Some).map_err(|e| SimError::Profile(e.to_string()))
}

/// The scenario and driver profile as `opts` make them: the profile
/// overrides, then the stress knobs.
pub fn as_run(sc: &Scenario, opts: &RunOptions) -> Result<(Scenario, DriverProfile), SimError> {
    let mut sc = sc.clone();
    let base = match &opts.profile {
        Some(p) => p.clone(),
        None => resolve_profile(&sc)?,
    };
    let profile = base.with_overrides(&opts.driver_overrides).map_err(|e| SimError::Profile(e.to_string()))?;
    let profile = knobs::apply(&opts.knobs, &mut sc, &profile)?;
    Ok((sc, profile))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_population_draws_per_seed_and_a_pinned_profile_is_kept() {
        let pinned = Scenario::parse("seed = 5\ndriver_profile = \"default\"\n", "p.toml").unwrap();
        let fitted = DriverProfile::fitted_default().unwrap();
        assert_eq!(resolve_profile(&pinned).unwrap(), fitted, "no population: the profile as it is");
        let text = "seed = 5\ndriver_profile = \"default\"\ndriver_population = \"default\"\n";
        let drawn = Scenario::parse(text, "q.toml").unwrap();
        let a = resolve_profile(&drawn).unwrap();
        assert_ne!(a, fitted);
        assert_eq!(resolve_profile(&drawn).unwrap(), a, "same seed, same driver");
        let other = Scenario { seed: 6, ..drawn.clone() };
        assert_ne!(resolve_profile(&other).unwrap().camera.focal_px, a.camera.focal_px);
        let missing = Scenario { driver_population: Some("nobody".into()), ..drawn };
        assert!(resolve_profile(&missing).unwrap_err().to_string().contains("nobody"));
    }
}
