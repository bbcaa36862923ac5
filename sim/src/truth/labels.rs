//! Ground truth: the maneuvers the ego physically made (`detect.rs`), each
//! with the intention that carried it out, and episodes cut like the real
//! ones.
//!
//! - A label is a detected lane change or turn, with its detected start,
//!   that a carried-out intention of the same kind explains (a lane
//!   change's executed within 1.5 s of the start; a turn's from 8 s
//!   before its start to the junction's exit: creeping through a queue,
//!   the car yaws seconds after its driver began the turn). A detected
//!   maneuver no intention
//!   explains has no cues before it: it is no label, the run's check
//!   counts it (`unlabelled_maneuvers`), and no straight sample covers it.
//! - Straight driving (`end_action`) is sampled from stretches with no
//!   detected maneuver and no intention within the 6 s of the episode, the
//!   2 s before it, nor the 2 s after.
//!
//! Episodes are 6 s (150 frames) ending at the maneuver start, at 25 fps;
//! their inside frames are copied from the drive's inside stream, so when
//! the head model fills that stream the cut episodes carry it.

use anticipator::{Episode, InsideFrame, Maneuver, OutsideFrame, Source};
use serde::Serialize;

use crate::truth::detect::{Detected, STRAIGHT_CLEARANCE_FRAMES, STRAIGHT_WINDOW_FRAMES};
use crate::ego::driver::Intention;
use crate::scenario::STEP_S;

/// Frames before the maneuver start in a cut episode (6 s at 25 fps).
pub const EPISODE_FRAMES_BEFORE: usize = STRAIGHT_WINDOW_FRAMES;

/// How far an intention's execution may be from a detected lane change's
/// start and still be what carried it out.
const CHANGE_MATCH_S: f64 = 1.5;
/// How long before a detected turn's start its intention may have been
/// executed (the steering looks into the junction from then on).
const TURN_EARLY_S: f64 = 8.0;

/// Whether an intention executed at `executed_s` can have carried out `d`;
/// the gap to its start, to pick the nearest.
fn explains(d: &Detected, executed_s: f64) -> Option<f64> {
    let gap = executed_s - d.start_s;
    let fits = match d.maneuver {
        Maneuver::LTurn | Maneuver::RTurn => gap >= -TURN_EARLY_S && executed_s <= d.key_frame as f64 * STEP_S,
        _ => gap.abs() < CHANGE_MATCH_S,
    };
    fits.then_some(gap.abs())
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundTruth {
    pub maneuver: Maneuver,
    pub start_frame: usize,
    pub start_s: f64,
    pub end_frame: usize,
    /// The intention this maneuver carried out (none for straight events).
    pub intention: Option<u32>,
}

/// The detected maneuvers that carried-out intentions explain, in time
/// order; each intention explains one maneuver at most.
pub fn label_maneuvers(detected: &[Detected], intentions: &[Intention]) -> Vec<GroundTruth> {
    let mut used = vec![false; intentions.len()];
    let mut out = Vec::new();
    for d in detected {
        let best = intentions
            .iter()
            .enumerate()
            .filter(|(k, i)| !used[*k] && i.maneuver == d.maneuver && !i.abandoned)
            .filter_map(|(k, i)| i.executed_s.and_then(|e| explains(d, e)).map(|gap| (k, gap)))
            .min_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((k, _)) = best {
            used[k] = true;
            out.push(GroundTruth {
                maneuver: d.maneuver,
                start_frame: d.start_frame,
                start_s: d.start_s,
                end_frame: d.end_frame,
                intention: Some(intentions[k].id),
            });
        }
    }
    out.sort_by_key(|g| g.start_frame);
    out
}

/// Slowest speed a straight event's 6 s may hold. The real straight
/// events are of driving: 4 % of those with a known speed fall under 5
/// km/h anywhere in their 6 s (against a third of the turns, which wait
/// to turn). Cut wherever the road was free, 10 % of the generated ones
/// stood at a light or a junction, most of them those at an intersection,
/// and the real-trained model read them as turns about to start.
pub const STRAIGHT_MIN_SPEED_KMH: f64 = 5.0;

/// Straight-driving events from stretches free of maneuvers (every one
/// detected, labelled or not) and intentions, where the car kept moving
/// (`outside`: the drive's outside stream, one frame per step; a frame of
/// unknown speed counts as moving).
pub fn sample_straight(outside: &[OutsideFrame], detected: &[Detected], intentions: &[Intention]) -> Vec<GroundTruth> {
    let frame_count = outside.len();
    let before = EPISODE_FRAMES_BEFORE + STRAIGHT_CLEARANCE_FRAMES;
    let after = STRAIGHT_CLEARANCE_FRAMES;
    let busy: Vec<(usize, usize)> = detected
        .iter()
        .map(|d| (d.start_frame, d.end_frame))
        .chain(intentions.iter().map(|i| {
            let f = (i.time_s / STEP_S).round() as usize;
            let e = i.executed_s.map_or(f + 100, |e| (e / STEP_S).round() as usize);
            (f, e)
        }))
        .collect();
    let moving = |e: usize| {
        outside[e - EPISODE_FRAMES_BEFORE..=e].iter().all(|o| o.speed_kmh.is_none_or(|v| v >= STRAIGHT_MIN_SPEED_KMH))
    };
    let free = |e: usize| {
        let (lo, hi) = (e - before, e + after);
        hi < frame_count && busy.iter().all(|&(s, t)| t < lo || s > hi) && moving(e)
    };
    let mut out = Vec::new();
    let mut e = before;
    while e < frame_count {
        if free(e) {
            out.push(GroundTruth {
                maneuver: Maneuver::EndAction,
                start_frame: e,
                start_s: e as f64 * STEP_S,
                end_frame: e,
                intention: None,
            });
            e += 250;
        } else {
            e += 25;
        }
    }
    out
}

/// Cut 6 s episodes ending at each event's start from the drive's streams;
/// events less than 6 s into the drive are skipped.
pub fn cut_episodes(
    scenario: &str,
    seed: u64,
    inside: &[InsideFrame],
    outside: &[OutsideFrame],
    events: &[GroundTruth],
) -> Vec<Episode> {
    events.iter().filter_map(|g| cut_episode(scenario, seed, inside, outside, g.start_frame, g.maneuver)).collect()
}

/// Where an event's episode lies in its drive, as the run file references
/// it (the reader cuts the episode again from the drive's frames).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRef {
    // Fields in the order of the keys of the JSON the run file held before.
    pub first_frame: usize,
    pub id: String,
    pub last_frame: usize,
    pub maneuver: Maneuver,
}

