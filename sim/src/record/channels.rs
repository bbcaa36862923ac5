//! The file's channels: topic, schema name and schema text of each, in
//! channel-id order, and the JSON Schemas of b4c's own messages.

use std::borrow::Cow;

use anticipator::episode_mcap::schema;

// The b4c.* schemas name every field, require each and allow no other, so
// a file's messages can be checked against the schemas it carries
// (tests/recording_schemas.rs) and a field added to or dropped from a
// message without its schema fails there. Maneuver and cause are the
// serde names of `anticipator::Maneuver` and `driver::Cause`.
pub(super) const EGO_STATE_SCHEMA: &str = r##"{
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
pub(super) const INTENTION_SCHEMA: &str = r##"{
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
pub(super) const GROUND_TRUTH_SCHEMA: &str = r##"{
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
pub(super) const HEAD_TRUE_SCHEMA: &str = r##"{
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
pub(super) const EPISODE_REF_SCHEMA: &str = r##"{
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

pub(super) const TIME_DEF: &str = r#"{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}}"#;
pub(super) fn vec3_def() -> &'static str {
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#
}
pub(super) fn quat_def() -> &'static str {
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#
}

/// The schemas the file carries for its `foxglove.*` channels: each
/// message's fields and types, a description for MCAP tools. Foxglove's
/// viewer goes by the schema name; what it expects of each message is the
/// official schema, which tests/recording_schemas.rs checks every message
/// against.
pub(super) fn foxglove_schema(name: &str) -> String {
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


/// Topic, schema name, schema text of every channel, in channel-id order.
pub(super) fn channels() -> Vec<(&'static str, &'static str, Cow<'static, str>)> {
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

pub(super) const CH_EPISODE: usize = 0;
pub(super) const CH_INSIDE: usize = 1;
pub(super) const CH_OUTSIDE: usize = 2;
pub(super) const CH_STATE: usize = 3;
pub(super) const CH_POSE: usize = 4;
pub(super) const CH_TF: usize = 5;
pub(super) const CH_LOCATION: usize = 6;
pub(super) const CH_TRAFFIC: usize = 7;
pub(super) const CH_ROADS: usize = 8;
pub(super) const CH_INTENTIONS: usize = 9;
pub(super) const CH_GT: usize = 10;
pub(super) const CH_EPISODES: usize = 11;
pub(super) const CH_HEAD_TRUE: usize = 12;
