//! The run file: one MCAP holding the continuous drive, the driver's
//! intentions, the ground truth and the cut episodes. Here: the recorded
//! frame types; `channels` (topics and JSON Schemas), `foxglove` (the
//! viewer's message types), [`write_run`] and [`read_run`].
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

use anticipator::Episode;
use serde::{Deserialize, Serialize};

use crate::ego::driver::Intention;
use crate::head::HeadPose;
use crate::truth::detect::TrackPoint;
use crate::truth::labels::{EpisodeRef, GroundTruth};

/// A SUMO id (lane, vehicle) as a frame holds it: shared with every other
/// frame naming the same one, so an hour's frames (90,000) do not each
/// carry copies of the same few strings.
pub type SumoId = std::sync::Arc<str>;

/// What one frame of the drive recorded, beyond the outside stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    pub lane_id: SumoId,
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Neighbour {
    pub id: SumoId,
    /// Gap along the lane (m).
    pub gap_m: f64,
    /// Its front bumper, network coordinates.
    pub x_m: f64,
    pub y_m: f64,
}

/// Everything a run writes.
pub struct RunRecord<'a, 's> {
    pub scenario_name: &'a str,
    pub seed: u64,
    pub scenario_toml: &'a str,
    /// The driver profile as used (overrides and knobs applied), TOML.
    pub profile_toml: &'a str,
    pub sumo_version: &'a str,
    /// Every frame's ego state, read once, in order.
    pub frames: &'a EgoTrack,
    /// The drive's episode: its header and outside stream (its inside
    /// frames come from `inside`).
    pub drive: &'a Episode,
    /// The true head pose and the tracker's frame of every frame, in order,
    /// made afresh for the writer: a long drive's inside stream need not be
    /// held whole.
    pub inside: &'a InsideSource<'s>,
    pub intentions: &'a [Intention],
    pub ground_truth: &'a [GroundTruth],
    /// Where each cut episode lies in the drive.
    pub episode_refs: &'a [EpisodeRef],
    /// Lane centre lines for the road scene.
    pub roads: Vec<(String, Vec<[f64; 2]>)>,
    pub car_length_m: f64,
    pub car_width_m: f64,
}


/// Makes the inside stream (true head pose, tracker frame) of every frame.
pub type InsideSource<'a> = dyn Fn() -> Box<dyn Iterator<Item = (HeadPose, anticipator::InsideFrame)> + Send + 'a> + Sync + 'a;

mod channels;
mod foxglove;
mod read;
mod track;
mod write;

pub use read::{read_run, RunFile};
pub use track::{EgoTrack, TrackWriter};
pub use write::write_run;

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::channels::INTENTION_SCHEMA;
    use super::*;
    use crate::error::SimError;
    use anticipator::{InsideFrame, Maneuver, OutsideFrame, Source};

    #[test]
    fn the_intention_schema_names_every_fate() {
        let schema: serde_json::Value = serde_json::from_str(INTENTION_SCHEMA).expect("schema is JSON");
        let listed: Vec<&str> = schema["properties"]["fate"]["enum"].as_array().expect("fate enum").iter().filter_map(|v| v.as_str()).collect();
        let fates: Vec<&str> = crate::ego::driver::Fate::ALL.iter().map(|f| f.name()).collect();
        assert_eq!(listed, fates);
    }

    pub(super) fn ego(i: usize) -> EgoFrame {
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
        let frames = EgoTrack::from_frames((0..n).map(ego).collect());
        let held = drive.inside.clone();
        let refs: Vec<EpisodeRef> = episodes
            .iter()
            .map(|e| {
                let range: Vec<usize> = e.id.rsplit('_').take(2).filter_map(|v| v.parse().ok()).collect();
                EpisodeRef { id: e.id.clone(), maneuver: e.maneuver, first_frame: range[1], last_frame: range[0] }
            })
            .collect();
        let inside = move || -> Box<dyn Iterator<Item = (HeadPose, anticipator::InsideFrame)> + Send + '_> {
            Box::new(held.clone().into_iter().map(|f| (HeadPose::default(), f)))
        };
        write_run(path, &RunRecord {
            scenario_name: "t",
            seed: 7,
            scenario_toml: "",
            profile_toml: "",
            sumo_version: "test",
            frames: &frames,
            drive: &drive,
            inside: &inside,
            intentions: &[],
            ground_truth: &[],
            episode_refs: &refs,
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
