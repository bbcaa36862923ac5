//! `b4c run --rerun FILE`: one simulated drive as a Rerun recording (.rrd).
//!
//! Everything is on one timeline, `sim_time` (a duration: simulated seconds
//! from the run's start, stored in ns); the SDK's wall-clock `log_time` is
//! switched off so that replaying a file shows the drive, not when it was
//! logged. Entity paths carry their unit or frame (`_m`: network metres,
//! `_px`: cabin-camera pixels, `_rad`, `_kmh`); the README lists them all
//! with their archetypes, and `tests/rerun_rrd.rs` checks that a written
//! file holds exactly those, with Rerun's own reader.
//!
//! The dependency lives in the CLI, not in `sim` or `anticipator`: only
//! `b4c run` writes these files, and the libraries stay free of Rerun's
//! build cost.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anticipator::atomic_file::write_atomically_at;
use anticipator::features::{window_features, Window, WINDOW_FRAMES};
use anticipator::sequence_model::SequenceModel;
use anticipator::{Episode, Maneuver};
use anyhow::{Context, Result};
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{
    Arrows3D, Boxes2D, Boxes3D, LineStrips3D, Points2D, Points3D, Scalars, TextLog, Transform3D, ViewCoordinates,
};
use re_sdk_types::components::{Color, RotationQuat, TextLogLevel};
use re_sdk_types::datatypes::Quaternion;
use sim::cabin::spec::CameraSpec;
use sim::run::RunOutput;

/// The timeline every entity is logged on.
pub const TIMELINE: &str = "sim_time";

/// The anticipator sees at most this many windows at once: 7 x 0.8 s is the
/// 6 s an episode spans, the longest context it was trained on. A single
/// stream over a ten-minute drive would carry LSTM state far outside what
/// training showed it, so every step replays the last 7 windows from a
/// fresh state.
pub const CONTEXT_WINDOWS: usize = 7;

/// The driver's head in the ego frame (x forward, y left, z up, from the
/// body's centre): the left front seat of a left-hand-drive car. The head
/// model has no seat of its own; this only places the gaze arrow.
const HEAD_IN_EGO_M: [f32; 3] = [-0.1, 0.37, 1.2];
const GAZE_LENGTH_M: f32 = 1.5;
const CAR_HEIGHT_M: f32 = 1.5;

/// What was written, for the run's summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RrdSummary {
    pub path: String,
    pub frames: usize,
    /// Windows the anticipator stepped (one per 0.8 s).
    pub anticipator_windows: usize,
    /// Windows where a maneuver's probability was at or above the model's
    /// threshold (the paper's rule fires).
    pub anticipator_alarms: usize,
    /// Frames that carried face landmarks.
    pub frames_with_landmarks: usize,
}

/// Inputs beyond the run itself.
pub struct RerunInputs<'a> {
    /// Any model of the one interface: the shipped RNN, a weights file or
    /// a fitted baseline (`b4c run --model`).
    pub model: &'a dyn SequenceModel,
    /// The model's threshold, drawn beside its probabilities.
    pub threshold: f32,
    /// For the image-sized 2D space and to turn the tracker's head pose
    /// (relative to facing the camera) back into the driver's frame.
    pub camera: &'a CameraSpec,
    pub car_length_m: f64,
    pub car_width_m: f64,
}

fn quat_z(yaw_rad: f64) -> Quaternion {
    let h = (yaw_rad / 2.0) as f32;
    Quaternion::from_xyzw([0.0, 0.0, h.sin(), h.cos()])
}

fn maneuver_color(m: Maneuver) -> Color {
    match m {
        Maneuver::LChange => Color::from_rgb(40, 120, 240),
        Maneuver::RChange => Color::from_rgb(240, 120, 40),
        Maneuver::LTurn => Color::from_rgb(40, 190, 90),
        Maneuver::RTurn => Color::from_rgb(200, 50, 160),
        _ => Color::from_rgb(150, 150, 150),
    }
}

