//! An [`Episode`] stored in an MCAP file, and read back losslessly.
//!
//! Layout, format version [`schema::FORMAT_VERSION`]:
//!
//! * a metadata record [`schema::METADATA_NAME`] holding the format version, so
//!   tools that list metadata see what the file is without decoding messages;
//! * channel [`schema::EPISODE_TOPIC`]: one message at log time 0 with the
//!   episode's header (id, source, maneuver, frame rate, annotated frames,
//!   frame count, format version);
//! * channels [`schema::INSIDE_TOPIC`] and [`schema::OUTSIDE_TOPIC`]: one
//!   message per frame, the [`InsideFrame`] and the [`OutsideFrame`]. A
//!   message's sequence number is its frame index; its log and publish times
//!   are `frame / frame_rate_hz` in nanoseconds, rounded.
//!
//! Messages are JSON (`json`), each channel carries a hand-written JSON Schema
//! (`jsonschema`). JSON because it needs no code generation, any MCAP viewer
//! shows it, and serde_json (with `float_roundtrip`) writes the shortest
//! decimal that parses back to the same `f64`, so values survive bit for bit.
//! JSON has no NaN or infinity; episodes hold finite values or `None`, and a
//! non-finite value is refused on write rather than silently written as null.
//!
//! Chunks are zstd-compressed (the `mcap` crate's default) on one thread, so
//! the same episode always gives the same bytes on every machine. The reader
//! checks every CRC the file carries, so a damaged file is an error, never a
//! slightly different episode.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::io::{self, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::{self, op, MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions, Writer};
use serde::{Deserialize, Serialize};

use crate::episode::{Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, PointPx, Source};

use schema::{ChannelDef, FORMAT_VERSION};

mod guard;

/// Channel names, schemas and conventions of the episode MCAP layout, for
/// any writer (the simulator, say) that produces files [`read_episode`] reads.
pub mod schema {
    /// Version of the layout. Bump it on any change to a schema, a topic or
    /// the message conventions; readers refuse versions they do not know.
    pub const FORMAT_VERSION: u32 = 1;

    /// MCAP message encoding of every channel.
    pub const MESSAGE_ENCODING: &str = "json";
    /// MCAP schema encoding of every channel.
    pub const SCHEMA_ENCODING: &str = "jsonschema";

    /// Name of the metadata record that carries the format version.
    pub const METADATA_NAME: &str = "b4c.episode";
    /// Key of the format version (decimal) in that metadata record.
    pub const METADATA_FORMAT_VERSION_KEY: &str = "format_version";

    pub const EPISODE_TOPIC: &str = "/episode";
    pub const INSIDE_TOPIC: &str = "/inside";
    pub const OUTSIDE_TOPIC: &str = "/outside";

    /// One channel of the layout: its topic and its schema.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct ChannelDef {
        pub topic: &'static str,
        pub schema_name: &'static str,
        /// The JSON Schema text, stored verbatim as the MCAP schema's data.
        pub schema: &'static str,
    }

    pub const EPISODE: ChannelDef =
        ChannelDef { topic: EPISODE_TOPIC, schema_name: "b4c.Episode", schema: EPISODE_SCHEMA };
    pub const INSIDE: ChannelDef =
        ChannelDef { topic: INSIDE_TOPIC, schema_name: "b4c.InsideFrame", schema: INSIDE_SCHEMA };
    pub const OUTSIDE: ChannelDef = ChannelDef {
        topic: OUTSIDE_TOPIC,
        schema_name: "b4c.OutsideFrame",
        schema: OUTSIDE_SCHEMA,
    };
    /// All channels, in the order the writer adds them.
    pub const CHANNELS: [ChannelDef; 3] = [EPISODE, INSIDE, OUTSIDE];

    /// Log and publish time of a frame: `frame / frame_rate_hz` seconds in
    /// nanoseconds, rounded to the nearest; `None` where that is not a `u64`
    /// (or the rate is not positive).
    pub fn frame_time_ns(frame: u64, frame_rate_hz: f64) -> Option<u64> {
        if !(frame_rate_hz.is_finite() && frame_rate_hz > 0.0) {
            return None;
        }
        // Multiplying first keeps the product exact for any realistic frame
        // index (below 2^53 / 1e9 ≈ 9 million), so only the division rounds.
        let ns = (frame as f64 * 1e9 / frame_rate_hz).round();
        // 2^64 is exactly representable; anything at or above it overflows.
        (ns.is_finite() && ns < 18_446_744_073_709_551_616.0).then_some(ns as u64)
    }

    /// Schema of the `/episode` message.
    pub const EPISODE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.Episode",
  "description": "Header of one annotated b4c driving episode, written once at log time 0. The frames follow on /inside and /outside.",
  "type": "object",
  "properties": {
    "format_version": {
      "description": "Version of the b4c episode MCAP layout; a reader refuses versions it does not know.",
      "const": 1
    },
    "id": {
      "description": "Episode id, e.g. the Brain4Cars event name 20141019_132535_1229_1379.",
      "type": "string"
    },
    "source": {
      "description": "Where the episode came from.",
      "oneOf": [
        {
          "type": "object",
          "properties": {
            "kind": { "const": "brain4cars" },
            "path": { "description": "The Brain4Cars file the event was read from.", "type": "string" }
          },
          "required": ["kind", "path"],
          "additionalProperties": false
        },
        {
          "type": "object",
          "properties": {
            "kind": { "const": "synthetic" },
            "scenario": { "description": "Name of the simulated scenario.", "type": "string" },
            "seed": { "description": "Seed of the run.", "type": "integer", "minimum": 0, "maximum": 18446744073709551615 }
          },
          "required": ["kind", "scenario", "seed"],
          "additionalProperties": false
        }
      ]
    },
    "maneuver": {
      "description": "The annotated maneuver; end_action is driving straight.",
      "enum": ["end_action", "lchange", "rchange", "lturn", "rturn"]
    },
    "frame_rate_hz": {
      "description": "Frame rate of both streams; frame i is logged at i / frame_rate_hz seconds.",
      "type": "number",
      "exclusiveMinimum": 0
    },
    "first_tracked_frame": {
      "description": "First frame (0-based) with a usable face track.",
      "type": "integer",
      "minimum": 0
    },
    "maneuver_start_frame": {
      "description": "Frame (0-based) at which the maneuver starts; for straight driving, the end of the annotated stretch.",
      "type": "integer",
      "minimum": 0
    },
    "frame_count": {
      "description": "Number of frames: messages on /inside and on /outside each.",
      "type": "integer",
      "minimum": 0,
      "maximum": 4294967296
    }
  },
  "required": ["format_version", "id", "source", "maneuver", "frame_rate_hz", "first_tracked_frame", "maneuver_start_frame", "frame_count"],
  "additionalProperties": false
}
"##;

    /// Schema of an `/inside` message.
    pub const INSIDE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.InsideFrame",
  "description": "What the cabin-camera face tracker reported for one frame. The message sequence is the 0-based frame index; log and publish times are frame / frame_rate_hz in nanoseconds. Track loss shows as null box, pose and likelihood and as empty point lists.",
  "type": "object",
  "properties": {
    "face_box_px": {
      "description": "Face box [x, y, w, h] in pixels; null when no face was found.",
      "type": ["array", "null"],
      "items": { "type": "number" },
      "minItems": 4,
      "maxItems": 4
    },
    "landmarks_px": {
      "description": "Facial landmarks as [x, y] pixel points: 68 for the CLM tracker, none when the track is lost.",
      "type": "array",
      "items": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 }
    },
    "match_prev_px": {
      "description": "This frame's points as matched to the previous frame, as [x, y] pixel points; none when the match was lost.",
      "type": "array",
      "items": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 }
    },
    "match_next_px": {
      "description": "This frame's points as matched to the next frame, as [x, y] pixel points; none when the match was lost.",
      "type": "array",
      "items": { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 }
    },
    "head_euler_rad": {
      "description": "Head pose from the tracker, three Euler angles in radians; null when unknown.",
      "type": ["array", "null"],
      "items": { "type": "number" },
      "minItems": 3,
      "maxItems": 3
    },
    "likelihood": {
      "description": "Tracker likelihood, higher is more confident; null when unknown.",
      "type": ["number", "null"]
    }
  },
  "required": ["face_box_px", "landmarks_px", "match_prev_px", "match_next_px", "head_euler_rad", "likelihood"],
  "additionalProperties": false
}
"##;

    /// Schema of an `/outside` message.
    pub const OUTSIDE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "b4c.OutsideFrame",
  "description": "What the outside sensors reported for one frame. The message sequence is the 0-based frame index; log and publish times are frame / frame_rate_hz in nanoseconds. Null means unknown.",
  "type": "object",
  "properties": {
    "speed_kmh": {
      "description": "Vehicle speed in km/h; null when unknown.",
      "type": ["number", "null"]
    },
    "lane": {
      "description": "Lane position, numbered from the right (lane 1 is the rightmost); null when unknown.",
      "type": ["object", "null"],
      "properties": {
        "lane_no": { "type": "integer", "minimum": 0, "maximum": 4294967295 },
        "total_lanes": { "type": "integer", "minimum": 0, "maximum": 4294967295 }
      },
      "required": ["lane_no", "total_lanes"],
      "additionalProperties": false
    },
    "intersection": {
      "description": "Near an intersection; null when unknown.",
      "type": ["boolean", "null"]
    },
    "junction_distance_m": {
      "description": "Distance to the next junction along the route in meters; null when unknown.",
      "type": ["number", "null"]
    }
  },
  "required": ["speed_kmh", "lane", "intersection", "junction_distance_m"],
  "additionalProperties": false
}
"##;
}

