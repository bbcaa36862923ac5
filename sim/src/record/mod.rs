//! The run file: one MCAP holding the continuous drive, the driver's
//! intentions, the ground truth and the cut episodes.
//!
//! Channels (JSON messages, JSON Schema; log times in ns from the run's
//! start, non-decreasing through the file):
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/episode`, `/inside`, `/outside` | `b4c.Episode`, `b4c.InsideFrame`, `b4c.OutsideFrame` (anticipator's episode layout) | the continuous drive as one episode, every frame; `/inside` is the simulated face tracker (68 landmarks, face box, matched points, head Euler angles, likelihood) |
//! | `/ego/state` | `b4c.EgoState` | every frame |
//! | `/ego/pose` | `foxglove.PoseInFrame` | every frame, frame `map` |
//! | `/tf` | `foxglove.FrameTransform` | every frame, `map` to `ego` |
//! | `/ego/location` | `foxglove.LocationFix` | every frame |
//! | `/scene/traffic` | `foxglove.SceneUpdate` | every frame: the ego and its neighbours |
//! | `/scene/roads` | `foxglove.SceneUpdate` | once at 0: every lane's centre line |
//! | `/intentions` | `b4c.Intention` | at the intention's time |
//! | `/ground_truth` | `b4c.GroundTruth` | at the maneuver's start |
//! | `/episodes` | `b4c.EpisodeRef` | at the cut episode's last frame: its id, maneuver and drive frames |
//! | `/head/true` | `b4c.HeadPose` | every frame: the head model's true pose |
//!
//! A cut episode is 6 s of the drive, so the file keeps only its reference
//! (`/episodes`): [`read_run`] cuts it again from the drive with the same
//! function the run used ([`crate::truth::labels::cut_episode`]), frame for
//! frame the episode the run made. (Earlier files also held each episode
//! as an attachment, a second copy of 63 % of the drive's inside stream
//! that took 40 % of the time spent writing the file.) The file as a whole
//! reads with `anticipator::episode_mcap::read_episode` as the continuous
//! drive.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use anticipator::episode_mcap::{self, schema};
use anticipator::{Episode, Source};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde::Serialize;
use serde_json::{json, Value};

use crate::ego::driver::Intention;
use crate::error::SimError;
use crate::head::HeadPose;
use crate::truth::detect::TrackPoint;
use crate::truth::labels::GroundTruth;

/// What one frame of the drive recorded, beyond the outside stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EgoFrame {
    pub time_s: f64,
    /// Centre of mass, network coordinates (m).
    pub x_m: f64,
    pub y_m: f64,
    /// Heading, radians counter-clockwise from east.
    pub heading_rad: f64,
    pub speed_ms: f64,
    pub yaw_rate: f64,
    pub steer_rad: f64,
    pub latitude: Option<f64>,
    pub longitude: Option<f64>,
    /// Matched lane (SUMO id), lane numbers from the right.
    pub lane_id: String,
    pub lane_no: u32,
    pub total_lanes: u32,
    pub left_lane: bool,
    pub right_lane: bool,
    /// Offset from the matched lane's centre (m, left positive).
    pub lateral_m: f64,
    pub junction_distance_m: Option<f64>,
    pub intersection: bool,
    /// The ego's target speed (m/s): SUMO's, capped by b4c's safe speed
    /// for the leader (`following`).
    pub target_speed_ms: f64,
    /// SUMO's position of the ego (front bumper) and its distance to the
    /// body's front bumper.
    pub sumo_x_m: f64,
    pub sumo_y_m: f64,
    pub coupling_error_m: f64,
    pub leader: Option<Neighbour>,
    pub left_leader: Option<Neighbour>,
    pub left_follower: Option<Neighbour>,
    pub right_leader: Option<Neighbour>,
    pub right_follower: Option<Neighbour>,
}

/// The detector reads a recorded frame as a point of the ego's track.
impl From<&EgoFrame> for TrackPoint {
    fn from(f: &EgoFrame) -> TrackPoint {
        TrackPoint { time_s: f.time_s, xy_m: [f.x_m, f.y_m], heading_rad: f.heading_rad, speed_ms: f.speed_ms }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Neighbour {
    pub id: String,
    /// Gap along the lane (m).
    pub gap_m: f64,
    /// Its front bumper, network coordinates.
    pub x_m: f64,
    pub y_m: f64,
}

/// Everything a run writes.
pub struct RunRecord<'a> {
    pub scenario_name: &'a str,
    pub seed: u64,
    pub scenario_toml: &'a str,
    /// The driver profile as used (overrides and knobs applied), TOML.
    pub profile_toml: &'a str,
    pub sumo_version: &'a str,
    pub frames: &'a [EgoFrame],
    pub drive: &'a Episode,
    pub intentions: &'a [Intention],
    pub ground_truth: &'a [GroundTruth],
    pub episodes: &'a [Episode],
    /// The head model's true pose per frame (what the tracker estimates).
    pub head_poses: &'a [HeadPose],
    /// Lane centre lines for the road scene.
    pub roads: Vec<(String, Vec<[f64; 2]>)>,
    pub car_length_m: f64,
    pub car_width_m: f64,
}

// The b4c.* schemas name every field, require each and allow no other, so
// a file's messages can be checked against the schemas it carries
// (tests/recording_schemas.rs) and a field added to or dropped from a
// message without its schema fails there. Maneuver and cause are the
// serde names of `anticipator::Maneuver` and `driver::Cause`.
const EGO_STATE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.EgoState",
  "description": "The ego car at one frame: body state (network coordinates, metres, radians counter-clockwise from east), matched lane numbered from the right, SUMO's target speed and position, and the nearest vehicles ahead and beside.",
  "type": "object",
  "$defs": {
    "neighbour": {
      "description": "A nearby vehicle: its SUMO id, gap along the lane (m) and front bumper (network coordinates); null when there is none.",
      "type": ["object", "null"],
      "properties": {
        "id": { "type": "string" },
        "gap_m": { "type": "number" },
        "x_m": { "type": "number" },
        "y_m": { "type": "number" }
      },
      "required": ["id", "gap_m", "x_m", "y_m"],
      "additionalProperties": false
    }
  },
  "properties": {
    "time_s": { "type": "number", "minimum": 0 },
    "x_m": { "description": "Centre of mass.", "type": "number" },
    "y_m": { "type": "number" },
    "heading_rad": { "type": "number" },
    "speed_ms": { "type": "number" },
    "yaw_rate": { "description": "rad/s.", "type": "number" },
    "steer_rad": { "type": "number" },
    "latitude": { "type": ["number", "null"], "minimum": -90, "maximum": 90 },
    "longitude": { "type": ["number", "null"], "minimum": -180, "maximum": 180 },
    "lane_id": { "description": "Matched lane, SUMO id.", "type": "string" },
    "lane_no": { "description": "Matched lane, 1 the rightmost.", "type": "integer", "minimum": 0 },
    "total_lanes": { "type": "integer", "minimum": 0 },
    "left_lane": { "description": "A lane to the left.", "type": "boolean" },
    "right_lane": { "type": "boolean" },
    "lateral_m": { "description": "Offset from the matched lane's centre, left positive.", "type": "number" },
    "junction_distance_m": { "type": ["number", "null"] },
    "intersection": { "type": "boolean" },
    "target_speed_ms": { "description": "SUMO's, capped by b4c's safe speed for the leader.", "type": "number" },
    "sumo_x_m": { "description": "SUMO's ego position (front bumper).", "type": "number" },
    "sumo_y_m": { "type": "number" },
    "coupling_error_m": { "description": "Distance from SUMO's ego to the body's front bumper.", "type": "number", "minimum": 0 },
    "leader": { "$ref": "#/$defs/neighbour" },
    "left_leader": { "$ref": "#/$defs/neighbour" },
    "left_follower": { "$ref": "#/$defs/neighbour" },
    "right_leader": { "$ref": "#/$defs/neighbour" },
    "right_follower": { "$ref": "#/$defs/neighbour" }
  },
  "required": ["time_s", "x_m", "y_m", "heading_rad", "speed_ms", "yaw_rate", "steer_rad", "latitude", "longitude", "lane_id", "lane_no", "total_lanes", "left_lane", "right_lane", "lateral_m", "junction_distance_m", "intersection", "target_speed_ms", "sumo_x_m", "sumo_y_m", "coupling_error_m", "leader", "left_leader", "left_follower", "right_leader", "right_follower"],
  "additionalProperties": false
}"##;
const INTENTION_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.Intention",
  "description": "A maneuver the driver decided on: kind, time_s, cause, executed_s (when b4c began executing it, null if it never did), abandoned, and fate (what became of it).",
  "type": "object",
  "properties": {
    "id": { "type": "integer", "minimum": 0, "maximum": 4294967295 },
    "maneuver": { "enum": ["lchange", "rchange", "lturn", "rturn"] },
    "time_s": { "type": "number", "minimum": 0 },
    "cause": { "enum": ["route", "script", "sumo_strategic", "sumo_speed_gain", "sumo_keep_right"] },
    "executed_s": { "type": ["number", "null"] },
    "abandoned": { "type": "boolean" },
    "fate": { "enum": ["pending", "executed", "not_seen", "unfinished", "no_lane", "blocked", "no_junction", "missed", "rerouted"] }
  },
  "required": ["id", "maneuver", "time_s", "cause", "executed_s", "abandoned", "fate"],
  "additionalProperties": false
}"##;
const GROUND_TRUTH_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.GroundTruth",
  "description": "A maneuver as the detector finds it in the ego's track (or a sampled straight-driving event, end_action): start_frame and start_s of the drive, end_frame, and the id of the intention it carried out (null if none).",
  "type": "object",
  "properties": {
    "maneuver": { "enum": ["end_action", "lchange", "rchange", "lturn", "rturn"] },
    "start_frame": { "type": "integer", "minimum": 0 },
    "start_s": { "type": "number", "minimum": 0 },
    "end_frame": { "type": "integer", "minimum": 0 },
    "intention": { "type": ["integer", "null"], "minimum": 0, "maximum": 4294967295 }
  },
  "required": ["maneuver", "start_frame", "start_s", "end_frame", "intention"],
  "additionalProperties": false
}"##;
const HEAD_TRUE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.HeadPose",
  "description": "The driver's true head orientation (head model, driver frame: yaw positive left, pitch positive up, roll positive right ear down), radians; /inside carries the tracker's noisy estimate of it.",
  "type": "object",
  "properties": {
    "yaw_rad": { "type": "number" },
    "pitch_rad": { "type": "number" },
    "roll_rad": { "type": "number" }
  },
  "required": ["yaw_rad", "pitch_rad", "roll_rad"],
  "additionalProperties": false
}"##;
const EPISODE_REF_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.EpisodeRef",
  "description": "A cut episode: its id, maneuver and the drive frames it spans (the 6 s ending at the maneuver start, last_frame); sim::record::read_run cuts it from the drive.",
  "type": "object",
  "properties": {
    "id": { "type": "string" },
    "maneuver": { "enum": ["end_action", "lchange", "rchange", "lturn", "rturn"] },
    "first_frame": { "type": "integer", "minimum": 0 },
    "last_frame": { "type": "integer", "minimum": 0 }
  },
  "required": ["id", "maneuver", "first_frame", "last_frame"],
  "additionalProperties": false
}"##;

const TIME_DEF: &str = r#"{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}}"#;
fn vec3_def() -> &'static str {
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#
}
fn quat_def() -> &'static str {
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#
}

/// The schemas the file carries for its `foxglove.*` channels: each
/// message's fields and types, a description for MCAP tools. Foxglove's
/// viewer goes by the schema name; what it expects of each message is the
/// official schema, which tests/recording_schemas.rs checks every message
/// against.
fn foxglove_schema(name: &str) -> String {
    let pose = format!(r#"{{"type":"object","properties":{{"position":{},"orientation":{}}}}}"#, vec3_def(), quat_def());
    let color = r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}"#;
    let body = match name {
        "foxglove.PoseInFrame" => format!(
            r#""properties":{{"timestamp":{TIME_DEF},"frame_id":{{"type":"string"}},"pose":{pose}}}"#
        ),
        "foxglove.FrameTransform" => format!(
            r#""properties":{{"timestamp":{TIME_DEF},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{},"rotation":{}}}"#,
            vec3_def(),
            quat_def()
        ),
        "foxglove.LocationFix" => format!(
            r#""properties":{{"timestamp":{TIME_DEF},"frame_id":{{"type":"string"}},"latitude":{{"type":"number"}},"longitude":{{"type":"number"}},"altitude":{{"type":"number"}},"position_covariance":{{"type":"array","items":{{"type":"number"}}}},"position_covariance_type":{{"type":"integer"}}}}"#
        ),
        _ => format!(
            r#""properties":{{"deletions":{{"type":"array"}},"entities":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME_DEF},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{TIME_DEF},"frame_locked":{{"type":"boolean"}},"metadata":{{"type":"array"}},"arrows":{{"type":"array"}},"spheres":{{"type":"array"}},"cylinders":{{"type":"array"}},"triangles":{{"type":"array"}},"texts":{{"type":"array"}},"models":{{"type":"array"}},"cubes":{{"type":"array","items":{{"type":"object","properties":{{"pose":{pose},"size":{},"color":{color}}}}}}},"lines":{{"type":"array","items":{{"type":"object","properties":{{"type":{{"type":"integer"}},"pose":{pose},"thickness":{{"type":"number"}},"scale_invariant":{{"type":"boolean"}},"points":{{"type":"array","items":{}}},"color":{color},"colors":{{"type":"array"}},"indices":{{"type":"array"}}}}}}}}}}}}}}}}"#,
            vec3_def(),
            vec3_def()
        ),
    };
    format!(r#"{{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"{name}","type":"object",{body}}}"#)
}

// Typed Foxglove messages: serialised straight to JSON, field order as in
// Foxglove's schemas, without building a `Value` tree (a map allocation
// per object) for each of the drive's frames.
#[derive(Serialize)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

fn stamp(ns: u64) -> Stamp {
    Stamp { sec: ns / 1_000_000_000, nsec: ns % 1_000_000_000 }
}

#[derive(Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

fn quat_z(yaw_rad: f64) -> Quat {
    Quat { x: 0.0, y: 0.0, z: (yaw_rad / 2.0).sin(), w: (yaw_rad / 2.0).cos() }
}

#[derive(Serialize)]
struct Pose {
    position: Vec3,
    orientation: Quat,
}

fn pose(x_m: f64, y_m: f64, z_m: f64, yaw_rad: f64) -> Pose {
    Pose { position: Vec3 { x: x_m, y: y_m, z: z_m }, orientation: quat_z(yaw_rad) }
}

#[derive(Serialize)]
struct PoseInFrame {
    timestamp: Stamp,
    frame_id: &'static str,
    pose: Pose,
}

#[derive(Serialize)]
struct FrameTransform {
    timestamp: Stamp,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vec3,
    rotation: Quat,
}

#[derive(Serialize)]
struct LocationFix {
    timestamp: Stamp,
    frame_id: &'static str,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: [f64; 9],
    position_covariance_type: u8,
}

#[derive(Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Serialize)]
struct Cube {
    pose: Pose,
    size: Vec3,
    color: Color,
}

#[derive(Serialize)]
struct Line {
    /// Foxglove's LineType: 0 is a line strip.
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Color,
    /// Per-point colours and indices into `points`: required by the
    /// schema, empty for one colour and the points in order.
    colors: Empty,
    indices: Empty,
}

/// A primitive list b4c never fills. Foxglove's schemas require every
/// list of a message, empty or not (a viewer may index any of them), so
/// these are written as `[]` rather than left out.
type Empty = [u8; 0];

/// Every field Foxglove's `foxglove.SceneEntity` requires, in its order.
#[derive(Serialize)]
struct SceneEntity {
    timestamp: Stamp,
    frame_id: &'static str,
    id: &'static str,
    lifetime: Stamp,
    frame_locked: bool,
    metadata: Empty,
    arrows: Empty,
    cubes: Vec<Cube>,
    spheres: Empty,
    cylinders: Empty,
    lines: Vec<Line>,
    triangles: Empty,
    texts: Empty,
    models: Empty,
}

impl SceneEntity {
    /// An entity of cubes and lines in frame `map`.
    fn new(ns: u64, id: &'static str, lifetime_ns: u64, cubes: Vec<Cube>, lines: Vec<Line>) -> SceneEntity {
        SceneEntity {
            timestamp: stamp(ns),
            frame_id: "map",
            id,
            lifetime: stamp(lifetime_ns),
            frame_locked: false,
            metadata: [],
            arrows: [],
            cubes,
            spheres: [],
            cylinders: [],
            lines,
            triangles: [],
            texts: [],
            models: [],
        }
    }
}

#[derive(Serialize)]
struct SceneUpdate {
    deletions: [u8; 0],
    entities: [SceneEntity; 1],
}

fn ns_of(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Topic, schema name, schema text of every channel, in channel-id order.
fn channels() -> Vec<(&'static str, &'static str, Cow<'static, str>)> {
    vec![
        (schema::EPISODE_TOPIC, schema::EPISODE.schema_name, Cow::Borrowed(schema::EPISODE.schema)),
        (schema::INSIDE_TOPIC, schema::INSIDE.schema_name, Cow::Borrowed(schema::INSIDE.schema)),
        (schema::OUTSIDE_TOPIC, schema::OUTSIDE.schema_name, Cow::Borrowed(schema::OUTSIDE.schema)),
        ("/ego/state", "b4c.EgoState", Cow::Borrowed(EGO_STATE_SCHEMA)),
        ("/ego/pose", "foxglove.PoseInFrame", Cow::Owned(foxglove_schema("foxglove.PoseInFrame"))),
        ("/tf", "foxglove.FrameTransform", Cow::Owned(foxglove_schema("foxglove.FrameTransform"))),
        ("/ego/location", "foxglove.LocationFix", Cow::Owned(foxglove_schema("foxglove.LocationFix"))),
        ("/scene/traffic", "foxglove.SceneUpdate", Cow::Owned(foxglove_schema("foxglove.SceneUpdate"))),
        ("/scene/roads", "foxglove.SceneUpdate", Cow::Owned(foxglove_schema("foxglove.SceneUpdate"))),
        ("/intentions", "b4c.Intention", Cow::Borrowed(INTENTION_SCHEMA)),
        ("/ground_truth", "b4c.GroundTruth", Cow::Borrowed(GROUND_TRUTH_SCHEMA)),
        ("/episodes", "b4c.EpisodeRef", Cow::Borrowed(EPISODE_REF_SCHEMA)),
        ("/head/true", "b4c.HeadPose", Cow::Borrowed(HEAD_TRUE_SCHEMA)),
    ]
}

const CH_EPISODE: usize = 0;
const CH_INSIDE: usize = 1;
const CH_OUTSIDE: usize = 2;
const CH_STATE: usize = 3;
const CH_POSE: usize = 4;
const CH_TF: usize = 5;
const CH_LOCATION: usize = 6;
const CH_TRAFFIC: usize = 7;
const CH_ROADS: usize = 8;
const CH_INTENTIONS: usize = 9;
const CH_GT: usize = 10;
const CH_EPISODES: usize = 11;
const CH_HEAD_TRUE: usize = 12;

/// The anticipator's episode message bodies, by the same field names (its
/// message structs are private; its JSON Schemas are the contract).
fn header_json(ep: &Episode) -> Value {
    json!({
        "format_version": schema::FORMAT_VERSION,
        "id": ep.id,
        "source": ep.source,
        "maneuver": ep.maneuver,
        "frame_rate_hz": ep.frame_rate_hz,
        "first_tracked_frame": ep.first_tracked_frame,
        "maneuver_start_frame": ep.maneuver_start_frame,
        "frame_count": ep.frame_count(),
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
fn each_msg(r: &RunRecord<'_>, emit: &mut Emit<'_>) -> Result<(), SimError> {
    emit(0, CH_EPISODE, 0, &header_json(r.drive))?;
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
    let drive_prefix = format!("{}_", crate::truth::labels::drive_id(r.scenario_name, r.seed));
    for (k, ep) in r.episodes.iter().enumerate() {
        let range = ep.id.strip_prefix(&drive_prefix).unwrap_or("");
        let mut it = range.split('_').map(|v| v.parse::<usize>().unwrap_or(0));
        let (first, last) = (it.next().unwrap_or(0), it.next().unwrap_or(0));
        sparse.push((ns_of(last as f64 * crate::scenario::STEP_S), CH_EPISODES, k as u32, Box::new(json!({"id": ep.id, "maneuver": ep.maneuver,
            "first_frame": first, "last_frame": last}))));
    }
    sparse.sort_by_key(|m| m.0);
    let mut sparse = sparse.into_iter().peekable();

    let frame_ns = |i: usize| {
        schema::frame_time_ns(i as u64, 1.0 / crate::scenario::STEP_S).ok_or_else(|| SimError::Record(format!("frame {i} has no log time")))
    };
    for (i, f) in r.frames.iter().enumerate() {
        let seq = i as u32;
        let ns = frame_ns(i)?;
        emit(ns, CH_INSIDE, seq, &InsideJson(&r.drive.inside[i]))?;
        emit(ns, CH_OUTSIDE, seq, &r.drive.outside[i])?;
        emit(ns, CH_STATE, seq, f)?;
        if let Some(h) = r.head_poses.get(i) {
            emit(ns, CH_HEAD_TRUE, seq, h)?;
        }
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
        let next_ns = if i + 1 < r.frames.len() { Some(frame_ns(i + 1)?) } else { None };
        while let Some((t, ch, k, v)) = sparse.next_if(|m| next_ns.is_none_or(|n| m.0 < n)) {
            emit(t, ch, k, v.as_ref())?;
        }
    }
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
pub fn write_run(path: &Path, r: &RunRecord<'_>) -> Result<(), SimError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| SimError::io(format!("cannot create {}", dir.display()), e))?;
    let tmp = tempfile::Builder::new()
        .prefix(".b4c-run.")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| SimError::io(format!("cannot create a temporary file in {}", dir.display()), e))?;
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
        let written = write_messages(tmp.as_file(), r, from_serialiser, &recycle);
        let serialised = serialiser.join().unwrap_or_else(|_| Err(SimError::Record("the run serialiser thread panicked".into())));
        // The writer's error is the cause when both failed.
        written.and(serialised)
    })?;
    tmp.as_file().sync_all().map_err(|e| SimError::io("syncing the run file", e))?;
    tmp.persist(path).map_err(|e| SimError::io(format!("cannot write {}", path.display()), e.error))?;
    Ok(())
}

/// The MCAP container around the message stream: metadata, channels, the
/// messages as they arrive.
fn write_messages(
    file: &std::fs::File,
    r: &RunRecord<'_>,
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

/// A run file read back.
#[derive(Debug, Clone)]
pub struct RunFile {
    /// The continuous drive.
    pub drive: Episode,
    /// The cut episodes, in the order written.
    pub episodes: Vec<Episode>,
    pub intentions: Vec<Value>,
    pub ground_truth: Vec<Value>,
    pub ego: Vec<Value>,
}

pub fn read_run(path: &Path) -> Result<RunFile, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(format!("cannot read {}", path.display()), e))?;
    let drive = episode_mcap::read_episode_from_bytes(&bytes).map_err(|e| SimError::Record(format!("{}: {e}", path.display())))?;
    let rec = |e: mcap::McapError| SimError::Record(format!("{}: {e}", path.display()));
    let bad = |what: String| SimError::Record(format!("{}: {what}", path.display()));
    let mut intentions = Vec::new();
    let mut ground_truth = Vec::new();
    let mut ego = Vec::new();
    let mut refs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).map_err(rec)? {
        let m = m.map_err(rec)?;
        match m.channel.topic.as_str() {
            "/intentions" => intentions.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/intentions: {e}")))?),
            "/ground_truth" => ground_truth.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/ground_truth: {e}")))?),
            "/ego/state" => ego.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/ego/state: {e}")))?),
            "/episodes" => refs.push(serde_json::from_slice::<EpisodeRef>(&m.data).map_err(|e| bad(format!("/episodes: {e}")))?),
            _ => {}
        }
    }
    let Source::Synthetic { scenario, seed } = &drive.source else {
        return Err(bad("the drive is not a simulated one".into()));
    };
    let episodes = refs
        .iter()
        .map(|r| {
            let ep = crate::truth::labels::cut_episode(scenario, *seed, &drive.inside, &drive.outside, r.last_frame, r.maneuver)
                .ok_or_else(|| bad(format!("episode {} ends at frame {}, outside the drive's {} frames or under 6 s into it", r.id, r.last_frame, drive.frame_count())))?;
            if ep.id != r.id {
                return Err(bad(format!("episode {} does not match its frames (they make {})", r.id, ep.id)));
            }
            Ok(ep)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(RunFile { drive, episodes, intentions, ground_truth, ego })
}

/// A `/episodes` message as read back.
#[derive(serde::Deserialize)]
struct EpisodeRef {
    id: String,
    maneuver: anticipator::Maneuver,
    last_frame: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use anticipator::{InsideFrame, Maneuver, OutsideFrame};

    #[test]
    fn the_intention_schema_names_every_fate() {
        let schema: serde_json::Value = serde_json::from_str(INTENTION_SCHEMA).expect("schema is JSON");
        let listed: Vec<&str> = schema["properties"]["fate"]["enum"].as_array().expect("fate enum").iter().filter_map(|v| v.as_str()).collect();
        let fates: Vec<&str> = crate::ego::driver::Fate::ALL.iter().map(|f| f.name()).collect();
        assert_eq!(listed, fates);
    }

    fn ego(i: usize) -> EgoFrame {
        let x_m = i as f64;
        EgoFrame {
            time_s: i as f64 * crate::scenario::STEP_S,
            x_m,
            y_m: 0.0,
            heading_rad: 0.0,
            speed_ms: 25.0,
            yaw_rate: 0.0,
            steer_rad: 0.0,
            latitude: None,
            longitude: None,
            lane_id: "e_0".into(),
            lane_no: 1,
            total_lanes: 2,
            left_lane: true,
            right_lane: false,
            lateral_m: 0.0,
            junction_distance_m: None,
            intersection: false,
            target_speed_ms: 25.0,
            sumo_x_m: x_m,
            sumo_y_m: 0.0,
            coupling_error_m: 0.0,
            leader: None,
            left_leader: None,
            left_follower: None,
            right_leader: None,
            right_follower: None,
        }
    }

    fn streams(n: usize) -> (Vec<InsideFrame>, Vec<OutsideFrame>) {
        let inside = (0..n).map(|i| InsideFrame { likelihood: Some(i as f64), ..InsideFrame::default() }).collect();
        let outside = (0..n).map(|i| OutsideFrame { speed_kmh: Some(i as f64), ..OutsideFrame::default() }).collect();
        (inside, outside)
    }

    /// A drive of `n` frames holding `episodes`.
    fn write(path: &Path, n: usize, episodes: &[Episode]) -> Result<(), SimError> {
        let (inside, outside) = streams(n);
        let drive = Episode {
            id: "sim7_t_drive".into(),
            source: Source::Synthetic { scenario: "t".into(), seed: 7 },
            maneuver: Maneuver::EndAction,
            frame_rate_hz: 1.0 / crate::scenario::STEP_S,
            first_tracked_frame: n - 1,
            maneuver_start_frame: n - 1,
            inside,
            outside,
        };
        let frames: Vec<EgoFrame> = (0..n).map(ego).collect();
        write_run(path, &RunRecord {
            scenario_name: "t",
            seed: 7,
            scenario_toml: "",
            profile_toml: "",
            sumo_version: "test",
            frames: &frames,
            drive: &drive,
            intentions: &[],
            ground_truth: &[],
            episodes,
            head_poses: &[],
            roads: Vec::new(),
            car_length_m: 4.5,
            car_width_m: 1.8,
        })
    }

    #[test]
    fn episodes_read_back_as_the_run_cut_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let (inside, outside) = streams(400);
        let cut = |f, m| crate::truth::labels::cut_episode("t", 7, &inside, &outside, f, m).expect("cut");
        let episodes = vec![cut(150, Maneuver::LTurn), cut(399, Maneuver::RChange)];
        write(&path, 400, &episodes).expect("write");
        let read = read_run(&path).expect("read");
        assert_eq!(read.episodes, episodes);
        assert_eq!(read.drive.frame_count(), 400);
    }

    #[test]
    fn an_episode_beyond_the_drive_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let (inside, outside) = streams(400);
        let ep = crate::truth::labels::cut_episode("t", 7, &inside, &outside, 300, Maneuver::LChange).expect("cut");
        write(&path, 200, std::slice::from_ref(&ep)).expect("write");
        let e = read_run(&path).err().expect("a reference past the drive");
        let msg = e.to_string();
        assert!(msg.contains(&ep.id) && msg.contains("outside the drive's 200 frames"), "{msg}");
    }
}
