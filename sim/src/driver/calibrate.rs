//! Fits a driver profile to real `params` episodes: face size and place in
//! pixels, the camera's direction (from the head pose at rest), landmark
//! jitter, the glances before each maneuver class (size, lead time,
//! duration, how often none), distraction glances while driving straight,
//! track losses and the likelihood. Two fits run the fitted profile's own
//! head, camera and tracker ([`simulate_inside`]) and measure it as the
//! real events are measured: the distraction rate and glance size, and the
//! face's pivot (the pixels a glance sweeps per radian, window by window).
//!
//! Pure computation over [`Episode`]s; reading the files is the caller's.
//!
//! Conventions of the real data (checked on the 594 events): `Euler[1]` is
//! the yaw (largest excursions before lane changes) and falls when the
//! driver looks left; the box is the landmarks' bounding box; tracked frames
//! carry 68 landmarks equal to `match_prev` and `match_next`; lost frames keep
//! a box and a likelihood only.

use anticipator::features::WINDOW_FRAMES;
use anticipator::{Episode, InsideFrame, Maneuver};
use serde::Serialize;

use crate::cabin::{CabinCamera, Face3d};
use crate::driver::simulate_inside;
use crate::driver::DriverProfile;
use crate::cabin::tracker::SHIFT_RETURN_S;
use crate::head::sample::DurationDist;
use crate::head::{CueIntention, HeadPose};

/// A deviation of the driver-frame yaw from the episode's median beyond
/// this counts as a glance (about 8.6 degrees: well above tracker noise,
/// below a mirror check).
pub const GLANCE_THRESHOLD_RAD: f64 = 0.15;
/// Events with a glance to a side a turn's own scale to it needs.
const MIN_SIDE_PEAKS: usize = 10;
/// Shorter excursions are tracker flicker, not glances.
const MIN_GLANCE_FRAMES: usize = 5;
/// Frames whose mean horizontal landmark motion stays below this on both
/// sides count as a still head (for jitter).
pub(super) const STILL_MOTION_PX: f64 = 0.3;
pub(super) const FPS: f64 = 25.0;
/// The last 0.4 s before a maneuver: where the driver looks as it starts.
const END_LOOK_FRAMES: usize = 10;
/// Frames whose estimated yaw changes by less than this to the next one
/// count as a steady head for the tracker's frame-to-frame shift: about
/// 2.5 sd of the estimate's own step noise, well below a glance's rate,
/// and chosen on the pose, not on the motion, so the motion's spread is
/// not truncated by the selection.
pub(super) const STEADY_YAW_STEP_RAD: f64 = 0.01;
/// Fewer events tracked whole than this: the omission share is read over
/// every event of the class.
const MIN_TRACKED_EVENTS: usize = 10;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    #[error("no episodes of class {0} with a tracked face")]
    NoEpisodes(&'static str),
    #[error("too little data to fit {what}: {got} samples, need {need}")]
    TooLittle { what: &'static str, got: usize, need: usize },
}

/// The glances found before one maneuver class.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct ClassFit {
    pub events: usize,
    pub with_glance: usize,
    /// The same over the events whose face is tracked from
    /// [`WHOLE_TRACK_FRAMES`] before the maneuver (see [`tracked_whole`]).
    pub tracked_events: usize,
    pub tracked_with_glance: usize,
    pub lead_time_s: Summary,
    pub fixation_s: Summary,
    /// The glances toward the side as the cue fit reads them (runs split
    /// by a dip shorter than [`MERGE_GAP_FRAMES`] as one), and the same on
    /// the fitted profile's simulated cue drive ([`super::cue_glance_fit`]).
    pub cue_glances: CueGlancesSeen,
    pub simulated_cue_glances: CueGlancesSeen,
    /// Peak yaw toward the expected side (driver frame, left positive).
    pub peak_yaw_rad: Summary,
    pub peak_left_rad: Summary,
    pub peak_right_rad: Summary,
    /// Events still looking left (right) of the median over the last
    /// [`END_LOOK_FRAMES`] before the maneuver starts.
    pub ends_left: usize,
    pub ends_right: usize,
    /// Mean yaw less the rest yaw (driver frame, left positive) of each of
    /// the 7 windows of the class's full-length events, in time order.
    pub yaw_course_rad: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    pub p05: f64,
    pub median: f64,
    pub p90: f64,
    pub p95: f64,
}

impl Summary {
    pub fn of(xs: &[f64]) -> Summary {
        let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Summary::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n.max(2).saturating_sub(1) as f64).sqrt();
        let q = |p: f64| v[((p * (n - 1) as f64).round() as usize).min(n - 1)];
        Summary { n, mean, sd, p05: q(0.05), median: q(0.5), p90: q(0.9), p95: q(0.95) }
    }
}

/// The numbers behind a fitted profile.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct CalibrationReport {
    pub episodes: usize,
    pub tracked_frames: usize,
    pub face_width_px: Summary,
    pub face_height_px: Summary,
    pub face_centre_x_px: Summary,
    pub face_centre_y_px: Summary,
    pub rest_euler_rad: [f64; 3],
    pub euler_step_sd_rad: [f64; 3],
    pub landmark_jitter_px: f64,
    pub shape_jitter_px: f64,
    /// Robust spread of the per-frame mean horizontal motion over frames
    /// where the estimated yaw holds still (px), facing as at rest, and its
    /// growth per radian of yaw away from the rest pose (px/rad).
    pub steady_dx_sd_px: f64,
    pub steady_dx_sd_per_rad_px: f64,
    /// Correlation of the motion of consecutive frame pairs, both with the
    /// head steady: -0.5 for a white position jitter, 0 for white motion.
    pub steady_dx_lag1_corr: f64,
    /// Spread of the steady 20-frame windows' mean horizontal motion on
    /// straight events (px a frame, [`window_motion_sd`]): the extractor's
    /// `mean_motion_px` with the head still.
    pub window_motion_sd_px: f64,
    /// The tracker's drifting share of the frame motion's variance at which
    /// the fitted profile's simulated straight drive has that spread.
    pub shift_drift_share: f64,
    /// Spread over straight-driving events of each event's median pose.
    pub euler_event_sd_rad: [f64; 3],
    /// Each straight event's median pose less the events' median
    /// ([`rest_pose_pool`]).
    pub rest_pose_pool_rad: Vec<[f64; 3]>,
    /// Mean over straight-driving events of the spread of the 0.8 s
    /// window means of the pose within the event.
    pub euler_window_sd_rad: [f64; 3],
    /// Window-mean horizontal motion (px a frame) per radian of window-mean
    /// yaw change a window ([`motion_per_yaw`]).
    pub window_dx_per_yaw_px: f64,
    /// The face's pivot behind the eyes (m) at which the fitted profile's
    /// simulated drive has the real window slope.
    pub pivot_behind_m: f64,
    pub yaw_rate_p99_rad_s: f64,
    /// Per glance its fastest frame's |mean horizontal motion| (px a
    /// frame): the real events', which the head's rate limit is fitted to
    /// ([`super::head_speed_fit`]), and the fitted profile's simulated ones.
    pub glance_speed_px: Summary,
    pub simulated_glance_speed_px: Summary,
    /// Glances' rise: from leaving the median by a third of the glance
    /// threshold to 90 % of the peak (s), and their peak size (rad).
    pub glance_rise_s: Summary,
    pub glance_peak_abs_rad: Summary,
    pub lchange: ClassFit,
    pub rchange: ClassFit,
    pub lturn: ClassFit,
    pub rturn: ClassFit,
    /// Straight-event glances per minute of road time, over the events not
    /// at an intersection (the fit's simulated drive has none).
    pub distraction_per_min: f64,
    /// The rate over the straight events at an intersection (flagged at
    /// their last frame) divided by [`Self::distraction_per_min`]; 1 with
    /// under a minute of such road time.
    pub distraction_intersection_factor: f64,
    pub distraction_duration_s: Summary,
    pub distraction_left_share: f64,
    /// Share of the straight events tracked whole with a feature window
    /// whose mean yaw is over [`GLANCE_THRESHOLD_RAD`] from the median of
    /// their windows' (see [`window_glance`]).
    pub distraction_window_share: f64,
    /// Size of the straight events' glances, |peak deviation| (rad).
    pub distraction_peak_abs_rad: Summary,
    /// The same four figures on the fitted profile's simulated straight
    /// drive ([`fit_distraction`]).
    pub simulated_distraction: DistractionSeen,
    pub loss_per_min: f64,
    pub loss_turned_per_min: f64,
    pub loss_duration_s: Summary,
    pub likelihood: Summary,
    pub lost_likelihood: Summary,
    pub likelihood_per_yaw: f64,
    /// The share of turned windows whose pitch or roll is far from the
    /// event's at rest ([`super::pose_error_fit::turned_wrong_share`]).
    pub pose_turned_wrong_share: f64,
    /// Median within-event spread of the window means of pitch and roll
    /// (rad) over the straight events, which the drift is fitted to
    /// ([`super::pose_error_fit::fit_still_drift`]).
    pub pose_still_window_sd_rad: [f64; 2],
    /// The same of yaw (its drift is fitted to it the same way).
    pub yaw_still_window_sd_rad: f64,
    /// How the speed reading holds ([`crate::ego::speed_sensor::read_holds`]):
    /// not a driver's, read here so the round trip of `b4c realism` shows
    /// the receiver beside the driver.
    pub speed_holds: crate::ego::speed_sensor::SpeedHolds,
}

/// A glance: a run of frames with |yaw deviation| above the threshold.
#[derive(Debug, Clone, Copy)]
pub(super) struct Glance {
    pub start: usize,
    pub end: usize,
    pub peak_rad: f64,
}

/// Driver-frame yaw deviations (left positive) of an episode's tracked
/// frames from its median, `None` where lost.
/// Frames of face track before the maneuver start that show a driver's
/// cue whenever it came: the real lead times reach 6 s, and an event with
/// all 7 feature windows is tracked from 140 frames before its start.
pub(super) const WHOLE_TRACK_FRAMES: usize = 140;

