//! Feature extraction (PROTOCOL.md section 2): from an episode's frames to
//! one feature vector per 0.8 s window, exactly as the reference computes
//! them, so that real and synthetic episodes share one feature space.

use std::f64::consts::FRAC_PI_2;

use serde::{Deserialize, Serialize};

use crate::episode::{Episode, InsideFrame, OutsideFrame};

/// Frames per window: 0.8 s at 25 fps.
pub const WINDOW_FRAMES: usize = 20;
/// Speed used when no frame of a window knows it, before scaling.
const DEFAULT_SPEED_KMH: f64 = 30.0;
/// The reference divides speeds by this.
const SPEED_SCALE_KMH: f64 = 160.0;

/// Which of the reference's feature types to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureLayout {
    /// Feature type 13: 9 face dimensions then 4 outside (the `all`,
    /// `lane` and `turns` folds, Table I).
    Face13,
    /// Feature type 15: 3 head-pose dimensions, then the 13 of `Face13`
    /// (the `all_new_features` folds, Table III).
    HeadPose16,
    /// The 8 raw-track motion dimensions of [`crate::features_motion`],
    /// then the 16 of `HeadPose16` (our `all_motion` setting; no published
    /// fold has them).
    Motion24,
}

impl FeatureLayout {
    pub fn dims(self) -> usize {
        match self {
            FeatureLayout::Face13 => 13,
            FeatureLayout::HeadPose16 => 16,
            FeatureLayout::Motion24 => 24,
        }
    }

    /// Frames after a window's end frame its features read: 0 for every
    /// layout here (each reads its own 21 frames), checked by the online
    /// interface ([`crate::causality`]) so a layout that needed the future
    /// would be refused there.
    pub fn lookahead_frames(self) -> usize {
        match self {
            FeatureLayout::Face13 | FeatureLayout::HeadPose16 | FeatureLayout::Motion24 => 0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FeatureLayout::Face13 => "face13",
            FeatureLayout::HeadPose16 => "head_pose16",
            FeatureLayout::Motion24 => "motion24",
        }
    }
}

/// The outside features are always the last four dimensions.
pub const OUTSIDE_DIMS: usize = 4;

/// A window `[end_frame - 20, end_frame]` (0-based, inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub end_frame: usize,
}

impl Window {
    pub fn start_frame(self) -> usize {
        self.end_frame - WINDOW_FRAMES
    }
}

/// The reference's window placement: k = e, e-20, e-40, ... while
/// k - 20 > s, returned in time order. `first_tracked` is s and
/// `last_frame` is e (both 0-based; the rule is shift-invariant).
pub fn window_placement(first_tracked: usize, last_frame: usize) -> Vec<Window> {
    let mut windows = Vec::new();
    let mut k = last_frame;
    while k >= WINDOW_FRAMES && k - WINDOW_FRAMES > first_tracked {
        windows.push(Window { end_frame: k });
        k -= WINDOW_FRAMES;
    }
    windows.reverse();
    windows
}

/// The windows of an episode, ending at its maneuver start.
pub fn episode_windows(ep: &Episode) -> Vec<Window> {
    window_placement(ep.first_tracked_frame, ep.maneuver_start_frame)
}

/// Feature vectors of every window of an episode, in time order
/// (`windows x layout.dims()`). Empty when the episode is too short.
pub fn extract(ep: &Episode, layout: FeatureLayout) -> Vec<Vec<f64>> {
    episode_windows(ep)
        .into_iter()
        .filter_map(|w| window_features(&ep.inside, &ep.outside, w, layout))
        .collect()
}

/// [`extract`] in the models' precision.
pub fn extract_f32(ep: &Episode, layout: FeatureLayout) -> Vec<Vec<f32>> {
    extract(ep, layout).into_iter().map(|w| w.into_iter().map(|v| v as f32).collect()).collect()
}

