//! The `label` stage: the maneuvers the car made (detected in its track),
//! the ground truth they give the driver's intentions, the intentions'
//! final fates, and the episodes cut around every event.

use anticipator::{Episode, InsideFrame, OutsideFrame};

use crate::ego::driver::{Fate, Intention};
use crate::road::network::RoadNet;
use crate::scenario::{Scenario, STEP_S};
use crate::truth::detect::{self, Detected, TrackPoint};
use crate::truth::labels::{self, GroundTruth};

/// A maneuver begun this close to the drive's end may be unfinished: a
/// lane change's move and a slow turn through a junction take up to this.
const UNFINISHED_S: f64 = 8.0;

/// Every maneuver the detector finds in the recorded frames, and those of
/// them that carried out an intention, as ground truth.
pub(super) fn detect_maneuvers(net: &RoadNet, track: &[TrackPoint], intentions: &[Intention]) -> (Vec<Detected>, Vec<GroundTruth>) {
    let detected = detect::detect(net, track);
    let maneuvers = labels::label_maneuvers(&detected, intentions);
    (detected, maneuvers)
}

/// An intention begun but followed by no maneuver of its kind: the run
/// says so (a maneuver begun in the drive's last seconds may just not be
/// done).
pub(super) fn settle_fates(intentions: &mut [Intention], maneuvers: &[GroundTruth], frame_count: usize) {
    let end_s = (frame_count.max(1) - 1) as f64 * STEP_S;
    for i in intentions {
        if i.fate == Fate::Executed && !maneuvers.iter().any(|g| g.intention == Some(i.id)) {
            let late = i.executed_s.is_some_and(|e| e + UNFINISHED_S > end_s);
            i.fate = if late { Fate::Unfinished } else { Fate::NotSeen };
        }
    }
}

/// The drive's events and the episodes cut around them.
pub(super) struct Events {
    /// Sampled straight driving, clear of every maneuver.
    pub straight: Vec<GroundTruth>,
    /// The maneuvers and the straight samples, by start frame.
    pub ground_truth: Vec<GroundTruth>,
    pub episodes: Vec<Episode>,
}

/// Samples straight driving between the maneuvers and cuts an episode
/// around every event from the drive's two streams.
pub(super) fn cut_events(
    sc: &Scenario,
    detected: &[Detected],
    intentions: &[Intention],
    maneuvers: &[GroundTruth],
    inside: &[InsideFrame],
    outside: &[OutsideFrame],
) -> Events {
    let straight = labels::sample_straight(outside, detected, intentions);
    let mut ground_truth: Vec<GroundTruth> = maneuvers.iter().chain(&straight).cloned().collect();
    ground_truth.sort_by_key(|g| g.start_frame);
    let episodes = labels::cut_episodes(&sc.name, sc.seed, inside, outside, &ground_truth);
    Events { straight, ground_truth, episodes }
}
