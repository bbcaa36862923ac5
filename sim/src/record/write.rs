//! Writing the run file: every message serialised in file order on one
//! thread, written and compressed on another, through a temporary file
//! renamed into place.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use anticipator::atomic_file::write_atomically_with;
use anticipator::episode_mcap::{self, schema};
use anticipator::Episode;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde_json::{json, Value};

use super::channels::{CH_EPISODE, CH_EPISODES, CH_GT, CH_HEAD_TRUE, CH_INSIDE, CH_INTENTIONS, CH_LOCATION, CH_OUTSIDE, CH_POSE, CH_ROADS, CH_STATE, CH_TF, CH_TRAFFIC, channels};
use super::foxglove::{Color, Cube, FrameTransform, Line, LocationFix, PoseInFrame, SceneEntity, SceneUpdate, Vec3, pose, quat_z, stamp};
use super::RunRecord;
use crate::error::SimError;

fn ns_of(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}


/// The anticipator's episode message bodies, by the same field names (its
/// message structs are private; its JSON Schemas are the contract).
fn header_json(ep: &Episode, frame_count: usize) -> Value {
    json!({
        "format_version": schema::FORMAT_VERSION,
        "id": ep.id,
        "source": ep.source,
        "maneuver": ep.maneuver,
        "frame_rate_hz": ep.frame_rate_hz,
        "first_tracked_frame": ep.first_tracked_frame,
        "maneuver_start_frame": ep.maneuver_start_frame,
        "frame_count": frame_count,
    })
}

/// One message, serialised.
struct Msg {
    time_ns: u64,
    channel: usize,
    sequence: u32,
    body: Vec<u8>,
}

/// A message before serialisation: a typed value, written straight to
/// JSON (no intermediate `Value`).
type Emit<'e> = dyn FnMut(u64, usize, u32, &dyn erased::Ser) -> Result<(), SimError> + 'e;