/// One window's feature vector, or `None` when the frames given do not
/// cover the window (the window placement guarantees they do for an
/// episode; an online caller may hold fewer frames).
pub fn window_features(
    inside: &[InsideFrame],
    outside: &[OutsideFrame],
    w: Window,
    layout: FeatureLayout,
) -> Option<Vec<f64>> {
    if w.end_frame < WINDOW_FRAMES || w.end_frame >= inside.len().min(outside.len()) {
        return None;
    }
    let inside = &inside[w.start_frame()..=w.end_frame];
    // The reference averages the outside sensors over the 20 frames that
    // start a frame pair (k-20 .. k-1), like the head pose; checked against
    // the published folds, where frames k-20 .. k match 137 events of 350.
    let outside = &outside[w.start_frame()..w.end_frame];
    let mut out = Vec::with_capacity(layout.dims());
    if layout == FeatureLayout::Motion24 {
        out.extend(crate::features_motion::motion_features(inside));
    }
    if matches!(layout, FeatureLayout::HeadPose16 | FeatureLayout::Motion24) {
        out.extend(head_pose(inside));
    }
    out.extend(face_motion(inside));
    out.extend(lane_features(outside));
    out.push(speed_feature(outside));
    Some(out)
}

/// Sum of the head-pose angles over the window's first 20 frames divided
/// by 21: the reference divides by the frame count plus one.
fn head_pose(inside: &[InsideFrame]) -> [f64; 3] {
    let mut sum = [0.0; 3];
    for f in &inside[..WINDOW_FRAMES] {
        if let Some(e) = f.head_euler_rad {
            for (s, x) in sum.iter_mut().zip(e) {
                *s += x;
            }
        }
    }
    sum.map(|s| s / (WINDOW_FRAMES + 1) as f64)
}

/// Motion of the matched points from frame i to i+1: this frame's points
/// as matched forward, and the next frame's as matched back. A lost match
/// gives one zero vector, as in the reference.
fn motion_vectors(this: &InsideFrame, next: &InsideFrame) -> Vec<[f64; 2]> {
    let (from, to) = (&this.match_next_px, &next.match_prev_px);
    if to.is_empty() || from.len() != to.len() {
        return vec![[0.0, 0.0]];
    }
    from.iter().zip(to).map(|(a, b)| [b[0] - a[0], b[1] - a[1]]).collect()
}

/// The 9 face dimensions: histogram of per-frame mean horizontal motion,
/// histogram of motion angles, and the mean horizontal motion.
fn face_motion(inside: &[InsideFrame]) -> Vec<f64> {
    let mut mean_dx = Vec::with_capacity(WINDOW_FRAMES);
    let mut angle_hist = [0.0; 4];
    for pair in inside.windows(2) {
        let v = motion_vectors(&pair[0], &pair[1]);
        mean_dx.push(v.iter().map(|p| p[0]).sum::<f64>() / v.len() as f64);
        for p in &v {
            angle_hist[bin4(p[1].atan2(p[0]), [-FRAC_PI_2, 0.0, FRAC_PI_2])] += 1.0;
        }
    }
    let mut motion_hist = [0.0; 4];
    for m in &mean_dx {
        motion_hist[bin4(*m, [-2.0, 0.0, 2.0])] += 1.0;
    }
    let motion_norm = l2(&motion_hist);
    let angle_norm = l2(&angle_hist).max(1.0);
    let mut out = Vec::with_capacity(9);
    out.extend(motion_hist.iter().map(|c| c / motion_norm));
    out.extend(angle_hist.iter().map(|c| c / angle_norm));
    out.push(mean_dx.iter().sum::<f64>() / mean_dx.len() as f64);
    out
}

/// MATLAB `hist` with four centres: three inner edges, outer bins open, a
/// value on an edge goes to the upper bin.
fn bin4(x: f64, edges: [f64; 3]) -> usize {
    edges.iter().filter(|&&e| x >= e).count()
}