/// Whether `ep`'s face is tracked from [`WHOLE_TRACK_FRAMES`] before its
/// maneuver. Only such events tell a driver who did not look from a
/// tracker that had not found the face yet: of the real right changes with
/// a shorter track about half show a glance toward the right, of those
/// tracked whole 86 %. Counted over all events, the omission share took
/// the tracker's late starts in, which the population makes again.
pub(super) fn tracked_whole(ep: &Episode) -> bool {
    ep.first_tracked_frame + WHOLE_TRACK_FRAMES <= ep.maneuver_start_frame
}

pub(super) fn yaw_deviation(ep: &Episode) -> Vec<Option<f64>> {
    frame_yaw_deviation(&ep.inside[ep.first_tracked_frame..=ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1))])
}

/// [`yaw_deviation`] of a run of frames.
pub(super) fn frame_yaw_deviation(frames: &[InsideFrame]) -> Vec<Option<f64>> {
    let mut yaws: Vec<f64> = frames.iter().filter_map(|f| f.head_euler_rad.map(|e| e[1])).collect();
    if yaws.is_empty() {
        return vec![None; frames.len()];
    }
    yaws.sort_by(f64::total_cmp);
    let median = yaws[yaws.len() / 2];
    frames.iter().map(|f| f.head_euler_rad.map(|e| -(e[1] - median))).collect()
}

pub(super) fn glances(dev: &[Option<f64>]) -> Vec<Glance> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < dev.len() {
        let Some(d) = dev[k] else {
            k += 1;
            continue;
        };
        if d.abs() <= GLANCE_THRESHOLD_RAD {
            k += 1;
            continue;
        }
        let sign = d.signum();
        let start = k;
        let mut peak = d;
        // A lost frame inside a glance does not end it (the tracker often
        // drops the face at the far point of a turn).
        while k < dev.len() && dev[k].is_none_or(|x| x * sign > GLANCE_THRESHOLD_RAD) {
            if let Some(x) = dev[k] {
                if x.abs() > peak.abs() {
                    peak = x;
                }
            }
            k += 1;
        }
        if k - start >= MIN_GLANCE_FRAMES {
            // Onset: back from the start to where the head left the median
            // by a third of the threshold.
            let mut onset = start;
            while onset > 0 && dev[onset - 1].is_some_and(|x| x * sign > GLANCE_THRESHOLD_RAD / 3.0) {
                onset -= 1;
            }
            out.push(Glance { start: onset, end: k, peak_rad: peak });
        }
    }
    out
}

/// The glances to the side a class looks to (`left_expected`; every
/// glance for the turns, which look both ways).
pub(super) fn toward(g: &[Glance], left_expected: Option<bool>) -> Vec<&Glance> {
    g.iter().filter(|g| left_expected.is_none_or(|left| (g.peak_rad > 0.0) == left)).collect()
}

/// Two glances to one side with fewer frames than this between them read
/// as one to the cue fit: the real tracker's yaw dips under the threshold
/// for a frame or two inside a glance (half the real road looks between
/// two glances before a right change were 0.08 s or less), which no head
/// turns back in.
pub const MERGE_GAP_FRAMES: usize = 5;

/// `g` (glances to one side, in time order) with the glances split by a
/// dip shorter than [`MERGE_GAP_FRAMES`] joined.
pub(super) fn merge_dips(g: &[Glance]) -> Vec<Glance> {
    let mut out: Vec<Glance> = Vec::new();
    for &x in g {
        match out.last_mut() {
            Some(last) if x.start.saturating_sub(last.end) < MERGE_GAP_FRAMES && (x.peak_rad > 0.0) == (last.peak_rad > 0.0) => {
                last.end = x.end;
                if x.peak_rad.abs() > last.peak_rad.abs() {
                    last.peak_rad = x.peak_rad;
                }
            }
            _ => out.push(x),
        }
    }
    out
}

/// A class's cue glances as the cue fit reads them, dips merged
/// ([`merge_dips`]): durations, road time between consecutive ones, and
/// glances per event with one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct CueGlancesSeen {
    /// Events read, and of them those with a glance toward the side (on
    /// the real events [`ClassFit`] holds the counts; these are only the
    /// events with one).
    pub events: usize,
    pub with_glance: usize,
    pub fixation_s: Summary,
    pub gap_s: Summary,
    pub glances_per_event: f64,
    /// Per event with one, its largest glance to the left (right), rad
    /// (driver frame, left positive).
    pub peak_left_rad: Summary,
    pub peak_right_rad: Summary,
}

impl CueGlancesSeen {
    /// From each event's glances toward the class's side.
    pub(super) fn of(events: &[Vec<Glance>], fps: f64) -> CueGlancesSeen {
        let (mut durations, mut gaps, mut with) = (Vec::new(), Vec::new(), 0usize);
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for g in events {
            let m = merge_dips(g);
            if m.is_empty() {
                continue;
            }
            with += 1;
            left.extend(m.iter().map(|g| g.peak_rad).filter(|&p| p > 0.0).reduce(f64::max));
            right.extend(m.iter().map(|g| g.peak_rad).filter(|&p| p < 0.0).reduce(f64::min));
            durations.extend(m.iter().map(|g| (g.end - g.start) as f64 / fps));
            gaps.extend(m.windows(2).map(|w| w[1].start.saturating_sub(w[0].end) as f64 / fps));
        }
        CueGlancesSeen {
            events: events.len(),
            with_glance: with,
            fixation_s: Summary::of(&durations),
            gap_s: Summary::of(&gaps),
            glances_per_event: if with > 0 { durations.len() as f64 / with as f64 } else { 0.0 },
            peak_left_rad: Summary::of(&left),
            peak_right_rad: Summary::of(&right),
        }
    }
}

/// The side a class's cues look to, as [`fit_class`] reads them.
pub(super) fn expected_side(m: Maneuver) -> Option<bool> {
    match m {
        Maneuver::LChange => Some(true),
        Maneuver::RChange => Some(false),
        _ => None,
    }
}

fn fit_class(eps: &[&Episode], left_expected: Option<bool>) -> ClassFit {
    let mut lead = Vec::new();
    let mut fix = Vec::new();
    let mut cue_events: Vec<Vec<Glance>> = Vec::new();
    let mut peak = Vec::new();
    let mut peak_l = Vec::new();
    let mut peak_r = Vec::new();
    let mut with = 0;
    let (mut tracked, mut tracked_with) = (0, 0);
    let (mut ends_left, mut ends_right) = (0, 0);
    for ep in eps {
        let whole = tracked_whole(ep);
        tracked += usize::from(whole);
        let dev = yaw_deviation(ep);
        let g = glances(&dev);
        let n = dev.len();
        let end: Vec<f64> = dev[n.saturating_sub(END_LOOK_FRAMES)..].iter().flatten().copied().collect();
        if !end.is_empty() {
            let m = end.iter().sum::<f64>() / end.len() as f64;
            if m > GLANCE_THRESHOLD_RAD {
                ends_left += 1;
            } else if m < -GLANCE_THRESHOLD_RAD {
                ends_right += 1;
            }
        }
        if let Some(p) = g.iter().filter(|g| g.peak_rad > 0.0).map(|g| g.peak_rad).reduce(f64::max) {
            peak_l.push(p);
        }
        if let Some(p) = g.iter().filter(|g| g.peak_rad < 0.0).map(|g| g.peak_rad).reduce(f64::min) {
            peak_r.push(p);
        }
        let toward = toward(&g, left_expected);
        let Some(first) = toward.first() else { continue };
        with += 1;
        tracked_with += usize::from(whole);
        lead.push((n - first.start) as f64 / FPS);
        let biggest = toward.iter().max_by(|a, b| a.peak_rad.abs().total_cmp(&b.peak_rad.abs())).copied();
        if let Some(b) = biggest {
            peak.push(b.peak_rad);
        }
        fix.extend(toward.iter().map(|g| (g.end - g.start) as f64 / FPS));
        cue_events.push(toward.into_iter().copied().collect());
    }
    ClassFit {
        events: eps.len(),
        with_glance: with,
        tracked_events: tracked,
        tracked_with_glance: tracked_with,
        lead_time_s: Summary::of(&lead),
        fixation_s: Summary::of(&fix),
        cue_glances: CueGlancesSeen::of(&cue_events, FPS),
        simulated_cue_glances: CueGlancesSeen::default(),
        peak_yaw_rad: Summary::of(&peak),
        peak_left_rad: Summary::of(&peak_l),
        peak_right_rad: Summary::of(&peak_r),
        ends_left,
        ends_right,
        yaw_course_rad: Vec::new(),
    }
}

/// Head turning as the extractor sees it, over consecutive window-long
/// blocks of frames: for each block with one on either side, the change of
/// the mean yaw from the block before to the block after, halved (rad per
/// window), and the block's mean horizontal motion (px a frame). Blocks
/// with fewer than half their frames tracked are skipped.
fn window_turns(frames: &[InsideFrame]) -> Vec<(f64, f64)> {
    let mean = |xs: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        (n * 2 >= WINDOW_FRAMES).then(|| sum / n as f64)
    };
    let blocks: Vec<(Option<f64>, Option<f64>)> = (0..frames.len() / WINDOW_FRAMES)
        .map(|b| {
            let range = b * WINDOW_FRAMES..(b + 1) * WINDOW_FRAMES;
            let yaw = mean(&mut frames[range.clone()].iter().filter_map(|f| f.head_euler_rad.map(|e| e[1])));
            let dx = mean(&mut range.filter_map(|i| mean_dx(frames, i)));
            (yaw, dx)
        })
        .collect();
    blocks
        .windows(3)
        .filter_map(|w| Some(((w[2].0? - w[0].0?) / 2.0, w[1].1?)))
        .collect()
}

/// Least-squares slope of the motion on the yaw change over
/// [`window_turns`] (px a frame per radian a window); 0 with too few.
/// Window means average the pose estimate's frame noise away, so the
/// slope is not shrunk by it. Fitted frame by frame instead (reduced major
/// axis over frames turning by more than 0.01 rad a frame), the real slope
/// came out far below the window-level one, and the model's face moved a
/// third as far per window of glance as the real one.
fn motion_per_yaw(turns: &[(f64, f64)]) -> f64 {
    let sxy: f64 = turns.iter().map(|(a, b)| a * b).sum();
    let sxx: f64 = turns.iter().map(|(a, _)| a * a).sum();
    if sxx > 0.0 && turns.len() >= 10 { sxy / sxx } else { 0.0 }
}

