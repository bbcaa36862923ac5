//! The fits of the tracker's pitch and roll errors to the real events:
//! the drift of a face at rest, and the wrong fits of a face turned away
//! ([`TurnedFitError`]).
//!
//! Both by simulation, as the pivot and the distraction are fitted: the
//! fitted profile's head, cues and tracker make a stream, cut into
//! event-long pieces, and the same window statistic is read on it and on
//! the real events (20-frame windows, the head-pose feature's time scale);
//! a parameter is stepped until the two agree, since the statistic depends
//! on the head's glances and dynamics, not on the parameter alone.

use anticipator::features::WINDOW_FRAMES;
use anticipator::{Episode, InsideFrame, Maneuver};

use crate::cabin::spec::TurnedFitError;
use super::calibrate::{FIT_SIM_FRAMES, STRAIGHT_EVENT_FRAMES};
use crate::driver::{simulate_inside, DriverProfile};

/// Within this of the event's median yaw a window is at rest (rad).
const REST_WITHIN_RAD: f64 = 0.1;
/// A window's pitch or roll this far from the event's at rest is a wrong
/// fit (rad): 4 % of the real windows at rest, 21-40 % of turned ones.
const WRONG_ABOVE_RAD: f64 = 0.2;
/// The wrong fits' offsets and how long one holds. The real turned
/// windows' deviations reach 0.45-1.1 rad at their 90th percentile, where
/// the good fits' stay under 0.1 (the windows at rest); a wrong fit
/// outlasts a window, since the real deviations of neighbouring turned
/// windows go together.
const OFFSET_SD_RAD: f64 = 0.5;
const DURATION_S: f64 = 1.0;
/// The share of wrong frames levels off this far from rest: the real
/// share is 35 % at 0.25-0.5 rad of yaw and 40 % beyond.
const MAX_WRONG_SHARE: f64 = 0.45;
/// Fewer windows or pieces than this fit nothing.
const MIN_WINDOWS: usize = 30;

