//! One simulated run: SUMO traffic drives around the ego; the ego is a
//! rapier body following SUMO's lanes toward SUMO's target speed.
//!
//! Coupling: the body leads, SUMO follows. Every frame b4c places SUMO's
//! ego at the body's front bumper (`moveToXY`, keepRoute 2, which keeps the
//! exact position, lateral offset included), so traffic reacts to where the
//! car physically is; SUMO in turn gives the body its target speed
//! (`getSpeedWithoutTraCI`: car following, signals, speed limits) and its
//! lane-change wishes; b4c caps that speed with its own safe speed for the
//! leader the outside stream sees ([`crate::following`]), as SUMO's
//! planning for a placed vehicle can miss one. Why this way: the lateral
//! motion of a lane change and the yaw of a turn must be physical, and
//! SUMO's own lane changes are instantaneous; a body chasing SUMO's ego
//! would lag it by speed x latency. The body runs one frame ahead of SUMO,
//! its step on a thread of its own ([`crate::stepper`]).
//!
//! A frame is the list of stages of [`Stage`], each timed:
//! `sumo_read` (SUMO's view of the ego), `driver` (decisions), `physics`
//! (the controller, and rapier's step or the hand-over to its thread),
//! `couple` (moveToXY), `sumo_step`, `observe`
//! (outside stream), and after the loop `label`, `inside` (the driver's
//! head, cabin camera and face tracker over the whole drive, cues hung on
//! the intentions) and `record`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anticipator::{Episode, LanePosition, Maneuver, OutsideFrame, Source};
use serde::Serialize;

use crate::cabin::{simulate_inside, InsideTrace};
use crate::demand::{self, EGO_TYPE};
use crate::head::{CueIntention, DriverProfile};
use crate::knobs::{self, KnobSetting};
use crate::driver::{Beside, Driver};
use crate::ego::{CarParams, Controller, EgoBody, EgoState, Reference};
use crate::error::SimError;
use crate::following::{LeaderSighting, LeaderWatch, SafeFollowing};
use crate::stepper::{Stepper, StepperStopped};
use crate::detect::{self, Check, Detected, TrackPoint};
use crate::labels::{self, GroundTruth};
use crate::netgen;
use crate::network::RoadNet;
use crate::python_env::PythonEnv;
use crate::record::{self, EgoFrame, Neighbour, RunRecord};
use crate::scenario::{Scenario, STEP_S};
use crate::sumo::{Nearby, Preflight, Sumo, SumoError, SumoTools, VehicleSpec, XY};

pub const EGO_ID: &str = "ego";

/// How far from the body SUMO looks for the lane to put its ego on: the
/// body is on the road (within a lane's width of the lane it follows), so
/// 10 m finds the same lane as SUMO's 100 m default, at half the cost; a
/// body farther than that from every lane has left the road, and the run
/// fails.
pub const EGO_MATCH_THRESHOLD_M: f64 = 10.0;

/// How far under its own speed (m/s) the driver sets its target while it
/// waits for a car alongside to pass before a lane change it must make:
/// about 3 m/s^2 at the controller's speed gain.
pub const MAKE_ROOM_MS: f64 = 1.5;

/// How far ahead the outside stream looks for the leader.
pub const LEADER_RANGE_M: f64 = 150.0;

/// A maneuver begun this close to the drive's end may be unfinished: a
/// lane change's move and a slow turn through a junction take up to this.
const UNFINISHED_S: f64 = 8.0;

/// Distance to a junction under which the intersection flag is set.
pub const INTERSECTION_RADIUS_M: f64 = 15.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The network read and the routes written (b4c's side of the inputs).
    Prepare,
    /// SUMO's start (its dry run, the network load) through the ego's
    /// insertion, and its close.
    Start,
    SumoRead,
    Driver,
    Physics,
    Couple,
    SumoStep,
    Observe,
    Label,
    Inside,
    Record,
}

impl Stage {
    pub const ALL: [Stage; 11] = [
        Stage::Prepare,
        Stage::Start,
        Stage::SumoRead,
        Stage::Driver,
        Stage::Physics,
        Stage::Couple,
        Stage::SumoStep,
        Stage::Observe,
        Stage::Label,
        Stage::Inside,
        Stage::Record,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Stage::Prepare => "prepare",
            Stage::Start => "start",
            Stage::SumoRead => "sumo_read",
            Stage::Driver => "driver",
            Stage::Physics => "physics",
            Stage::Couple => "couple",
            Stage::SumoStep => "sumo_step",
            Stage::Observe => "observe",
            Stage::Label => "label",
            Stage::Inside => "inside",
            Stage::Record => "record",
        }
    }
}