/// Per-frame mean horizontal motion of the matched points from frame i to
/// i+1 (the extractor's m_i), where both frames have matches.
pub(super) fn mean_dx(frames: &[InsideFrame], i: usize) -> Option<f64> {
    let (a, b) = (&frames.get(i)?.match_next_px, &frames.get(i + 1)?.match_prev_px);
    if a.is_empty() || a.len() != b.len() {
        return None;
    }
    Some(a.iter().zip(b).map(|(p, q)| q[0] - p[0]).sum::<f64>() / a.len() as f64)
}

/// The steady frames' motion spread against the yaw away from rest, in
/// bins of |yaw - rest| (real windows turned away 0.2 rad or more have
/// twice the large motions of frontal ones), then a count-weighted
/// least-squares line through the bins; intercept and slope (not below 0).
/// A bin's spread is the normal sd with the bin's share of motions beyond
/// the extractor's outer histogram edge (2 px): the real motions have
/// heavier tails than a normal, so the robust (MAD) sd, matching the
/// centre, made large frontal motions half as frequent as in the data
/// (9 % of steady frames beyond 2 px against 16 %), and the extractor
/// sees only the edges and the mean.
fn jitter_by_yaw(frames: &[(f64, f64)], rest_yaw_rad: f64) -> (f64, f64) {
    const EDGES: [f64; 5] = [0.0, 0.1, 0.2, 0.4, 0.8];
    let mut pts = Vec::new();
    for b in EDGES.windows(2) {
        let mut dx: Vec<f64> = frames.iter().filter(|(y, _)| (b[0]..b[1]).contains(&(y - rest_yaw_rad).abs())).map(|p| p.1).collect();
        if dx.len() >= 50 {
            let mut d: Vec<f64> = frames.iter().map(|(y, _)| (y - rest_yaw_rad).abs()).filter(|d| (b[0]..b[1]).contains(d)).collect();
            d.sort_by(f64::total_cmp);
            let beyond = dx.iter().filter(|x| x.abs() >= OUTER_MOTION_PX).count() as f64 / dx.len() as f64;
            let sd = if beyond > 0.0 && beyond < 1.0 { OUTER_MOTION_PX / normal_quantile(1.0 - beyond / 2.0) } else { robust_sd(&mut dx) };
            pts.push((d[d.len() / 2], sd, dx.len() as f64));
        }
    }
    let w: f64 = pts.iter().map(|p| p.2).sum();
    if pts.len() < 2 || w <= 0.0 {
        let mut all: Vec<f64> = frames.iter().map(|p| p.1).collect();
        return (robust_sd(&mut all), 0.0);
    }
    let mx = pts.iter().map(|p| p.0 * p.2).sum::<f64>() / w;
    let my = pts.iter().map(|p| p.1 * p.2).sum::<f64>() / w;
    let sxy: f64 = pts.iter().map(|p| p.2 * (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
    let slope = if sxx > 0.0 { (sxy / sxx).max(0.0) } else { 0.0 };
    ((my - slope * mx).max(0.0), slope)
}

/// Per angle: the spread over events of each event's median pose, and the
/// mean within-event spread of its 0.8 s window means (the head-pose
/// feature's time scale).
/// Each straight event's median pose (pitch, yaw, roll), less the median
/// over the events per angle: the drives' biases as the tracker draws
/// them ([`crate::cabin::spec::TrackerSpec::euler_bias_pool_rad`]).
/// Events with fewer tracked frames than a window give none.
fn rest_pose_pool(eps: &[&Episode]) -> Vec<[f64; 3]> {
    let mut pool: Vec<[f64; 3]> = Vec::new();
    for ep in eps {
        let last = ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1));
        let frames = &ep.inside[ep.first_tracked_frame.min(last)..=last];
        let poses: Vec<[f64; 3]> = frames.iter().filter_map(|f| f.head_euler_rad).collect();
        if poses.len() < WINDOW_FRAMES {
            continue;
        }
        pool.push([0, 1, 2].map(|k| {
            let mut v: Vec<f64> = poses.iter().map(|p| p[k]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        }));
    }
    if pool.is_empty() {
        return pool;
    }
    let centre = [0, 1, 2].map(|k| {
        let mut v: Vec<f64> = pool.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    pool.iter().map(|p| [0, 1, 2].map(|k| round(p[k] - centre[k], 4))).collect()
}

fn pose_spreads(eps: &[&Episode]) -> ([f64; 3], [f64; 3]) {
    let mut medians: [Vec<f64>; 3] = Default::default();
    let mut within: [Vec<f64>; 3] = Default::default();
    for ep in eps {
        let last = ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1));
        let frames = &ep.inside[ep.first_tracked_frame.min(last)..=last];
        for k in 0..3 {
            let mut v: Vec<f64> = frames.iter().filter_map(|f| f.head_euler_rad.map(|e| e[k])).collect();
            if v.len() < WINDOW_FRAMES {
                continue;
            }
            let means: Vec<f64> = v.chunks_exact(WINDOW_FRAMES).map(|c| c.iter().sum::<f64>() / WINDOW_FRAMES as f64).collect();
            v.sort_by(f64::total_cmp);
            medians[k].push(v[v.len() / 2]);
            if means.len() >= 2 {
                within[k].push(population_sd(&means));
            }
        }
    }
    let event = [0, 1, 2].map(|k| Summary::of(&medians[k]).sd);
    let window = [0, 1, 2].map(|k| if within[k].is_empty() { 0.0 } else { within[k].iter().sum::<f64>() / within[k].len() as f64 });
    (event, window)
}

fn correlation(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len() as f64;
    if pairs.len() < 10 {
        return 0.0;
    }
    let (ma, mb) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let cov: f64 = pairs.iter().map(|p| (p.0 - ma) * (p.1 - mb)).sum();
    let va: f64 = pairs.iter().map(|p| (p.0 - ma).powi(2)).sum();
    let vb: f64 = pairs.iter().map(|p| (p.1 - mb).powi(2)).sum();
    if va > 0.0 && vb > 0.0 { cov / (va * vb).sqrt() } else { 0.0 }
}

pub(super) fn population_sd(xs: &[f64]) -> f64 {
    let n = xs.len().max(1) as f64;
    let m = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// [`pose_spreads`]'s within-event statistic for a unit-sd OU drift of
/// time constant `tau_s` over events of `frames` frames, by simulation on
/// a fixed seed: the factor from the statistic to the drift's sd (an event
/// of a few seconds sees less than the stationary spread).
fn ou_window_sd_per_unit(tau_s: f64, frames: usize) -> f64 {
    let mut rng = anticipator::rng::SplitMix64::new(0x0CA1_1B8A);
    let a = (-1.0 / FPS / tau_s).exp();
    let k = (1.0 - a * a).sqrt();
    let runs = 400;
    let mut total = 0.0;
    for _ in 0..runs {
        let mut x = crate::head::sample::normal(&mut rng);
        let mut v = Vec::with_capacity(frames);
        for _ in 0..frames {
            v.push(x);
            x = a * x + k * crate::head::sample::normal(&mut rng);
        }
        let means: Vec<f64> = v.chunks_exact(WINDOW_FRAMES).map(|c| c.iter().sum::<f64>() / WINDOW_FRAMES as f64).collect();
        total += population_sd(&means);
    }
    total / runs as f64
}

/// The extractor's outer motion-histogram edges are at +-2 px.
const OUTER_MOTION_PX: f64 = 2.0;

/// Standard normal CDF (Abramowitz and Stegun 7.1.26, error below 1.5e-7).
fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-z * z).exp();
    if x >= 0.0 { 1.0 - erfc / 2.0 } else { erfc / 2.0 }
}

/// Inverse of [`normal_cdf`] by bisection, for p in (0, 1).
fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-10.0, 10.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

pub(super) fn robust_sd(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let med = xs[xs.len() / 2];
    let mut dev: Vec<f64> = xs.iter().map(|x| (x - med).abs()).collect();
    dev.sort_by(f64::total_cmp);
    1.4826 * dev[dev.len() / 2]
}

/// Fits the profile's measurable parts to the episodes; the rest (targets
/// never looked at in the data, head damping) stays as in `base`.
pub fn fit_profile(episodes: &[Episode], base: &DriverProfile) -> Result<(DriverProfile, CalibrationReport), CalibrateError> {
    let mut r = measure(episodes, base)?;
    let profile = apply(base, &r);
    let straight_glances = DistractionSeen {
        rate_per_min: r.distraction_per_min,
        peak_median_rad: r.distraction_peak_abs_rad.median,
        duration_median_s: r.distraction_duration_s.median,
        left_share: r.distraction_left_share,
        window_share: r.distraction_window_share,
    };
    let profile = fit_distraction(profile, &straight_glances);
    let profile = fit_pivot(profile, r.window_dx_per_yaw_px);
    r.pivot_behind_m = profile.face.pivot_behind_m;
    // After the pivot, which sets the pixels a radian of yaw sweeps; the
    // distraction is fitted again since how far a short glance gets
    // depends on the head's speed.
    let profile = super::head_speed_fit::fit_head_speed(profile, &r.glance_speed_px);
    // One stiffness moves every glance at one speed; the real ones spread.
    let profile = super::head_speed_fit::fit_glance_speed_spread(profile, &r.glance_speed_px);
    r.simulated_glance_speed_px = super::head_speed_fit::simulated_glance_speeds_px(&profile);
    // After the head's speed, whose rise and fall the durations read hold.
    let real_cues = [&r.lchange, &r.rchange, &r.lturn, &r.rturn].map(|c| c.cue_glances);
    let tracked_share = [&r.lchange, &r.rchange, &r.lturn, &r.rturn]
        .map(|c| (c.tracked_events >= MIN_TRACKED_EVENTS).then(|| c.tracked_with_glance as f64 / c.tracked_events as f64));
    let profile = super::cue_glance_fit::fit_cue_glances(profile, &real_cues, &tracked_share);
    let [l, rc, lt, rt] = super::cue_glance_fit::simulated_cue_glances(&profile);
    (r.lchange.simulated_cue_glances, r.rchange.simulated_cue_glances, r.lturn.simulated_cue_glances, r.rturn.simulated_cue_glances) = (l, rc, lt, rt);
    let profile = fit_distraction(profile, &straight_glances);
    r.simulated_distraction = simulated_distraction(&profile);
    let profile = fit_shift_motion(profile, r.window_motion_sd_px, r.steady_dx_lag1_corr);
    r.shift_drift_share = profile.tracker.shift_drift_share.unwrap_or(1.0);
    // Last: the sweeps are what the fitted cues leave of the real course.
    let (mut profile, _) = super::sweep_fit::fit_sweeps(profile, episodes, r.rest_euler_rad[1]);
    // After every fit that simulates the profile: these errors draw from
    // the tracker's stream, which those fits were made on.
    if r.pose_still_window_sd_rad != [0.0; 2] {
        let [pitch, roll] = r.pose_still_window_sd_rad;
        profile = super::pose_error_fit::fit_still_drift(&profile, [pitch, r.yaw_still_window_sd_rad, roll]);
    }
    profile.tracker.turned_fit_error = super::pose_error_fit::fit_turned_fit_error(&profile, r.pose_turned_wrong_share);
    Ok((profile, r))
}

