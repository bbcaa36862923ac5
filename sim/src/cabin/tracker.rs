//! The face tracker's view of the projected face: what a CLM-style tracker
//! writes per frame, with its errors. Form as in the real `params` frames:
//! when tracked, 68 landmarks, the same 68 as `match_prev` and `match_next`,
//! the box as the landmarks' bounding box `[x, y, w, h]`, three Euler
//! angles and a likelihood; when lost, the last box and a likelihood only
//! (the real files keep both on lost frames).

use anticipator::InsideFrame;

use super::spec::TrackerSpec;
use crate::head::sample::normal;
use anticipator::rng::SplitMix64 as Rng;

#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackerState {
    /// Frames left in the current loss (0 = tracking).
    pub lost_frames_left: usize,
    pub last_box_px: Option<[f64; 4]>,
    pub losses: usize,
    /// The drive's pose-estimate bias and the current drift (pitch, yaw,
    /// roll), drawn at the first frame.
    pub euler_bias_rad: Option<[f64; 3]>,
    pub euler_drift_rad: [f64; 3],
    /// The common shift of the landmarks and its velocity (px, px a
    /// frame), for [`TrackerSpec::shift_velocity_corr`].
    pub shift_px: [f64; 2],
    pub shift_velocity_px: [f64; 2],
    /// The pitch and roll offsets of a wrong fit while it lasts
    /// ([`TrackerSpec::turned_fit_error`]).
    pub wrong_fit_rad: Option<[f64; 2]>,
}

/// Time over which a drifting common shift returns to the face: the real
/// face box wanders within an event by tens of pixels, not without bound.
pub const SHIFT_RETURN_S: f64 = 2.0;

/// The share of the bias spread added to a drawn pool entry: Silverman's
/// rule for a pool of a few hundred drives (1.06 n^(-1/5) at n = 230).
pub const BIAS_POOL_SMOOTHING: f64 = 0.35;

/// A drive's pose-estimate bias: from the pool when there is one, else
/// independent normals.
fn draw_bias(s: &TrackerSpec, rng: &mut Rng) -> [f64; 3] {
    if s.euler_bias_pool_rad.is_empty() {
        return [0, 1, 2].map(|i| s.euler_bias_sd_rad[i] * normal(rng));
    }
    let n = s.euler_bias_pool_rad.len();
    let pick = s.euler_bias_pool_rad[((rng.uniform() * n as f64) as usize).min(n - 1)];
    [0, 1, 2].map(|i| pick[i] + BIAS_POOL_SMOOTHING * s.euler_bias_sd_rad[i] * normal(rng))
}

pub struct Tracker<'p> {
    pub spec: &'p TrackerSpec,
    pub frame_rate_hz: f64,
    /// The true camera-frame yaw with the head at rest (the camera's
    /// direction), from which the turned-face jitter grows.
    pub rest_yaw_rad: f64,
}