/// Fail before the drive, not after it, when the recording cannot go to
/// `path` (its directory cannot be made, or the path is a directory).
pub fn check_target(path: &Path) -> Result<()> {
    anyhow::ensure!(!path.is_dir(), "--rerun {} is a directory; give a file name", path.display());
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("--rerun: cannot create {}", dir.display()))
}

/// Write the run as a Rerun recording at `path`, through a temporary file
/// in the same directory renamed into place once complete (a failed write
/// leaves no partial file under the name asked for).
pub fn write_rrd(path: &Path, run: &RunOutput, inputs: &RerunInputs<'_>) -> Result<RrdSummary> {
    let drive = &run.drive;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    crate::out_dir::create(dir)?;
    let summary = write_atomically_at(path, |tmp| -> Result<RrdSummary> {
        let rec = RecordingStreamBuilder::new("b4c")
            .recording_name(drive.id.clone())
            .save(tmp.to_path_buf())
            .with_context(|| format!("cannot open {} for the Rerun recording", tmp.display()))?;
        // One timeline only: simulated time.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let summary = log_run(&rec, run, drive, inputs).with_context(|| format!("logging to {}", path.display()))?;
        rec.flush_blocking().map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        // Dropping the stream closes the file sink (it writes the footer).
        drop(rec);
        Ok(summary)
    })?;
    Ok(RrdSummary { path: path.display().to_string(), ..summary })
}

fn set_time(rec: &RecordingStream, t_s: f64) {
    rec.set_duration_secs(TIMELINE, t_s.max(0.0));
}