/// What calibrate reads of the episodes, simulating nothing: the report's
/// measured half (the `simulated_*` figures and those a fit sets stay
/// empty). Read on generated episodes and set beside the real reading, it
/// shows what the fits by simulation missed (`b4c realism`'s round trip).
pub fn measure(episodes: &[Episode], base: &DriverProfile) -> Result<CalibrationReport, CalibrateError> {
    let mut r = CalibrationReport { episodes: episodes.len(), ..CalibrationReport::default() };
    let of = |m: Maneuver| -> Vec<&Episode> { episodes.iter().filter(|e| e.maneuver == m && e.inside.len() > e.maneuver_start_frame).collect() };
    let straight = of(Maneuver::EndAction);
    if straight.is_empty() {
        return Err(CalibrateError::NoEpisodes("end_action"));
    }
    fit_face(episodes, &straight, &mut r)?;
    fit_glance_rise(episodes, &mut r);
    // Glances before each maneuver class.
    r.lchange = fit_class(&of(Maneuver::LChange), expected_side(Maneuver::LChange));
    r.rchange = fit_class(&of(Maneuver::RChange), expected_side(Maneuver::RChange));
    r.lturn = fit_class(&of(Maneuver::LTurn), expected_side(Maneuver::LTurn));
    r.rturn = fit_class(&of(Maneuver::RTurn), expected_side(Maneuver::RTurn));
    fit_distraction_and_losses(episodes, base, &mut r);
    r.glance_speed_px = super::head_speed_fit::real_glance_speeds_px(episodes);
    r.window_motion_sd_px = window_motion_sd(straight.iter().map(|ep| {
        let last = ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1));
        &ep.inside[ep.first_tracked_frame.min(last)..=last]
    }));
    if let Some([pitch, yaw, roll]) = super::pose_error_fit::real_still_spread_rad(episodes) {
        r.pose_still_window_sd_rad = [pitch, roll].map(|x| round(x, 4));
        r.yaw_still_window_sd_rad = round(yaw, 4);
    }
    r.pose_turned_wrong_share = super::pose_error_fit::real_turned_wrong_share(episodes).map_or(0.0, |x| round(x, 4));
    let streams: Vec<(&[anticipator::OutsideFrame], f64)> = episodes.iter().map(|ep| (ep.outside.as_slice(), ep.frame_rate_hz)).collect();
    r.speed_holds = crate::ego::speed_sensor::read_holds(&streams);
    for (m, fit) in [(Maneuver::LChange, &mut r.lchange), (Maneuver::RChange, &mut r.rchange), (Maneuver::LTurn, &mut r.lturn), (Maneuver::RTurn, &mut r.rturn)] {
        if let Some(c) = super::sweep_fit::real_course(episodes, m, r.rest_euler_rad[1]) {
            fit.yaw_course_rad = c.iter().map(|x| round(*x, 3)).collect();
        }
    }
    Ok(r)
}

/// The face's size and place in the image, its pose at rest, the
/// tracker's jitter and motion per yaw, and the likelihood it reports.
fn fit_face(episodes: &[Episode], straight: &[&Episode], r: &mut CalibrationReport) -> Result<(), CalibrateError> {
    let (mut w, mut h, mut cx, mut cy) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut euler: [Vec<f64>; 3] = Default::default();
    let mut euler_step: [Vec<f64>; 3] = Default::default();
    let (mut resid, mut still_dx, mut steady_dx) = (Vec::new(), Vec::new(), Vec::new());
    let mut turns = Vec::new();
    let (mut lk, mut lk_lost, mut lk_yaw) = (Vec::new(), Vec::new(), Vec::new());
    let mut yaw_rates = Vec::new();
    let mut lag_pairs: Vec<(f64, f64)> = Vec::new();
    for ep in episodes {
        let last = ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1));
        for i in ep.first_tracked_frame..=last {
            let f = &ep.inside[i];
            let Some(e) = f.head_euler_rad else {
                lk_lost.extend(f.likelihood);
                continue;
            };
            r.tracked_frames += 1;
            if let Some(b) = f.face_box_px {
                w.push(b[2]);
                h.push(b[3]);
                cx.push(b[0] + b[2] / 2.0);
                cy.push(b[1] + b[3] / 2.0);
            }
            if ep.maneuver == Maneuver::EndAction {
                for k in 0..3 {
                    euler[k].push(e[k]);
                }
            }
            if let Some(l) = f.likelihood {
                lk.push(l);
                lk_yaw.push((e[1], l));
            }
            let next = ep.inside.get(i + 1).and_then(|n| n.head_euler_rad);
            if let (Some(n), Some(m)) = (next, mean_dx(&ep.inside, i)) {
                if (n[1] - e[1]).abs() < STEADY_YAW_STEP_RAD {
                    steady_dx.push((e[1], m));
                }
                yaw_rates.push(((n[1] - e[1]) * FPS).abs());
                let before = i.checked_sub(1).and_then(|p| mean_dx(&ep.inside, p));
                let after = mean_dx(&ep.inside, i + 1);
                if before.is_some_and(|b| b.abs() < STILL_MOTION_PX) && m.abs() < STILL_MOTION_PX && after.is_some_and(|a| a.abs() < STILL_MOTION_PX) {
                    still_dx.push(m);
                    for k in 0..3 {
                        euler_step[k].push(n[k] - e[k]);
                    }
                    let a = &ep.inside[i].match_next_px;
                    let b = &ep.inside[i + 1].match_prev_px;
                    for (p, q) in a.iter().zip(b) {
                        resid.push(q[0] - p[0] - m);
                    }
                }
            }
        }
        turns.extend(window_turns(&ep.inside[ep.first_tracked_frame..=last]));
        lag_pairs.extend(steady_dx_pairs(&ep.inside[ep.first_tracked_frame..=last]));
    }
    if w.len() < 100 {
        return Err(CalibrateError::TooLittle { what: "the face box", got: w.len(), need: 100 });
    }
    r.face_width_px = Summary::of(&w);
    r.face_height_px = Summary::of(&h);
    r.face_centre_x_px = Summary::of(&cx);
    r.face_centre_y_px = Summary::of(&cy);
    for k in 0..3 {
        r.rest_euler_rad[k] = Summary::of(&euler[k]).median;
        // A difference of two independent errors has sqrt(2) their sd.
        r.euler_step_sd_rad[k] = robust_sd(&mut euler_step[k]) / 2f64.sqrt();
    }
    r.landmark_jitter_px = robust_sd(&mut resid) / 2f64.sqrt();
    let _ = still_dx;
    // The common shift is white per frame in the model, so a frame pair's
    // motion has sqrt(2) its sd. Fitted on frames steady by the pose, not
    // by the motion: selecting on the motion itself (|dx| < 0.3 px, as
    // before) kept only the stillest frames and gave a tenth of the real
    // spread, so large frame-to-frame motions were 4x rarer than in the data.
    let (sd0, per_rad) = jitter_by_yaw(&steady_dx, r.rest_euler_rad[1]);
    r.steady_dx_sd_px = sd0;
    r.steady_dx_sd_per_rad_px = per_rad;
    r.shape_jitter_px = sd0 / 2f64.sqrt();
    r.steady_dx_lag1_corr = correlation(&lag_pairs);
    let (event_sd, window_sd) = pose_spreads(straight);
    r.rest_pose_pool_rad = rest_pose_pool(straight);
    r.euler_event_sd_rad = event_sd;
    r.euler_window_sd_rad = window_sd;
    r.window_dx_per_yaw_px = motion_per_yaw(&turns);
    r.yaw_rate_p99_rad_s = {
        let mut v = yaw_rates;
        v.sort_by(f64::total_cmp);
        v.get((v.len() as f64 * 0.99) as usize).copied().unwrap_or(3.0)
    };
    r.likelihood = Summary::of(&lk);
    r.lost_likelihood = Summary::of(&lk_lost);
    {
        let rest = r.rest_euler_rad[1];
        let xs: Vec<f64> = lk_yaw.iter().map(|(y, _)| (y - rest).abs()).collect();
        let ys: Vec<f64> = lk_yaw.iter().map(|(_, l)| *l).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / xs.len().max(1) as f64, ys.iter().sum::<f64>() / ys.len().max(1) as f64);
        let cov: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let var: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        r.likelihood_per_yaw = if var > 0.0 { (-cov / var).max(0.0) } else { 0.0 };
    }
    Ok(())
}

/// How fast heads turn: the rise of every glance.
fn fit_glance_rise(episodes: &[Episode], r: &mut CalibrationReport) {
    let (mut rises, mut peaks) = (Vec::new(), Vec::new());
    for ep in episodes {
        let dev = yaw_deviation(ep);
        for g in glances(&dev) {
            let target = 0.9 * g.peak_rad.abs();
            if let Some(k) = (g.start..g.end).find(|&k| dev[k].is_some_and(|x| x.abs() >= target)) {
                rises.push((k - g.start) as f64 / FPS);
                peaks.push(g.peak_rad.abs());
            }
        }
    }
    r.glance_rise_s = Summary::of(&rises);
    r.glance_peak_abs_rad = Summary::of(&peaks);
}