impl Tracker<'_> {
    /// One frame: `landmarks_px` are the true projections, `euler_true_rad`
    /// the true head pose relative to the camera (`[pitch, yaw, roll]`).
    pub fn observe(
        &self,
        state: &mut TrackerState,
        landmarks_px: &[[f64; 2]],
        euler_true_rad: [f64; 3],
        rng: &mut Rng,
    ) -> InsideFrame {
        let s = self.spec;
        let dt_s = 1.0 / self.frame_rate_hz;
        // The estimate's error moves on whether or not the face is found.
        match state.euler_bias_rad {
            None => {
                state.euler_bias_rad = Some(draw_bias(s, rng));
                state.euler_drift_rad = [0, 1, 2].map(|i| s.euler_drift_sd_rad[i] * normal(rng));
            }
            Some(_) => {
                // Exact OU update over one frame (stationary sd kept).
                let a = (-dt_s / s.euler_drift_time_constant_s).exp();
                let k = (1.0 - a * a).sqrt();
                for i in 0..3 {
                    state.euler_drift_rad[i] = a * state.euler_drift_rad[i] + k * s.euler_drift_sd_rad[i] * normal(rng);
                }
            }
        }
        // Drawn only for a profile that has it, so one without keeps its stream.
        if let Some(e) = &s.turned_fit_error {
            let away_rad = (euler_true_rad[1] - self.rest_yaw_rad).abs();
            let share = (e.wrong_per_rad * away_rad).clamp(0.0, e.max_wrong_share.min(0.95));
            let end_p = dt_s / e.duration_s.max(dt_s);
            let u = rng.uniform();
            state.wrong_fit_rad = match state.wrong_fit_rad {
                Some(_) if u < end_p => None,
                Some(off) => Some(off),
                // The onset hazard whose stationary share is `share`.
                None if u < end_p * share / (1.0 - share) => Some([e.offset_sd_rad * normal(rng), e.offset_sd_rad * normal(rng)]),
                None => None,
            };
        }
        // Losses start as a hazard, much higher with the face turned away
        // (shoulder checks hide half the landmarks).
        if state.lost_frames_left == 0 {
            let turned = euler_true_rad[1].abs() > s.loss_yaw_rad;
            let rate_per_min = if turned { s.loss_rate_turned_per_min } else { s.loss_rate_per_min };
            if rng.uniform() < rate_per_min / 60.0 * dt_s {
                let frames = (s.loss_duration.sample(rng) * self.frame_rate_hz).round().max(1.0) as usize;
                state.lost_frames_left = frames;
                state.losses += 1;
            }
        }
        if state.lost_frames_left > 0 {
            state.lost_frames_left -= 1;
            return reported(InsideFrame {
                face_box_px: state.last_box_px,
                likelihood: Some(s.lost_likelihood_mean + s.likelihood_sd * normal(rng)),
                ..InsideFrame::default()
            });
        }
        let shape_sd_px = s.shape_jitter_px + s.shape_jitter_per_rad_px * (euler_true_rad[1] - self.rest_yaw_rad).abs();
        let shift = match s.shift_velocity_corr {
            None => [shape_sd_px * normal(rng), shape_sd_px * normal(rng)],
            Some(rho) => {
                let share = s.shift_drift_share.unwrap_or(1.0);
                let sd_v = shape_sd_px * (2.0 * share).sqrt();
                let k = (1.0 - rho * rho).max(0.0).sqrt();
                let keep = 1.0 - dt_s / s.shift_return_s.unwrap_or(SHIFT_RETURN_S).max(dt_s);
                // Horizontal only: the vertical shift stays white. Smooth
                // in both, every landmark's motion pointed one way for a
                // whole window, and the motion-angle histograms (the
                // quadrant of each point's motion) told synthetic from
                // real at AUC 0.87 per feature, against 0.6 with white.
                state.shift_velocity_px[0] = rho * state.shift_velocity_px[0] + k * sd_v * normal(rng);
                state.shift_px[0] = keep * state.shift_px[0] + state.shift_velocity_px[0];
                state.shift_px[1] = shape_sd_px * normal(rng);
                // The white part (its motion has 2 (1 - share) of the
                // shape variance), drawn only when there is one so that a
                // profile without the share keeps its stream.
                let white_px = match s.shift_drift_share {
                    Some(share) => shape_sd_px * (1.0 - share).sqrt() * normal(rng),
                    None => 0.0,
                };
                [state.shift_px[0] + white_px, state.shift_px[1]]
            }
        };
        let points: Vec<[f64; 2]> = landmarks_px
            .iter()
            .map(|p| {
                [p[0] + shift[0] + s.landmark_jitter_px * normal(rng), p[1] + shift[1] + s.landmark_jitter_px * normal(rng)]
            })
            .collect();
        let face_box = bounding_box(&points);
        state.last_box_px = face_box;
        let bias = state.euler_bias_rad.unwrap_or_default();
        let drift = state.euler_drift_rad;
        let mut euler = [0, 1, 2].map(|i| {
            s.euler_gain[i] * euler_true_rad[i] + s.euler_offset_rad[i] + bias[i] + drift[i] + s.euler_sd_rad[i] * normal(rng)
        });
        if let Some([p, r]) = state.wrong_fit_rad {
            euler[0] += p;
            euler[2] += r;
        }
        let likelihood = s.likelihood_mean - s.likelihood_per_yaw * euler_true_rad[1].abs() + s.likelihood_sd * normal(rng);
        let mut frame = reported(InsideFrame {
            face_box_px: face_box,
            landmarks_px: points,
            head_euler_rad: Some(euler),
            likelihood: Some(likelihood),
            ..InsideFrame::default()
        });
        // The matches are the landmarks, rounded once.
        frame.match_prev_px = frame.landmarks_px.clone();
        frame.match_next_px = frame.landmarks_px.clone();
        frame
    }
}

