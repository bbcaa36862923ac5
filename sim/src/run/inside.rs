//! The `inside` stage: the driver's head over the whole drive, its cues
//! hung on the intentions the drive carried out, seen by the cabin camera
//! and the face tracker.

use anticipator::{Episode, Maneuver, OutsideFrame, Source};

use anticipator::InsideFrame;

use crate::driver::{InsideStream, InsideTrace};
use crate::ego::driver::Intention;
use crate::head::CueIntention;
use crate::scenario::{Scenario, STEP_S};
use crate::truth::labels::{self, GroundTruth};

/// Where the car drives straight toward or through an intersection: each
/// run of frames flagged at one (the label's flag, 15 m either side),
/// from an event's length (6 s) before it, since a straight event is
/// flagged by its last frame and the real ones' glances are counted over
/// their 6 s. A run where a turn starts is the turn's, whose cues stand
/// for the driver's looking. Sorted and disjoint, in seconds.
pub(super) fn near_intersections_s(outside: &[OutsideFrame], cues: &[CueIntention]) -> Vec<(f64, f64)> {
    let lead_s = labels::EPISODE_FRAMES_BEFORE as f64 * STEP_S;
    let turn_starts: Vec<f64> =
        cues.iter().filter(|c| matches!(c.maneuver, Maneuver::LTurn | Maneuver::RTurn)).map(|c| c.maneuver_start_s).collect();
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut k = 0;
    while k < outside.len() {
        if outside[k].intersection != Some(true) {
            k += 1;
            continue;
        }
        let first = k;
        while k < outside.len() && outside[k].intersection == Some(true) {
            k += 1;
        }
        let (t0, t1) = (first as f64 * STEP_S, k as f64 * STEP_S);
        if turn_starts.iter().any(|&t| t >= t0 - 1.0 && t <= t1 + 1.0) {
            continue;
        }
        let span = ((t0 - lead_s).max(0.0), t1);
        match out.last_mut() {
            Some(last) if span.0 <= last.1 => last.1 = last.1.max(span.1),
            _ => out.push(span),
        }
    }
    out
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Outside frames flagged at an intersection over `flagged` frame ranges.
    fn road(frames: usize, flagged: &[std::ops::Range<usize>]) -> Vec<OutsideFrame> {
        (0..frames).map(|k| OutsideFrame { intersection: Some(flagged.iter().any(|r| r.contains(&k))), ..OutsideFrame::default() }).collect()
    }

    #[test]
    fn straight_crossings_are_near_intersections_from_six_seconds_before() {
        // 60 s at 25 frames a second; crossings at 20-21 s, 23-24 s (merged
        // with the first: their 6 s overlap), 40-41 s (a turn starts in it)
        // and 2-3 s (its lead cut at the drive's start).
        let outside = road(1500, &[500..525, 575..600, 1000..1025, 50..75]);
        let turn = CueIntention { maneuver: Maneuver::RTurn, intention_time_s: 36.0, maneuver_start_s: 40.2 };
        let lane = CueIntention { maneuver: Maneuver::LChange, intention_time_s: 15.0, maneuver_start_s: 20.5 };
        let spans = near_intersections_s(&outside, &[turn, lane]);
        let close = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
        assert_eq!(spans.len(), 2, "{spans:?}");
        assert!(close(spans[0], (0.0, 3.0)), "{spans:?}");
        assert!(close(spans[1], (14.0, 24.0)), "{spans:?}");
        // Unknown or absent flags give none.
        let unknown: Vec<OutsideFrame> = (0..100).map(|_| OutsideFrame::default()).collect();
        assert!(near_intersections_s(&unknown, &[]).is_empty());
    }
}