/// Distraction (glances while driving straight) and track losses, frontal
/// and turned away.
fn fit_distraction_and_losses(episodes: &[Episode], base: &DriverProfile, r: &mut CalibrationReport) {
    let mut n_glances = 0usize;
    let mut straight_peaks = Vec::new();
    let mut left = 0usize;
    let mut road_s = 0.0;
    let mut durations = Vec::new();
    let (mut losses, mut losses_turned, mut loss_len) = (0usize, 0usize, Vec::new());
    let (mut tracked_s, mut turned_s) = (0.0, 0.0);
    let (mut whole, mut with_window_glance) = (0usize, 0usize);
    let loss_yaw = base.tracker.loss_yaw_rad;
    // Straight glances and road time (s) away from intersections, and at one.
    let mut by_place = [(0usize, 0.0f64); 2];
    for ep in episodes {
        let dev = yaw_deviation(ep);
        let frames = &ep.inside[ep.first_tracked_frame..ep.first_tracked_frame + dev.len()];
        let mut k = 0;
        while k < frames.len() {
            if frames[k].head_euler_rad.is_some() {
                tracked_s += 1.0 / FPS;
                let rel = frames[k].head_euler_rad.map_or(0.0, |e| e[1]).abs();
                if rel > loss_yaw {
                    turned_s += 1.0 / FPS;
                }
                k += 1;
                continue;
            }
            let start = k;
            while k < frames.len() && frames[k].head_euler_rad.is_none() {
                k += 1;
            }
            if start > 0 {
                losses += 1;
                loss_len.push((k - start) as f64 / FPS);
                if frames[start - 1].head_euler_rad.is_some_and(|e| e[1].abs() > loss_yaw) {
                    losses_turned += 1;
                }
            }
        }
        let last_event_frames = ep.maneuver_start_frame.checked_sub(STRAIGHT_EVENT_FRAMES - 1).and_then(|lo| ep.inside.get(lo..=ep.maneuver_start_frame));
        // Over every straight event, at an intersection or not, though the
        // fit's simulated drive has none: read away from them only (0.272
        // against 0.290) the rate fitted to it fell from 8.19 to 7.70 a
        // minute, and the generated straight events, whose detected rate is
        // already under the real one (6.7 against 7.2), told the domains
        // apart more easily (logistic AUC 0.640 against 0.615, seeds 1-4).
        if let (Maneuver::EndAction, true, Some(frames)) = (ep.maneuver, tracked_whole(ep), last_event_frames) {
            if let Some(seen) = window_glance(frames) {
                whole += 1;
                with_window_glance += usize::from(seen);
            }
        }
        if ep.maneuver == Maneuver::EndAction {
            let g = glances(&dev);
            let at_intersection = ep.outside.get(ep.maneuver_start_frame).is_some_and(|o| o.intersection == Some(true));
            let near = &mut by_place[usize::from(at_intersection)];
            near.0 += g.len();
            near.1 += dev.len() as f64 / FPS - g.iter().map(|g| (g.end - g.start) as f64 / FPS).sum::<f64>();
            n_glances += g.len();
            left += g.iter().filter(|g| g.peak_rad > 0.0).count();
            straight_peaks.extend(g.iter().map(|g| g.peak_rad.abs()));
            let away: f64 = g.iter().map(|g| (g.end - g.start) as f64 / FPS).sum();
            durations.extend(g.iter().map(|g| (g.end - g.start) as f64 / FPS));
            road_s += dev.len() as f64 / FPS - away;
        }
    }
    let rate = |(n, road): (usize, f64)| (road > 0.0).then(|| n as f64 / road * 60.0);
    let overall = if road_s > 0.0 { n_glances as f64 / road_s * 60.0 } else { 0.0 };
    r.distraction_per_min = rate(by_place[0]).unwrap_or(overall);
    r.distraction_intersection_factor = match rate(by_place[1]) {
        Some(at) if by_place[1].1 >= MIN_INTERSECTION_ROAD_S && r.distraction_per_min > 0.0 => (at / r.distraction_per_min).clamp(0.0, 20.0),
        _ => 1.0,
    };
    r.distraction_duration_s = Summary::of(&durations);
    r.distraction_peak_abs_rad = Summary::of(&straight_peaks);
    r.distraction_left_share = if n_glances > 0 { left as f64 / n_glances as f64 } else { 0.5 };
    r.distraction_window_share = if whole > 0 { with_window_glance as f64 / whole as f64 } else { 0.0 };
    let frontal_s = (tracked_s - turned_s).max(1.0);
    r.loss_per_min = (losses - losses_turned) as f64 / frontal_s * 60.0;
    r.loss_turned_per_min = if turned_s > 1.0 { losses_turned as f64 / turned_s * 60.0 } else { base.tracker.loss_rate_turned_per_min };
    r.loss_duration_s = Summary::of(&loss_len);
}

/// Road time (s) of straight events at an intersection below which their
/// glance rate is not read apart from the others'.
const MIN_INTERSECTION_ROAD_S: f64 = 60.0;

/// Simulated frames every fit by simulation measures on (the distraction,
/// the pivot, the head's speed, the pose errors): 40 minutes of driving,
/// one seed each.
pub(super) const FIT_SIM_FRAMES: usize = 60_000;

/// The real events' length the simulated drives are cut into.
pub(super) const STRAIGHT_EVENT_FRAMES: usize = 150;

/// Distraction glances as the real straight events show them, measured on
/// `profile`'s simulated straight drive (no maneuvers) cut into event-long
/// pieces: the same detector ([`glances`] on each piece's deviation from
/// its median) gives the rate per minute of road time and the median
/// |peak|.
fn simulated_distraction(profile: &DriverProfile) -> DistractionSeen {
    let trace = simulate_inside(FIT_SIM_FRAMES, &[], profile, 0xD157);
    let pieces: Vec<Vec<Glance>> = trace.frames.chunks(STRAIGHT_EVENT_FRAMES).map(|piece| glances(&frame_yaw_deviation(piece))).collect();
    let lengths = trace.frames.chunks(STRAIGHT_EVENT_FRAMES).map(<[InsideFrame]>::len);
    let mut seen = DistractionSeen::of(pieces.iter().map(Vec::as_slice).zip(lengths));
    let windowed: Vec<bool> = trace.frames.chunks_exact(STRAIGHT_EVENT_FRAMES).filter_map(window_glance).collect();
    seen.window_share = windowed.iter().filter(|&&w| w).count() as f64 / windowed.len().max(1) as f64;
    seen
}

/// Windows of a straight event the window glance reads (all 7 of a 6 s
/// event, 20 frames each, ending at its last frame and every 20 before).
const EVENT_WINDOWS: usize = 7;

/// Whether a straight event's frames (its last [`STRAIGHT_EVENT_FRAMES`])
/// hold a glance as the anticipator's features see it: a window whose mean
/// yaw is over [`GLANCE_THRESHOLD_RAD`] from the median of the event's
/// window means. `None` when a window has less than half its frames
/// tracked. The frame detector reads the same rate, size and duration of
/// glances in the simulated straight drive as in the real events, yet the
/// generated straight events showed such a window in 28 % of them
/// against the real 18 % (and the real-trained model read a left change
/// in 21 % against 10 %): the real detected glances hold more that the
/// window means smooth away.
pub(super) fn window_glance(frames: &[InsideFrame]) -> Option<bool> {
    let n = frames.len();
    let means = (0..EVENT_WINDOWS).map(|w| super::sweep_fit::window_yaw(frames, n.checked_sub(w * WINDOW_FRAMES)?)).collect::<Option<Vec<f64>>>()?;
    let mut sorted = means.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    Some(means.iter().any(|m| (m - median).abs() > GLANCE_THRESHOLD_RAD))
}

/// Straight driving's glances as the detector reads them: what the real
/// straight events give and the distraction fit matches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct DistractionSeen {
    /// Glances per minute of road time (an event's time less its glances').
    pub rate_per_min: f64,
    pub peak_median_rad: f64,
    /// Median time from onset to the fall under the threshold.
    pub duration_median_s: f64,
    /// Share of glances to the left.
    pub left_share: f64,
    /// Share of events with a glance the feature windows show
    /// ([`window_glance`]); 0 where not measured.
    #[serde(default)]
    pub window_share: f64,
}

impl DistractionSeen {
    /// From each event's (or piece's) glances and its length in frames.
    pub(super) fn of<'a>(events: impl Iterator<Item = (&'a [Glance], usize)>) -> DistractionSeen {
        let (mut peaks, mut durations, mut road_s, mut left) = (Vec::new(), Vec::new(), 0.0, 0usize);
        for (g, frames) in events {
            let away_s: f64 = g.iter().map(|g| (g.end - g.start) as f64 / FPS).sum();
            road_s += frames as f64 / FPS - away_s;
            peaks.extend(g.iter().map(|g| g.peak_rad.abs()));
            durations.extend(g.iter().map(|g| (g.end - g.start) as f64 / FPS));
            left += g.iter().filter(|g| g.peak_rad > 0.0).count();
        }
        let n = peaks.len();
        DistractionSeen {
            rate_per_min: if road_s > 0.0 { n as f64 / road_s * 60.0 } else { 0.0 },
            peak_median_rad: Summary::of(&peaks).median,
            duration_median_s: Summary::of(&durations).median,
            left_share: if n > 0 { left as f64 / n as f64 } else { 0.5 },
            window_share: 0.0,
        }
    }

    fn usable(&self) -> bool {
        self.rate_per_min.is_finite()
            && self.rate_per_min > 0.0
            && self.peak_median_rad.is_finite()
            && self.peak_median_rad > GLANCE_THRESHOLD_RAD
            && self.duration_median_s.is_finite()
            && self.duration_median_s > 0.0
            && (0.0..=1.0).contains(&self.left_share)
    }
}