/// Mean (pitch, yaw, roll) of each 20-frame window, none where a frame of
/// it is not tracked.
fn window_means(frames: &[InsideFrame]) -> Vec<Option<[f64; 3]>> {
    frames
        .chunks_exact(WINDOW_FRAMES)
        .map(|c| {
            let e: Option<Vec<[f64; 3]>> = c.iter().map(|f| f.head_euler_rad).collect();
            e.map(|e| {
                let n = e.len() as f64;
                [0, 1, 2].map(|k| e.iter().map(|v| v[k]).sum::<f64>() / n)
            })
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Over `pieces`: the share of turned windows (yaw more than
/// `REST_WITHIN_RAD` from the piece's median) whose pitch or roll is more
/// than `WRONG_ABOVE_RAD` from the piece's at rest; none with too few.
pub fn turned_wrong_share<'a>(pieces: impl Iterator<Item = &'a [InsideFrame]>) -> Option<f64> {
    let (mut turned, mut wrong) = (0usize, 0usize);
    for p in pieces {
        let w: Vec<[f64; 3]> = window_means(p).into_iter().flatten().collect();
        let Some(rest_yaw) = median(w.iter().map(|x| x[1]).collect()) else { continue };
        let rest: Vec<&[f64; 3]> = w.iter().filter(|x| (x[1] - rest_yaw).abs() < REST_WITHIN_RAD).collect();
        let (Some(p0), Some(r0)) = (median(rest.iter().map(|x| x[0]).collect()), median(rest.iter().map(|x| x[2]).collect())) else {
            continue;
        };
        for x in w.iter().filter(|x| (x[1] - rest_yaw).abs() >= REST_WITHIN_RAD) {
            turned += 1;
            wrong += usize::from((x[0] - p0).abs().max((x[2] - r0).abs()) > WRONG_ABOVE_RAD);
        }
    }
    (turned >= MIN_WINDOWS).then(|| wrong as f64 / turned as f64)
}

/// Each real event's tracked frames up to its maneuver's start.
fn real_pieces(episodes: &[Episode]) -> impl Iterator<Item = &[InsideFrame]> {
    episodes.iter().map(|ep| {
        let last = ep.maneuver_start_frame.min(ep.inside.len().saturating_sub(1));
        &ep.inside[ep.first_tracked_frame.min(last)..=last]
    })
}

/// The real events' [`turned_wrong_share`].
pub fn real_turned_wrong_share(episodes: &[Episode]) -> Option<f64> {
    turned_wrong_share(real_pieces(episodes))
}

/// [`turned_wrong_share`] of `profile`'s simulated cue drive
/// ([`super::calibrate::cue_drive_frames`]), cut into event-long pieces.
fn simulated_turned_wrong_share(profile: &DriverProfile) -> Option<f64> {
    let frames = super::calibrate::cue_drive_frames(profile, FIT_SIM_FRAMES, 0x9170);
    turned_wrong_share(frames.chunks(STRAIGHT_EVENT_FRAMES))
}

/// The wrong fits at which `profile`'s simulated stream shows `target`'s
/// share of wrong turned windows: proportional steps on `wrong_per_rad`
/// over the share the profile makes without them. None without a usable
/// target, or when the profile already shows it.
pub fn fit_turned_fit_error(profile: &DriverProfile, target: f64) -> Option<TurnedFitError> {
    if !(target.is_finite() && target > 0.0) {
        return None;
    }
    let mut p = profile.clone();
    p.tracker.turned_fit_error = None;
    let without = simulated_turned_wrong_share(&p)?;
    if without >= target {
        return None;
    }
    let mut e = TurnedFitError { wrong_per_rad: 0.5, max_wrong_share: MAX_WRONG_SHARE, offset_sd_rad: OFFSET_SD_RAD, duration_s: DURATION_S };
    for _ in 0..5 {
        p.tracker.turned_fit_error = Some(e);
        let Some(seen) = simulated_turned_wrong_share(&p) else { break };
        e.wrong_per_rad = (e.wrong_per_rad * (target - without) / (seen - without).max(1e-6)).clamp(0.0, 10.0);
    }
    e.wrong_per_rad = (e.wrong_per_rad * 1e4).round() / 1e4;
    Some(e)
}

/// Median over `pieces` of the within-piece spread (population sd) of the
/// 20-frame window means of pitch, yaw and roll (rad); none with too few
/// pieces of two windows. The median piece of straight driving holds no
/// glance (a third of the real ones show one in their windows), so for yaw
/// too it is the head's slow wander the glances ride on.
pub fn window_spread_median_rad<'a>(pieces: impl Iterator<Item = &'a [InsideFrame]>) -> Option<[f64; 3]> {
    let mut spreads: [Vec<f64>; 3] = Default::default();
    for p in pieces {
        let w: Vec<[f64; 3]> = window_means(p).into_iter().flatten().collect();
        if w.len() < 2 {
            continue;
        }
        for (k, spread) in spreads.iter_mut().enumerate() {
            let n = w.len() as f64;
            let m = w.iter().map(|x| x[k]).sum::<f64>() / n;
            spread.push((w.iter().map(|x| (x[k] - m).powi(2)).sum::<f64>() / n).sqrt());
        }
    }
    if spreads[0].len() < MIN_WINDOWS {
        return None;
    }
    let [p, y, r] = spreads;
    Some([median(p)?, median(y)?, median(r)?])
}

/// The real straight events' [`window_spread_median_rad`], each event's
/// tracked frames up to its end.
pub fn real_still_spread_rad(episodes: &[Episode]) -> Option<[f64; 3]> {
    window_spread_median_rad(real_pieces(episodes).zip(episodes).filter(|(_, ep)| ep.maneuver == Maneuver::EndAction).map(|(p, _)| p))
}

/// The pitch and roll drift (`tracker.euler_drift_sd_rad`) at which the
/// profile's simulated straight driving (no maneuver; its glances and
/// distractions included) shows `target`'s within-event spread. The drift
/// was first sized as if it alone made the real straight events' mean
/// spread; on top of the simulated glances that doubled the median (0.055
/// against 0.031 rad of pitch), while the maneuvers' spread stayed short
/// of the real one. Proportional steps in quadrature over the spread the
/// profile makes without drift; a target under that leaves no drift.
///
/// Yaw too (its target 0: left alone): it had no drift, its wander left
/// to the glances; once the distraction was fitted to the glances the
/// feature windows show, the generated straight events' median window
/// spread of yaw was 0.020 rad against the real 0.038, and a forest told
/// them apart by it first.
pub fn fit_still_drift(profile: &DriverProfile, target_rad: [f64; 3]) -> DriverProfile {
    let spread = |p: &DriverProfile| {
        let trace = simulate_inside(FIT_SIM_FRAMES, &[], p, 0x57177);
        window_spread_median_rad(trace.frames.chunks(STRAIGHT_EVENT_FRAMES))
    };
    let mut p = profile.clone();
    let saved = p.tracker.turned_fit_error.take();
    let mut zero = p.clone();
    zero.tracker.euler_drift_sd_rad = [0.0; 3];
    let Some(without) = spread(&zero) else { return profile.clone() };
    let fitted: Vec<usize> = (0..3).filter(|&k| target_rad[k] > 0.0).collect();
    // Started where a drift alone would make the spread left over, for an
    // axis the profile had none on.
    for &k in &fitted {
        let want = (target_rad[k].powi(2) - without[k].powi(2)).max(0.0).sqrt();
        if p.tracker.euler_drift_sd_rad[k] == 0.0 {
            p.tracker.euler_drift_sd_rad[k] = want;
        }
    }
    for _ in 0..5 {
        let Some(seen) = spread(&p) else { break };
        for &k in &fitted {
            let want = (target_rad[k].powi(2) - without[k].powi(2)).max(0.0).sqrt();
            let got = (seen[k].powi(2) - without[k].powi(2)).max(1e-12).sqrt();
            let d = &mut p.tracker.euler_drift_sd_rad[k];
            *d = if want == 0.0 || *d == 0.0 { 0.0 } else { (*d * want / got).clamp(0.0, 1.0) };
        }
    }
    for k in 0..3 {
        p.tracker.euler_drift_sd_rad[k] = (p.tracker.euler_drift_sd_rad[k] * 1e4).round() / 1e4;
    }
    p.tracker.turned_fit_error = saved;
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(pitch: f64, yaw: f64, roll: f64) -> InsideFrame {
        InsideFrame { head_euler_rad: Some([pitch, yaw, roll]), ..InsideFrame::default() }
    }

    #[test]
    fn a_turned_window_far_off_in_pitch_or_roll_is_wrong_and_one_at_rest_is_not() {
        // Pieces of seven windows: four at rest (one of them 0.3 rad off in
        // pitch, not counted), three turned: 0.25 off in roll, 0.1 off, on.
        let piece: Vec<InsideFrame> = (0..7 * WINDOW_FRAMES)
            .map(|i| match i / WINDOW_FRAMES {
                0 => frame(0.3, 0.0, 0.0),
                4 => frame(0.0, 0.5, 0.25),
                5 => frame(0.1, 0.5, 0.0),
                6 => frame(0.0, 0.5, 0.0),
                _ => frame(0.0, 0.0, 0.0),
            })
            .collect();
        let share = turned_wrong_share(std::iter::repeat_n(piece.as_slice(), 10)).expect("30 turned windows");
        assert!((share - 1.0 / 3.0).abs() < 1e-12, "{share}");
        assert_eq!(turned_wrong_share(std::iter::repeat_n(piece.as_slice(), 9)), None, "27 turned windows");
    }

    #[test]
    fn the_still_spread_is_the_median_over_pieces_of_the_window_means_spread() {
        // Windows alternating pitch +-a (roll 0): each piece's spread is a;
        // a third of the pieces at 0.1, the rest at 0.02, so the median 0.02.
        let piece = |a: f64| -> Vec<InsideFrame> {
            (0..4 * WINDOW_FRAMES).map(|i| frame(if (i / WINDOW_FRAMES) % 2 == 0 { a } else { -a }, 0.0, 0.0)).collect()
        };
        let (wide, narrow) = (piece(0.1), piece(0.02));
        let pieces: Vec<&[InsideFrame]> = (0..60).map(|i| if i % 3 == 0 { wide.as_slice() } else { narrow.as_slice() }).collect();
        let [p, y, r] = window_spread_median_rad(pieces.iter().copied()).expect("enough pieces");
        assert!((p - 0.02).abs() < 1e-12 && y.abs() < 1e-12 && r.abs() < 1e-12, "{p} {y} {r}");
        // An untracked frame drops its window; a piece left with one window counts for nothing.
        let mut short = piece(0.3)[..2 * WINDOW_FRAMES].to_vec();
        short[0].head_euler_rad = None;
        assert_eq!(window_spread_median_rad(std::iter::repeat_n(short.as_slice(), 60)), None);
    }
}