fn log_run(rec: &RecordingStream, run: &RunOutput, drive: &Episode, inputs: &RerunInputs<'_>) -> Result<RrdSummary> {
    let dt_s = 1.0 / drive.frame_rate_hz.max(1e-9);
    set_time(rec, 0.0);
    log_static(rec, run, inputs)?;

    // The drive's streams and the ego frames are one per frame; a shorter
    // one bounds what is logged rather than being indexed past.
    let frames = drive.inside.len().min(drive.outside.len()).min(run.frames.len());
    let mut frames_with_landmarks = 0;
    for (k, f) in run.frames.iter().enumerate().take(frames) {
        set_time(rec, k as f64 * dt_s);
        rec.log(
            "world/ego",
            &Transform3D::from_translation([f.x_m as f32, f.y_m as f32, 0.0]).with_quaternion(quat_z(f.heading_rad)),
        )?;
        // Neighbours' centres, half a car behind their front bumpers; SUMO
        // gives no heading for them here, so they point as the ego does
        // (they are in its lane or the next one).
        let (c, s) = (f.heading_rad.cos(), f.heading_rad.sin());
        let half = inputs.car_length_m / 2.0;
        let neighbours: Vec<_> = [&f.leader, &f.left_leader, &f.left_follower, &f.right_leader, &f.right_follower]
            .into_iter()
            .flatten()
            .collect();
        let centres = neighbours.iter().map(|n| [(n.x_m - half * c) as f32, (n.y_m - half * s) as f32, CAR_HEIGHT_M / 2.0]);
        let half_size = [half as f32, (inputs.car_width_m / 2.0) as f32, CAR_HEIGHT_M / 2.0];
        rec.log(
            "world/traffic/neighbours_m",
            &Boxes3D::from_centers_and_half_sizes(centres, neighbours.iter().map(|_| half_size))
                .with_quaternions(neighbours.iter().map(|_| RotationQuat(quat_z(f.heading_rad))))
                .with_labels(neighbours.iter().map(|n| n.id.to_string()))
                .with_colors(neighbours.iter().map(|_| Color::from_rgb(230, 110, 30))),
        )?;

        let inside = &drive.inside[k];
        // Head pose: the tracker reports it relative to facing the camera
        // ([pitch, yaw, roll], yaw decreasing to the left); the gaze arrow
        // needs it in the ego frame, so the camera's direction is added back.
        match inside.head_euler_rad {
            Some([pitch, yaw, roll]) => {
                rec.log("series/inside/head_pitch_rad", &Scalars::single(pitch))?;
                rec.log("series/inside/head_yaw_rad", &Scalars::single(yaw))?;
                rec.log("series/inside/head_roll_rad", &Scalars::single(roll))?;
                let yaw_ego = inputs.camera.azimuth_rad - yaw;
                let pitch_ego = inputs.camera.elevation_rad - pitch;
                let dir = [pitch_ego.cos() * yaw_ego.cos(), pitch_ego.cos() * yaw_ego.sin(), pitch_ego.sin()];
                rec.log(
                    "world/ego/head_gaze_m",
                    &Arrows3D::from_vectors([dir.map(|d| d as f32 * GAZE_LENGTH_M)]).with_origins([HEAD_IN_EGO_M]),
                )?;
            }
            // A lost track shows as no arrow and a gap in the series (empty
            // batches), not as the last pose frozen.
            None => {
                rec.log("world/ego/head_gaze_m", &Arrows3D::from_vectors(Vec::<[f32; 3]>::new()))?;
                for path in ["series/inside/head_pitch_rad", "series/inside/head_yaw_rad", "series/inside/head_roll_rad"] {
                    rec.log(path, &Scalars::new(Vec::<f64>::new()))?;
                }
            }
        }
        if !inside.landmarks_px.is_empty() {
            frames_with_landmarks += 1;
        }
        rec.log(
            "cabin/camera_px/landmarks",
            &Points2D::new(inside.landmarks_px.iter().map(|p| [p[0] as f32, p[1] as f32])).with_radii([3.0]),
        )?;
        let face_box = inside.face_box_px.map(|b| b.map(|v| v as f32));
        rec.log(
            "cabin/camera_px/face_box",
            &Boxes2D::from_mins_and_sizes(face_box.iter().map(|b| [b[0], b[1]]), face_box.iter().map(|b| [b[2], b[3]])),
        )?;

        let out = &drive.outside[k];
        if let Some(v) = out.speed_kmh {
            rec.log("series/outside/speed_kmh", &Scalars::single(v))?;
        }
        if let Some(l) = out.lane {
            rec.log("series/outside/lane_no", &Scalars::single(f64::from(l.lane_no)))?;
            rec.log("series/outside/total_lanes", &Scalars::single(f64::from(l.total_lanes)))?;
        }
        if let Some(d) = out.junction_distance_m {
            rec.log("series/outside/junction_distance_m", &Scalars::single(d))?;
        }
        if let Some(i) = out.intersection {
            rec.log("series/outside/intersection", &Scalars::single(if i { 1.0 } else { 0.0 }))?;
        }
    }

    let (windows, alarms) = log_anticipator(rec, drive, frames, dt_s, inputs.model, inputs.threshold)?;
    log_events(rec, run, dt_s)?;
    Ok(RrdSummary {
        path: String::new(),
        frames,
        anticipator_windows: windows,
        anticipator_alarms: alarms,
        frames_with_landmarks,
    })
}

/// What does not change over the drive: axes, roads, the car's body, the
/// camera image's extent.
fn log_static(rec: &RecordingStream, run: &RunOutput, inputs: &RerunInputs<'_>) -> Result<()> {
    rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    let net = &run.net;
    let strips = |internal: bool| -> Vec<Vec<[f32; 3]>> {
        net.lanes
            .iter()
            .filter(|l| net.edges.get(l.edge).is_some_and(|e| e.internal == internal))
            .map(|l| l.shape.points.iter().map(|p| [p[0] as f32, p[1] as f32, 0.0]).collect())
            .collect()
    };
    rec.log_static(
        "world/roads/lanes_m",
        &LineStrips3D::new(strips(false)).with_colors([Color::from_rgb(150, 150, 150)]).with_radii([0.15]),
    )?;
    rec.log_static(
        "world/roads/junction_lanes_m",
        &LineStrips3D::new(strips(true)).with_colors([Color::from_rgb(110, 110, 130)]).with_radii([0.08]),
    )?;
    rec.log_static(
        "world/ego/body_m",
        &Boxes3D::from_centers_and_half_sizes(
            [[0.0, 0.0, CAR_HEIGHT_M / 2.0]],
            [[(inputs.car_length_m / 2.0) as f32, (inputs.car_width_m / 2.0) as f32, CAR_HEIGHT_M / 2.0]],
        )
        .with_colors([Color::from_rgb(30, 130, 255)])
        .with_labels(["ego"]),
    )?;
    let (w, h) = (inputs.camera.image_width_px as f32, inputs.camera.image_height_px as f32);
    rec.log_static(
        "cabin/camera_px/image_frame",
        &Boxes2D::from_mins_and_sizes([[0.0, 0.0]], [[w, h]]).with_colors([Color::from_rgb(80, 80, 80)]).with_labels(["cabin camera"]),
    )?;
    Ok(())
}

