//! Ground truth from the ego's recorded motion alone (not from what the
//! driver intended), and episodes cut like the real ones.
//!
//! - A lane change starts when the ego begins to move laterally toward the
//!   new lane: from the frame its centre crosses into the new lane, back
//!   while its lateral speed toward it stays above 0.03 m/s.
//! - A turn starts when its yaw rate departs from the approach lane's: from
//!   the peak of the turn in the junction, back while the difference stays
//!   above 0.03 rad/s.
//! - Straight driving (`end_action`) is sampled from stretches with no
//!   maneuver, intention or junction turn within the 6 s before nor the
//!   2 s after.
//!
//! Episodes are 6 s (150 frames) ending at the maneuver start, at 25 fps;
//! their inside frames are copied from the drive's inside stream, so when
//! the head model fills that stream the cut episodes carry it.

use anticipator::{Episode, InsideFrame, Maneuver, OutsideFrame, Source};
use serde::Serialize;

use crate::driver::Intention;
use crate::scenario::STEP_S;

/// Frames before the maneuver start in a cut episode (6 s at 25 fps).
pub const EPISODE_FRAMES_BEFORE: usize = 150;

const LATERAL_SPEED_THRESHOLD: f64 = 0.03;
const YAW_RATE_THRESHOLD: f64 = 0.03;

/// What the labeller needs of each frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Normal edge of the matched lane, or None inside a junction.
    pub edge: Option<usize>,
    /// Index of the matched lane on its edge (0 = rightmost).
    pub lane_index: u32,
    /// Offset from the matched lane's centre (m, left positive).
    pub lateral_m: f64,
    pub yaw_rate: f64,
    /// Yaw rate the approach lane's own curvature gives at this speed.
    pub lane_yaw_rate: f64,
    /// Inside a junction on a connection turning 'l' or 'r'.
    pub turn_dir: Option<char>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundTruth {
    pub maneuver: Maneuver,
    pub start_frame: usize,
    pub start_s: f64,
    pub end_frame: usize,
    /// The intention this maneuver carried out, if one matches.
    pub intention: Option<u32>,
}

/// Lane changes and turns, in time order.
pub fn label_maneuvers(m: &[Motion], intentions: &[Intention]) -> Vec<GroundTruth> {
    let mut out = Vec::new();
    let dt = STEP_S;
    for k in 1..m.len() {
        let (a, b) = (&m[k - 1], &m[k]);
        if a.edge.is_some() && a.edge == b.edge && a.lane_index != b.lane_index {
            let left = b.lane_index > a.lane_index;
            let sign = if left { 1.0 } else { -1.0 };
            let v = |j: usize| (m[j].lateral_m - m[j - 1].lateral_m) / dt * sign;
            let mut j = k - 1;
            while j > 0 && m[j - 1].edge == a.edge && m[j - 1].lane_index == a.lane_index && v(j) > LATERAL_SPEED_THRESHOLD {
                j -= 1;
            }
            let mut end = k;
            while end + 1 < m.len() && m[end + 1].edge == b.edge && m[end + 1].lane_index == b.lane_index && v(end + 1) > LATERAL_SPEED_THRESHOLD {
                end += 1;
            }
            // A real change: the ego kept to the old lane for a second
            // before and keeps to the new one for a second after (a match
            // that flips at a junction's exit is no maneuver).
            let hold = (1.0 / dt) as usize;
            let kept_before = k >= hold && (k - hold..k).all(|i| m[i].edge == a.edge && m[i].lane_index == a.lane_index);
            let kept_after = k + hold <= m.len() && (k..k + hold).all(|i| m[i].edge == b.edge && m[i].lane_index == b.lane_index);
            if !(kept_after && (kept_before || j + hold <= k)) {
                continue;
            }
            let maneuver = if left { Maneuver::LChange } else { Maneuver::RChange };
            out.push(GroundTruth { maneuver, start_frame: j, start_s: j as f64 * dt, end_frame: end, intention: None });
        }
    }
    let mut k = 0;
    while k < m.len() {
        let Some(dir) = m[k].turn_dir else {
            k += 1;
            continue;
        };
        let a = k;
        while k < m.len() && m[k].turn_dir == Some(dir) {
            k += 1;
        }
        let b = k - 1;
        let sign = if dir == 'l' { 1.0 } else { -1.0 };
        let r = |j: usize| (m[j].yaw_rate - m[j].lane_yaw_rate) * sign;
        let peak = (a..=b).max_by(|&x, &y| r(x).total_cmp(&r(y))).unwrap_or(a);
        if r(peak) <= YAW_RATE_THRESHOLD * 3.0 {
            continue;
        }
        let mut j = peak;
        while j > 0 && r(j - 1) > YAW_RATE_THRESHOLD {
            j -= 1;
        }
        let maneuver = if dir == 'l' { Maneuver::LTurn } else { Maneuver::RTurn };
        out.push(GroundTruth { maneuver, start_frame: j, start_s: j as f64 * dt, end_frame: b, intention: None });
    }
    out.sort_by_key(|g| g.start_frame);
    for g in &mut out {
        g.intention = intentions
            .iter()
            .filter(|i| i.maneuver == g.maneuver && !i.abandoned)
            .filter_map(|i| i.executed_s.map(|e| (i.id, (e - g.start_s).abs())))
            .filter(|&(_, d)| d < 1.5)
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(id, _)| id);
    }
    out
}

