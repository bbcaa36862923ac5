//! One simulated run: SUMO traffic drives around the ego; the ego is a
//! rapier body following SUMO's lanes toward SUMO's target speed.
//!
//! Coupling: the body leads, SUMO follows. Every frame b4c places SUMO's
//! ego at the body's front bumper (`moveToXY`, keepRoute 2, which keeps the
//! exact position, lateral offset included), so traffic reacts to where the
//! car physically is; SUMO in turn gives the body its target speed
//! (`getSpeedWithoutTraCI`: car following, signals, speed limits) and its
//! lane-change wishes; b4c caps that speed with its own safe speed for the
//! leader the outside stream sees ([`crate::ego::following`]), as SUMO's
//! planning for a placed vehicle can miss one. Why this way: the lateral
//! motion of a lane change and the yaw of a turn must be physical, and
//! SUMO's own lane changes are instantaneous; a body chasing SUMO's ego
//! would lag it by speed x latency. The body runs one frame ahead of SUMO,
//! its step on a thread of its own ([`crate::ego::stepper`]).
//!
//! A run is the list of stages of [`Stage`], each a function in a module
//! of its name, each timed: `prepare` (the inputs), `start` (SUMO and the
//! ego's insertion), then per frame (`frame`) `observe` (the outside
//! stream, `observer`), `sumo_read` (SUMO's view of the ego), `driver`
//! (decisions), `physics` (the controller, and rapier's step or the
//! hand-over to its thread), `couple` (moveToXY) and `sumo_step`; after
//! the frames `label` (detected maneuvers, ground truth, episodes),
//! `inside` (the driver's head, cabin camera and face tracker over the
//! whole drive, cues hung on the intentions) and `record`. `drive` reads
//! as that list. [`generate`] runs many drives into a dataset.

mod frame;
pub mod generate;
mod inside;
mod label;
mod observer;
mod options;
mod prepare;
mod recording;
mod stage;
mod start;
mod summary;

use std::path::Path;
use std::time::Instant;

use anticipator::{Episode, InsideFrame};

use crate::driver::{InsideStream, InsideTrace};
use crate::head::HeadPose;
use crate::ego::body::CarParams;
use crate::ego::controller::Controller;
use crate::ego::cruise::Cruise;
use crate::ego::driver::{Driver, Intention};
use crate::ego::following::SafeFollowing;
use crate::ego::signals::SignalStop;
use crate::ego::yielding::JunctionYield;
use crate::error::SimError;
use crate::driver::DriverProfile;
use crate::record::{EgoFrame, EgoTrack, TrackWriter};
use crate::road::network::RoadNet;
use crate::scenario::{Scenario, STEP_S};
use crate::sumo::python_env::PythonEnv;
use crate::sumo::{Sumo, SumoError, SumoTools};
use crate::truth::detect::Detected;
use crate::truth::labels::{self, EpisodeRef, GroundTruth};

pub use options::{as_run, resolve_population, resolve_profile, PreflightPolicy, RunOptions};
use prepare::{prepare, Prepared};
pub use stage::Stage;
pub use summary::{ManeuverCounts, Summary};

use frame::{Drove, Fixed};
use stage::Timers;
use label::Events;
use summary::Clock;

/// SUMO's name for the ego.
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

/// Distance to a junction under which the intersection flag is set.
pub const INTERSECTION_RADIUS_M: f64 = 15.0;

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
    /// Every frame's ego state, when the run kept its streams
    /// ([`RunOptions::keep_streams`]); else empty (the run file has them).
    pub frames: Vec<EgoFrame>,
    /// Every maneuver the detector found in the ego's track.
    pub detected: Vec<Detected>,
    pub intentions: Vec<Intention>,
    pub maneuvers: Vec<GroundTruth>,
    pub straight: Vec<GroundTruth>,
    pub episodes: Vec<Episode>,
    pub net: RoadNet,
    /// The continuous drive (inside and outside streams of every frame),
    /// as recorded on `/inside` and `/outside`; the Rerun view reads it.
    pub drive: Episode,
}

/// What the drive made after its frames: the recorded frames, the
/// continuous drive, the inside trace, the intentions and their truth.
struct Made {
    pub track: EgoTrack,
    pub drive: Episode,
    pub inside: InsideTrace,
    pub intentions: Vec<Intention>,
    pub detected: Vec<Detected>,
    pub maneuvers: Vec<GroundTruth>,
    pub events: Events,
    pub episode_refs: Vec<EpisodeRef>,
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
        prep.remove_inputs();
    }
    result
}