/// The anticipator online over the drive: every 20 frames (0.8 s)
/// one window of features, stepped over the last [`CONTEXT_WINDOWS`]
/// windows. Returns (windows stepped, alarms).
fn log_anticipator(rec: &RecordingStream, drive: &Episode, frames: usize, dt_s: f64, model: &dyn SequenceModel, threshold: f32) -> Result<(usize, usize)> {
    let classes = model.setting().classes();
    let layout = model.layout();
    let paths: Vec<String> = classes.iter().map(|c| format!("series/anticipator/p_{}", c.name())).collect();
    let mut context: VecDeque<Vec<f32>> = VecDeque::with_capacity(CONTEXT_WINDOWS);
    let (mut windows, mut alarms) = (0, 0);
    let mut last_alarm: Option<Maneuver> = None;
    let mut end = WINDOW_FRAMES;
    while end < frames {
        let w = Window { end_frame: end };
        end += WINDOW_FRAMES;
        let Some(x) = window_features(&drive.inside[..frames], &drive.outside[..frames], w, layout) else { continue };
        if context.len() == CONTEXT_WINDOWS {
            context.pop_front();
        }
        context.push_back(x.iter().map(|&v| v as f32).collect());
        let mut state = model.zero_state();
        let mut probs: Vec<f32> = Vec::new();
        for x in &context {
            probs = model.step(&mut state, x).with_context(|| format!("anticipator at frame {}", w.end_frame))?.to_vec();
        }
        windows += 1;
        set_time(rec, w.end_frame as f64 * dt_s);
        // Output 0 is the padding class; 1..=K are the classes.
        for (path, p) in paths.iter().zip(probs.iter().skip(1)) {
            rec.log(path.as_str(), &Scalars::single(f64::from(*p)))?;
        }
        rec.log("series/anticipator/threshold", &Scalars::single(f64::from(threshold)))?;
        // The paper's rule: the arg-max maneuver at or above the threshold.
        let best = probs
            .iter()
            .enumerate()
            .skip(1)
            .max_by(|a, b| a.1.total_cmp(b.1))
            .and_then(|(i, &p)| classes.get(i - 1).map(|&m| (m, p)));
        let alarm = best.filter(|&(m, p)| m.is_maneuver() && p >= threshold);
        if let Some((m, p)) = alarm {
            alarms += 1;
            // One line per onset, not one per window while it lasts.
            if last_alarm != Some(m) {
                rec.log(
                    "events/anticipator",
                    &TextLog::new(format!("anticipates {m} (p = {p:.2}, threshold {threshold:.2})"))
                        .with_level(TextLogLevel::WARN)
                        .with_color(maneuver_color(m)),
                )?;
            }
        }
        last_alarm = alarm.map(|(m, _)| m);
    }
    Ok((windows, alarms))
}