/// Straight-driving events from stretches free of maneuvers.
pub fn sample_straight(frame_count: usize, maneuvers: &[GroundTruth], intentions: &[Intention]) -> Vec<GroundTruth> {
    let before = EPISODE_FRAMES_BEFORE;
    let after = 50;
    let busy: Vec<(usize, usize)> = maneuvers
        .iter()
        .map(|g| (g.start_frame, g.end_frame))
        .chain(intentions.iter().map(|i| {
            let f = (i.time_s / STEP_S).round() as usize;
            let e = i.executed_s.map_or(f + 100, |e| (e / STEP_S).round() as usize);
            (f, e)
        }))
        .collect();
    let free = |e: usize| {
        let (lo, hi) = (e - before, e + after);
        hi < frame_count && busy.iter().all(|&(s, t)| t < lo || s > hi)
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
    let ins = inside[lo..=f].to_vec();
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

    fn straight(n: usize) -> Vec<Motion> {
        vec![
            Motion { edge: Some(0), lane_index: 0, lateral_m: 0.0, yaw_rate: 0.0, lane_yaw_rate: 0.0, turn_dir: None };
            n
        ]
    }

    #[test]
    fn lane_change_starts_where_the_lateral_motion_starts() {
        let mut m = straight(400);
        // Cosine move of 3.2 m over 4 s starting at frame 200.
        for (k, f) in m.iter_mut().enumerate().skip(200) {
            let tau = ((k - 200) as f64 * STEP_S / 4.0).min(1.0);
            let y = 3.2 * 0.5 * (1.0 - (std::f64::consts::PI * tau).cos());
            if y > 1.6 {
                f.lane_index = 1;
                f.lateral_m = y - 3.2;
            } else {
                f.lateral_m = y;
            }
        }
        let g = label_maneuvers(&m, &[]);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].maneuver, Maneuver::LChange);
        assert!((g[0].start_s - 8.0).abs() <= 0.2, "{g:?}");
        let ep = cut_episodes("t_x", 3, &vec![InsideFrame::default(); 400], &vec![OutsideFrame::default(); 400], &g);
        assert_eq!(ep[0].frame_count(), 151);
        assert_eq!(ep[0].drive_id(), "sim3_t-x");
        ep[0].validate().unwrap();
        let s = sample_straight(400, &g, &[]);
        // No straight event whose 6 s window or 2 s after overlaps the change.
        assert!(s.iter().all(|e| e.start_frame + 50 < g[0].start_frame || e.start_frame - 150 > g[0].end_frame), "{s:?} {g:?}");
    }
}