/// Wall time per stage.
#[derive(Debug, Clone, Default)]
pub struct Timers([f64; Stage::ALL.len()]);

impl Timers {
    fn time<R>(&mut self, s: Stage, f: impl FnOnce() -> R) -> R {
        let t0 = Instant::now();
        let r = f();
        self.0[s as usize] += t0.elapsed().as_secs_f64();
        r
    }
}

/// Options of a run beyond the scenario. Build with [`RunOptions::new`]
/// (or `..Default::default()`) so fields added later keep callers compiling.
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
    /// [`crate::stepper`]); the same bytes either way. Off for runs that
    /// fill every core already (`b4c generate`'s workers).
    pub body_thread: bool,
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
static VETTED_NETWORKS: std::sync::Mutex<std::collections::BTreeSet<PathBuf>> = std::sync::Mutex::new(std::collections::BTreeSet::new());

fn preflight_for(policy: PreflightPolicy, net_file: &Path) -> Preflight {
    let vetted = || VETTED_NETWORKS.lock().map(|set| set.contains(net_file)).unwrap_or(false);
    match policy {
        PreflightPolicy::OncePerNetwork if vetted() => Preflight::Skip,
        _ => Preflight::Subprocess,
    }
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
        }
    }
}

impl Default for RunOptions {
    /// Work dir `$TMPDIR/b4c`, no recording, the scenario's own driver.
    fn default() -> Self {
        RunOptions::new(std::env::temp_dir().join("b4c"))
    }
}

/// The scenario's driver profile: `drivers/<name>.toml` beside the scenario
/// file, else `scenarios/drivers/<name>.toml` under the working directory;
/// `default` falls back to the committed fitted profile (the embedded
/// scenario has no file). Then the scenario's `[driver]` overrides.
pub fn resolve_profile(sc: &Scenario) -> Result<DriverProfile, SimError> {
    let name = &sc.driver_profile;
    let file = format!("{name}.toml");
    let candidates: Vec<PathBuf> = sc
        .dir
        .iter()
        .map(|d| d.join("drivers").join(&file))
        .chain(std::iter::once(Path::new("scenarios").join("drivers").join(&file)))
        .collect();
    let base = match candidates.iter().find(|p| p.is_file()) {
        Some(path) => DriverProfile::load(path).map_err(|e| SimError::Profile(e.to_string()))?,
        None if name == "default" => DriverProfile::fitted_default().map_err(|e| SimError::Profile(e.to_string()))?,
        None => {
            let tried: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
            return Err(SimError::Profile(format!("no profile {name:?} (looked for {})", tried.join(", "))));
        }
    };
    base.with_overrides(&sc.driver_overrides()).map_err(|e| SimError::Profile(e.to_string()))
}

#[derive(Debug, Clone, Serialize)]
pub struct ManeuverCounts {
    pub lchange: usize,
    pub rchange: usize,
    pub lturn: usize,
    pub rturn: usize,
    pub end_action: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub seed: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    pub real_time_factor: f64,
    /// Vehicles that drove in the run, the ego included.
    pub vehicles: i64,
    /// Ground-truth maneuvers by kind (end_action: sampled straight events).
    pub maneuvers: ManeuverCounts,
    pub intentions: usize,
    /// Intentions by what became of them (`driver::Fate`): a script's
    /// maneuver the road cannot give shows here as `no_lane` or
    /// `no_junction`.
    pub intention_fates: std::collections::BTreeMap<String, usize>,
    /// The detector's check of the labels (`detect.rs`).
    #[serde(flatten)]
    pub check: Check,
    /// The detected maneuvers no label covers, to look at.
    pub unlabelled: Vec<Detected>,
    pub episodes: usize,
    pub max_coupling_error_m: f64,
    pub ego_collisions: usize,
    /// Seconds of wall time by stage.
    pub stages_s: std::collections::BTreeMap<String, f64>,
    pub out: Option<String>,
}