/// Resolution of what the tracker reports, as steps per unit: 1/1000 px,
/// 1e-5 rad, 1e-4 of likelihood. (Divided by an exact integer, a rounded
/// value is the double nearest its decimal, which JSON writes short.)
pub const STEPS_PER_PX: f64 = 1e3;
pub const STEPS_PER_RAD: f64 = 1e5;
pub const STEPS_PER_LIKELIHOOD: f64 = 1e4;

/// The frame as the tracker writes it: to 1/1000 px and 1e-5 rad. The
/// tracker's own error is ~1 px and ~0.01 rad, so the digits below these
/// are noise; writing them tripled the size (and the time) of the
/// recording's `/inside` JSON. Rounded here, at the source, so the episode
/// in memory and the one read back from a recording are the same numbers.
fn reported(mut f: InsideFrame) -> InsideFrame {
    let q = |v: f64, steps: f64| (v * steps).round() / steps;
    let px = |p: &mut [f64; 2]| *p = p.map(|v| q(v, STEPS_PER_PX));
    f.landmarks_px.iter_mut().for_each(px);
    f.match_prev_px.iter_mut().for_each(px);
    f.match_next_px.iter_mut().for_each(px);
    f.face_box_px = f.face_box_px.map(|b| b.map(|v| q(v, STEPS_PER_PX)));
    f.head_euler_rad = f.head_euler_rad.map(|e| e.map(|v| q(v, STEPS_PER_RAD)));
    f.likelihood = f.likelihood.map(|v| q(v, STEPS_PER_LIKELIHOOD));
    f
}