/// Largest message the writer emits. With the 1 MiB chunk target this keeps
/// every chunk well under [`MAX_RECORD_BYTES`].
const MAX_MESSAGE_BYTES: usize = 16 << 20;

/// Largest record (or decompressed chunk) the reader accepts: a bound on what
/// a corrupt length field can make it allocate.
const MAX_RECORD_BYTES: usize = 64 << 20;

/// An episode file could not be written or read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", location(.path))]
pub struct EpisodeFileError {
    path: Option<PathBuf>,
    kind: EpisodeFileErrorKind,
}

fn location(path: &Option<PathBuf>) -> String {
    match path {
        Some(path) => format!("episode file {}", path.display()),
        None => "episode MCAP data".to_string(),
    }
}

impl EpisodeFileError {
    fn at(path: &Path, kind: EpisodeFileErrorKind) -> Self {
        EpisodeFileError { path: Some(path.to_path_buf()), kind }
    }

    fn unnamed(kind: EpisodeFileErrorKind) -> Self {
        EpisodeFileError { path: None, kind }
    }

    /// The file, where the error concerns one.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// What was wrong.
    pub fn kind(&self) -> &EpisodeFileErrorKind {
        &self.kind
    }
}

/// What was wrong with an episode file. The messages carry their causes
/// inline (as the project's other errors do), so none is chained as a source.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EpisodeFileErrorKind {
    #[error("{action}: {cause}")]
    Io { action: &'static str, cause: io::Error },
    #[error("not an MCAP file (bad magic bytes)")]
    BadMagic,
    #[error("truncated: the data ends in the middle of a record")]
    Truncated,
    #[error("malformed MCAP: {cause}")]
    Mcap { cause: McapError },
    #[error("malformed MCAP: {0}")]
    Corrupt(String),
    #[error("no {topic} channel")]
    MissingChannel { topic: &'static str },
    #[error("no message on {topic}")]
    MissingMessage { topic: &'static str },
    #[error("channel {topic}: schema mismatch: {detail}")]
    SchemaMismatch { topic: &'static str, detail: String },
    #[error("episode format version {found} is not supported (this build reads version {FORMAT_VERSION})")]
    UnsupportedVersion { found: String },
    #[error("frame count mismatch: /episode announces {expected} frames but {topic} has {found}")]
    FrameCountMismatch { topic: &'static str, expected: u64, found: u64 },
    #[error("{topic}: message with sequence {found} where frame {expected} was due")]
    OutOfOrder { topic: &'static str, expected: u64, found: u32 },
    #[error("{topic} message {sequence}: JSON does not fit the schema: {cause}")]
    Json { topic: &'static str, sequence: u32, cause: serde_json::Error },
    #[error("{field} holds {value}, which JSON cannot represent")]
    NonFinite { field: String, value: f64 },
    #[error("invalid episode: {0}")]
    InvalidEpisode(String),
    #[error("cannot be stored: {0}")]
    Unrepresentable(String),
}

use EpisodeFileErrorKind as Kind;

// ---------------------------------------------------------------------------
// Message bodies. They mirror the episode types field by field instead of
// reusing their serde derives, so the file format changes only on purpose:
// the conversions destructure exhaustively, and a new field in an episode type
// fails to compile here until the format (and FORMAT_VERSION) is updated.

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeaderMsg<'a> {
    format_version: u32,
    id: Cow<'a, str>,
    source: SourceMsg<'a>,
    maneuver: ManeuverMsg,
    frame_rate_hz: f64,
    first_tracked_frame: u64,
    maneuver_start_frame: u64,
    frame_count: u64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
enum SourceMsg<'a> {
    #[serde(rename = "brain4cars")]
    Brain4Cars { path: Cow<'a, str> },
    #[serde(rename = "synthetic")]
    Synthetic { scenario: Cow<'a, str>, seed: u64 },
}

/// The data set's own names, as `Maneuver::name` spells them.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
enum ManeuverMsg {
    #[serde(rename = "end_action")]
    EndAction,
    #[serde(rename = "lchange")]
    LChange,
    #[serde(rename = "rchange")]
    RChange,
    #[serde(rename = "lturn")]
    LTurn,
    #[serde(rename = "rturn")]
    RTurn,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InsideMsg<'a> {
    face_box_px: Option<[f64; 4]>,
    landmarks_px: Cow<'a, [PointPx]>,
    match_prev_px: Cow<'a, [PointPx]>,
    match_next_px: Cow<'a, [PointPx]>,
    head_euler_rad: Option<[f64; 3]>,
    likelihood: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutsideMsg {
    speed_kmh: Option<f64>,
    lane: Option<LaneMsg>,
    intersection: Option<bool>,
    junction_distance_m: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LaneMsg {
    lane_no: u32,
    total_lanes: u32,
}

/// usize is at most 64 bits on every target Rust supports.
fn to_u64(n: usize) -> u64 {
    n as u64
}

impl<'a> HeaderMsg<'a> {
    fn of(ep: &'a Episode) -> Self {
        let Episode {
            id,
            source,
            maneuver,
            frame_rate_hz,
            first_tracked_frame,
            maneuver_start_frame,
            inside,
            outside: _,
        } = ep;
        HeaderMsg {
            format_version: FORMAT_VERSION,
            id: Cow::Borrowed(id),
            source: SourceMsg::of(source),
            maneuver: ManeuverMsg::from(*maneuver),
            frame_rate_hz: *frame_rate_hz,
            first_tracked_frame: to_u64(*first_tracked_frame),
            maneuver_start_frame: to_u64(*maneuver_start_frame),
            frame_count: to_u64(inside.len()),
        }
    }
}

impl<'a> SourceMsg<'a> {
    fn of(source: &'a Source) -> Self {
        match source {
            Source::Brain4Cars { path } => SourceMsg::Brain4Cars { path: Cow::Borrowed(path) },
            Source::Synthetic { scenario, seed } => {
                SourceMsg::Synthetic { scenario: Cow::Borrowed(scenario), seed: *seed }
            }
        }
    }

    fn into_source(self) -> Source {
        match self {
            SourceMsg::Brain4Cars { path } => Source::Brain4Cars { path: path.into_owned() },
            SourceMsg::Synthetic { scenario, seed } => {
                Source::Synthetic { scenario: scenario.into_owned(), seed }
            }
        }
    }
}

impl From<Maneuver> for ManeuverMsg {
    fn from(m: Maneuver) -> Self {
        match m {
            Maneuver::EndAction => ManeuverMsg::EndAction,
            Maneuver::LChange => ManeuverMsg::LChange,
            Maneuver::RChange => ManeuverMsg::RChange,
            Maneuver::LTurn => ManeuverMsg::LTurn,
            Maneuver::RTurn => ManeuverMsg::RTurn,
        }
    }
}

impl From<ManeuverMsg> for Maneuver {
    fn from(m: ManeuverMsg) -> Self {
        match m {
            ManeuverMsg::EndAction => Maneuver::EndAction,
            ManeuverMsg::LChange => Maneuver::LChange,
            ManeuverMsg::RChange => Maneuver::RChange,
            ManeuverMsg::LTurn => Maneuver::LTurn,
            ManeuverMsg::RTurn => Maneuver::RTurn,
        }
    }
}

/// The JSON of one inside frame, byte for byte what serde writes for it
/// (the `/inside` message of episode and run files), but with matched
/// points that repeat the landmarks copied from the landmarks' text rather
/// than formatted again: every tracked frame of the reference tracker, and
/// of the simulated one, has both sets of matches equal to its landmarks,
/// two thirds of the numbers in a recording.
pub fn inside_json(frame: &InsideFrame, out: &mut Vec<u8>) -> serde_json::Result<()> {
    // Bit equality: 0.0 and -0.0 are equal numbers but different text.
    let same = |pts: &[PointPx]| {
        pts.len() == frame.landmarks_px.len()
            && pts.iter().zip(&frame.landmarks_px).all(|(a, b)| {
                a[0].to_bits() == b[0].to_bits() && a[1].to_bits() == b[1].to_bits()
            })
    };
    out.extend_from_slice(b"{\"face_box_px\":");
    serde_json::to_writer(&mut *out, &frame.face_box_px)?;
    out.extend_from_slice(b",\"landmarks_px\":");
    let landmarks = out.len();
    serde_json::to_writer(&mut *out, &frame.landmarks_px)?;
    let landmarks = landmarks..out.len();
    for (key, pts) in [
        (&b",\"match_prev_px\":"[..], &frame.match_prev_px),
        (&b",\"match_next_px\":"[..], &frame.match_next_px),
    ] {
        out.extend_from_slice(key);
        if same(pts) {
            out.extend_from_within(landmarks.clone());
        } else {
            serde_json::to_writer(&mut *out, pts)?;
        }
    }
    out.extend_from_slice(b",\"head_euler_rad\":");
    serde_json::to_writer(&mut *out, &frame.head_euler_rad)?;
    out.extend_from_slice(b",\"likelihood\":");
    serde_json::to_writer(&mut *out, &frame.likelihood)?;
    out.push(b'}');
    Ok(())
}

impl<'a> InsideMsg<'a> {
    /// The serde form [`inside_json`] is checked against; the writers use
    /// `inside_json`.
    #[cfg(test)]
    fn of(frame: &'a InsideFrame) -> Self {
        let InsideFrame {
            face_box_px,
            landmarks_px,
            match_prev_px,
            match_next_px,
            head_euler_rad,
            likelihood,
        } = frame;
        InsideMsg {
            face_box_px: *face_box_px,
            landmarks_px: Cow::Borrowed(landmarks_px),
            match_prev_px: Cow::Borrowed(match_prev_px),
            match_next_px: Cow::Borrowed(match_next_px),
            head_euler_rad: *head_euler_rad,
            likelihood: *likelihood,
        }
    }

    fn into_frame(self) -> InsideFrame {
        InsideFrame {
            face_box_px: self.face_box_px,
            landmarks_px: self.landmarks_px.into_owned(),
            match_prev_px: self.match_prev_px.into_owned(),
            match_next_px: self.match_next_px.into_owned(),
            head_euler_rad: self.head_euler_rad,
            likelihood: self.likelihood,
        }
    }
}

impl OutsideMsg {
    fn of(frame: &OutsideFrame) -> Self {
        let OutsideFrame { speed_kmh, lane, intersection, junction_distance_m } = frame;
        OutsideMsg {
            speed_kmh: *speed_kmh,
            lane: lane
                .map(|LanePosition { lane_no, total_lanes }| LaneMsg { lane_no, total_lanes }),
            intersection: *intersection,
            junction_distance_m: *junction_distance_m,
        }
    }

    fn into_frame(self) -> OutsideFrame {
        OutsideFrame {
            speed_kmh: self.speed_kmh,
            lane: self
                .lane
                .map(|LaneMsg { lane_no, total_lanes }| LanePosition { lane_no, total_lanes }),
            intersection: self.intersection,
            junction_distance_m: self.junction_distance_m,
        }
    }
}

// ---------------------------------------------------------------------------
// Writing

/// Writes `ep` to `path` through a temporary file in the same directory that
/// is renamed over `path` only once complete, so a failed write leaves
/// neither a half-written episode nor the temporary file behind.
pub fn write_episode(path: &Path, ep: &Episode) -> Result<(), EpisodeFileError> {
    let fail = |kind| EpisodeFileError::at(path, kind);
    // Refuse an unwritable episode before touching the file system.
    let checked = check_writable(ep).map_err(fail)?;
    let temp = TempFile::create_beside(path).map_err(fail)?;
    write_checked(BufWriter::new(&temp.file), checked).map_err(fail)?;
    temp.commit(path).map_err(fail)
}

/// Writes `ep` as a complete MCAP file to `w`. Nothing is written when the
/// episode cannot be stored (invalid, non-finite values, too long).
pub fn write_episode_to<W: Write + Seek>(w: W, ep: &Episode) -> Result<(), EpisodeFileError> {
    let checked = check_writable(ep).map_err(EpisodeFileError::unnamed)?;
    write_checked(w, checked).map_err(EpisodeFileError::unnamed)
}

/// An episode that passed [`check_writable`].
#[derive(Clone, Copy)]
struct Checked<'a>(&'a Episode);

/// Everything that could stop a write midway is checked here first.
fn check_writable(ep: &Episode) -> Result<Checked<'_>, Kind> {
    ep.validate().map_err(Kind::InvalidEpisode)?;
    check_finite(ep)?;
    let frames = ep.frame_count();
    if let Some(last) = frames.checked_sub(1) {
        // The frame index is the message sequence, a u32.
        if u32::try_from(last).is_err() {
            return Err(Kind::Unrepresentable(format!(
                "{frames} frames exceed the 2^32 an MCAP sequence number can count"
            )));
        }
        if schema::frame_time_ns(to_u64(last), ep.frame_rate_hz).is_none() {
            return Err(Kind::Unrepresentable(format!(
                "frame {last} at {} Hz is past the last nanosecond a u64 log time holds",
                ep.frame_rate_hz
            )));
        }
    }
    Ok(Checked(ep))
}

/// serde_json would write NaN and infinities as `null`, i.e. as "unknown".
fn check_finite(ep: &Episode) -> Result<(), Kind> {
    for (i, f) in ep.inside.iter().enumerate() {
        let at = |field: &'static str| move || format!("inside frame {i} {field}");
        all_finite(f.face_box_px.iter().flatten(), at("face_box_px"))?;
        all_finite(f.landmarks_px.iter().flatten(), at("landmarks_px"))?;
        all_finite(f.match_prev_px.iter().flatten(), at("match_prev_px"))?;
        all_finite(f.match_next_px.iter().flatten(), at("match_next_px"))?;
        all_finite(f.head_euler_rad.iter().flatten(), at("head_euler_rad"))?;
        all_finite(f.likelihood.iter(), at("likelihood"))?;
    }
    for (i, f) in ep.outside.iter().enumerate() {
        let at = |field: &'static str| move || format!("outside frame {i} {field}");
        all_finite(f.speed_kmh.iter(), at("speed_kmh"))?;
        all_finite(f.junction_distance_m.iter(), at("junction_distance_m"))?;
    }
    Ok(())
}

fn all_finite<'v>(
    values: impl IntoIterator<Item = &'v f64>,
    field: impl FnOnce() -> String,
) -> Result<(), Kind> {
    match values.into_iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(Kind::NonFinite { field: field(), value }),
        None => Ok(()),
    }
}

fn write_options() -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        // One thread: zstd's output then cannot depend on the machine's core
        // count, and a ~1 MiB chunk gains nothing from a thread pool.
        .compression_threads(0)
        // Level 1: the chunks are JSON of numbers, where level 1 compressed
        // a simulated run 1.6x faster than the default (3) and to a smaller
        // file (39.4 MB against 42.1 MB).
        .compression_level(1)
        // No timestamps anywhere in the header; the library id is fixed per build.
        .library(format!(
            "b4c-anticipator/{} {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
}

fn write_checked<W: Write + Seek>(w: W, checked: Checked<'_>) -> Result<(), Kind> {
    let ep = checked.0;
    let mut out = write_options().create(w).map_err(write_error)?;
    // Before any message, so the record does not split a chunk.
    out.write_metadata(&format_metadata()).map_err(write_error)?;
    let ids = ChannelIds::add(&mut out)?;
    let mut buf = Vec::new();
    let header =
        Stamp { channel_id: ids.episode, topic: schema::EPISODE_TOPIC, sequence: 0, time_ns: 0 };
    header.write(&mut out, &HeaderMsg::of(ep), &mut buf)?;
    for (i, (inside, outside)) in ep.inside.iter().zip(&ep.outside).enumerate() {
        let (sequence, time_ns) = frame_stamp(i, ep.frame_rate_hz)?;
        // Inside then outside per frame keeps log times non-decreasing through
        // the file, which streaming MCAP readers expect.
        let stamp =
            Stamp { channel_id: ids.inside, topic: schema::INSIDE_TOPIC, sequence, time_ns };
        stamp.write_json(&mut out, &mut buf, |b| inside_json(inside, b))?;
        let stamp =
            Stamp { channel_id: ids.outside, topic: schema::OUTSIDE_TOPIC, sequence, time_ns };
        stamp.write(&mut out, &OutsideMsg::of(outside), &mut buf)?;
    }
    out.finish().map_err(write_error)?;
    out.into_inner().flush().map_err(|cause| Kind::Io { action: "flushing MCAP output", cause })
}

fn format_metadata() -> Metadata {
    Metadata {
        name: schema::METADATA_NAME.to_string(),
        metadata: BTreeMap::from([(
            schema::METADATA_FORMAT_VERSION_KEY.to_string(),
            FORMAT_VERSION.to_string(),
        )]),
    }
}

fn frame_stamp(frame: usize, frame_rate_hz: f64) -> Result<(u32, u64), Kind> {
    let too_far =
        || Kind::Unrepresentable(format!("frame {frame} has no MCAP sequence or log time"));
    let sequence = u32::try_from(frame).map_err(|_| too_far())?;
    let time_ns = schema::frame_time_ns(to_u64(frame), frame_rate_hz).ok_or_else(too_far)?;
    Ok((sequence, time_ns))
}

struct ChannelIds {
    episode: u16,
    inside: u16,
    outside: u16,
}

impl ChannelIds {
    fn add<W: Write + Seek>(out: &mut Writer<W>) -> Result<Self, Kind> {
        Ok(ChannelIds {
            episode: add_channel(out, &schema::EPISODE)?,
            inside: add_channel(out, &schema::INSIDE)?,
            outside: add_channel(out, &schema::OUTSIDE)?,
        })
    }
}

fn add_channel<W: Write + Seek>(out: &mut Writer<W>, def: &ChannelDef) -> Result<u16, Kind> {
    let schema_id = out
        .add_schema(def.schema_name, schema::SCHEMA_ENCODING, def.schema.as_bytes())
        .map_err(write_error)?;
    out.add_channel(schema_id, def.topic, schema::MESSAGE_ENCODING, &BTreeMap::new())
        .map_err(write_error)
}

/// Where and when one message goes.
struct Stamp {
    channel_id: u16,
    topic: &'static str,
    sequence: u32,
    time_ns: u64,
}

impl Stamp {
    /// `buf` is reused across messages to spare an allocation per frame.
    fn write<W: Write + Seek, T: Serialize>(
        &self,
        out: &mut Writer<W>,
        body: &T,
        buf: &mut Vec<u8>,
    ) -> Result<(), Kind> {
        self.write_json(out, buf, |b| serde_json::to_writer(b, body))
    }

    /// [`Stamp::write`] with the body's JSON written by `json`.
    fn write_json<W: Write + Seek>(
        &self,
        out: &mut Writer<W>,
        buf: &mut Vec<u8>,
        json: impl FnOnce(&mut Vec<u8>) -> serde_json::Result<()>,
    ) -> Result<(), Kind> {
        buf.clear();
        json(buf).map_err(|cause| Kind::Json {
            topic: self.topic,
            sequence: self.sequence,
            cause,
        })?;
        if buf.len() > MAX_MESSAGE_BYTES {
            return Err(Kind::Unrepresentable(format!(
                "{} message {} is {} bytes, over the {MAX_MESSAGE_BYTES} a reader accepts",
                self.topic,
                self.sequence,
                buf.len()
            )));
        }
        let header = MessageHeader {
            channel_id: self.channel_id,
            sequence: self.sequence,
            log_time: self.time_ns,
            publish_time: self.time_ns,
        };
        out.write_to_known_channel(&header, buf).map_err(write_error)
    }
}

fn write_error(e: McapError) -> Kind {
    match e {
        McapError::Io(cause) => Kind::Io { action: "writing MCAP", cause },
        cause => Kind::Mcap { cause },
    }
}

/// The temporary file `write_episode` writes into; removed on drop unless
/// committed.
struct TempFile {
    path: PathBuf,
    file: fs::File,
    committed: bool,
}

impl TempFile {
    fn create_beside(target: &Path) -> Result<Self, Kind> {
        let path = temp_path_beside(target)?;
        // create_new: never clobber anything, even another writer's temp file.
        let file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|cause| Kind::Io { action: "creating the temporary file", cause })?;
        Ok(TempFile { path, file, committed: false })
    }

    fn commit(mut self, target: &Path) -> Result<(), Kind> {
        // Flush to disk before the rename, or a crash could leave `target`
        // renamed but empty.
        self.file
            .sync_all()
            .map_err(|cause| Kind::Io { action: "syncing the temporary file", cause })?;
        fs::rename(&self.path, target).map_err(|cause| Kind::Io {
            action: "renaming the temporary file into place",
            cause,
        })?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.committed {
            // Best effort: there is no one left to report a failure to.
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// `dir/.name.<pid>.<n>.tmp`: hidden, unique within the process and between
/// processes, and in the target's directory so the final rename cannot cross
/// file systems.
fn temp_path_beside(target: &Path) -> Result<PathBuf, Kind> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let Some(name) = target.file_name() else {
        return Err(Kind::Io {
            action: "choosing a temporary file",
            cause: io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"),
        });
    };
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let temp_name = format!(".{}.{}.{n}.tmp", name.to_string_lossy(), std::process::id());
    let dir = target.parent().unwrap_or(Path::new(""));
    Ok(dir.join(temp_name))
}

// ---------------------------------------------------------------------------
// Reading

/// Reads an episode written by [`write_episode`] (or by any writer following
/// [`schema`]).
pub fn read_episode(path: &Path) -> Result<Episode, EpisodeFileError> {
    let bytes = fs::read(path)
        .map_err(|cause| EpisodeFileError::at(path, Kind::Io { action: "reading", cause }))?;
    read_bytes(&bytes).map_err(|kind| EpisodeFileError::at(path, kind))
}

/// Reads an episode from a complete MCAP file in memory. Any input, however
/// damaged, gives an episode or an error, never a panic.
pub fn read_episode_from_bytes(bytes: &[u8]) -> Result<Episode, EpisodeFileError> {
    read_bytes(bytes).map_err(EpisodeFileError::unnamed)
}

fn read_bytes(bytes: &[u8]) -> Result<Episode, Kind> {
    let mut assembler = Assembler::default();
    let mut first_error = None;
    // Records outside chunks (the metadata record, say) are covered only by
    // the data section CRC, checked at the data end. So the scan goes on past
    // a bad record, and a damaged file is reported as damaged rather than as,
    // say, an unknown format version.
    for_each_record(bytes, |opcode, body| {
        if first_error.is_none() {
            first_error = assembler.record(opcode, body).err();
        }
    })?;
    match first_error {
        Some(e) => Err(e),
        None => assembler.finish(),
    }
}

fn reader_options() -> LinearReaderOptions {
    LinearReaderOptions::default()
        // Check every CRC the file has: a flipped bit inside a number would
        // otherwise still parse, as a different number.
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_prevalidate_chunk_crcs(true)
        .with_check_finishes_after_end_magic(true)
        .with_record_length_limit(MAX_RECORD_BYTES)
}

/// Feeds `bytes` through the crate's sans-io reader, which unpacks chunks and
/// checks CRCs, and hands each record's opcode and body to `on_record`.
fn for_each_record(bytes: &[u8], mut on_record: impl FnMut(u8, &[u8])) -> Result<(), Kind> {
    guard::chunks(bytes).map_err(Kind::Corrupt)?;
    let mut reader = LinearReader::new_with_options(reader_options());
    let mut unread = bytes;
    while let Some(event) = reader.next_event() {
        match event.map_err(read_error)? {
            LinearReadEvent::ReadRequest(wanted) => {
                let dest = reader.insert(wanted.min(unread.len()));
                let n = dest.len().min(unread.len());
                let (now, later) = unread.split_at(n);
                dest[..n].copy_from_slice(now);
                // n == 0 tells the reader the input has ended.
                reader.notify_read(n);
                unread = later;
            }
            LinearReadEvent::Record { opcode, data } => on_record(opcode, data),
        }
    }
    Ok(())
}

fn read_error(e: McapError) -> Kind {
    match e {
        McapError::BadMagic => Kind::BadMagic,
        McapError::UnexpectedEof => Kind::Truncated,
        cause => Kind::Mcap { cause },
    }
}

/// The three streams of the layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    Episode = 0,
    Inside = 1,
    Outside = 2,
}

impl Stream {
    const ALL: [Stream; 3] = [Stream::Episode, Stream::Inside, Stream::Outside];

    fn def(self) -> &'static ChannelDef {
        match self {
            Stream::Episode => &schema::EPISODE,
            Stream::Inside => &schema::INSIDE,
            Stream::Outside => &schema::OUTSIDE,
        }
    }

    fn of_topic(topic: &str) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.def().topic == topic)
    }

    fn topic(self) -> &'static str {
        self.def().topic
    }
}

struct SchemaRec {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

/// Builds the episode from records as they stream by.
#[derive(Default)]
struct Assembler {
    schemas: HashMap<u16, SchemaRec>,
    /// Channel id -> its record and, for the layout's topics, its stream.
    channels: HashMap<u16, (records::Channel, Option<Stream>)>,
    /// Channel id of each stream, indexed by `Stream as usize`.
    stream_channel: [Option<u16>; 3],
    header: Option<HeaderMsg<'static>>,
    inside: Vec<InsideFrame>,
    outside: Vec<OutsideFrame>,
    past_data_end: bool,
}

impl Assembler {
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), Kind> {
        // The summary after the data end repeats schemas and channels; the
        // reader has checked its CRC and there is nothing new in it.
        if self.past_data_end {
            return Ok(());
        }
        match opcode {
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => {}
            op::DATA_END => {
                self.past_data_end = true;
                return Ok(());
            }
            // Chunks arrive unpacked; indexes, statistics, attachments and
            // unknown records carry nothing needed, so they are not even parsed.
            _ => return Ok(()),
        }
        guard::record_fields(opcode, body).map_err(Kind::Corrupt)?;
        match mcap::parse_record(opcode, body).map_err(read_error)? {
            Record::Schema { header, data } => self.schema(header, &data),
            Record::Channel(channel) => self.channel(channel),
            Record::Message { header, data } => self.message(&header, &data),
            Record::Metadata(metadata) => check_metadata(&metadata),
            _ => Ok(()),
        }
    }

    fn schema(&mut self, header: records::SchemaHeader, data: &[u8]) -> Result<(), Kind> {
        if header.id == 0 {
            return Err(Kind::Corrupt("a schema has the reserved id 0".to_string()));
        }
        let rec = SchemaRec { name: header.name, encoding: header.encoding, data: data.to_vec() };
        match self.schemas.get(&header.id) {
            // MCAP writers may repeat a schema record; only a change is wrong.
            Some(old)
                if old.name == rec.name && old.encoding == rec.encoding && old.data == rec.data =>
            {
                Ok(())
            }
            Some(_) => Err(Kind::Corrupt(format!("schema {} is redefined differently", header.id))),
            None => {
                self.schemas.insert(header.id, rec);
                Ok(())
            }
        }
    }

    fn channel(&mut self, channel: records::Channel) -> Result<(), Kind> {
        if let Some((old, _)) = self.channels.get(&channel.id) {
            return if *old == channel {
                Ok(())
            } else {
                Err(Kind::Corrupt(format!("channel {} is redefined differently", channel.id)))
            };
        }
        if channel.schema_id != 0 && !self.schemas.contains_key(&channel.schema_id) {
            return Err(Kind::Corrupt(format!(
                "channel {} refers to undefined schema {}",
                channel.topic, channel.schema_id
            )));
        }
        let stream = Stream::of_topic(&channel.topic);
        if let Some(stream) = stream {
            self.claim_stream(stream, &channel)?;
        }
        self.channels.insert(channel.id, (channel, stream));
        Ok(())
    }

    fn claim_stream(&mut self, stream: Stream, channel: &records::Channel) -> Result<(), Kind> {
        if self.stream_channel[stream as usize].is_some() {
            return Err(Kind::Corrupt(format!("more than one {} channel", stream.topic())));
        }
        check_channel_schema(stream.def(), channel, self.schemas.get(&channel.schema_id))?;
        self.stream_channel[stream as usize] = Some(channel.id);
        Ok(())
    }

    fn message(&mut self, header: &MessageHeader, data: &[u8]) -> Result<(), Kind> {
        let Some((_, stream)) = self.channels.get(&header.channel_id) else {
            return Err(Kind::Corrupt(format!(
                "message {} on undefined channel {}",
                header.sequence, header.channel_id
            )));
        };
        match stream {
            Some(Stream::Episode) => self.header_message(header.sequence, data),
            Some(Stream::Inside) => {
                expect_sequence(Stream::Inside, self.inside.len(), header.sequence)?;
                let msg: InsideMsg = parse_json(Stream::Inside, header.sequence, data)?;
                self.inside.push(msg.into_frame());
                Ok(())
            }
            Some(Stream::Outside) => {
                expect_sequence(Stream::Outside, self.outside.len(), header.sequence)?;
                let msg: OutsideMsg = parse_json(Stream::Outside, header.sequence, data)?;
                self.outside.push(msg.into_frame());
                Ok(())
            }
            // Channels of later additions (ground truth, say) do not concern
            // the episode.
            None => Ok(()),
        }
    }

    fn header_message(&mut self, sequence: u32, data: &[u8]) -> Result<(), Kind> {
        if self.header.is_some() {
            return Err(Kind::Corrupt("more than one /episode message".to_string()));
        }
        // The version first: a newer file should say "unsupported version",
        // not "unknown field".
        let probe: VersionProbe = parse_json(Stream::Episode, sequence, data)?;
        if probe.format_version != FORMAT_VERSION {
            return Err(Kind::UnsupportedVersion { found: probe.format_version.to_string() });
        }
        self.header = Some(parse_json(Stream::Episode, sequence, data)?);
        Ok(())
    }

    fn finish(self) -> Result<Episode, Kind> {
        for stream in Stream::ALL {
            if self.stream_channel[stream as usize].is_none() {
                return Err(Kind::MissingChannel { topic: stream.topic() });
            }
        }
        let header = self.header.ok_or(Kind::MissingMessage { topic: schema::EPISODE_TOPIC })?;
        expect_count(Stream::Inside, header.frame_count, self.inside.len())?;
        expect_count(Stream::Outside, header.frame_count, self.outside.len())?;
        let episode = Episode {
            id: header.id.into_owned(),
            source: header.source.into_source(),
            maneuver: header.maneuver.into(),
            frame_rate_hz: header.frame_rate_hz,
            first_tracked_frame: frame_index(header.first_tracked_frame)?,
            maneuver_start_frame: frame_index(header.maneuver_start_frame)?,
            inside: self.inside,
            outside: self.outside,
        };
        // Files hold only valid episodes; a reader's consumers rely on that.
        episode.validate().map_err(Kind::InvalidEpisode)?;
        Ok(episode)
    }
}

#[derive(Deserialize)]
struct VersionProbe {
    format_version: serde_json::Value,
}

fn check_metadata(metadata: &Metadata) -> Result<(), Kind> {
    if metadata.name != schema::METADATA_NAME {
        return Ok(());
    }
    match metadata.metadata.get(schema::METADATA_FORMAT_VERSION_KEY) {
        Some(v) if *v == FORMAT_VERSION.to_string() => Ok(()),
        found => Err(Kind::UnsupportedVersion {
            found: found.map_or_else(|| "(none)".to_string(), |v| format!("{v:?}")),
        }),
    }
}

fn check_channel_schema(
    def: &ChannelDef,
    channel: &records::Channel,
    schema: Option<&SchemaRec>,
) -> Result<(), Kind> {
    let mismatch = |detail: String| Err(Kind::SchemaMismatch { topic: def.topic, detail });
    if channel.message_encoding != schema::MESSAGE_ENCODING {
        return mismatch(format!(
            "message encoding {:?}, expected {:?}",
            channel.message_encoding,
            schema::MESSAGE_ENCODING
        ));
    }
    let Some(schema) = schema else {
        return mismatch("the channel has no schema".to_string());
    };
    if schema.encoding != schema::SCHEMA_ENCODING || schema.name != def.schema_name {
        return mismatch(format!(
            "schema {:?} ({:?}), expected {:?} ({:?})",
            schema.name,
            schema.encoding,
            def.schema_name,
            schema::SCHEMA_ENCODING
        ));
    }
    // The schema text is part of the versioned format: same version, same text.
    if schema.data != def.schema.as_bytes() {
        return mismatch(format!("the schema text is not that of format version {FORMAT_VERSION}"));
    }
    Ok(())
}

fn parse_json<'de, T: Deserialize<'de>>(
    stream: Stream,
    sequence: u32,
    data: &'de [u8],
) -> Result<T, Kind> {
    serde_json::from_slice(data).map_err(|cause| Kind::Json {
        topic: stream.topic(),
        sequence,
        cause,
    })
}

/// Frames arrive in order, one message per frame and stream.
fn expect_sequence(stream: Stream, next_frame: usize, found: u32) -> Result<(), Kind> {
    if u64::from(found) == to_u64(next_frame) {
        Ok(())
    } else {
        Err(Kind::OutOfOrder { topic: stream.topic(), expected: to_u64(next_frame), found })
    }
}

fn expect_count(stream: Stream, expected: u64, found: usize) -> Result<(), Kind> {
    if expected == to_u64(found) {
        Ok(())
    } else {
        Err(Kind::FrameCountMismatch { topic: stream.topic(), expected, found: to_u64(found) })
    }
}

fn frame_index(n: u64) -> Result<usize, Kind> {
    usize::try_from(n)
        .map_err(|_| Kind::InvalidEpisode(format!("frame index {n} does not fit this platform")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inside_json_is_what_serde_writes() {
        let lm: Vec<PointPx> = (0..68).map(|k| [500.0 + k as f64 * 1.25, 300.5 - k as f64]).collect();
        let mut other = lm.clone();
        other[3][1] += 0.001;
        let mut signed = lm.clone();
        signed[0] = [0.0, 1.0];
        let mut signed_neg = signed.clone();
        signed_neg[0] = [-0.0, 1.0];
        let tracked = |prev: Vec<PointPx>, next: Vec<PointPx>, landmarks: Vec<PointPx>| InsideFrame {
            face_box_px: Some([480.0, 250.25, 340.0, 360.5]),
            landmarks_px: landmarks,
            match_prev_px: prev,
            match_next_px: next,
            head_euler_rad: Some([0.01, -0.3, 0.002]),
            likelihood: Some(-0.25),
        };
        let frames = [
            tracked(lm.clone(), lm.clone(), lm.clone()),
            tracked(other.clone(), lm.clone(), lm.clone()),
            tracked(lm.clone(), other.clone(), lm.clone()),
            tracked(Vec::new(), lm.clone(), lm.clone()),
            tracked(signed_neg.clone(), signed.clone(), signed.clone()),
            InsideFrame { face_box_px: Some([1.0, 2.0, 3.0, 4.0]), likelihood: Some(0.0), ..InsideFrame::default() },
            InsideFrame::default(),
        ];
        for f in &frames {
            let mut ours = Vec::new();
            inside_json(f, &mut ours).unwrap();
            assert_eq!(String::from_utf8(ours.clone()).unwrap(), serde_json::to_string(&InsideMsg::of(f)).unwrap());
            assert_eq!(ours, serde_json::to_vec(f).unwrap(), "the run file's /inside is the episode's");
        }
    }
    use std::io::Cursor;

    /// xorshift64: a few lines, seeded, enough to scatter test inputs.
    struct XorShift(u64);

    impl XorShift {
        fn next(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            self.0 = x;
            x
        }

        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }

        /// Any finite f64, drawn from its bit patterns: all exponents and
        /// subnormals turn up, the hard cases for decimal round trips.
        fn finite(&mut self) -> f64 {
            loop {
                let v = f64::from_bits(self.next());
                if v.is_finite() {
                    return v;
                }
            }
        }

        fn points(&mut self, n: usize) -> Vec<PointPx> {
            (0..n).map(|_| [self.finite(), self.finite()]).collect()
        }
    }

    const EXTREMES: [f64; 10] = [
        f64::MIN_POSITIVE,
        1e300,
        -0.0,
        0.0,
        5e-324, // smallest subnormal
        f64::MAX,
        f64::MIN,
        0.1,
        1.0 / 3.0,
        -123456.789e-200,
    ];

    /// Track loss, unknowns, extremes and random bit patterns, frame by frame.
    fn sample_episode() -> Episode {
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
        let lost = InsideFrame::default();
        let full = InsideFrame {
            face_box_px: Some([f64::MIN_POSITIVE, 1e300, -0.0, 640.5]),
            landmarks_px: (0..68).map(|i| [EXTREMES[i % 10], EXTREMES[(i + 3) % 10]]).collect(),
            match_prev_px: vec![[-0.0, 0.0], [1e300, -1e300]],
            match_next_px: Vec::new(),
            head_euler_rad: Some([-0.0, f64::MIN_POSITIVE, -std::f64::consts::PI]),
            likelihood: Some(-0.0),
        };
        let random = |rng: &mut XorShift| InsideFrame {
            face_box_px: Some([rng.finite(), rng.finite(), rng.finite(), rng.finite()]),
            landmarks_px: rng.points(68),
            match_prev_px: rng.points(30),
            match_next_px: rng.points(31),
            head_euler_rad: Some([rng.finite(), rng.finite(), rng.finite()]),
            likelihood: Some(rng.finite()),
        };
        let partial = InsideFrame {
            face_box_px: None,
            landmarks_px: vec![[1.5, 2.25]; 68],
            match_prev_px: Vec::new(),
            match_next_px: vec![[3.0, 4.0]],
            head_euler_rad: None,
            likelihood: Some(-12.5),
        };
        let inside = vec![lost.clone(), lost, full, random(&mut rng), partial, random(&mut rng)];
        let unknown = OutsideFrame::default();
        let known = OutsideFrame {
            speed_kmh: Some(1e300),
            lane: Some(LanePosition { lane_no: 1, total_lanes: u32::MAX }),
            intersection: Some(true),
            junction_distance_m: Some(f64::MIN_POSITIVE),
        };
        let mixed = OutsideFrame {
            speed_kmh: Some(-0.0),
            lane: None,
            intersection: Some(false),
            junction_distance_m: None,
        };
        let outside = vec![
            unknown.clone(),
            known,
            mixed,
            unknown,
            OutsideFrame {
                speed_kmh: Some(rng.finite()),
                junction_distance_m: Some(rng.finite()),
                ..Default::default()
            },
            OutsideFrame {
                speed_kmh: None,
                lane: Some(LanePosition { lane_no: 0, total_lanes: 0 }),
                ..Default::default()
            },
        ];
        Episode {
            id: "20141019_132535_1229_1379 \"quoted\" ünïcode".to_string(),
            source: Source::Synthetic { scenario: "highway_merge".to_string(), seed: u64::MAX },
            maneuver: Maneuver::LChange,
            frame_rate_hz: 25.0,
            first_tracked_frame: 2,
            maneuver_start_frame: 4,
            inside,
            outside,
        }
    }

    fn small_episode() -> Episode {
        let mut rng = XorShift(7);
        let inside: Vec<InsideFrame> = (0..3)
            .map(|_| InsideFrame {
                face_box_px: Some([10.0, 20.0, 30.0, 40.0]),
                landmarks_px: rng.points(8),
                likelihood: Some(0.5),
                ..Default::default()
            })
            .collect();
        Episode {
            id: "small".to_string(),
            source: Source::Brain4Cars { path: "/data/face/lchange/x.mat".to_string() },
            maneuver: Maneuver::RTurn,
            frame_rate_hz: 30.0,
            first_tracked_frame: 0,
            maneuver_start_frame: 2,
            outside: vec![
                OutsideFrame { speed_kmh: Some(30.0), ..Default::default() };
                inside.len()
            ],
            inside,
        }
    }

    fn to_bytes(ep: &Episode) -> Vec<u8> {
        let mut cursor = Cursor::new(Vec::new());
        write_episode_to(&mut cursor, ep).expect("writable episode");
        cursor.into_inner()
    }

    /// Every f64 of an episode, as bits, in a fixed order: PartialEq alone
    /// would take -0.0 for 0.0.
    fn float_bits(ep: &Episode) -> Vec<u64> {
        let mut v = vec![ep.frame_rate_hz];
        for f in &ep.inside {
            v.extend(f.face_box_px.iter().flatten());
            v.extend(f.landmarks_px.iter().flatten());
            v.extend(f.match_prev_px.iter().flatten());
            v.extend(f.match_next_px.iter().flatten());
            v.extend(f.head_euler_rad.iter().flatten());
            v.extend(f.likelihood);
        }
        for f in &ep.outside {
            v.extend(f.speed_kmh);
            v.extend(f.junction_distance_m);
        }
        v.into_iter().map(f64::to_bits).collect()
    }

    fn assert_same(read: &Episode, written: &Episode) {
        assert_eq!(read, written);
        assert_eq!(float_bits(read), float_bits(written));
    }

    fn kind_of(result: Result<Episode, EpisodeFileError>) -> EpisodeFileErrorKind {
        result.expect_err("reading should fail").kind
    }

    #[test]
    fn round_trip_is_lossless() {
        let ep = sample_episode();
        ep.validate().expect("sample is valid");
        let read = read_episode_from_bytes(&to_bytes(&ep)).expect("readable");
        assert_same(&read, &ep);
        assert!(float_bits(&ep).contains(&(-0.0f64).to_bits()));
    }

    #[test]
    fn every_source_and_maneuver_round_trips() {
        let mut ep = small_episode();
        for m in Maneuver::ALL {
            for source in [
                Source::Brain4Cars { path: String::new() },
                Source::Synthetic { scenario: "s".to_string(), seed: 0 },
            ] {
                ep.maneuver = m;
                ep.source = source;
                assert_same(&read_episode_from_bytes(&to_bytes(&ep)).expect("readable"), &ep);
            }
        }
    }

    #[test]
    fn empty_episode_round_trips() {
        let ep = Episode {
            inside: Vec::new(),
            outside: Vec::new(),
            first_tracked_frame: 0,
            maneuver_start_frame: 0,
            ..small_episode()
        };
        assert_same(&read_episode_from_bytes(&to_bytes(&ep)).expect("readable"), &ep);
    }

    #[test]
    fn file_round_trip_and_overwrite() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("ep.mcap");
        write_episode(&path, &small_episode()).expect("first write");
        let ep = sample_episode();
        write_episode(&path, &ep).expect("overwrite");
        assert_same(&read_episode(&path).expect("readable"), &ep);
        assert_eq!(fs::read(&path).expect("file"), to_bytes(&ep));
        assert_eq!(fs::read_dir(dir.path()).expect("dir").count(), 1, "no temp file left");
    }

    #[test]
    fn same_episode_same_bytes() {
        let ep = sample_episode();
        let a = to_bytes(&ep);
        assert_eq!(a, to_bytes(&ep));
        assert_eq!(a, to_bytes(&ep.clone()));
    }

    #[test]
    fn file_is_chunked_zstd_with_schemas_and_ns_times() {
        let ep = Episode { frame_rate_hz: 3.0, ..small_episode() };
        let bytes = to_bytes(&ep);
        let summary = mcap::Summary::read(&bytes).expect("summary").expect("present");
        assert!(!summary.chunk_indexes.is_empty());
        assert!(summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));
        let mut seen = Vec::new();
        for msg in mcap::MessageStream::new(&bytes).expect("stream") {
            let msg = msg.expect("message");
            let schema = msg.channel.schema.as_ref().expect("schema");
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(msg.channel.message_encoding, "json");
            assert_eq!(msg.log_time, msg.publish_time);
            seen.push((msg.channel.topic.clone(), msg.sequence, msg.log_time));
        }
        let frame = |topic: &str, i: u32, t: u64| (topic.to_string(), i, t);
        assert_eq!(
            seen,
            vec![
                frame("/episode", 0, 0),
                frame("/inside", 0, 0),
                frame("/outside", 0, 0),
                frame("/inside", 1, 333_333_333),
                frame("/outside", 1, 333_333_333),
                frame("/inside", 2, 666_666_667),
                frame("/outside", 2, 666_666_667),
            ]
        );
        let meta = &summary.metadata_indexes;
        assert_eq!(meta.len(), 1);
        let meta = mcap::read::metadata(&bytes, &meta[0]).expect("metadata");
        assert_eq!(meta, format_metadata());
    }

    #[test]
    fn frame_times() {
        assert_eq!(schema::frame_time_ns(0, 25.0), Some(0));
        assert_eq!(schema::frame_time_ns(151, 25.0), Some(6_040_000_000));
        assert_eq!(schema::frame_time_ns(1, 0.0), None);
        assert_eq!(schema::frame_time_ns(1, f64::NAN), None);
        assert_eq!(schema::frame_time_ns(u64::MAX, 1e-9), None);
    }

    #[test]
    fn non_finite_values_are_refused() {
        type Spoil = fn(&mut Episode);
        let cases: [(Spoil, &str); 4] = [
            (|ep| ep.inside[1].landmarks_px = vec![[1.0, f64::NAN]], "inside frame 1 landmarks_px"),
            (|ep| ep.inside[2].likelihood = Some(f64::INFINITY), "inside frame 2 likelihood"),
            (
                |ep| ep.inside[0].face_box_px = Some([0.0, 0.0, f64::NEG_INFINITY, 0.0]),
                "inside frame 0 face_box_px",
            ),
            (|ep| ep.outside[2].speed_kmh = Some(f64::NAN), "outside frame 2 speed_kmh"),
        ];
        for (spoil, field) in cases {
            let mut ep = small_episode();
            spoil(&mut ep);
            let mut out = Cursor::new(Vec::new());
            let err = write_episode_to(&mut out, &ep).expect_err("non-finite must be refused");
            assert!(matches!(&err.kind, Kind::NonFinite { field: f, .. } if f == field), "{err}");
            assert!(out.get_ref().is_empty(), "nothing written");
        }
    }

    #[test]
    fn refused_write_leaves_no_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("nan.mcap");
        let mut ep = small_episode();
        ep.inside[0].head_euler_rad = Some([0.0, f64::NAN, 0.0]);
        let err = write_episode(&path, &ep).expect_err("refused");
        assert!(err.to_string().contains("nan.mcap"), "{err}");
        assert_eq!(fs::read_dir(dir.path()).expect("dir").count(), 0);
    }

    #[test]
    fn invalid_episode_is_refused() {
        let ep = Episode { maneuver_start_frame: 99, ..small_episode() };
        let err = write_episode_to(Cursor::new(Vec::new()), &ep).expect_err("invalid");
        assert!(matches!(err.kind, Kind::InvalidEpisode(_)), "{err}");
    }

    #[test]
    fn write_into_missing_directory_fails_cleanly() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("no").join("such").join("ep.mcap");
        let err = write_episode(&path, &small_episode()).expect_err("no directory");
        assert!(matches!(err.kind, Kind::Io { .. }), "{err}");
        assert_eq!(err.path(), Some(path.as_path()));
        assert_eq!(fs::read_dir(dir.path()).expect("dir").count(), 0);
    }

    #[test]
    fn failed_rename_removes_the_temp_file() {
        // The target is a non-empty directory: the temp file gets written,
        // then the rename over it fails.
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("ep.mcap");
        fs::create_dir(&path).expect("dir");
        fs::write(path.join("keep"), b"x").expect("file");
        let err = write_episode(&path, &small_episode()).expect_err("rename fails");
        assert!(
            matches!(err.kind, Kind::Io { action, .. } if action.contains("renaming")),
            "{err}"
        );
        let names: Vec<_> =
            fs::read_dir(dir.path()).expect("dir").map(|e| e.expect("entry").file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("ep.mcap")]);
    }

    #[test]
    fn read_errors_name_the_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("garbage.mcap");
        fs::write(&path, b"not an mcap file at all").expect("write");
        let err = read_episode(&path).expect_err("garbage");
        assert!(matches!(err.kind, Kind::BadMagic), "{err}");
        assert!(
            err.to_string().contains("garbage.mcap") && err.to_string().contains("magic"),
            "{err}"
        );
        let err = read_episode(&dir.path().join("absent.mcap")).expect_err("absent");
        assert!(
            matches!(err.kind, Kind::Io { .. }) && err.to_string().contains("absent.mcap"),
            "{err}"
        );
    }

    #[test]
    fn truncations_are_errors() {
        let bytes = to_bytes(&small_episode());
        for len in 0..bytes.len() {
            let kind = kind_of(read_episode_from_bytes(&bytes[..len]));
            if len >= mcap::MAGIC.len() {
                assert!(!matches!(kind, Kind::BadMagic), "truncated to {len}: {kind}");
            }
        }
        assert!(matches!(
            kind_of(read_episode_from_bytes(&bytes[..bytes.len() - 1])),
            Kind::BadMagic | Kind::Truncated
        ));
        assert!(matches!(
            kind_of(read_episode_from_bytes(&bytes[..bytes.len() / 2])),
            Kind::Truncated
        ));
    }

    #[test]
    fn mutations_never_panic_nor_pass_as_another_episode() {
        let ep = small_episode();
        let bytes = to_bytes(&ep);
        let mut rng = XorShift(0xdead_beef);
        let mut failures = 0;
        let rounds = 600;
        for _ in 0..rounds {
            let mut m = bytes.clone();
            for _ in 0..1 + rng.below(3) {
                let at = rng.below(m.len());
                m[at] ^= 1 << rng.below(8);
            }
            if rng.below(3) == 0 {
                m.truncate(rng.below(m.len()));
            }
            match read_episode_from_bytes(&m) {
                Ok(read) => assert_same(&read, &ep),
                Err(_) => failures += 1,
            }
        }
        // Every byte is under some CRC, so each mutation should be caught.
        assert_eq!(failures, rounds);
    }

    #[test]
    fn garbage_never_panics() {
        let mut rng = XorShift(12345);
        for round in 0..300 {
            let len = rng.below(4096);
            let mut g: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            if round % 2 == 0 {
                // Past the magic, so the record parser gets to chew on it.
                g.splice(0..0, mcap::MAGIC.iter().copied());
            }
            assert!(read_episode_from_bytes(&g).is_err());
        }
        assert!(matches!(kind_of(read_episode_from_bytes(&[])), Kind::Truncated));
    }

    // --- Files from other (hypothetical, faulty) writers -------------------

    /// A channel of a hand-made file: topic, schema name, schema text.
    type Chan<'a> = (&'a str, &'a str, &'a str);

    /// An MCAP with the given channels and messages (channel index,
    /// sequence, JSON), written by the crate's default writer.
    fn hand_made(channels: &[Chan<'_>], messages: &[(usize, u32, String)]) -> Vec<u8> {
        let mut out = Writer::new(Cursor::new(Vec::new())).expect("writer");
        let ids: Vec<u16> = channels
            .iter()
            .map(|(topic, name, text)| {
                let schema = out.add_schema(name, "jsonschema", text.as_bytes()).expect("schema");
                out.add_channel(schema, topic, "json", &BTreeMap::new()).expect("channel")
            })
            .collect();
        for (channel, sequence, json) in messages {
            let header = MessageHeader {
                channel_id: ids[*channel],
                sequence: *sequence,
                log_time: 0,
                publish_time: 0,
            };
            out.write_to_known_channel(&header, json.as_bytes()).expect("message");
        }
        out.finish().expect("finish");
        out.into_inner().into_inner()
    }

    fn chan(def: &ChannelDef) -> Chan<'static> {
        (def.topic, def.schema_name, def.schema)
    }

    fn header_json(ep: &Episode) -> serde_json::Value {
        serde_json::to_value(HeaderMsg::of(ep)).expect("json")
    }

    fn json(value: impl Serialize) -> String {
        serde_json::to_string(&value).expect("json")
    }

    /// The small episode as separate messages, to be spoiled by a test.
    fn small_messages() -> Vec<(usize, u32, String)> {
        let ep = small_episode();
        let mut msgs = vec![(0, 0, json(header_json(&ep)))];
        for (i, (a, b)) in ep.inside.iter().zip(&ep.outside).enumerate() {
            msgs.push((1, i as u32, json(InsideMsg::of(a))));
            msgs.push((2, i as u32, json(OutsideMsg::of(b))));
        }
        msgs
    }

    fn all_chans() -> Vec<Chan<'static>> {
        schema::CHANNELS.iter().map(chan).collect()
    }

    #[test]
    fn hand_made_file_following_the_schema_reads() {
        let bytes = hand_made(&all_chans(), &small_messages());
        assert_same(&read_episode_from_bytes(&bytes).expect("readable"), &small_episode());
    }

    #[test]
    fn extra_channels_are_ignored() {
        let mut chans = all_chans();
        chans.push(("/ground_truth", "x", "{}"));
        let mut msgs = small_messages();
        msgs.push((3, 0, "{\"anything\": 1}".to_string()));
        let bytes = hand_made(&chans, &msgs);
        assert_same(&read_episode_from_bytes(&bytes).expect("readable"), &small_episode());
    }

    #[test]
    fn missing_inside_channel_is_an_error() {
        let chans = [chan(&schema::EPISODE), chan(&schema::OUTSIDE)];
        let msgs: Vec<_> = small_messages()
            .into_iter()
            .filter(|(c, ..)| *c != 1)
            .map(|(c, s, j)| (if c == 2 { 1 } else { c }, s, j))
            .collect();
        let kind = kind_of(read_episode_from_bytes(&hand_made(&chans, &msgs)));
        assert!(matches!(kind, Kind::MissingChannel { topic: "/inside" }), "{kind}");
    }

    #[test]
    fn missing_header_message_is_an_error() {
        let msgs: Vec<_> = small_messages().into_iter().filter(|(c, ..)| *c != 0).collect();
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(matches!(kind, Kind::MissingMessage { topic: "/episode" }), "{kind}");
    }

    #[test]
    fn frame_count_mismatch_is_an_error() {
        let mut msgs = small_messages();
        let mut header = header_json(&small_episode());
        header["frame_count"] = 4.into();
        msgs[0].2 = json(header);
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(
            matches!(kind, Kind::FrameCountMismatch { topic: "/inside", expected: 4, found: 3 }),
            "{kind}"
        );
    }

    #[test]
    fn missing_outside_frame_is_an_error() {
        let msgs: Vec<_> =
            small_messages().into_iter().filter(|&(c, s, _)| !(c == 2 && s == 2)).collect();
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(
            matches!(kind, Kind::FrameCountMismatch { topic: "/outside", expected: 3, found: 2 }),
            "{kind}"
        );
    }

    #[test]
    fn out_of_order_frames_are_an_error() {
        let mut msgs = small_messages();
        msgs.swap(1, 3); // /inside 1 before /inside 0
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(
            matches!(kind, Kind::OutOfOrder { topic: "/inside", expected: 0, found: 1 }),
            "{kind}"
        );
    }

    #[test]
    fn schema_mismatch_is_an_error() {
        let mut chans = all_chans();
        chans[1].2 = "{\"type\": \"object\"}";
        let kind = kind_of(read_episode_from_bytes(&hand_made(&chans, &small_messages())));
        assert!(matches!(kind, Kind::SchemaMismatch { topic: "/inside", .. }), "{kind}");
        let mut chans = all_chans();
        chans[2].1 = "b4c.Outside";
        let kind = kind_of(read_episode_from_bytes(&hand_made(&chans, &small_messages())));
        assert!(matches!(kind, Kind::SchemaMismatch { topic: "/outside", .. }), "{kind}");
    }

    #[test]
    fn unknown_format_version_is_refused() {
        let mut msgs = small_messages();
        let mut header = header_json(&small_episode());
        header["format_version"] = 2.into();
        header["something_new"] = "x".into();
        msgs[0].2 = json(header);
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(matches!(&kind, Kind::UnsupportedVersion { found } if found == "2"), "{kind}");
    }

    #[test]
    fn bad_json_names_channel_and_sequence() {
        let mut msgs = small_messages();
        msgs[3].2 = "{\"face_box_px\": \"wide\"}".to_string(); // /inside 1
        let err = read_episode_from_bytes(&hand_made(&all_chans(), &msgs)).expect_err("bad json");
        assert!(matches!(err.kind, Kind::Json { topic: "/inside", sequence: 1, .. }), "{err}");
        assert!(err.to_string().contains("/inside message 1"), "{err}");
        let mut msgs = small_messages();
        msgs[2].2 = "{\"speed_kmh\": null, \"lane\": null, \"intersection\": null, \"junction_distance_m\": null, \"extra\": 1}".to_string();
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(matches!(kind, Kind::Json { topic: "/outside", sequence: 0, .. }), "{kind}");
    }

    #[test]
    fn invalid_episode_in_file_is_an_error() {
        let mut msgs = small_messages();
        let mut header = header_json(&small_episode());
        header["first_tracked_frame"] = 3.into();
        msgs[0].2 = json(header);
        let kind = kind_of(read_episode_from_bytes(&hand_made(&all_chans(), &msgs)));
        assert!(matches!(kind, Kind::InvalidEpisode(_)), "{kind}");
    }

    // --- The schemas tell the truth about the messages ---------------------

    /// A small JSON Schema check: the keywords the layout's schemas use.
    fn conforms(schema: &serde_json::Value, v: &serde_json::Value) -> Result<(), String> {
        use serde_json::Value;
        let fail = |what: &str| Err(format!("{v} fails {what} of {schema}"));
        if let Some(types) = schema.get("type") {
            let types: Vec<&str> = match types {
                Value::String(t) => vec![t.as_str()],
                Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                _ => return fail("a malformed type"),
            };
            let ok = types.iter().any(|t| match *t {
                "object" => v.is_object(),
                "array" => v.is_array(),
                "string" => v.is_string(),
                "number" => v.is_number(),
                "integer" => v.is_u64() || v.is_i64(),
                "boolean" => v.is_boolean(),
                "null" => v.is_null(),
                _ => false,
            });
            if !ok {
                return fail("type");
            }
        }
        if schema.get("const").is_some_and(|c| c != v) {
            return fail("const");
        }
        if schema.get("enum").and_then(Value::as_array).is_some_and(|e| !e.contains(v)) {
            return fail("enum");
        }
        if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
            if options.iter().filter(|s| conforms(s, v).is_ok()).count() != 1 {
                return fail("oneOf");
            }
        }
        if let Value::Object(obj) = v {
            let props = schema.get("properties").and_then(Value::as_object);
            for key in schema.get("required").and_then(Value::as_array).into_iter().flatten() {
                if !key.as_str().is_some_and(|k| obj.contains_key(k)) {
                    return fail("required");
                }
            }
            for (key, value) in obj {
                match props.and_then(|p| p.get(key)) {
                    Some(s) => conforms(s, value)?,
                    None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                        return fail("additionalProperties")
                    }
                    None => {}
                }
            }
        }
        if let Value::Array(items) = v {
            let len = items.len() as u64;
            if schema.get("minItems").and_then(Value::as_u64).is_some_and(|n| len < n)
                || schema.get("maxItems").and_then(Value::as_u64).is_some_and(|n| len > n)
            {
                return fail("item count");
            }
            if let Some(s) = schema.get("items") {
                items.iter().try_for_each(|item| conforms(s, item))?;
            }
        }
        Ok(())
    }

    fn parsed_schema(def: &ChannelDef) -> serde_json::Value {
        serde_json::from_str(def.schema).expect("schema is JSON")
    }

    #[test]
    fn schemas_describe_the_messages() {
        let ep = sample_episode();
        let mut ep2 = small_episode();
        let check = |def: &ChannelDef, msg: serde_json::Value| {
            let schema = parsed_schema(def);
            assert_eq!(schema["title"], def.schema_name);
            // Every field of the message is declared and required, and back.
            let props: Vec<&String> =
                schema["properties"].as_object().expect("properties").keys().collect();
            let mut required: Vec<&str> = schema["required"]
                .as_array()
                .expect("required")
                .iter()
                .filter_map(|k| k.as_str())
                .collect();
            let mut fields: Vec<&String> = msg.as_object().expect("object").keys().collect();
            required.sort_unstable();
            fields.sort_unstable();
            let mut props_sorted = props.clone();
            props_sorted.sort_unstable();
            assert_eq!(fields, props_sorted, "{}", def.topic);
            assert_eq!(
                fields.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
                required,
                "{}",
                def.topic
            );
            conforms(&schema, &msg).unwrap_or_else(|e| panic!("{}: {e}", def.topic));
        };
        for e in [&ep, &ep2] {
            check(&schema::EPISODE, serde_json::to_value(HeaderMsg::of(e)).expect("json"));
            for f in &e.inside {
                check(&schema::INSIDE, serde_json::to_value(InsideMsg::of(f)).expect("json"));
            }
            for f in &e.outside {
                check(&schema::OUTSIDE, serde_json::to_value(OutsideMsg::of(f)).expect("json"));
            }
        }
        ep2.source = Source::Brain4Cars { path: "p".to_string() };
        check(&schema::EPISODE, serde_json::to_value(HeaderMsg::of(&ep2)).expect("json"));
    }

    #[test]
    fn schemas_reject_what_the_reader_rejects() {
        // The checker is not vacuous: wrong values fail it.
        let inside = parsed_schema(&schema::INSIDE);
        let bad = serde_json::json!({"face_box_px": [1, 2, 3], "landmarks_px": [], "match_prev_px": [], "match_next_px": [], "head_euler_rad": null, "likelihood": null});
        assert!(conforms(&inside, &bad).is_err());
        let outside = parsed_schema(&schema::OUTSIDE);
        let bad = serde_json::json!({"speed_kmh": "fast", "lane": null, "intersection": null, "junction_distance_m": null});
        assert!(conforms(&outside, &bad).is_err());
        let episode = parsed_schema(&schema::EPISODE);
        let mut header = header_json(&small_episode());
        header["maneuver"] = "uturn".into();
        assert!(conforms(&episode, &header).is_err());
    }
}