/// The distraction process at which the simulated straight drive shows
/// the real events' glances ([`simulated_distraction`]): their rate, median
/// size, median duration and left share. Glances below the detector's
/// threshold are not seen in either, so the process's own rate is above
/// the detected one, and a target near the road (the phone, 0.05 rad off
/// it at the fitted scale) is never seen, so the left share the mix holds
/// came out 0.62 seen against the real 0.53; the targets' shared
/// directions (made for the cues) overstate a glance on a straight road;
/// and the head's rise and fall add to a glance's planned duration (the
/// real durations planned as they were read came out 1.04 s seen against
/// 0.80). Proportional steps on rate, size and share, additive ones on the
/// duration; unchanged without usable targets.
fn fit_distraction(mut profile: DriverProfile, target: &DistractionSeen) -> DriverProfile {
    if !target.usable() {
        return profile;
    }
    let d = &profile.distraction;
    let (mut rate, mut scale, mut shift_s) = (d.rate_per_min.max(0.1), d.yaw_scale, 0.0);
    let mut share = d.mix.left_share().unwrap_or(0.5);
    let planned = d.duration;
    for _ in 0..DISTRACTION_PASSES {
        let d = &mut profile.distraction;
        d.rate_per_min = rate;
        d.yaw_scale = scale;
        d.duration = shifted(planned, shift_s);
        d.mix.set_left_share(share);
        let seen = simulated_distraction(&profile);
        if !seen.usable() {
            break;
        }
        // The rate that makes the glances the features see, when both
        // sides have that share (over events, about 1 - exp(-rate)); else
        // the detector's rate. Half steps: the share of 400 simulated
        // pieces moves by 0.03 between seeds, and full steps chased it
        // (the rate swung between 7 and 9 a minute).
        let windowed = |w: f64| w > 0.0 && w < 1.0;
        rate = if windowed(target.window_share) && windowed(seen.window_share) {
            (rate * ((1.0 - target.window_share).ln() / (1.0 - seen.window_share).ln()).sqrt()).clamp(0.1, 120.0)
        } else {
            (rate * target.rate_per_min / seen.rate_per_min).clamp(0.1, 120.0)
        };
        scale = (scale * target.peak_median_rad / seen.peak_median_rad).clamp(0.05, 2.0);
        shift_s += target.duration_median_s - seen.duration_median_s;
        if seen.left_share > 0.0 && seen.left_share < 1.0 {
            // On the odds, so that a share near 0 or 1 moves as freely.
            let odds = share / (1.0 - share) * (target.left_share / (1.0 - target.left_share)) / (seen.left_share / (1.0 - seen.left_share));
            share = (odds / (1.0 + odds)).clamp(0.02, 0.98);
        }
    }
    let d = &mut profile.distraction;
    d.rate_per_min = round(rate, 3);
    d.yaw_scale = round(scale, 3);
    d.duration = round_dist(shifted(planned, shift_s));
    d.mix.set_left_share(share);
    d.mix = d.mix.rounded();
    profile
}

/// Passes of the distraction fit: the rate's half steps on the window
/// share need more than the six the detector's rate did.
const DISTRACTION_PASSES: usize = 8;

/// Shortest planned glance: 3 frames.
const MIN_PLANNED_GLANCE_S: f64 = 0.12;

/// A duration distribution moved by `shift_s` (its mean and both bounds),
/// kept at or above [`MIN_PLANNED_GLANCE_S`].
pub(super) fn shifted(d: DurationDist, shift_s: f64) -> DurationDist {
    let min_s = (d.min_s + shift_s).max(MIN_PLANNED_GLANCE_S);
    let max_s = (d.max_s + shift_s).max(min_s);
    DurationDist { mean_s: (d.mean_s + shift_s).clamp(min_s, max_s), sd_s: d.sd_s, min_s, max_s }
}

/// `profile`'s simulated inside frames over a drive of `frames` with a
/// maneuver of each kind in turn every 15 s, each decided 6 s ahead (their
/// cues, plus the distraction glances): what the fits by simulation read.
pub(super) fn cue_drive_frames(profile: &DriverProfile, frames: usize, seed: u64) -> Vec<InsideFrame> {
    simulate_inside(frames, &cue_drive_intentions(profile, frames), profile, seed).frames
}

/// The maneuvers of [`cue_drive_frames`]'s drive.
pub(super) fn cue_drive_intentions(profile: &DriverProfile, frames: usize) -> Vec<CueIntention> {
    const KINDS: [Maneuver; 4] = [Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn];
    let duration_s = frames as f64 / profile.camera.frame_rate_hz;
    (1..)
        .map(|k| k as f64 * 15.0)
        .take_while(|t| t + 6.0 < duration_s)
        .enumerate()
        .map(|(k, t)| CueIntention { maneuver: KINDS[k % 4], intention_time_s: t, maneuver_start_s: t + 6.0 })
        .collect()
}

/// The window slope ([`motion_per_yaw`]) of `profile`'s simulated cue drive
/// ([`cue_drive_frames`]), one seed.
fn pivot_slope(profile: &DriverProfile) -> f64 {
    motion_per_yaw(&window_turns(&cue_drive_frames(profile, FIT_SIM_FRAMES, 0xCA1B)))
}

/// The pivot behind the eyes at which `profile`'s simulated inside stream
/// has `target` window slope: the pixels a glance sweeps grow with the
/// pivot's distance, and the slope also depends on the cues, the head's
/// dynamics and the tracker, so it is measured on the fitted profile
/// ([`pivot_slope`]) rather than taken from the geometry alone. The slope
/// is nearly proportional to the pivot, so a few proportional steps settle
/// it. Both slopes are per radian of the tracker's Euler yaw, which falls
/// as the driver looks left (so they are negative). Unchanged without a
/// usable target.
fn fit_pivot(mut profile: DriverProfile, target: f64) -> DriverProfile {
    if !(target.is_finite() && target != 0.0) {
        return profile;
    }
    let mut pivot = profile.face.pivot_behind_m.max(0.01);
    for _ in 0..4 {
        profile.face.pivot_behind_m = pivot;
        let s = pivot_slope(&profile);
        if !(s.is_finite() && s * target > 0.0) {
            break;
        }
        pivot = (pivot * target / s).clamp(0.0, 0.3);
    }
    profile.face.pivot_behind_m = round(pivot, 4);
    profile
}

/// A window counts as steady for [`window_motion_sd`] when its estimated
/// yaw stays within this range: sway and the estimate's noise pass, a
/// glance (the detector's threshold is 0.15 rad) does not.
const STEADY_WINDOW_YAW_RANGE_RAD: f64 = 0.05;

/// Population sd of the steady windows' mean motion over the pieces: the
/// consecutive 20-frame windows of each piece whose frames are all tracked
/// with motion and whose yaw stays within [`STEADY_WINDOW_YAW_RANGE_RAD`],
/// each the mean of its per-frame mean horizontal motion (px a frame, the
/// extractor's `mean_motion_px`). Steady windows leave out the glances,
/// which the distraction fit sets, so this is the tracker's own drift.
/// 0 with fewer than 10 windows.
fn window_motion_sd<'a>(pieces: impl Iterator<Item = &'a [InsideFrame]>) -> f64 {
    let mut means = Vec::new();
    for frames in pieces {
        for b in 0..frames.len() / WINDOW_FRAMES {
            let range = b * WINDOW_FRAMES..(b + 1) * WINDOW_FRAMES;
            let yaws: Option<Vec<f64>> = frames[range.clone()].iter().map(|f| f.head_euler_rad.map(|e| e[1])).collect();
            let dx: Option<Vec<f64>> = range.map(|i| mean_dx(frames, i)).collect();
            let (Some(yaws), Some(dx)) = (yaws, dx) else { continue };
            let lo = yaws.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = yaws.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            if hi - lo < STEADY_WINDOW_YAW_RANGE_RAD {
                means.push(dx.iter().sum::<f64>() / dx.len() as f64);
            }
        }
    }
    if means.len() < 10 { 0.0 } else { population_sd(&means) }
}

/// Consecutive frame motions (mean horizontal landmark motion) with the
/// head steady by its pose over both: what the steady motion's lag-1
/// correlation is read on.
fn steady_dx_pairs(frames: &[InsideFrame]) -> Vec<(f64, f64)> {
    let steady = |k: usize| match (frames[k].head_euler_rad, frames.get(k + 1).and_then(|n| n.head_euler_rad)) {
        (Some(a), Some(b)) => (b[1] - a[1]).abs() < STEADY_YAW_STEP_RAD,
        _ => false,
    };
    (0..frames.len().saturating_sub(2))
        .filter_map(|i| match (steady(i), steady(i + 1), mean_dx(frames, i), mean_dx(frames, i + 1)) {
            (true, true, Some(a), Some(b)) => Some((a, b)),
            _ => None,
        })
        .collect()
}

/// [`window_motion_sd`] of `profile`'s simulated straight drive (no
/// maneuvers) cut into event-long pieces.
fn simulated_window_motion_sd(profile: &DriverProfile) -> f64 {
    simulated_steady_motion(profile).0
}

/// The simulated straight drive's window motion spread
/// ([`window_motion_sd`]) and its steady motion's lag-1 correlation.
fn simulated_steady_motion(profile: &DriverProfile) -> (f64, f64) {
    let trace = simulate_inside(FIT_SIM_FRAMES, &[], profile, 0x5D1F);
    let pairs: Vec<(f64, f64)> = trace.frames.chunks(STRAIGHT_EVENT_FRAMES).flat_map(steady_dx_pairs).collect();
    (window_motion_sd(trace.frames.chunks(STRAIGHT_EVENT_FRAMES)), correlation(&pairs))
}

/// Return times tried for the drifting shift, longest first.
const SHIFT_RETURN_CANDIDATES_S: [f64; 5] = [2.0, 1.0, 0.5, 0.3, 0.2];

/// The drifting shift's return time and share fitted together: for each
/// candidate return time the share that gives the real window spread
/// (`window_sd`, [`fit_shift_drift`]), and of those the one whose steady
/// motion's lag-1 correlation is nearest the real `lag1`. With the 2 s
/// return alone the share that held the windows' spread left half the
/// motion white, and the steady motion's correlation read 0.21 against
/// the real 0.82: the real face box drifts smoothly but comes back
/// within a window, where the shift drifted on for seconds.
fn fit_shift_motion(profile: DriverProfile, window_sd: f64, lag1: f64) -> DriverProfile {
    if profile.tracker.shift_velocity_corr.is_none() || !(window_sd.is_finite() && window_sd > 0.0 && lag1.is_finite()) {
        return profile;
    }
    let mut best: Option<(f64, DriverProfile)> = None;
    for &return_s in &SHIFT_RETURN_CANDIDATES_S {
        let mut p = profile.clone();
        p.tracker.shift_return_s = (return_s != SHIFT_RETURN_S).then_some(return_s);
        let p = fit_shift_drift(p, window_sd);
        let miss = (simulated_steady_motion(&p).1 - lag1).abs();
        // Ties keep the longer return (the model as it was).
        if best.as_ref().is_none_or(|(m, _)| miss < *m - 1e-9) {
            best = Some((miss, p));
        }
    }
    best.map_or(profile, |(_, p)| p)
}