/// Every message of the run, in file order, to `emit`: log times
/// non-decreasing, and at equal times the frame's messages first, in
/// channel order (inside before outside, as the episode reader expects of
/// a frame), then the sparse ones (intentions, ground truth, episode
/// references) in that order.
fn each_msg(r: &RunRecord<'_, '_>, emit: &mut Emit<'_>) -> Result<(), SimError> {
    emit(0, CH_EPISODE, 0, &header_json(r.drive, r.frames.len()))?;
    let lines: Vec<Line> = r
        .roads
        .iter()
        .map(|(_, pts)| Line {
            kind: 0,
            pose: pose(0.0, 0.0, 0.0, 0.0),
            thickness: 0.15,
            scale_invariant: false,
            points: pts.iter().map(|p| Vec3 { x: p[0], y: p[1], z: 0.0 }).collect(),
            color: Color { r: 0.6, g: 0.6, b: 0.6, a: 1.0 },
            colors: [],
            indices: [],
        })
        .collect();
    // Lifetime 0: the roads stay until replaced.
    let roads = SceneEntity::new(0, "roads", 0, Vec::new(), lines);
    emit(0, CH_ROADS, 0, &SceneUpdate { deletions: [], entities: [roads] })?;

    // The sparse messages, stably by time, merged in after the frames at
    // or before their time.
    let mut sparse: Vec<(u64, usize, u32, Box<dyn erased::Ser + '_>)> = Vec::new();
    for (k, i) in r.intentions.iter().enumerate() {
        sparse.push((ns_of(i.time_s), CH_INTENTIONS, k as u32, Box::new(i)));
    }
    for (k, g) in r.ground_truth.iter().enumerate() {
        sparse.push((ns_of(g.start_s), CH_GT, k as u32, Box::new(g)));
    }
    for (k, e) in r.episode_refs.iter().enumerate() {
        sparse.push((ns_of(e.last_frame as f64 * crate::scenario::STEP_S), CH_EPISODES, k as u32, Box::new(e)));
    }
    sparse.sort_by_key(|m| m.0);
    let mut sparse = sparse.into_iter().peekable();

    let frame_ns = |i: usize| {
        schema::frame_time_ns(i as u64, 1.0 / crate::scenario::STEP_S).ok_or_else(|| SimError::Record(format!("frame {i} has no log time")))
    };
    let mut inside = (r.inside)();
    let n_frames = r.frames.len();
    r.frames.try_for_each(|i, f| {
        let seq = i as u32;
        let ns = frame_ns(i)?;
        let (head_pose, inside_frame) = inside.next().ok_or_else(|| SimError::Record(format!("the inside stream ended before frame {i}")))?;
        emit(ns, CH_INSIDE, seq, &InsideJson(&inside_frame))?;
        emit(ns, CH_OUTSIDE, seq, &r.drive.outside[i])?;
        emit(ns, CH_STATE, seq, f)?;
        emit(ns, CH_HEAD_TRUE, seq, &head_pose)?;
        emit(ns, CH_POSE, seq, &PoseInFrame { timestamp: stamp(ns), frame_id: "map", pose: pose(f.x_m, f.y_m, 0.0, f.heading_rad) })?;
        emit(ns, CH_TF, seq, &FrameTransform {
            timestamp: stamp(ns),
            parent_frame_id: "map",
            child_frame_id: "ego",
            translation: Vec3 { x: f.x_m, y: f.y_m, z: 0.0 },
            rotation: quat_z(f.heading_rad),
        })?;
        if let (Some(lat), Some(lon)) = (f.latitude, f.longitude) {
            emit(ns, CH_LOCATION, seq, &LocationFix {
                timestamp: stamp(ns),
                frame_id: "ego",
                latitude: lat,
                longitude: lon,
                altitude: 0.0,
                position_covariance: [0.0; 9],
                position_covariance_type: 0,
            })?;
        }
        let cube = |x_m: f64, y_m: f64, yaw_rad: f64, rgb: [f64; 3]| Cube {
            pose: pose(x_m, y_m, 0.75, yaw_rad),
            size: Vec3 { x: r.car_length_m, y: r.car_width_m, z: 1.5 },
            color: Color { r: rgb[0], g: rgb[1], b: rgb[2], a: 0.9 },
        };
        let mut cubes = vec![cube(f.x_m, f.y_m, f.heading_rad, [0.1, 0.5, 1.0])];
        for n in [&f.leader, &f.left_leader, &f.left_follower, &f.right_leader, &f.right_follower].into_iter().flatten() {
            // Neighbours' centres, half a car behind their front bumpers.
            let (c, s) = (f.heading_rad.cos(), f.heading_rad.sin());
            let d = r.car_length_m / 2.0;
            cubes.push(cube(n.x_m - d * c, n.y_m - d * s, f.heading_rad, [0.9, 0.4, 0.1]));
        }
        let traffic = SceneEntity::new(ns, "traffic", 80_000_000, cubes, Vec::new());
        emit(ns, CH_TRAFFIC, seq, &SceneUpdate { deletions: [], entities: [traffic] })?;
        let next_ns = if i + 1 < n_frames { Some(frame_ns(i + 1)?) } else { None };
        while let Some((t, ch, k, v)) = sparse.next_if(|m| next_ns.is_none_or(|n| m.0 < n)) {
            emit(t, ch, k, v.as_ref())?;
        }
        Ok(())
    })?;
    for (t, ch, k, v) in sparse {
        emit(t, ch, k, v.as_ref())?;
    }
    Ok(())
}

/// Object-safe JSON serialisation for the message stream.
mod erased {
    pub trait Ser {
        fn to_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()>;
    }
    impl<T: serde::Serialize> Ser for T {
        fn to_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
            serde_json::to_writer(out, self)
        }
    }
}

/// An `/inside` body, as the episode files write it (same bytes as serde,
/// matches that repeat the landmarks copied rather than formatted again).
struct InsideJson<'a>(&'a anticipator::InsideFrame);

impl erased::Ser for InsideJson<'_> {
    fn to_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        episode_mcap::inside_json(self.0, out)
    }
}