/// The episodes [`cut_episodes`] would cut from a drive of `frame_count`
/// frames, without their frames.
pub fn episode_refs(scenario: &str, seed: u64, frame_count: usize, events: &[GroundTruth]) -> Vec<EpisodeRef> {
    events
        .iter()
        .filter(|g| g.start_frame >= EPISODE_FRAMES_BEFORE && g.start_frame < frame_count)
        .map(|g| {
            let (lo, f) = (g.start_frame - EPISODE_FRAMES_BEFORE, g.start_frame);
            EpisodeRef { id: format!("{}_{lo}_{f}", drive_id(scenario, seed)), maneuver: g.maneuver, first_frame: lo, last_frame: f }
        })
        .collect()
}

/// The episode of a maneuver starting at drive frame `start_frame`: the
/// 6 s up to and including it. `None` when the drive does not hold them.
/// The run file keeps only each episode's frames and maneuver, and reading
/// it cuts the episode again with this.
pub fn cut_episode(
    scenario: &str,
    seed: u64,
    inside: &[InsideFrame],
    outside: &[OutsideFrame],
    start_frame: usize,
    maneuver: Maneuver,
) -> Option<Episode> {
    let f = start_frame;
    if f < EPISODE_FRAMES_BEFORE || f >= inside.len().min(outside.len()) {
        return None;
    }
    let lo = f - EPISODE_FRAMES_BEFORE;
    cut_episode_window(scenario, seed, inside[lo..=f].to_vec(), outside, start_frame, maneuver)
}

/// [`cut_episode`] from the inside frames of its window alone (drive
/// frames `start_frame - 150 ..= start_frame`), for a drive whose inside
/// stream is not held whole. `None` when the drive does not hold them.
pub fn cut_episode_window(
    scenario: &str,
    seed: u64,
    ins: Vec<InsideFrame>,
    outside: &[OutsideFrame],
    start_frame: usize,
    maneuver: Maneuver,
) -> Option<Episode> {
    let f = start_frame;
    if f < EPISODE_FRAMES_BEFORE || f >= outside.len() || ins.len() != EPISODE_FRAMES_BEFORE + 1 {
        return None;
    }
    let lo = f - EPISODE_FRAMES_BEFORE;
    let first_tracked = ins.iter().position(|x| !x.landmarks_px.is_empty()).unwrap_or(EPISODE_FRAMES_BEFORE);
    Some(Episode {
        id: format!("{}_{lo}_{f}", drive_id(scenario, seed)),
        source: Source::Synthetic { scenario: scenario.to_string(), seed },
        maneuver,
        frame_rate_hz: 1.0 / STEP_S,
        first_tracked_frame: first_tracked.min(EPISODE_FRAMES_BEFORE),
        maneuver_start_frame: EPISODE_FRAMES_BEFORE,
        inside: ins,
        outside: annotated(&outside[lo..=f], &outside[f]),
    })
}

