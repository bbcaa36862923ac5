//! Typed Foxglove messages (`foxglove.*`): the pose, transform, location
//! and scene messages the file carries for Foxglove's viewer.

use serde::Serialize;

// Serialised straight to JSON, field order as in
// Foxglove's schemas, without building a `Value` tree (a map allocation
// per object) for each of the drive's frames.
#[derive(Serialize)]
pub(super) struct Stamp {
    pub(super) sec: u64,
    pub(super) nsec: u64,
}

pub(super) fn stamp(ns: u64) -> Stamp {
    Stamp { sec: ns / 1_000_000_000, nsec: ns % 1_000_000_000 }
}

#[derive(Serialize)]
pub(super) struct Vec3 {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
}

#[derive(Serialize)]
pub(super) struct Quat {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
    pub(super) w: f64,
}

pub(super) fn quat_z(yaw_rad: f64) -> Quat {
    Quat { x: 0.0, y: 0.0, z: (yaw_rad / 2.0).sin(), w: (yaw_rad / 2.0).cos() }
}

#[derive(Serialize)]
pub(super) struct Pose {
    pub(super) position: Vec3,
    pub(super) orientation: Quat,
}

pub(super) fn pose(x_m: f64, y_m: f64, z_m: f64, yaw_rad: f64) -> Pose {
    Pose { position: Vec3 { x: x_m, y: y_m, z: z_m }, orientation: quat_z(yaw_rad) }
}

#[derive(Serialize)]
pub(super) struct PoseInFrame {
    pub(super) timestamp: Stamp,
    pub(super) frame_id: &'static str,
    pub(super) pose: Pose,
}

#[derive(Serialize)]
pub(super) struct FrameTransform {
    pub(super) timestamp: Stamp,
    pub(super) parent_frame_id: &'static str,
    pub(super) child_frame_id: &'static str,
    pub(super) translation: Vec3,
    pub(super) rotation: Quat,
}

#[derive(Serialize)]
pub(super) struct LocationFix {
    pub(super) timestamp: Stamp,
    pub(super) frame_id: &'static str,
    pub(super) latitude: f64,
    pub(super) longitude: f64,
    pub(super) altitude: f64,
    pub(super) position_covariance: [f64; 9],
    pub(super) position_covariance_type: u8,
}

#[derive(Serialize)]
pub(super) struct Color {
    pub(super) r: f64,
    pub(super) g: f64,
    pub(super) b: f64,
    pub(super) a: f64,
}

#[derive(Serialize)]
pub(super) struct Cube {
    pub(super) pose: Pose,
    pub(super) size: Vec3,
    pub(super) color: Color,
}

#[derive(Serialize)]
pub(super) struct Line {
    /// Foxglove's LineType: 0 is a line strip.
    #[serde(rename = "type")]
    pub(super) kind: u8,
    pub(super) pose: Pose,
    pub(super) thickness: f64,
    pub(super) scale_invariant: bool,
    pub(super) points: Vec<Vec3>,
    pub(super) color: Color,
    /// Per-point colours and indices into `points`: required by the
    /// schema, empty for one colour and the points in order.
    pub(super) colors: Empty,
    pub(super) indices: Empty,
}

/// A primitive list b4c never fills. Foxglove's schemas require every
/// list of a message, empty or not (a viewer may index any of them), so
/// these are written as `[]` rather than left out.
pub(super) type Empty = [u8; 0];

/// Every field Foxglove's `foxglove.SceneEntity` requires, in its order.
#[derive(Serialize)]
pub(super) struct SceneEntity {
    pub(super) timestamp: Stamp,
    pub(super) frame_id: &'static str,
    pub(super) id: &'static str,
    pub(super) lifetime: Stamp,
    pub(super) frame_locked: bool,
    pub(super) metadata: Empty,
    pub(super) arrows: Empty,
    pub(super) cubes: Vec<Cube>,
    pub(super) spheres: Empty,
    pub(super) cylinders: Empty,
    pub(super) lines: Vec<Line>,
    pub(super) triangles: Empty,
    pub(super) texts: Empty,
    pub(super) models: Empty,
}

impl SceneEntity {
    /// An entity of cubes and lines in frame `map`.
    pub(super) fn new(ns: u64, id: &'static str, lifetime_ns: u64, cubes: Vec<Cube>, lines: Vec<Line>) -> SceneEntity {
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
pub(super) struct SceneUpdate {
    pub(super) deletions: [u8; 0],
    pub(super) entities: [SceneEntity; 1],
}