/// What a run produced (also what tests look at).
pub struct RunOutput {
    pub summary: Summary,
    /// The scenario as run (the knobs applied) and its driver profile.
    pub scenario: Scenario,
    pub profile: DriverProfile,
    /// The head model's ground truth: plan, cue onsets, true head poses
    /// (one per frame). Its tracked frames moved to `drive.inside` (a
    /// copy cost 0.06 s of the run), so `inside.frames` is empty.
    pub inside: InsideTrace,
    pub frames: Vec<EgoFrame>,
    /// Every maneuver the detector found in the ego's track.
    pub detected: Vec<Detected>,
    pub intentions: Vec<crate::driver::Intention>,
    pub maneuvers: Vec<GroundTruth>,
    pub straight: Vec<GroundTruth>,
    pub episodes: Vec<Episode>,
    pub net: RoadNet,
    /// The continuous drive (inside and outside streams of every frame),
    /// as recorded on `/inside` and `/outside`; the Rerun view reads it.
    pub drive: Episode,
}

/// The SUMO inputs of a scenario: network file, route file, arguments.
pub struct Prepared {
    pub net_file: PathBuf,
    pub net: RoadNet,
    pub routes_file: PathBuf,
    pub args: Vec<String>,
    pub route: Vec<usize>,
    pub start_lane: usize,
}

/// Generate (or reuse) the network, check the ego's route, write the demand.
pub fn prepare(sc: &Scenario, tools: &SumoTools, work_dir: &Path, params: &CarParams) -> Result<Prepared, SimError> {
    let net_file = netgen::network_file(tools, &sc.network, work_dir)?;
    let net = RoadNet::load(&net_file)?;
    let mut route = Vec::new();
    for id in &sc.ego.route {
        let e = net
            .edge_id(id)
            .filter(|&e| !net.edges[e].internal)
            .ok_or_else(|| SimError::Route(format!("edge {id:?} is not in the network")))?;
        if let Some(&prev) = route.last() {
            if !net.next_edges(prev).iter().any(|&(n, _)| n == e) {
                return Err(SimError::Route(format!(
                    "edge {id:?} cannot be reached from {:?}: the route is unreachable",
                    net.edges[prev].id
                )));
            }
        }
        route.push(e);
    }
    if route.is_empty() {
        let live = net.live_edges();
        let first = (0..net.edges.len())
            .find(|&e| live[e])
            .or_else(|| (0..net.edges.len()).find(|&e| !net.edges[e].internal))
            .ok_or_else(|| SimError::Network("no road to start on".into()))?;
        route.push(first);
    }
    let first = &net.edges[route[0]];
    let start_lane = *first.lanes.get(sc.ego.start_lane as usize).ok_or_else(|| {
        SimError::Route(format!("edge {} has {} lanes, no lane {}", first.id, first.lanes.len(), sc.ego.start_lane))
    })?;
    if sc.ego.start_pos_m + 10.0 > net.lanes[start_lane].shape.length() {
        return Err(SimError::Route(format!("start_pos_m {} is past the end of edge {}", sc.ego.start_pos_m, first.id)));
    }
    let dir = work_dir.join("runs");
    std::fs::create_dir_all(&dir).map_err(|e| SimError::io(format!("cannot create {}", dir.display()), e))?;
    let routes_file = dir.join(format!("{}-{}-{}.rou.xml", sc.name, sc.seed, std::process::id()));
    let xml = demand::routes_xml(sc, &net, params.length_m, params.width_m)?;
    std::fs::write(&routes_file, xml).map_err(|e| SimError::io(format!("cannot write {}", routes_file.display()), e))?;
    let args = vec![
        "-n".into(),
        net_file.display().to_string(),
        "-r".into(),
        routes_file.display().to_string(),
        "--step-length".into(),
        format!("{STEP_S}"),
        "--seed".into(),
        sc.seed.to_string(),
        "--begin".into(),
        "0".into(),
        "--end".into(),
        format!("{}", sc.duration_s + 10.0),
        // Traffic decides every 0.2 s (a human reaction time) and moves
        // every step; the ego's type decides every step. A third of the
        // cost of deciding every 0.04 s.
        "--default.action-step-length".into(),
        "0.2".into(),
        "--time-to-teleport".into(),
        "-1".into(),
        "--collision.action".into(),
        "warn".into(),
        "--ignore-route-errors".into(),
        "true".into(),
        "--no-step-log".into(),
        "true".into(),
        "--no-warnings".into(),
        "true".into(),
        "--log".into(),
        routes_file.with_extension("log").display().to_string(),
    ];
    Ok(Prepared { net_file, net, routes_file, args, route, start_lane })
}

fn removed(t: f64, e: SumoError) -> SimError {
    match e {
        SumoError::TraCI { message } if message.contains("not known") => SimError::EgoRemoved {
            time_s: t,
            reason: format!("{message} (it left the network or SUMO dropped it)"),
        },
        other => SimError::Sumo(other),
    }
}