/// Messages in flight between the serialising thread and the writer: deep
/// enough to ride out a chunk's compression, small enough to stay in cache.
const PIPELINE_DEPTH: usize = 512;

/// Write the run to `path` through a temporary file renamed into place
/// once complete: a failed run leaves no file behind.
///
/// Two threads, producing the same bytes as one would: the messages are
/// serialised on one, and this one writes (and compresses) them in order
/// as they come.
pub fn write_run(path: &Path, r: &RunRecord<'_, '_>) -> Result<(), SimError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| SimError::io(format!("cannot create {}", dir.display()), e))?;
    write_atomically_with(path, |file| {
        std::thread::scope(|scope| -> Result<(), SimError> {
            let (to_writer, from_serialiser) = std::sync::mpsc::sync_channel::<Msg>(PIPELINE_DEPTH);
            // Written bodies come back for reuse: no allocation per message.
            let (recycle, recycled) = std::sync::mpsc::channel::<Vec<u8>>();
            let serialiser = scope.spawn(move || -> Result<(), SimError> {
                each_msg(r, &mut |time_ns, channel, sequence, v| {
                    let mut body = recycled.try_recv().unwrap_or_default();
                    body.clear();
                    v.to_json(&mut body).map_err(|e| SimError::Record(e.to_string()))?;
                    // A closed channel: the writer failed and says why.
                    to_writer.send(Msg { time_ns, channel, sequence, body }).map_err(|_| SimError::Record("the run writer stopped".into()))
                })
            });
            let written = write_messages(file, r, from_serialiser, &recycle);
            let serialised = serialiser.join().unwrap_or_else(|_| Err(SimError::Record("the run serialiser thread panicked".into())));
            // The writer's error is the cause when both failed.
            written.and(serialised)
        })
    })
}

/// The MCAP container around the message stream: metadata, channels, the
/// messages as they arrive.
fn write_messages(
    file: &std::fs::File,
    r: &RunRecord<'_, '_>,
    messages: std::sync::mpsc::Receiver<Msg>,
    recycle: &std::sync::mpsc::Sender<Vec<u8>>,
) -> Result<(), SimError> {
    let rec = |e: mcap::McapError| SimError::Record(e.to_string());
    let options = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        // Level 1, as the episode files (see anticipator's episode_mcap).
        .compression_threads(0)
        .compression_level(1)
        .library(format!("b4c-sim/{}", env!("CARGO_PKG_VERSION")));
    let mut w = options.create(BufWriter::new(file)).map_err(rec)?;
    w.write_metadata(&Metadata {
        name: schema::METADATA_NAME.into(),
        metadata: BTreeMap::from([(schema::METADATA_FORMAT_VERSION_KEY.into(), schema::FORMAT_VERSION.to_string())]),
    })
    .map_err(rec)?;
    w.write_metadata(&Metadata {
        name: "b4c.run".into(),
        metadata: BTreeMap::from([
            ("scenario".into(), r.scenario_name.to_string()),
            ("seed".into(), r.seed.to_string()),
            ("sumo".into(), r.sumo_version.to_string()),
            ("scenario_toml".into(), r.scenario_toml.to_string()),
            ("driver_profile_toml".into(), r.profile_toml.to_string()),
        ]),
    })
    .map_err(rec)?;
    let mut ids = Vec::new();
    for (topic, name, text) in channels() {
        let schema_id = w.add_schema(name, schema::SCHEMA_ENCODING, text.as_bytes()).map_err(rec)?;
        ids.push(w.add_channel(schema_id, topic, schema::MESSAGE_ENCODING, &BTreeMap::new()).map_err(rec)?);
    }
    for m in messages {
        let header = MessageHeader { channel_id: ids[m.channel], sequence: m.sequence, log_time: m.time_ns, publish_time: m.time_ns };
        w.write_to_known_channel(&header, &m.body).map_err(rec)?;
        let _ = recycle.send(m.body);
    }
    w.finish().map_err(rec)?;
    w.into_inner().flush().map_err(|e| SimError::io("flushing the run file", e))?;
    Ok(())
}