fn l2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Left change possible, right change possible, intersection; unknown lane
/// information gives `[1, 1, 0]`. Read at the last frame given: the most
/// recent road state (constant over a real event anyway).
fn lane_features(outside: &[OutsideFrame]) -> [f64; 3] {
    let Some(last) = outside.last() else { return [1.0, 1.0, 0.0] };
    let (left, right) = match last.lane {
        Some(l) => (l.total_lanes > l.lane_no, l.lane_no > 1),
        None => (true, true),
    };
    let inter = last.intersection.unwrap_or(false);
    [left, right, inter].map(|b| if b { 1.0 } else { 0.0 })
}

/// Mean known speed over the window, scaled by 1/160; 30/160 when none.
fn speed_feature(outside: &[OutsideFrame]) -> f64 {
    let known: Vec<f64> = outside.iter().filter_map(|o| o.speed_kmh).collect();
    let mean = if known.is_empty() { DEFAULT_SPEED_KMH } else { known.iter().sum::<f64>() / known.len() as f64 };
    mean / SPEED_SCALE_KMH
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_150_frame_event_gives_7_windows_in_time_order() {
        // frame_start = 1, frame_end = 150 in 1-based terms.
        let w = window_placement(0, 149);
        assert_eq!(w.len(), 7);
        assert_eq!(w.first().unwrap().end_frame, 29);
        assert_eq!(w.last().unwrap().end_frame, 149);
    }

    #[test]
    fn events_shorter_than_a_window_have_none() {
        assert!(window_placement(0, 19).is_empty());
        assert!(window_placement(0, 20).is_empty()); // k - 20 > s fails at equality
        assert_eq!(window_placement(0, 21).len(), 1);
        assert!(window_placement(5, 5).is_empty());
    }

    #[test]
    fn edges_go_to_the_upper_bin() {
        let e = [-2.0, 0.0, 2.0];
        assert_eq!(bin4(-2.5, e), 0);
        assert_eq!(bin4(-2.0, e), 1);
        assert_eq!(bin4(0.0, e), 2);
        assert_eq!(bin4(2.0, e), 3);
        // atan2(0, 0) = 0: a zero vector is in the third angle bin.
        assert_eq!(bin4(0f64.atan2(0.0), [-FRAC_PI_2, 0.0, FRAC_PI_2]), 2);
    }

    use crate::episode::{LanePosition, Maneuver, Source};

    /// An episode of `n` frames where every point moves by (dx, dy) pixels
    /// per frame, at a known speed, on lane 2 of 3.
    fn moving(n: usize, dx: f64, dy: f64) -> Episode {
        let inside = (0..n)
            .map(|i| {
                let p = |k: usize| [k as f64 + dx * i as f64, 2.0 * k as f64 + dy * i as f64];
                InsideFrame {
                    face_box_px: Some([0.0, 0.0, 100.0, 100.0]),
                    landmarks_px: (0..68).map(p).collect(),
                    match_prev_px: if i == 0 { vec![] } else { (0..68).map(p).collect() },
                    match_next_px: (0..68).map(p).collect(),
                    head_euler_rad: Some([0.1, -0.2, 0.3]),
                    likelihood: Some(-0.1),
                }
            })
            .collect();
        let outside = (0..n)
            .map(|_| OutsideFrame {
                speed_kmh: Some(80.0),
                lane: Some(LanePosition { lane_no: 2, total_lanes: 3 }),
                intersection: Some(false),
                junction_distance_m: None,
            })
            .collect();
        Episode {
            id: "test_0_0_1".into(),
            source: Source::Synthetic { scenario: "unit".into(), seed: 0 },
            maneuver: Maneuver::LChange,
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: n - 1,
            inside,
            outside,
        }
    }

    #[test]
    fn steady_rightward_motion() {
        let ep = moving(150, 3.0, 0.0);
        let f = extract(&ep, FeatureLayout::HeadPose16);
        assert_eq!(f.len(), 7);
        let w = &f[6];
        assert_eq!(w.len(), 16);
        // Head pose: 20 frames of (0.1, -0.2, 0.3) summed, over 21.
        assert!((w[0] - 2.0 / 21.0).abs() < 1e-12);
        assert!((w[1] + 4.0 / 21.0).abs() < 1e-12);
        // All 20 per-frame means are 3: the fourth bin, L2-normalised.
        assert_eq!(&w[3..7], &[0.0, 0.0, 0.0, 1.0]);
        // 1360 angles of 0: third bin, divided by the norm 1360.
        assert_eq!(&w[7..11], &[0.0, 0.0, 1.0, 0.0]);
        assert_eq!(w[11], 3.0);
        // Lane 2 of 3: both changes possible, no intersection; 80 km/h.
        assert_eq!(&w[12..15], &[1.0, 1.0, 0.0]);
        assert_eq!(w[15], 0.5);
    }

    #[test]
    fn frames_with_no_matched_points_count_one_zero_vector() {
        let mut ep = moving(150, -3.0, 0.0);
        for f in &mut ep.inside[130..=149] {
            f.match_prev_px.clear();
        }
        let w = &extract(&ep, FeatureLayout::Face13)[6];
        // The last window is frames 129..149; every pair in it lost its
        // matches: 20 zero means (third bin) and 20 single zero vectors
        // (third angle bin, normalised by sqrt(20^2)).
        assert_eq!(&w[0..4], &[0.0, 0.0, 1.0, 0.0]);
        assert_eq!(&w[4..8], &[0.0, 0.0, 1.0, 0.0]);
        assert_eq!(w[8], 0.0);
    }

    #[test]
    fn unknown_speed_and_lane_use_the_reference_defaults() {
        let mut ep = moving(150, 1.0, 1.0);
        for o in &mut ep.outside {
            o.speed_kmh = None;
            o.lane = None;
            o.intersection = None;
        }
        let w = &extract(&ep, FeatureLayout::Face13)[0];
        assert_eq!(&w[9..12], &[1.0, 1.0, 0.0]);
        assert_eq!(w[12], 30.0 / 160.0);
    }

    #[test]
    fn unknown_speed_frames_are_ignored_in_the_mean() {
        let mut ep = moving(150, 1.0, 1.0);
        // Window 7 averages frames 129..148; make half of them unknown and
        // the rest 40 km/h.
        for (i, o) in ep.outside.iter_mut().enumerate() {
            o.speed_kmh = if i % 2 == 0 { None } else { Some(40.0) };
        }
        let w = &extract(&ep, FeatureLayout::Face13)[6];
        assert_eq!(w[12], 40.0 / 160.0);
    }

    #[test]
    fn lane_edges_and_intersection() {
        let mut ep = moving(150, 0.0, 0.0);
        for o in &mut ep.outside {
            o.lane = Some(LanePosition { lane_no: 1, total_lanes: 1 });
            o.intersection = Some(true);
        }
        let w = &extract(&ep, FeatureLayout::Face13)[0];
        assert_eq!(&w[9..12], &[0.0, 0.0, 1.0]);
    }

    #[test]
    fn short_events_give_no_windows_and_late_tracks_fewer() {
        assert!(extract(&moving(20, 1.0, 0.0), FeatureLayout::Face13).is_empty());
        let mut ep = moving(150, 1.0, 0.0);
        ep.first_tracked_frame = 60;
        // k = 149, 129, 109, 89 (k - 20 > 60); 69 - 20 = 49 is not.
        assert_eq!(extract(&ep, FeatureLayout::Face13).len(), 4);
    }

    #[test]
    fn window_beyond_the_frames_is_none() {
        let ep = moving(30, 1.0, 0.0);
        assert!(window_features(&ep.inside, &ep.outside, Window { end_frame: 30 }, FeatureLayout::Face13).is_none());
        assert!(window_features(&ep.inside, &ep.outside, Window { end_frame: 10 }, FeatureLayout::Face13).is_none());
        assert!(window_features(&ep.inside, &ep.outside, Window { end_frame: 29 }, FeatureLayout::Face13).is_some());
    }
}