fn sumo_angle(heading_rad: f64) -> f64 {
    // SUMO: degrees clockwise from north.
    (90.0 - heading_rad.to_degrees()).rem_euclid(360.0)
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

/// Run the scenario; writes the recording (if `out`) only when it all worked.
pub fn run(env: &PythonEnv, sc: &Scenario, opts: &RunOptions) -> Result<RunOutput, SimError> {
    let wall = Instant::now();
    // Profile and knobs first: a bad override fails before SUMO starts.
    let (sc, profile) = as_run(sc, opts)?;
    let sc = &sc;
    let tools = SumoTools::locate(env)?;
    let params = CarParams::default();
    let mut timers = Timers::default();
    let prep = timers.time(Stage::Prepare, || prepare(sc, &tools, &opts.work_dir, &params))?;
    let result = drive(env, sc, opts, &prep, params, profile, wall, timers);
    if !opts.keep_inputs {
        let _ = std::fs::remove_file(&prep.routes_file);
        let _ = std::fs::remove_file(prep.routes_file.with_extension("log"));
    }
    result
}

#[allow(clippy::too_many_arguments)]
fn drive(
    env: &PythonEnv,
    sc: &Scenario,
    opts: &RunOptions,
    prep: &Prepared,
    params: CarParams,
    profile: DriverProfile,
    wall: Instant,
    mut timers: Timers,
) -> Result<RunOutput, SimError> {
    let net = &prep.net;
    let started = Instant::now();
    let mut sumo = Sumo::start_with(env, &prep.args, preflight_for(opts.preflight, &prep.net_file))?;
    if opts.preflight == PreflightPolicy::OncePerNetwork {
        if let Ok(mut set) = VETTED_NETWORKS.lock() {
            set.insert(prep.net_file.clone());
        }
    }
    let sumo_version = sumo.version_label().to_string();
    let mut driver = Driver::new(&sc.ego, net, prep.route.clone(), prep.start_lane, sc.seed);

    // The ego enters as a SUMO vehicle on the driver's route.
    let route_ids = driver.sumo_route(net);
    sumo.add_route("ego_route", &route_ids)?;
    let mut spec = VehicleSpec::new(EGO_ID, "ego_route");
    spec.type_id = EGO_TYPE.into();
    spec.depart_lane = sc.ego.start_lane.to_string();
    spec.depart_pos = format!("{}", sc.ego.start_pos_m + params.length_m);
    spec.depart_speed = format!("{}", sc.ego.start_speed_kmh / 3.6);
    sumo.add_vehicle(&spec)?;
    let mut departed = 0i64;
    let mut inserted = false;
    for _ in 0..250 {
        sumo.step()?;
        departed += sumo.departed_number()?;
        if sumo.vehicle_road_id(EGO_ID).is_ok() {
            inserted = true;
            break;
        }
    }
    if !inserted {
        return Err(SimError::EgoRemoved { time_s: 0.0, reason: "SUMO could not insert the ego within 10 s (its start is blocked)".into() });
    }
    sumo.set_lane_change_mode(EGO_ID, 0)?;
    let front = sumo.vehicle_position(EGO_ID)?;
    let heading = (90.0 - sumo.vehicle_angle(EGO_ID)?).to_radians();
    let half = params.length_m / 2.0;
    let centre = [front.x - half * heading.cos(), front.y - half * heading.sin()];
    let body = EgoBody::new(params, centre, heading, sumo.vehicle_speed(EGO_ID)?);
    let mut st = body.state();
    timers.0[Stage::Start as usize] += started.elapsed().as_secs_f64();
    let controller = Controller::default();

    let n_frames = (sc.duration_s / STEP_S).round() as usize;
    let mut frames: Vec<EgoFrame> = Vec::with_capacity(n_frames + 1);
    let mut outside: Vec<OutsideFrame> = Vec::with_capacity(n_frames + 1);
    let mut observer = Observer::default();
    let mut target_speed = sumo.vehicle_speed(EGO_ID)?;
    let mut max_err: f64 = 0.0;
    let mut collisions = 0usize;
    let geo = net.projection != "!";
    let mut last_cmd_front = front;
    let following = SafeFollowing::default();
    let mut leader_watch = LeaderWatch::default();
    let threaded = opts.body_thread && std::thread::available_parallelism().is_ok_and(|n| n.get() > 1);

    // The body runs a frame ahead on a thread of its own (see `stepper`):
    // `ahead` is its state at t + dt once known.
    std::thread::scope(|scope| -> Result<(), SimError> {
        let mut stepper = if threaded { Stepper::spawn(scope, body) } else { Stepper::inline(body) };
        let mut ahead: Option<EgoState> = None;
        for k in 0..=n_frames {
            let t = k as f64 * STEP_S;
            // Observe the state at t (after the previous frame's SUMO step).
            let (frame, out) = timers.time(Stage::Observe, || {
                observer.observe(net, &driver, &mut sumo, &st, t, target_speed, last_cmd_front, geo)
            });
            let frame = frame.map_err(|e| removed(t, e))?;
            max_err = max_err.max(frame.coupling_error_m);
            frames.push(frame);
            outside.push(out);
            if k == n_frames || driver.route_ended {
                break;
            }

            // SUMO's view: target speed and lane-change wishes.
            let on_lane = driver.segment_at(driver.path.project(st.front_xy(&params)).s).dir.is_none();
            let advice = timers.time(Stage::SumoRead, || sumo.advice(EGO_ID, on_lane)).map_err(|e| removed(t, e))?;
            let wish = advice.lane_change;
            let last = frames.last();
            let gap = |n: &Option<Neighbour>| n.as_ref().map(|n| n.gap_m);
            let beside = last.map_or(Beside::CLEAR, |f| {
                Beside::from_gaps([gap(&f.left_leader), gap(&f.left_follower)], [gap(&f.right_leader), gap(&f.right_follower)])
            });
            let seen = last.and_then(|f| f.leader.as_ref());
            let sighting = seen.map(|n| LeaderSighting { id: &n.id, gap_m: n.gap_m, xy_m: [n.x_m, n.y_m] });
            let cap = timers.time(Stage::Driver, || leader_watch.cap_ms(&following, sighting, STEP_S));
            target_speed = cap.map_or(advice.speed_ms, |c| advice.speed_ms.min(c));

            // The driver decides.
            timers.time(Stage::Driver, || {
                let front_axle = [st.xy[0] + params.lf_m * st.heading_rad.cos(), st.xy[1] + params.lf_m * st.heading_rad.sin()];
                let s_front = driver.path.project(front_axle).s;
                let s_steer = driver.path.project(st.xy).s + controller.steering_reach_m(st.speed_ms);
                driver.step(net, t, s_front, s_steer, st.speed_ms, target_speed, wish, beside);
            });
            if driver.make_room {
                target_speed = target_speed.min((st.speed_ms - MAKE_ROOM_MS).max(0.0));
            }
            if driver.route_dirty {
                let road = sumo.vehicle_road_id(EGO_ID).map_err(|e| removed(t, e))?;
                if net.edge_id(&road) == Some(driver.route[driver.cur]) {
                    let ids = driver.sumo_route(net);
                    // SUMO refuses a route it cannot take from where its ego
                    // is (mid-junction); the route stays dirty and is sent again
                    // on the next frame.
                    if sumo.set_route(EGO_ID, &ids).is_ok() {
                        driver.route_dirty = false;
                    }
                }
            }

            // Physics: the body's state at t + dt (stepped on the first frame,
            // else already there), and the command for its step on to t + 2 dt,
            // which runs while SUMO steps.
            let next = timers.time(Stage::Physics, || -> Result<EgoState, StepperStopped> {
                let command_at = |from: &EgoState, t_s: f64| {
                    let plan = |dt_s: f64| driver.offset(t_s + dt_s);
                    let reference = Reference { path: &driver.path, offset: &plan, target_speed_ms: target_speed };
                    controller.command(from, &params, &reference)
                };
                let next = match ahead.take() {
                    Some(next) => next,
                    None => {
                        stepper.submit(command_at(&st, t))?;
                        stepper.collect()?
                    }
                };
                stepper.submit(command_at(&next, t + STEP_S))?;
                Ok(next)
            })
            .map_err(SimError::from)?;

            // Coupling: SUMO's ego goes where the body is.
            let f = next.front_xy(&params);
            timers.time(Stage::Couple, || {
                let lane = &net.lanes[driver.lane];
                let edge = &net.edges[lane.edge].id;
                sumo.move_to_xy(EGO_ID, edge, lane.index as i32, XY { x: f[0], y: f[1] }, Some(sumo_angle(next.heading_rad)), 2, EGO_MATCH_THRESHOLD_M)
            })
            .map_err(|e| removed(t, e))?;
            last_cmd_front = XY { x: f[0], y: f[1] };

            timers.time(Stage::SumoStep, || -> Result<(), SumoError> {
                let counts = sumo.step_counted()?;
                departed += counts.departed;
                // The list only in the rare step with a collision.
                if counts.colliding > 0 && sumo.colliding_vehicles()?.iter().any(|v| v == EGO_ID) {
                    collisions += 1;
                }
                Ok(())
            })?;
            ahead = Some(timers.time(Stage::Physics, || stepper.collect()).map_err(SimError::from)?);
            st = next;
        }
        stepper.finish().map_err(SimError::from)
    })?;
    timers.time(Stage::Start, || sumo.close())?;

    let simulated_s = (frames.len() - 1) as f64 * STEP_S;
    let (detected, maneuvers) = timers.time(Stage::Label, || {
        let track: Vec<TrackPoint> = frames.iter().map(TrackPoint::from).collect();
        let detected = detect::detect(net, &track);
        let maneuvers = labels::label_maneuvers(&detected, &driver.intentions);
        (detected, maneuvers)
    });
    // Begun, but no maneuver of its kind followed: the run says so (a
    // maneuver begun in the drive's last seconds may just not be done).
    let end_s = (frames.len().max(1) - 1) as f64 * STEP_S;
    for i in &mut driver.intentions {
        if i.fate == crate::driver::Fate::Executed && !maneuvers.iter().any(|g| g.intention == Some(i.id)) {
            let late = i.executed_s.is_some_and(|e| e + UNFINISHED_S > end_s);
            i.fate = if late { crate::driver::Fate::Unfinished } else { crate::driver::Fate::NotSeen };
        }
    }
    // The driver's head: cues hang on each carried-out intention, ending at
    // the maneuver's labelled start (its executed time if no label
    // matched); abandoned intentions give no cues.
    let mut inside = timers.time(Stage::Inside, || {
        let cues = cue_intentions(&driver.intentions, &maneuvers);
        simulate_inside(outside.len(), &cues, &profile, sc.seed)
    });
    let (straight, episodes) = timers.time(Stage::Label, || {
        let straight = labels::sample_straight(frames.len(), &detected, &driver.intentions);
        let inside = &inside.frames;
        let mut events: Vec<GroundTruth> = maneuvers.iter().chain(&straight).cloned().collect();
        events.sort_by_key(|g| g.start_frame);
        let episodes = labels::cut_episodes(&sc.name, sc.seed, inside, &outside, &events);
        (straight, episodes)
    });
    let drive_ep = Episode {
        id: format!("{}_drive", labels::drive_id(&sc.name, sc.seed)),
        source: Source::Synthetic { scenario: sc.name.clone(), seed: sc.seed },
        maneuver: Maneuver::EndAction,
        frame_rate_hz: 1.0 / STEP_S,
        first_tracked_frame: outside.len() - 1,
        maneuver_start_frame: outside.len() - 1,
        inside: std::mem::take(&mut inside.frames),
        outside,
    };
    let mut all_gt: Vec<GroundTruth> = maneuvers.iter().chain(&straight).cloned().collect();
    all_gt.sort_by_key(|g| g.start_frame);
    if let Some(out) = &opts.out {
        let toml = sc.to_toml();
        let profile_toml = profile.to_toml().map_err(|e| SimError::Profile(e.to_string()))?;
        let roads = net
            .lanes
            .iter()
            .filter(|l| !net.edges[l.edge].internal)
            .map(|l| (l.id.clone(), l.shape.points.clone()))
            .collect();
        let rec = RunRecord {
            scenario_name: &sc.name,
            seed: sc.seed,
            scenario_toml: &toml,
            profile_toml: &profile_toml,
            sumo_version: &sumo_version,
            frames: &frames,
            drive: &drive_ep,
            intentions: &driver.intentions,
            ground_truth: &all_gt,
            episodes: &episodes,
            head_poses: &inside.head_poses,
            roads,
            car_length_m: params.length_m,
            car_width_m: params.width_m,
        };
        timers.time(Stage::Record, || record::write_run(out, &rec))?;
    }
    let count = |m: Maneuver| all_gt.iter().filter(|g| g.maneuver == m).count();
    let label_starts: Vec<(Maneuver, f64)> = maneuvers.iter().map(|g| (g.maneuver, g.start_s)).collect();
    let straight_ends: Vec<usize> = straight.iter().map(|g| g.start_frame).collect();
    let check = detect::check(&detected, &label_starts, &straight_ends);
    let unlabelled: Vec<Detected> = detected.iter().filter(|d| !detect::is_labelled(d, &label_starts)).copied().collect();
    let mut intention_fates = std::collections::BTreeMap::new();
    for i in &driver.intentions {
        *intention_fates.entry(i.fate.name().to_string()).or_insert(0) += 1;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let summary = Summary {
        scenario: sc.name.clone(),
        seed: sc.seed,
        simulated_s,
        wall_s,
        real_time_factor: simulated_s / wall_s.max(1e-9),
        vehicles: departed,
        maneuvers: ManeuverCounts {
            lchange: count(Maneuver::LChange),
            rchange: count(Maneuver::RChange),
            lturn: count(Maneuver::LTurn),
            rturn: count(Maneuver::RTurn),
            end_action: count(Maneuver::EndAction),
        },
        intentions: driver.intentions.len(),
        intention_fates,
        check,
        unlabelled,
        episodes: episodes.len(),
        max_coupling_error_m: max_err,
        ego_collisions: collisions,
        stages_s: Stage::ALL.iter().map(|s| (s.name().to_string(), timers.0[*s as usize])).collect(),
        out: opts.out.as_ref().map(|p| p.display().to_string()),
    };
    Ok(RunOutput {
        summary,
        scenario: sc.clone(),
        profile,
        inside,
        frames,
        detected,
        intentions: driver.intentions,
        maneuvers,
        straight,
        episodes,
        net: prep.net.clone(),
        drive: drive_ep,
    })
}

/// The head model's view of the driver's intentions: each one carried out
/// (not abandoned, executed), with the start of the maneuver that carried
/// it out.
pub fn cue_intentions(intentions: &[crate::driver::Intention], maneuvers: &[GroundTruth]) -> Vec<CueIntention> {
    intentions
        .iter()
        .filter(|i| !i.abandoned)
        .filter_map(|i| {
            let labelled = maneuvers.iter().find(|g| g.intention == Some(i.id)).map(|g| g.start_s);
            let start = labelled.or(i.executed_s)?;
            Some(CueIntention { maneuver: i.maneuver, intention_time_s: i.time_s, maneuver_start_s: start.max(i.time_s) })
        })
        .collect()
}

/// SUMO alone on the same network and demand for the same time, no ego and
/// no b4c stages: the benchmark's reference. Returns wall seconds.
pub fn sumo_alone(env: &PythonEnv, sc: &Scenario, work_dir: &Path) -> Result<f64, SimError> {
    let tools = SumoTools::locate(env)?;
    let prep = prepare(sc, &tools, work_dir, &CarParams::default())?;
    let wall = Instant::now();
    let result = (|| -> Result<(), SimError> {
        let mut sumo = Sumo::start(env, &prep.args)?;
        let n = (sc.duration_s / STEP_S).round() as usize;
        for _ in 0..n {
            sumo.step()?;
        }
        sumo.close()?;
        Ok(())
    })();
    let _ = std::fs::remove_file(&prep.routes_file);
    let _ = std::fs::remove_file(prep.routes_file.with_extension("log"));
    result.map(|()| wall.elapsed().as_secs_f64())
}

/// The outside stream: reads the network, the driver's path and SUMO's
/// neighbours; changes nothing.
#[derive(Default)]
struct Observer {
    last_matched: Option<usize>,
    last_lane_pos: Option<(u32, u32)>,
    since_junction_m: f64,
    odometer_m: f64,
    last_t: f64,
}

impl Observer {
    #[allow(clippy::too_many_arguments)]
    fn observe(
        &mut self,
        net: &RoadNet,
        driver: &Driver,
        sumo: &mut Sumo,
        st: &crate::ego::EgoState,
        t: f64,
        target_speed: f64,
        commanded_front: XY,
        geo: bool,
    ) -> (Result<EgoFrame, SumoError>, OutsideFrame) {
        let dt = t - self.last_t;
        self.last_t = t;
        self.odometer_m += st.speed_ms.max(0.0) * dt;
        let proj = driver.path.project(st.xy);
        let seg = driver.segment_at(proj.s);
        let lane = &net.lanes[seg.lane];
        let edge = &net.edges[lane.edge];
        let speed = st.speed_ms.max(0.0);
        // Map matching: the lane of the edge whose centre is nearest, with
        // 0.3 m of hysteresis so the match does not flicker on a marking.
        let (matched, lateral) = if edge.internal {
            (seg.lane, lane.shape.project(st.xy).lateral_m)
        } else {
            let lat = |l: usize| net.lanes[l].shape.project(st.xy).lateral_m;
            let best = edge.lanes
                .iter()
                .map(|&l| (l, lat(l)))
                .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .unwrap_or((seg.lane, proj.lateral_m));
            match self.last_matched.filter(|l| edge.lanes.contains(l)) {
                Some(prev) if prev != best.0 && lat(prev).abs() < best.1.abs() + 0.3 => (prev, lat(prev)),
                _ => best,
            }
        };
        self.last_matched = Some(matched);
        let mlane = &net.lanes[matched];
        let (lane_no, total) = if edge.internal {
            self.last_lane_pos.unwrap_or((1, 1))
        } else {
            let p = (mlane.index + 1, edge.lanes.len() as u32);
            self.last_lane_pos = Some(p);
            p
        };
        // Distance to the next intersection along the path.
        let mut junction_distance = None;
        let mut inside_junction = false;
        if edge.internal {
            let j = net.junction(&junction_of_internal(&edge.id));
            if j.is_some_and(|j| j.is_intersection()) {
                junction_distance = Some(0.0);
                inside_junction = true;
                self.since_junction_m = 0.0;
            }
        }
        if junction_distance.is_none() {
            let i0 = driver.segments.iter().position(|g| g.s0 > proj.s).unwrap_or(driver.segments.len());
            let start = proj.s;
            let mut seg_i = i0.saturating_sub(1);
            loop {
                let g = driver.segments[seg_i];
                let l = &net.lanes[g.lane];
                let e = &net.edges[l.edge];
                let end = g.s0 + l.shape.length();
                if !e.internal && net.junction(&e.to).is_some_and(|j| j.is_intersection()) {
                    junction_distance = Some((end - start).max(0.0));
                    break;
                }
                seg_i += 1;
                if seg_i >= driver.segments.len() {
                    break;
                }
            }
        }
        if !inside_junction {
            self.since_junction_m += speed * dt;
        }
        let intersection = inside_junction
            || junction_distance.is_some_and(|d| d <= INTERSECTION_RADIUS_M)
            || self.since_junction_m <= INTERSECTION_RADIUS_M;
        let out = OutsideFrame {
            speed_kmh: Some(speed * 3.6),
            lane: Some(LanePosition { lane_no, total_lanes: total }),
            intersection: Some(intersection),
            junction_distance_m: junction_distance,
        };
        let frame = (|| -> Result<EgoFrame, SumoError> {
            let around = sumo.neighbourhood(EGO_ID, LEADER_RANGE_M)?;
            let sp = around.position;
            // The network's own projection where it has one, else the
            // tangent plane of generated networks.
            let (lat, lon) = if geo {
                let g = sumo.xy_to_lon_lat(XY { x: st.xy[0], y: st.xy[1] })?;
                (g.lat, g.lon)
            } else {
                crate::netgen::local_lat_lon(st.xy)
            };
            let neighbour = |v: Option<Nearby>| v.map(|n| Neighbour { id: n.id, gap_m: n.gap_m, x_m: n.position.x, y_m: n.position.y });
            Ok(EgoFrame {
                time_s: t,
                x_m: st.xy[0],
                y_m: st.xy[1],
                heading_rad: st.heading_rad,
                speed_ms: speed,
                yaw_rate: st.yaw_rate,
                steer_rad: st.steer_rad,
                latitude: Some(lat),
                longitude: Some(lon),
                lane_id: mlane.id.clone(),
                lane_no,
                total_lanes: total,
                left_lane: lane_no < total,
                right_lane: lane_no > 1,
                lateral_m: lateral,
                junction_distance_m: junction_distance,
                intersection,
                target_speed_ms: target_speed,
                sumo_x_m: sp.x,
                sumo_y_m: sp.y,
                coupling_error_m: ((sp.x - commanded_front.x).powi(2) + (sp.y - commanded_front.y).powi(2)).sqrt(),
                leader: neighbour(around.leader),
                left_leader: neighbour(around.left_leader),
                left_follower: neighbour(around.left_follower),
                right_leader: neighbour(around.right_leader),
                right_follower: neighbour(around.right_follower),
            })
        })();
        (frame, out)
    }
}

/// `:J3_0` (an internal edge id) -> `J3`.
fn junction_of_internal(edge_id: &str) -> String {
    let s = edge_id.strip_prefix(':').unwrap_or(edge_id);
    match s.rfind('_') {
        Some(i) => s[..i].to_string(),
        None => s.to_string(),
    }
}