/// Ground truth (maneuvers and sampled straight driving) and the driver's
/// intentions, as text on the timeline and as markers where the car was.
fn log_events(rec: &RecordingStream, run: &RunOutput, dt_s: f64) -> Result<()> {
    let at = |t_s: f64| {
        let k = ((t_s / dt_s).round().max(0.0) as usize).min(run.frames.len().saturating_sub(1));
        run.frames.get(k).map(|f| [f.x_m as f32, f.y_m as f32, 3.0])
    };
    let mut gt: Vec<_> = run.maneuvers.iter().chain(&run.straight).collect();
    gt.sort_by_key(|g| g.start_frame);
    for g in gt {
        set_time(rec, g.start_s);
        let text = match g.intention {
            Some(i) => format!("ground truth: {} starts (intention {i})", g.maneuver),
            None => format!("ground truth: {} starts", g.maneuver),
        };
        rec.log("events/ground_truth", &TextLog::new(text).with_level(TextLogLevel::INFO).with_color(maneuver_color(g.maneuver)))?;
        if let Some(p) = at(g.start_s) {
            rec.log(
                "world/markers/ground_truth_m",
                &Points3D::new([p]).with_labels([g.maneuver.name()]).with_colors([maneuver_color(g.maneuver)]).with_radii([0.6]),
            )?;
        }
    }
    for i in &run.intentions {
        set_time(rec, i.time_s);
        let fate = match i.executed_s {
            Some(t) => format!("{} (begun at {t:.2} s)", i.fate.name()),
            None => i.fate.name().to_string(),
        };
        rec.log(
            "events/intentions",
            &TextLog::new(format!("intention {}: {} ({:?}), {fate}", i.id, i.maneuver, i.cause))
                .with_level(TextLogLevel::DEBUG)
                .with_color(maneuver_color(i.maneuver)),
        )?;
        if let Some(p) = at(i.time_s) {
            rec.log(
                "world/markers/intentions_m",
                &Points3D::new([p]).with_labels([format!("intends {}", i.maneuver)]).with_colors([maneuver_color(i.maneuver)]).with_radii([0.4]),
            )?;
        }
    }
    Ok(())
}

/// The Rerun viewer to open a file with: `$B4C_RERUN_VIEWER`, else `rerun`
/// on `PATH`, else the one `pip install rerun-sdk` put in the project's
/// venv.
pub fn find_viewer() -> Option<PathBuf> {
    if let Some(v) = std::env::var_os("B4C_RERUN_VIEWER").filter(|v| !v.is_empty()) {
        let p = PathBuf::from(v);
        return p.is_file().then_some(p);
    }
    let on_path = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join("rerun"))
        .find(|p| p.is_file());
    on_path.or_else(|| {
        crate::python_env::find().ok().map(|env| env.root.join("bin").join("rerun")).filter(|p| p.is_file())
    })
}

/// Open `file` in a viewer, detached (b4c does not wait for the window).
/// Returns what happened, for the user; never fails the run, whose file is
/// written already.
pub fn spawn_viewer(file: &Path) -> String {
    let Some(viewer) = find_viewer() else {
        return format!(
            "no Rerun viewer found (set B4C_RERUN_VIEWER, put `rerun` on PATH, or `pip install rerun-sdk==0.36.3`); \
             open {} in a Rerun 0.36 viewer",
            file.display()
        );
    };
    match std::process::Command::new(&viewer)
        .arg(file)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
    {
        Ok(child) => format!("spawned {} {} (pid {})", viewer.display(), file.display(), child.id()),
        Err(e) => format!("could not start the Rerun viewer {}: {e}; open {} by hand", viewer.display(), file.display()),
    }
}

/// The anticipator `--model` names (the shipped one by default) and the
/// cabin camera of the fitted default driver profile (the spec's defaults
/// if it cannot be read).
pub fn inputs(model: &crate::model_arg::ModelArgs) -> Result<(crate::model_arg::Anticipator, CameraSpec)> {
    let anticipator = model.load().context("loading the anticipator for the Rerun view")?;
    let camera = sim::driver::DriverProfile::fitted_default().map(|p| p.camera).unwrap_or_default();
    Ok((anticipator, camera))
}