/// The run's stages in order, each taking the state it needs and
/// returning what it makes.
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
    let mut sumo = start::start_sumo(env, opts, prep)?;
    start::start_signals(&mut sumo, sc)?;
    let sumo_version = sumo.version_label().to_string();
    let mut driver = Driver::new(&sc.ego, net, prep.route.clone(), prep.start_lane, sc.seed);
    let start::Started { mut sumo, body, front, departed } = start::insert_ego(sumo, sc, net, &driver, params)?;
    timers.add(Stage::Start, started.elapsed());

    let fixed = Fixed { net, params, controller: Controller::default(), following: SafeFollowing::default(), junction_yield: JunctionYield::default(), signal_stop: SignalStop::default(), geo: net.projection != "!", speed_sensor: sc.ego.speed_sensor.map(|spec| (spec, sc.seed)), turn_approach: sc.ego.turn_approach.map(|spec| (spec, sc.seed)) };
    let n_frames = (sc.duration_s / STEP_S).round() as usize;
    let threaded = opts.body_thread && std::thread::available_parallelism().is_ok_and(|n| n.get() > 1);
    // A caller that wants the frames gets them held; otherwise they go to
    // disk as the drive runs (an hour's frames are about 35 MB).
    let track = if opts.keep_streams {
        TrackWriter::held(n_frames + 1, frame::LOOK_BACK_FRAMES)
    } else {
        let dir = prep.routes_file.parent().unwrap_or(&opts.work_dir);
        TrackWriter::spilled(dir, n_frames + 1, frame::LOOK_BACK_FRAMES)?
    };
    let cruise = match sc.ego.speed_wander {
        Some(w) => Some(Cruise::new(w, sumo.vehicle_speed_factor(EGO_ID)?, sc.seed)),
        None => None,
    };
    let Drove { track, outside, mut tally } = frame::drive_frames(&fixed, &mut sumo, &mut driver, body, front, n_frames, track, threaded, cruise, &mut timers)?;
    tally.departed += departed;
    timers.time(Stage::Start, || sumo.close())?;

    let (detected, maneuvers) = timers.time(Stage::Label, || label::detect_maneuvers(net, track.points(), &driver.intentions));
    label::settle_fates(&mut driver.intentions, &maneuvers, track.len());
    let cues = inside::cue_intentions(&driver.intentions, &maneuvers);
    let near = inside::near_intersections_s(&outside, &cues);
    let frame_count = outside.len();
    let (mut inside, events) = if opts.keep_streams {
        let inside = timers.time(Stage::Inside, || crate::driver::simulate_inside_on_road(frame_count, &cues, &near, &profile, sc.seed));
        let events = timers.time(Stage::Label, || label::cut_events(sc, &detected, &driver.intentions, &maneuvers, &inside.frames, &outside));
        (inside, events)
    } else {
        // The stream goes by once for the episodes' windows; the writer
        // makes it again.
        let mut events = timers.time(Stage::Label, || label::cut_events(sc, &detected, &driver.intentions, &maneuvers, &[], &outside));
        let mut stream = InsideStream::new(frame_count, &cues, &near, &profile, sc.seed);
        let wanted: &[GroundTruth] = if opts.keep_episodes { &events.ground_truth } else { &[] };
        events.episodes = timers.time(Stage::Inside, || inside::cut_streamed(sc, &mut stream, &outside, wanted));
        let track_losses = stream.track_losses();
        let InsideStream { plan, cue_onsets, .. } = stream;
        (InsideTrace { plan, cue_onsets, head_poses: Vec::new(), frames: Vec::new(), track_losses }, events)
    };
    let drive = inside::drive_episode(sc, &mut inside, outside);
    let episode_refs = labels::episode_refs(&sc.name, sc.seed, frame_count, &events.ground_truth);
    let made = Made { track, drive, inside, intentions: driver.intentions, detected, maneuvers, events, episode_refs };

    if let Some(out) = &opts.out {
        let held = opts.keep_streams;
        let (drive_inside, head_poses) = (&made.drive.inside, &made.inside.head_poses);
        let (cues, near, profile) = (&cues, &near, &profile);
        let source = move || -> Box<dyn Iterator<Item = (HeadPose, InsideFrame)> + Send + '_> {
            if held {
                Box::new(head_poses.iter().copied().zip(drive_inside.iter().cloned()))
            } else {
                Box::new(InsideStream::new(frame_count, cues, near, profile, sc.seed))
            }
        };
        timers.time(Stage::Record, || recording::write_recording(out, sc, profile, &sumo_version, net, &params, &made, &source))?;
    }
    let clock = Clock { wall_s: wall.elapsed().as_secs_f64(), stages_s: timers.by_name() };
    let summary = summary::summarize(sc, &made, tally, clock, opts.out.as_ref().map(|p| p.display().to_string()));
    Ok(RunOutput {
        summary,
        scenario: sc.clone(),
        profile,
        inside: made.inside,
        frames: made.track.into_held(),
        detected: made.detected,
        intentions: made.intentions,
        maneuvers: made.maneuvers,
        straight: made.events.straight,
        episodes: made.events.episodes,
        net: prep.net.clone(),
        drive: made.drive,
    })
}

/// A SUMO error on the ego: "not known" means SUMO dropped it.
fn removed(t: f64, e: SumoError) -> SimError {
    match e {
        SumoError::TraCI { message } if message.contains("not known") => SimError::EgoRemoved {
            time_s: t,
            reason: format!("{message} (it left the network or SUMO dropped it)"),
        },
        other => SimError::Sumo(other),
    }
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
    prep.remove_inputs();
    result.map(|()| wall.elapsed().as_secs_f64())
}