/// `[x, y, w, h]` of the points, as the real box is.
pub fn bounding_box(points: &[[f64; 2]]) -> Option<[f64; 4]> {
    let first = points.first()?;
    let mut lo = *first;
    let mut hi = *first;
    for p in points {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    Some([lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> TrackerSpec {
        TrackerSpec {
            euler_sd_rad: [0.0; 3],
            euler_offset_rad: [0.0; 3],
            euler_bias_sd_rad: [0.1, 0.0, 0.05],
            euler_drift_sd_rad: [0.0; 3],
            loss_rate_per_min: 0.0,
            loss_rate_turned_per_min: 0.0,
            ..TrackerSpec::default()
        }
    }

    fn pitches(spec: &TrackerSpec, seed: u64, frames: usize) -> Vec<f64> {
        let tracker = Tracker { spec, frame_rate_hz: 25.0, rest_yaw_rad: 0.0 };
        let mut state = TrackerState::default();
        let mut rng = Rng::new(seed);
        let points = vec![[100.0, 100.0], [200.0, 150.0]];
        (0..frames).filter_map(|_| tracker.observe(&mut state, &points, [0.0; 3], &mut rng).head_euler_rad.map(|e| e[0])).collect()
    }

    #[test]
    fn the_pose_bias_holds_for_a_drive_and_varies_between_drives() {
        let s = spec();
        let a = pitches(&s, 1, 50);
        assert!(a.iter().all(|x| (x - a[0]).abs() < 1e-12), "{a:?}");
        let firsts: Vec<f64> = (0..400).map(|seed| pitches(&s, seed, 1)[0]).collect();
        let sd = (firsts.iter().map(|x| x * x).sum::<f64>() / firsts.len() as f64).sqrt();
        assert!((sd - 0.1).abs() < 0.015, "bias sd {sd}");
    }

    #[test]
    fn a_pooled_bias_is_a_pool_entry_plus_a_little_and_keeps_its_angles_together() {
        // Two drives' rest poses with pitch and roll opposed: independent
        // normals could not make that, the pool must.
        let s = TrackerSpec { euler_bias_pool_rad: vec![[0.2, 0.0, -0.1], [-0.2, 0.0, 0.1]], ..spec() };
        let tracker = Tracker { spec: &s, frame_rate_hz: 25.0, rest_yaw_rad: 0.0 };
        let points = vec![[100.0, 100.0], [200.0, 150.0]];
        let (mut near_a, mut near_b) = (0, 0);
        for seed in 0..200 {
            let mut state = TrackerState::default();
            let e = tracker.observe(&mut state, &points, [0.0; 3], &mut Rng::new(seed)).head_euler_rad.unwrap_or_default();
            // Smoothing sd: 0.35 x (0.1, 0, 0.05) rad.
            if (e[0] - 0.2).abs() < 0.15 && (e[2] + 0.1).abs() < 0.08 {
                near_a += 1;
            } else if (e[0] + 0.2).abs() < 0.15 && (e[2] - 0.1).abs() < 0.08 {
                near_b += 1;
            }
        }
        assert_eq!(near_a + near_b, 200, "{near_a} + {near_b}");
        assert!(near_a > 70 && near_b > 70, "{near_a} and {near_b}");
    }

    #[test]
    fn the_drift_wanders_with_its_stationary_spread() {
        let s = TrackerSpec { euler_bias_sd_rad: [0.0; 3], euler_drift_sd_rad: [0.05, 0.0, 0.0], ..spec() };
        let v = pitches(&s, 9, 20_000);
        let sd = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        assert!((sd - 0.05).abs() < 0.01, "drift sd {sd}");
        // Slow: a frame step has sd * sqrt(2 (1 - exp(-dt / tau))), about
        // 0.23 sd at 1.5 s, where independent draws would give 1.41 sd.
        let step = (v.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        assert!((step / 0.05 - 0.229).abs() < 0.02, "{step}");
    }

    #[test]
    fn fits_go_wrong_only_with_the_face_turned_and_in_the_share_of_the_turn() {
        use crate::cabin::spec::TurnedFitError;
        let s = TrackerSpec {
            euler_bias_sd_rad: [0.0; 3],
            turned_fit_error: Some(TurnedFitError { wrong_per_rad: 0.5, max_wrong_share: 0.4, offset_sd_rad: 0.5, duration_s: 1.0 }),
            ..spec()
        };
        let tracker = Tracker { spec: &s, frame_rate_hz: 25.0, rest_yaw_rad: 0.0 };
        let points = vec![[100.0, 100.0], [200.0, 150.0]];
        let wrong_share = |yaw: f64| {
            let mut state = TrackerState::default();
            let mut rng = Rng::new(3);
            let e: Vec<[f64; 3]> = (0..100_000).filter_map(|_| tracker.observe(&mut state, &points, [0.0, yaw, 0.0], &mut rng).head_euler_rad).collect();
            e.iter().filter(|e| e[0] != 0.0 || e[2] != 0.0).count() as f64 / e.len() as f64
        };
        assert_eq!(wrong_share(0.0), 0.0, "no wrong fit at rest");
        let (half, far) = (wrong_share(0.4), wrong_share(1.5));
        assert!((half - 0.2).abs() < 0.03, "{half}");
        assert!((far - 0.4).abs() < 0.04, "capped: {far}");
    }
}
