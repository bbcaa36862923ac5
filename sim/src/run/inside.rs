//! The `inside` stage: the driver's head over the whole drive, its cues
//! hung on the intentions the drive carried out, seen by the cabin camera
//! and the face tracker.

use anticipator::{Episode, Maneuver, OutsideFrame, Source};

use anticipator::InsideFrame;

use crate::driver::{simulate_inside, InsideStream, InsideTrace};
use crate::ego::driver::Intention;
use crate::driver::DriverProfile;
use crate::head::CueIntention;
use crate::scenario::{Scenario, STEP_S};
use crate::truth::labels::{self, GroundTruth};

/// The inside stream of `frame_count` frames: cues end at each carried-out
/// intention's labelled maneuver start (its executed time if no label
/// matched); abandoned intentions give no cues.
pub(super) fn simulate_driver(
    intentions: &[Intention],
    maneuvers: &[GroundTruth],
    frame_count: usize,
    profile: &DriverProfile,
    seed: u64,
) -> InsideTrace {
    let cues = cue_intentions(intentions, maneuvers);
    simulate_inside(frame_count, &cues, profile, seed)
}

/// The head model's view of the driver's intentions: each one carried out
/// (not abandoned, executed), with the start of the maneuver that carried
/// it out.
pub(super) fn cue_intentions(intentions: &[Intention], maneuvers: &[GroundTruth]) -> Vec<CueIntention> {
    intentions
        .iter()
        .filter(|i| !i.abandoned)
        .filter_map(|i| {
            let labelled = maneuvers.iter().find(|g| g.intention == Some(i.id)).map(|g| g.start_s);
            let start = labelled.or(i.executed_s)?;
            Some(CueIntention { maneuver: i.maneuver, intention_time_s: i.time_s, maneuver_start_s: start.max(i.time_s) })
        })
        .collect()
}

/// The episodes of `events` cut from an inside stream that is not held
/// whole: only the frames of their windows are kept as it goes by.
pub(super) fn cut_streamed(
    sc: &Scenario,
    stream: &mut InsideStream<'_>,
    outside: &[OutsideFrame],
    events: &[GroundTruth],
) -> Vec<Episode> {
    let before = labels::EPISODE_FRAMES_BEFORE;
    // Window start -> the events ending 150 frames later, in frame order.
    let mut windows: Vec<(usize, usize, Maneuver)> =
        events.iter().filter(|g| g.start_frame >= before).map(|g| (g.start_frame - before, g.start_frame, g.maneuver)).collect();
    windows.sort_by_key(|w| w.0);
    debug_assert!(events.windows(2).all(|p| p[0].start_frame <= p[1].start_frame));
    let mut open: std::collections::VecDeque<InsideFrame> = std::collections::VecDeque::with_capacity(before + 1);
    let mut cut = Vec::with_capacity(windows.len());
    let mut next = 0;
    // The whole stream, for its track-loss count.
    for (k, (_, frame)) in stream.by_ref().enumerate() {
        // The last 151 frames: every window ending here lies within them.
        if open.len() == before + 1 {
            open.pop_front();
        }
        open.push_back(frame);
        while next < windows.len() && windows[next].1 == k {
            let (_, end, maneuver) = windows[next];
            if open.len() == before + 1 {
                cut.extend(labels::cut_episode_window(&sc.name, sc.seed, open.iter().cloned().collect(), outside, end, maneuver));
            }
            next += 1;
        }
    }
    // `events` are by start frame, and the stable sort kept their order.
    cut
}

/// The continuous drive as one episode: the inside stream (taken out of
/// `inside`, a copy cost 0.06 s of the run) and the outside stream.
pub(super) fn drive_episode(sc: &Scenario, inside: &mut InsideTrace, outside: Vec<OutsideFrame>) -> Episode {
    Episode {
        id: format!("{}_drive", labels::drive_id(&sc.name, sc.seed)),
        source: Source::Synthetic { scenario: sc.name.clone(), seed: sc.seed },
        maneuver: Maneuver::EndAction,
        frame_rate_hz: 1.0 / STEP_S,
        first_tracked_frame: outside.len() - 1,
        maneuver_start_frame: outside.len() - 1,
        inside: std::mem::take(&mut inside.frames),
        outside,
    }
}
