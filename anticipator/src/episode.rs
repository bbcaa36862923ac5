//! One annotated driving event, real or synthetic: the type every importer
//! produces and every feature extractor consumes.

use serde::{Deserialize, Serialize};

/// Number of facial landmarks in the CLM tracker's 68-point scheme.
pub const LANDMARK_COUNT: usize = 68;

/// The five classes of the Brain4Cars data, in the order of the published
/// folds' `actions` lists (index + 1 is the fold label; 0 is padding).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Maneuver {
    /// Driving straight: no maneuver follows.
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

impl Maneuver {
    pub const ALL: [Maneuver; 5] = [
        Maneuver::EndAction,
        Maneuver::LChange,
        Maneuver::RChange,
        Maneuver::LTurn,
        Maneuver::RTurn,
    ];

    /// The name used by the data set's folders and the folds' `actions`.
    pub fn name(self) -> &'static str {
        match self {
            Maneuver::EndAction => "end_action",
            Maneuver::LChange => "lchange",
            Maneuver::RChange => "rchange",
            Maneuver::LTurn => "lturn",
            Maneuver::RTurn => "rturn",
        }
    }

    pub fn from_name(name: &str) -> Option<Maneuver> {
        Maneuver::ALL.into_iter().find(|m| m.name() == name)
    }

    pub fn is_maneuver(self) -> bool {
        self != Maneuver::EndAction
    }
}

impl std::fmt::Display for Maneuver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where an episode came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Source {
    /// An event of the Brain4Cars data set; `path` is the file it was read from.
    Brain4Cars { path: String },
    /// A simulated drive: the scenario name and the run's seed.
    Synthetic { scenario: String, seed: u64 },
}

/// A 2D point in image pixels.
pub type PointPx = [f64; 2];

/// What the face tracker reported for one cabin-camera frame.
///
/// Track loss is representable at every level: no box, no landmarks, or no
/// matched points (the reference tracker writes 0 matches when it lost the
/// face between two frames).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct InsideFrame {
    /// Face box `[x, y, w, h]` in pixels.
    pub face_box_px: Option<[f64; 4]>,
    /// Landmark positions (68 for the CLM tracker, empty when lost).
    pub landmarks_px: Vec<PointPx>,
    /// This frame's points as matched to the previous frame.
    pub match_prev_px: Vec<PointPx>,
    /// This frame's points as matched to the next frame.
    pub match_next_px: Vec<PointPx>,
    /// Head pose from the tracker, three Euler angles in radians.
    pub head_euler_rad: Option<[f64; 3]>,
    /// Tracker likelihood (higher is more confident).
    pub likelihood: Option<f64>,
}

/// Lane position, numbered from the right: lane 1 is the rightmost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LanePosition {
    pub lane_no: u32,
    pub total_lanes: u32,
}

/// What the outside sensors reported for one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct OutsideFrame {
    /// Vehicle speed in km/h; `None` where unknown (the real data writes -1).
    pub speed_kmh: Option<f64>,
    /// Lane position; `None` where unknown.
    pub lane: Option<LanePosition>,
    /// Near an intersection; `None` where unknown.
    pub intersection: Option<bool>,
    /// Distance to the next junction along the route, where known.
    pub junction_distance_m: Option<f64>,
}

/// One annotated event: per-frame inside and outside streams at one frame
/// rate, and the maneuver that starts at `maneuver_start_frame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub id: String,
    pub source: Source,
    pub maneuver: Maneuver,
    pub frame_rate_hz: f64,
    /// First frame with a usable track (0-based). Frames before it are
    /// present but carry nothing the extractor may use.
    pub first_tracked_frame: usize,
    /// The frame at which the maneuver starts (0-based); for straight
    /// driving, the end of the annotated stretch.
    pub maneuver_start_frame: usize,
    pub inside: Vec<InsideFrame>,
    pub outside: Vec<OutsideFrame>,
}

impl Episode {
    pub fn frame_count(&self) -> usize {
        self.inside.len()
    }

    /// The drive an event belongs to: the `<date>_<time>` prefix of a
    /// Brain4Cars event name, or the whole id where it has no such prefix.
    pub fn drive_id(&self) -> &str {
        drive_id_of(&self.id)
    }

    /// Checks the invariants every consumer relies on.
    pub fn validate(&self) -> Result<(), String> {
        if self.inside.len() != self.outside.len() {
            return Err(format!(
                "inside has {} frames but outside has {}",
                self.inside.len(),
                self.outside.len()
            ));
        }
        if !(self.frame_rate_hz.is_finite() && self.frame_rate_hz > 0.0) {
            return Err(format!("frame rate {} Hz is not positive", self.frame_rate_hz));
        }
        if self.maneuver_start_frame >= self.inside.len().max(1) {
            return Err(format!(
                "maneuver start frame {} is past the last frame ({} frames)",
                self.maneuver_start_frame,
                self.inside.len()
            ));
        }
        if self.first_tracked_frame > self.maneuver_start_frame {
            return Err(format!(
                "first tracked frame {} is after the maneuver start {}",
                self.first_tracked_frame, self.maneuver_start_frame
            ));
        }
        Ok(())
    }
}

/// `20141019_132535_1229_1379` -> `20141019_132535`.
pub fn drive_id_of(event_id: &str) -> &str {
    let mut underscores = event_id.match_indices('_').map(|(i, _)| i);
    match (underscores.next(), underscores.next()) {
        (Some(_), Some(second)) => &event_id[..second],
        _ => event_id,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drive_id_is_date_and_time() {
        assert_eq!(drive_id_of("20141019_132535_1229_1379"), "20141019_132535");
        assert_eq!(drive_id_of("single"), "single");
        assert_eq!(drive_id_of("a_b"), "a_b");
    }

    #[test]
    fn maneuver_names_round_trip() {
        for m in Maneuver::ALL {
            assert_eq!(Maneuver::from_name(m.name()), Some(m));
        }
        assert_eq!(Maneuver::from_name("uturn"), None);
    }

    #[test]
    fn serialised_names_are_the_data_set_names() {
        for m in Maneuver::ALL {
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{}\"", m.name()));
        }
    }
}