/// The tracker's drifting share ([`crate::cabin::spec::TrackerSpec::shift_drift_share`])
/// at which the simulated straight drive's steady windows vary as much as
/// the real ones (`target`): an all-drifting shift, of the real frame
/// motion's spread and lag-1 correlation, moves whole windows more than
/// the real face does (the real motion is smooth from frame to frame but
/// does not keep one way over a window as an AR(1) velocity does). The
/// white rest keeps the frame motion's spread. The spread rises with the
/// share, so a bisection, ending at 1 or 0 when the target is beyond
/// either. Unchanged without a drifting shift or a usable target.
fn fit_shift_drift(mut profile: DriverProfile, target: f64) -> DriverProfile {
    if profile.tracker.shift_velocity_corr.is_none() || !(target.is_finite() && target > 0.0) {
        return profile;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..6 {
        let mid = (lo + hi) / 2.0;
        profile.tracker.shift_drift_share = Some(mid);
        if simulated_window_motion_sd(&profile) > target { hi = mid } else { lo = mid }
    }
    profile.tracker.shift_drift_share = Some(round((lo + hi) / 2.0, 3));
    profile
}

/// Rise time of the head model with natural frequency `w` for a glance of
/// `size_rad`, measured as [`fit_profile`] measures the real glances.
fn step_rise_s(head: &crate::head::params::HeadDynamics, w: f64, size_rad: f64) -> f64 {
    use crate::head::plan::{Fixation, FixationCause, GazePlan};
    use crate::head::params::Direction;
    let params = crate::head::params::HeadDynamics { natural_frequency_rad_s: w, sway_sd_rad: 0.0, ..head.clone() };
    let model = crate::head::HeadModel { params: &params };
    let plan = GazePlan {
        road: Some(Direction { yaw_rad: 0.0, pitch_rad: 0.0 }),
        fixations: vec![Fixation {
            start_s: 0.0,
            end_s: 10.0,
            target: crate::head::target::GazeTarget::LeftMirror,
            direction: Direction { yaw_rad: size_rad, pitch_rad: 0.0 },
            cause: FixationCause::Distraction,
        }],
        sweeps: Vec::new(),
    };
    let mut state = crate::head::HeadState::default();
    let mut rng = anticipator::rng::SplitMix64::new(1);
    let mut yaws = Vec::new();
    for _ in 0..250 {
        yaws.push(model.step(&mut state, &plan, 1.0 / FPS, &mut rng).yaw_rad);
    }
    let peak = yaws.iter().cloned().fold(0.0, f64::max);
    let start = yaws.iter().position(|&y| y > GLANCE_THRESHOLD_RAD / 3.0).unwrap_or(0);
    let end = yaws.iter().position(|&y| y >= 0.9 * peak).unwrap_or(start);
    (end.saturating_sub(start)) as f64 / FPS
}

fn dist(s: &Summary, fallback: DurationDist, floor_s: f64) -> DurationDist {
    if s.n < 3 {
        return fallback;
    }
    let min_s = s.p05.max(floor_s);
    let max_s = s.p95.max(min_s);
    DurationDist { mean_s: s.mean.clamp(min_s, max_s), sd_s: s.sd, min_s, max_s }
}

fn round(x: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (x * k).round() / k
}

fn round_dist(d: DurationDist) -> DurationDist {
    DurationDist { mean_s: round(d.mean_s, 3), sd_s: round(d.sd_s, 3), min_s: round(d.min_s, 3), max_s: round(d.max_s, 3) }
}

/// The head's natural frequency: the one whose step response (of the
/// median glance size) rises in the median real rise time, for the
/// profile's rate limit. Unchanged with fewer than 20 real glances.
fn fit_natural_frequency(mut p: DriverProfile, r: &CalibrationReport) -> DriverProfile {
    if r.glance_rise_s.n >= 20 && r.glance_rise_s.median > 0.0 {
        let rise = |w: f64| step_rise_s(&p.head, w, r.glance_peak_abs_rad.median);
        let (mut lo, mut hi) = (1.0f64, 30.0f64);
        for _ in 0..40 {
            let mid = (lo * hi).sqrt();
            if rise(mid) > r.glance_rise_s.median { lo = mid } else { hi = mid }
        }
        p.head.natural_frequency_rad_s = round((lo * hi).sqrt(), 2);
    }
    p
}

/// The fitted numbers written into a copy of `base`.
fn apply(base: &DriverProfile, r: &CalibrationReport) -> DriverProfile {
    let mut p = base.clone();
    p.name = "fitted".into();
    // Camera direction from the pose at rest: Euler = [-(pitch - elevation),
    // -(yaw - azimuth), roll] with the head at rest (pitch = yaw = 0).
    p.camera.azimuth_rad = round(r.rest_euler_rad[1].clamp(-1.2, 1.2), 4);
    p.camera.elevation_rad = round(r.rest_euler_rad[0].clamp(-1.0, 1.0), 4);
    p.tracker.euler_offset_rad = [0.0, 0.0, round(r.rest_euler_rad[2], 4)];
    p.camera.face_centre_px = [round(r.face_centre_x_px.median, 1), round(r.face_centre_y_px.median, 1)];
    // Focal length: the box width scales with it (the landmarks' width at
    // rest, seen with a 1000 px focal length).
    let w0 = {
        let mut q = p.clone();
        q.camera.focal_px = 1000.0;
        let face = Face3d::from_spec(&q.face);
        let xs: Vec<f64> = CabinCamera::new(&q.camera, &face).project(&face, &HeadPose::default()).iter().map(|u| u[0]).collect();
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min)
    };
    if w0 > 0.0 && r.face_width_px.median > 0.0 {
        p.camera.focal_px = round(1000.0 * r.face_width_px.median / w0, 1);
    }
    p.tracker.landmark_jitter_px = round(r.landmark_jitter_px, 3);
    p.tracker.shape_jitter_px = round(r.shape_jitter_px, 3);
    p.tracker.shape_jitter_per_rad_px = round(r.steady_dx_sd_per_rad_px / 2f64.sqrt(), 3);
    // The real steady motion is smooth (lag-1 correlation about 0.8): a
    // white shift made it -0.5, so windows split their frames between the
    // two inner motion bins where the real ones keep to one side.
    if r.steady_dx_lag1_corr > 0.0 {
        p.tracker.shift_velocity_corr = Some(round(r.steady_dx_lag1_corr.min(0.95), 3));
    }
    p.tracker.euler_sd_rad = r.euler_step_sd_rad.map(|x| round(x, 4));
    // A bias per drive: the spread of straight events' median pose (the
    // median ignores glances, which the model makes on top).
    p.tracker.euler_bias_sd_rad = r.euler_event_sd_rad.map(|x| round(x, 4));
    p.tracker.euler_bias_pool_rad = r.rest_pose_pool_rad.clone();
    // Pitch and roll wander within an event that the head model lacks
    // (yaw's comes from glances and sway): an OU drift whose window-mean
    // spread over a 6 s event matches the real one.
    let unit = ou_window_sd_per_unit(p.tracker.euler_drift_time_constant_s, 150);
    if unit > 0.0 {
        p.tracker.euler_drift_sd_rad = [round(r.euler_window_sd_rad[0] / unit, 4), 0.0, round(r.euler_window_sd_rad[2] / unit, 4)];
    }
    p.tracker.likelihood_mean = round(r.likelihood.mean, 3);
    p.tracker.likelihood_sd = round(r.likelihood.sd, 3);
    p.tracker.likelihood_per_yaw = round(r.likelihood_per_yaw, 3);
    p.tracker.lost_likelihood_mean = round(r.lost_likelihood.mean, 3);
    p.tracker.loss_rate_per_min = round(r.loss_per_min, 3);
    p.tracker.loss_rate_turned_per_min = round(r.loss_turned_per_min, 3);
    p.tracker.loss_duration = round_dist(dist(&r.loss_duration_s, base.tracker.loss_duration, 0.04));
    p.head.max_rate_rad_s = round(r.yaw_rate_p99_rad_s.clamp(1.0, 6.0), 3);
    // A first guess from the rise time, refitted to the landmarks' speed
    // in glances ([`super::head_speed_fit`]) once the face's geometry is.
    let mut p = fit_natural_frequency(p, r);

    // Cues: lead times, fixations, omission, target yaws.
    for (fit, spec) in [(&r.lchange, &mut p.cues.lchange), (&r.rchange, &mut p.cues.rchange), (&r.lturn, &mut p.cues.lturn), (&r.rturn, &mut p.cues.rturn)] {
        spec.lead_time = round_dist(dist(&fit.lead_time_s, spec.lead_time, 0.2));
        spec.fixation = round_dist(dist(&fit.fixation_s, spec.fixation, 0.2));
        if fit.events > 0 && !spec.sequence.is_empty() {
            // No glance at all means every cue was left out: p^n, over the
            // events tracked whole when there are enough of them.
            let none = if fit.tracked_events >= MIN_TRACKED_EVENTS {
                1.0 - fit.tracked_with_glance as f64 / fit.tracked_events as f64
            } else {
                1.0 - fit.with_glance as f64 / fit.events as f64
            };
            spec.omit_probability = round(none.powf(1.0 / spec.sequence.len() as f64).clamp(0.0, 1.0), 3);
            // Events still looking to the side of the sequence's last cue
            // as the maneuver starts; only events with a cue can, so the
            // share is over those (1 - none).
            if let Some(&last) = spec.sequence.last() {
                let left = base.targets.direction(last).yaw_rad > 0.0;
                let held = if left { fit.ends_left } else { fit.ends_right } as f64 / fit.events as f64;
                if none < 1.0 {
                    spec.hold_probability = round((held / (1.0 - none)).clamp(0.0, 1.0), 3);
                }
            }
        }
    }
    let t = &mut p.targets;
    if r.lchange.peak_yaw_rad.n >= 3 {
        t.left_mirror.yaw_rad = round(r.lchange.peak_yaw_rad.median, 3);
        t.left_shoulder.yaw_rad = round(r.lchange.peak_yaw_rad.p90.max(t.left_mirror.yaw_rad), 3);
    }
    if r.rchange.peak_yaw_rad.n >= 3 {
        t.right_mirror.yaw_rad = round(r.rchange.peak_yaw_rad.median, 3);
        t.right_shoulder.yaw_rad = round(r.rchange.peak_yaw_rad.p05.min(t.right_mirror.yaw_rad), 3);
    }
    let turns_left: Vec<f64> = [&r.lturn, &r.rturn].iter().filter(|f| f.peak_left_rad.n > 0).map(|f| f.peak_left_rad.median).collect();
    let turns_right: Vec<f64> = [&r.lturn, &r.rturn].iter().filter(|f| f.peak_right_rad.n > 0).map(|f| f.peak_right_rad.median).collect();
    if !turns_left.is_empty() {
        t.cross_left.yaw_rad = round(turns_left.iter().sum::<f64>() / turns_left.len() as f64, 3);
    }
    if !turns_right.is_empty() {
        t.cross_right.yaw_rad = round(turns_right.iter().sum::<f64>() / turns_right.len() as f64, 3);
    }
    for d in [&mut t.left_mirror, &mut t.left_shoulder, &mut t.cross_left] {
        d.yaw_rad = d.yaw_rad.clamp(0.05, 2.4);
    }
    for d in [&mut t.right_mirror, &mut t.right_shoulder, &mut t.cross_right] {
        d.yaw_rad = d.yaw_rad.clamp(-2.4, -0.05);
    }
    // The turns share the crossing targets at their mean; each turn's own
    // largest glance to either side is its scale on them.
    let (cross_left, cross_right) = (t.cross_left.yaw_rad, t.cross_right.yaw_rad);
    for (fit, spec) in [(&r.lturn, &mut p.cues.lturn), (&r.rturn, &mut p.cues.rturn)] {
        if fit.peak_left_rad.n >= MIN_SIDE_PEAKS {
            spec.left_yaw_scale = round((fit.peak_left_rad.median / cross_left).clamp(0.5, 2.0), 3);
        }
        if fit.peak_right_rad.n >= MIN_SIDE_PEAKS {
            spec.right_yaw_scale = round((fit.peak_right_rad.median / cross_right).clamp(0.5, 2.0), 3);
        }
    }
    // Yaw scatter of one glance around its target.
    if r.lchange.peak_yaw_rad.n >= 3 {
        t.yaw_sd_rad = round(((r.lchange.peak_yaw_rad.sd + r.rchange.peak_yaw_rad.sd) / 2.0).clamp(0.0, 0.5), 3);
    }

    // Distraction, with the left/right share of the mix.
    p.distraction.rate_per_min = round(r.distraction_per_min.clamp(0.0, 120.0), 3);
    p.distraction.intersection_rate_factor = round(r.distraction_intersection_factor, 3);
    p.distraction.duration = round_dist(dist(&r.distraction_duration_s, base.distraction.duration, 0.2));
    p.distraction.mix.set_left_share(r.distraction_left_share.clamp(0.0, 1.0));
    p.distraction.mix = p.distraction.mix.rounded();
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_inverts_the_cdf() {
        assert!(normal_quantile(0.5).abs() < 1e-6);
        assert!((normal_quantile(0.975) - 1.959_964).abs() < 1e-4);
        assert!((normal_quantile(0.025) + 1.959_964).abs() < 1e-4);
    }

    #[test]
    fn jitter_by_yaw_recovers_a_normal_spread_and_its_growth() {
        // dx ~ N(0, (1 + 2 d)^2) at |yaw - rest| = d.
        let mut rng = anticipator::rng::SplitMix64::new(5);
        let frames: Vec<(f64, f64)> = (0..40_000)
            .map(|i| {
                let d = 0.7 * (i % 100) as f64 / 100.0;
                (0.3 + d, (1.0 + 2.0 * d) * crate::head::sample::normal(&mut rng))
            })
            .collect();
        let (sd0, slope) = jitter_by_yaw(&frames, 0.3);
        assert!((sd0 - 1.0).abs() < 0.1 && (slope - 2.0).abs() < 0.3, "{sd0} {slope}");
    }

    #[test]
    fn motion_per_yaw_is_the_slope_despite_motion_noise() {
        // Windows turning by up to 0.4 rad, moving -15 px/rad plus 3 px noise.
        let mut rng = anticipator::rng::SplitMix64::new(9);
        let turns: Vec<(f64, f64)> = (0..5_000)
            .map(|i| {
                let change = 0.4 * ((i % 81) as f64 - 40.0) / 40.0;
                (change, -15.0 * change + 3.0 * crate::head::sample::normal(&mut rng))
            })
            .collect();
        let slope = motion_per_yaw(&turns);
        assert!((slope + 15.0).abs() < 0.5, "{slope}");
        assert_eq!(motion_per_yaw(&turns[..5]), 0.0, "too few windows give no slope");
    }

    #[test]
    fn fit_distraction_finds_the_process_that_made_a_drive() {
        let mut p = DriverProfile::fitted_default().unwrap();
        // As calibrate fits it: before the yaw drift, fitted last.
        p.tracker.euler_drift_sd_rad[1] = 0.0;
        p.distraction.rate_per_min = 6.0;
        p.distraction.yaw_scale = 0.6;
        p.distraction.duration = DurationDist { mean_s: 0.6, sd_s: 0.3, min_s: 0.2, max_s: 1.6 };
        p.distraction.mix.set_left_share(0.3);
        let seen = simulated_distraction(&p);
        assert!(seen.usable(), "{seen:?}");
        let made = p.distraction.clone();
        p.distraction.rate_per_min = 12.0;
        p.distraction.yaw_scale = 1.0;
        p.distraction.duration = DurationDist { mean_s: 1.0, sd_s: 0.3, min_s: 0.6, max_s: 2.0 };
        p.distraction.mix.set_left_share(0.7);
        let fitted = fit_distraction(p, &seen).distraction;
        // One seed's detected rate wanders by several per cent.
        assert!((fitted.rate_per_min - 6.0).abs() < 1.0 && (fitted.yaw_scale - 0.6).abs() < 0.06, "{fitted:?}");
        assert!((fitted.duration.mean_s - made.duration.mean_s).abs() < 0.12, "{fitted:?}");
        let share = fitted.mix.left_share().unwrap();
        assert!((share - 0.3).abs() < 0.06, "{share} {fitted:?}");
    }

    #[test]
    fn a_mix_keeps_each_sides_proportions_when_its_share_moves() {
        let mut m = crate::head::params::DistractionMix::default();
        m.set_left_share(0.8);
        assert!((m.left_share().unwrap() - 0.8).abs() < 1e-12);
        assert!((m.scenery_left / m.left_mirror - 0.15 / 0.125).abs() < 1e-9);
        assert!((m.passenger / m.phone - 1.5).abs() < 1e-9);
        let before = m.clone();
        m.set_left_share(f64::NAN);
        assert_eq!(m, before, "no share, no change");
    }

    #[test]
    fn fit_shift_drift_finds_the_share_that_made_a_window_spread() {
        let mut p = DriverProfile::fitted_default().unwrap();
        p.tracker.shift_velocity_corr = Some(0.8);
        p.tracker.shift_drift_share = Some(0.4);
        let target = simulated_window_motion_sd(&p);
        p.tracker.shift_drift_share = Some(1.0);
        let all = simulated_window_motion_sd(&p);
        assert!(all > target * 1.2, "more drift, more window spread: {all} {target}");
        let fitted = fit_shift_drift(p.clone(), target).tracker.shift_drift_share.unwrap_or(1.0);
        assert!((fitted - 0.4).abs() < 0.05, "{fitted}");
        p.tracker.shift_velocity_corr = None;
        assert_eq!(fit_shift_drift(p, target).tracker.shift_drift_share, Some(1.0), "a white shift has no share to fit");
    }

    #[test]
    fn a_quicker_return_of_the_drifting_shift_holds_windows_still_and_motion_smooth() {
        // What fit_shift_motion chooses between: drifting all the way, the
        // 2 s return moves whole windows; a 0.3 s one keeps them near the
        // face with the frame motion as smooth.
        let mut p = DriverProfile::fitted_default().unwrap();
        p.tracker.shift_velocity_corr = Some(0.8);
        p.tracker.shift_drift_share = Some(1.0);
        p.tracker.shift_return_s = None;
        let (sd_long, corr_long) = simulated_steady_motion(&p);
        p.tracker.shift_return_s = Some(0.3);
        let (sd_short, corr_short) = simulated_steady_motion(&p);
        assert!(sd_short < 0.8 * sd_long, "window spread {sd_short} against {sd_long}");
        assert!(corr_short > 0.5 && corr_long > 0.5, "steady motion's lag-1 correlation {corr_short}, {corr_long}");
        // Half white, the motion is no longer smooth: what the 2 s return
        // needed to hold the windows' spread.
        p.tracker.shift_return_s = None;
        p.tracker.shift_drift_share = Some(0.5);
        let (_, corr_half) = simulated_steady_motion(&p);
        assert!(corr_half < corr_short - 0.2, "{corr_half} against {corr_short}");
    }

    #[test]
    fn fit_pivot_finds_the_pivot_that_made_a_slope() {
        let mut p = DriverProfile::fitted_default().unwrap();
        p.face.pivot_behind_m = 0.08;
        let target = pivot_slope(&p);
        assert!(target < 0.0, "the face moves left in the image as the yaw rises: {target}");
        assert_eq!(fit_pivot(p.clone(), f64::NAN).face.pivot_behind_m, 0.08, "no target leaves the pivot");
        p.face.pivot_behind_m = 0.03;
        let fitted = fit_pivot(p, target).face.pivot_behind_m;
        assert!((fitted - 0.08).abs() < 0.004, "{fitted}");
    }
}
