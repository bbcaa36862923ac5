//! How fast the head turns, fitted to how fast the real faces move in the
//! image during a glance.
//!
//! The head's natural frequency was the one whose step response rises in
//! the real glances' median rise time, read on the tracker's yaw. That
//! yaw jumps (5 % of the real glances reach 90 % of their peak on their
//! first frame, and its frame-to-frame difference has a 0.018 rad sd at
//! rest), so the rise was short, the head stiff (9.5 rad/s), and the
//! simulated glances swept the face across the image at 1.4 times the real
//! landmark speed (median 18 px a frame against 12.6; 99th percentile of
//! the per-frame mean motion 33 px against 20), the motion features'
//! largest difference from the real ones. The landmarks are the tracker's
//! steadier output and what the motion features read, so the frequency is
//! fitted to them instead: the median over glances of the fastest frame
//! of the glance, on the real events and on the fitted profile's simulated
//! cue drive (the same glance detector on both). The rate limit stays the
//! real yaw rate's 99th percentile, which keeps the fast tail (the
//! simulated 95th percentile 33 px against the real 35).

use anticipator::{Episode, InsideFrame};

use super::calibrate::{cue_drive_frames, glances, mean_dx, yaw_deviation, Glance, Summary, FIT_SIM_FRAMES, STRAIGHT_EVENT_FRAMES};
use crate::driver::DriverProfile;

const SIM_SEED: u64 = 0x5EED_4EAD;
/// Fewer glances than this fit nothing.
const MIN_GLANCES: usize = 30;
/// The natural frequencies searched (rad/s).
const MIN_FREQUENCY_RAD_S: f64 = 1.0;
const MAX_FREQUENCY_RAD_S: f64 = 30.0;

/// The largest |mean horizontal motion| (px a frame) over a glance's
/// frames, for each glance with a motion on some frame of it.
fn glance_peak_speeds_px(frames: &[InsideFrame], dev_offset: usize, gs: &[Glance]) -> Vec<f64> {
    gs.iter()
        .filter_map(|g| {
            (g.start..g.end)
                .filter_map(|k| mean_dx(frames, k + dev_offset).map(f64::abs))
                .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
        })
        .collect()
}

/// The real events' glance speeds: per glance before the maneuver (or the
/// end of a straight event), its fastest frame.
pub fn real_glance_speeds_px(episodes: &[Episode]) -> Summary {
    let mut speeds = Vec::new();
    for ep in episodes {
        let dev = yaw_deviation(ep);
        speeds.extend(glance_peak_speeds_px(&ep.inside, ep.first_tracked_frame, &glances(&dev)));
    }
    Summary::of(&speeds)
}

/// The same on `profile`'s simulated cue drive cut into event-long pieces.
pub fn simulated_glance_speeds_px(profile: &DriverProfile) -> Summary {
    let frames = cue_drive_frames(profile, FIT_SIM_FRAMES, SIM_SEED);
    let mut speeds = Vec::new();
    for piece in frames.chunks(STRAIGHT_EVENT_FRAMES) {
        let dev = super::calibrate::frame_yaw_deviation(piece);
        speeds.extend(glance_peak_speeds_px(piece, 0, &glances(&dev)));
    }
    Summary::of(&speeds)
}

/// The natural frequency at which the simulated glances' median speed is
/// the real one (`target`). A stiffer head turns faster, so a bisection on
/// the log of the frequency; unchanged without a usable target or enough
/// simulated glances.
pub fn fit_head_speed(mut profile: DriverProfile, target: &Summary) -> DriverProfile {
    if target.n < MIN_GLANCES || !(target.median.is_finite() && target.median > 0.0) {
        return profile;
    }
    let start = profile.head.natural_frequency_rad_s;
    let (mut lo, mut hi) = (MIN_FREQUENCY_RAD_S.ln(), MAX_FREQUENCY_RAD_S.ln());
    for _ in 0..8 {
        let mid = (lo + hi) / 2.0;
        profile.head.natural_frequency_rad_s = mid.exp();
        let seen = simulated_glance_speeds_px(&profile);
        if seen.n < MIN_GLANCES {
            profile.head.natural_frequency_rad_s = start;
            return profile;
        }
        if seen.median > target.median { hi = mid } else { lo = mid }
    }
    profile.head.natural_frequency_rad_s = (((lo + hi) / 2.0).exp() * 100.0).round() / 100.0;
    profile
}