/// A cut episode's outside frames with the lane position and intersection
/// flag of `at` (its maneuver-start frame) on every frame: the real data
/// annotates them once per event (`laneInfo`), where the maneuver starts
/// (the lane a change leaves, the junction a turn takes), and the extractor
/// reads them so. Speed and junction distance stay per frame, as recorded.
fn annotated(frames: &[OutsideFrame], at: &OutsideFrame) -> Vec<OutsideFrame> {
    frames.iter().map(|o| OutsideFrame { lane: at.lane, intersection: at.intersection, ..o.clone() }).collect()
}

/// `sim<seed>_<scenario>`: the drive id of a run's episodes (what
/// `anticipator::episode::drive_id_of` gives back from an episode id).
pub fn drive_id(scenario: &str, seed: u64) -> String {
    format!("sim{seed}_{}", scenario.replace('_', "-"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ego::driver::Cause;

    fn intention(id: u32, maneuver: Maneuver, executed_s: Option<f64>, abandoned: bool) -> Intention {
        Intention { id, maneuver, time_s: 1.0, cause: Cause::Script, executed_s, abandoned, fate: crate::ego::driver::Fate::Executed }
    }

    #[test]
    fn labels_are_detected_maneuvers_an_intention_explains() {
        let d = |m, f: usize| Detected { maneuver: m, start_frame: f, start_s: f as f64 * STEP_S, key_frame: f + 40, end_frame: f + 90 };
        let detected = [d(Maneuver::LChange, 200), d(Maneuver::RTurn, 600), d(Maneuver::RChange, 1000)];
        let intentions = [
            intention(0, Maneuver::LChange, Some(8.1), false),
            // The right turn's intention was given up: no label.
            intention(1, Maneuver::RTurn, Some(24.0), true),
            // A right change executed 3 s off the detected one: another maneuver.
            intention(2, Maneuver::RChange, Some(43.0), false),
        ];
        let g = label_maneuvers(&detected, &intentions);
        assert_eq!(g.len(), 1, "{g:?}");
        assert_eq!((g[0].maneuver, g[0].start_frame, g[0].intention), (Maneuver::LChange, 200, Some(0)));
        let ep = cut_episodes("t_x", 3, &vec![InsideFrame::default(); 1400], &vec![OutsideFrame::default(); 1400], &g);
        assert_eq!(ep[0].frame_count(), 151);
        assert_eq!(ep[0].drive_id(), "sim3_t-x");
        ep[0].validate().unwrap();
        // No straight event whose 6 s, the 2 s before, or the 2 s after
        // overlaps any detected maneuver, labelled or not.
        // A turn crept through a queue: begun 4.5 s before the yaw shows,
        // still its turn; one begun after the junction's exit is not.
        let slow = [d(Maneuver::LTurn, 800)];
        let g = label_maneuvers(&slow, &[intention(0, Maneuver::LTurn, Some(27.5), false)]);
        assert_eq!(g.len(), 1, "{g:?}");
        assert!(label_maneuvers(&slow, &[intention(0, Maneuver::LTurn, Some(33.7), false)]).is_empty());
        let moving = vec![OutsideFrame { speed_kmh: Some(30.0), ..OutsideFrame::default() }; 1400];
        let s = sample_straight(&moving, &detected, &[]);
        assert!(!s.is_empty());
        for e in &s {
            for x in &detected {
                assert!(e.start_frame + 50 < x.start_frame || e.start_frame - 200 > x.end_frame, "{e:?} {x:?}");
            }
        }
    }

    #[test]
    fn no_straight_event_holds_a_stop() {
        let moving = vec![OutsideFrame { speed_kmh: Some(30.0), ..OutsideFrame::default() }; 1400];
        let mut stops = moving.clone();
        for o in &mut stops[600..700] {
            o.speed_kmh = Some(2.0);
        }
        let all = sample_straight(&moving, &[], &[]);
        let some = sample_straight(&stops, &[], &[]);
        assert!(!some.is_empty() && some.len() < all.len(), "{} of {}", some.len(), all.len());
        for e in &some {
            assert!(e.start_frame < 600 || e.start_frame > 699 + EPISODE_FRAMES_BEFORE, "{e:?}");
        }
        // A speed nobody measured is no stop.
        let unknown = vec![OutsideFrame { speed_kmh: None, ..OutsideFrame::default() }; 1400];
        assert_eq!(sample_straight(&unknown, &[], &[]).len(), all.len());
    }
}