/// The upper spread of glance speeds: the log of the 90th percentile over
/// the median (the lower tail is the glance detector's: its slowest
/// glances are the ones that barely cross its threshold).
fn upper_spread(s: &Summary) -> Option<f64> {
    (s.n >= MIN_GLANCES && s.median > 0.0 && s.p90 > 0.0).then(|| (s.p90 / s.median).ln())
}

/// The largest per-glance log sd searched.
const MAX_SPEED_LOG_SD: f64 = 1.0;

/// The spread of each glance's speed (`head.glance_speed_log_sd`) at which
/// the simulated glances' upper spread is the real one: a bisection, since
/// a wider factor spreads the speeds wider. Then the stiffness again, for
/// the median the factor moved. Unchanged without a usable target; 0 when
/// one speed already spreads the glances as wide.
pub fn fit_glance_speed_spread(mut profile: DriverProfile, target: &Summary) -> DriverProfile {
    let Some(want) = upper_spread(target) else { return profile };
    profile.head.glance_speed_log_sd = 0.0;
    match upper_spread(&simulated_glance_speeds_px(&profile)) {
        Some(one) if one < want => {}
        _ => return profile,
    }
    let (mut lo, mut hi) = (0.0, MAX_SPEED_LOG_SD);
    for _ in 0..7 {
        let mid = (lo + hi) / 2.0;
        profile.head.glance_speed_log_sd = mid;
        match upper_spread(&simulated_glance_speeds_px(&profile)) {
            Some(seen) if seen > want => hi = mid,
            Some(_) => lo = mid,
            None => break,
        }
    }
    profile.head.glance_speed_log_sd = (((lo + hi) / 2.0) * 1000.0).round() / 1000.0;
    fit_head_speed(profile, target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slower_head_moves_the_face_slower_in_the_image() {
        let fast = DriverProfile::default();
        let mut slow = fast.clone();
        slow.head.natural_frequency_rad_s = fast.head.natural_frequency_rad_s / 3.0;
        let (f, s) = (simulated_glance_speeds_px(&fast), simulated_glance_speeds_px(&slow));
        assert!(f.n >= MIN_GLANCES && s.n >= MIN_GLANCES, "glances: {} and {}", f.n, s.n);
        assert!(s.median < 0.8 * f.median, "slow {} px against fast {} px", s.median, f.median);
    }

    #[test]
    fn the_fit_finds_the_speed_of_a_known_profile() {
        // The target is what a head of 5 rad/s shows; the fit starts from
        // the default's and must come back near 5.
        let mut known = DriverProfile::default();
        known.head.natural_frequency_rad_s = 5.0;
        let target = simulated_glance_speeds_px(&known);
        let fitted = fit_head_speed(DriverProfile::default(), &target);
        let w = fitted.head.natural_frequency_rad_s;
        assert!((w - 5.0).abs() < 0.5, "fitted {w} rad/s");
    }

    #[test]
    fn the_spread_fit_finds_the_spread_of_a_known_profile() {
        // Glances made at a speed spread of 0.4 by the fitted head (the
        // builtin's rate limit, 3 rad/s, caps the fast ones); the fit
        // starts from one speed and must find the spread again, and the
        // median with it.
        let mut start = DriverProfile::fitted_default().unwrap();
        start.head.glance_speed_log_sd = 0.0;
        let mut known = start.clone();
        known.head.glance_speed_log_sd = 0.4;
        let target = simulated_glance_speeds_px(&known);
        let one = simulated_glance_speeds_px(&start);
        assert!(upper_spread(&one).unwrap() < upper_spread(&target).unwrap() - 0.05, "{one:?} against {target:?}");
        let fitted = fit_glance_speed_spread(start, &target);
        let sd = fitted.head.glance_speed_log_sd;
        assert!((sd - 0.4).abs() < 0.12, "fitted spread {sd}");
        let seen = simulated_glance_speeds_px(&fitted);
        assert!((seen.median / target.median - 1.0).abs() < 0.1, "median {} against {}", seen.median, target.median);
        // Glances already as spread as the target's keep one speed.
        let narrow = Summary { p90: target.median * 1.05, ..target };
        assert_eq!(fit_glance_speed_spread(known.clone(), &narrow).head.glance_speed_log_sd, 0.0);
    }

    #[test]
    fn too_few_real_glances_leave_the_profile_alone() {
        let p = DriverProfile::default();
        let target = Summary { n: 3, median: 5.0, ..Summary::default() };
        assert_eq!(fit_head_speed(p.clone(), &target), p);
        assert_eq!(fit_glance_speed_spread(p.clone(), &target), p);
    }
}
