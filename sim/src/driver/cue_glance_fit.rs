//! The cue glances before each maneuver class, fitted to the glances the
//! detector reads on the real events: how long they last, how long the
//! driver looks back at the road between them, and how many there are.
//!
//! The glance detector times a glance from where the head leaves the road
//! (a third of its threshold) until it falls back under the threshold, so
//! the head's rise and fall are in the reading, and two cues whose road
//! look between them is shorter than the head's return read as one. With
//! the real durations planned as they were read, a 0.5 s road look and no
//! second look, 700 generated episodes read back by `b4c calibrate
//! --episodes` gave cue glances longer and fewer than the real ones:
//! medians of 1.48 s against the real 1.04 before left changes, 1.36
//! against 0.84 before right changes, 1.40 against 0.80 before right
//! turns, and 1.3 glances per event with one before a right change
//! against the real 1.7 (1.6 against 2.4 before right turns).
//!
//! On the fitted profile's simulated cue drive (the same detector, each
//! maneuver's event the stretch before its start), each pass moves a
//! class's planned fixation and road gap (mean and bounds) by the
//! difference of the medians, and its `repeat_probability` so that the
//! glances per event follow: the passes over the cues are about
//! geometric, their mean 1 / (1 - p).
//!
//! The lane changes' omission too: planned as the real share of events
//! without a glance (p^n), 700 generated episodes read back a glance
//! before 75 % of the right changes tracked whole against the real 86 %
//! (92 against 97 % before left changes): some planned glances stay under
//! the detector's threshold or merge into the rest pose. Each pass moves
//! the share of events whose every cue is left out by the difference of
//! the shares without a glance. Not the turns': their look to the side
//! comes with the head's sweep into the turn as well, fitted after.

use anticipator::Maneuver;

use super::calibrate::{cue_drive_intentions, expected_side, frame_yaw_deviation, glances, shifted, toward, CueGlancesSeen, Glance, Summary, FIT_SIM_FRAMES, STRAIGHT_EVENT_FRAMES};
use crate::driver::{simulate_inside, DriverProfile};
use crate::head::params::{CueSpec, MAX_REPEAT_PROBABILITY};
use crate::head::sample::DurationDist;

const SIM_SEED: u64 = 0xF1A7;
/// Fewer glances than this (real or simulated) fit nothing.
const MIN_GLANCES: usize = 10;
const PASSES: usize = 5;
/// The planned mean fixation stays at or above this: a look into a mirror
/// or across a junction is not shorter, and where the reading stays long
/// (a class whose held cues and merged pairs make its median) the fit
/// would otherwise push the plan to a frame or two.
const MIN_FIXATION_MEAN_S: f64 = 0.3;
/// Passes of the size fit, after the timing's.
const SIZE_PASSES: usize = 3;
/// The fitted side scales stay within these (the profile allows 0.1-5).
const MIN_YAW_SCALE: f64 = 0.3;
const MAX_YAW_SCALE: f64 = 3.0;
/// The fitted repeat probability stays below this (the profile's bound).
const MAX_REPEAT: f64 = 0.9;
/// Share of the gap in events without a glance the omission moves by per pass.
const OMIT_STEP: f64 = 0.7;
const CLASSES: [Maneuver; 4] = [Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn];

/// Per class (lchange, rchange, lturn, rturn), the cue glances read on
/// `profile`'s simulated cue drive: each maneuver's event is the
/// [`STRAIGHT_EVENT_FRAMES`] before its start, read as the real events are
/// (deviation from the event's median yaw, glances toward the class's
/// side).
pub fn simulated_cue_glances(profile: &DriverProfile) -> [CueGlancesSeen; 4] {
    let fps = profile.camera.frame_rate_hz;
    let intentions = cue_drive_intentions(profile, FIT_SIM_FRAMES);
    let frames = simulate_inside(FIT_SIM_FRAMES, &intentions, profile, SIM_SEED).frames;
    let mut events: [Vec<Vec<Glance>>; 4] = Default::default();
    for it in &intentions {
        let Some(c) = CLASSES.iter().position(|&m| m == it.maneuver) else { continue };
        let end = ((it.maneuver_start_s * fps).round() as usize).min(frames.len().saturating_sub(1));
        let piece = &frames[end.saturating_sub(STRAIGHT_EVENT_FRAMES)..=end];
        let g = glances(&frame_yaw_deviation(piece));
        events[c].push(toward(&g, expected_side(it.maneuver)).into_iter().copied().collect());
    }
    events.map(|e| CueGlancesSeen::of(&e, fps))
}

fn spec_mut(p: &mut DriverProfile, m: Maneuver) -> Option<&mut CueSpec> {
    p.cues.for_maneuver_mut(m)
}

/// Medians both sides have enough of to compare.
fn usable(s: &Summary) -> bool {
    s.n >= MIN_GLANCES && s.median.is_finite()
}

/// `profile` with each class's fixation, road gap and repeat probability
/// fitted so that its simulated cue glances read as the real ones do
/// (`real`, in the order lchange, rchange, lturn, rturn), and the lane
/// changes' omission so that the share of events with a glance is the
/// real one over events tracked whole (`glance_share`, same order). A
/// figure with too few real or simulated glances behind it leaves its
/// parameter alone.
pub fn fit_cue_glances(mut profile: DriverProfile, real: &[CueGlancesSeen; 4], glance_share: &[Option<f64>; 4]) -> DriverProfile {
    let planned: Vec<Option<(DurationDist, DurationDist)>> = CLASSES.iter().map(|&m| spec_mut(&mut profile, m).map(|s| (s.fixation, s.gap))).collect();
    let mut fixation_shift_s = [0.0; 4];
    let mut gap_shift_s = [0.0; 4];
    for _ in 0..PASSES {
        let seen = simulated_cue_glances(&profile);
        for c in 0..4 {
            let (r, s) = (&real[c], &seen[c]);
            let Some(((fixation, gap), spec)) = planned[c].zip(spec_mut(&mut profile, CLASSES[c])) else { continue };
            if usable(&r.fixation_s) && usable(&s.fixation_s) {
                fixation_shift_s[c] = (fixation_shift_s[c] + r.fixation_s.median - s.fixation_s.median).max(MIN_FIXATION_MEAN_S - fixation.mean_s);
                spec.fixation = shifted(fixation, fixation_shift_s[c]);
            }
            if usable(&r.gap_s) && usable(&s.gap_s) {
                gap_shift_s[c] += r.gap_s.median - s.gap_s.median;
                spec.gap = shifted(gap, gap_shift_s[c]);
            }
            if r.fixation_s.n >= MIN_GLANCES && s.fixation_s.n >= MIN_GLANCES && r.glances_per_event > 0.0 && s.glances_per_event > 0.0 {
                // Mean passes 1 / (1 - p): scale them by the ratio of counts.
                // Half steps: the count of one simulated drive is noisy
                // (about 40 events a class), and a full step chased it.
                let passes = 1.0 / (1.0 - spec.repeat_probability) * (r.glances_per_event / s.glances_per_event).sqrt();
                spec.repeat_probability = (1.0 - 1.0 / passes.max(1.0)).clamp(0.0, MAX_REPEAT.min(MAX_REPEAT_PROBABILITY));
            }
            let change = matches!(CLASSES[c], Maneuver::LChange | Maneuver::RChange);
            if let (true, Some(target), false) = (change && s.events >= MIN_GLANCES, glance_share[c], spec.sequence.is_empty()) {
                // Every cue left out, p^n, moves the share without a glance
                // one for one but for the planned glances the detector
                // misses; a step of OMIT_STEP of the gap keeps one drive's
                // noise (about 40 events) from being chased.
                let n = spec.sequence.len() as i32;
                let seen_none = 1.0 - s.with_glance as f64 / s.events as f64;
                let none = (spec.omit_probability.powi(n) + OMIT_STEP * ((1.0 - target) - seen_none)).clamp(0.0, 1.0);
                spec.omit_probability = none.powf(1.0 / f64::from(n));
            }
        }
    }
    // Then the glances' size, once their timing and count hold: shortened,
    // the planned glances stop short of their targets with the fitted
    // head, so each side's scale is stepped until the events' largest
    // glance reads as the real one (fitted with the counts in the same
    // passes, it chased them: an event's largest glance grows with its
    // number of glances).
    for _ in 0..SIZE_PASSES {
        let seen = simulated_cue_glances(&profile);
        for c in 0..4 {
            let (r, s) = (&real[c], &seen[c]);
            let Some(spec) = spec_mut(&mut profile, CLASSES[c]) else { continue };
            for (real_peak, seen_peak, scale) in [
                (&r.peak_left_rad, &s.peak_left_rad, &mut spec.left_yaw_scale),
                (&r.peak_right_rad, &s.peak_right_rad, &mut spec.right_yaw_scale),
            ] {
                if usable(real_peak) && usable(seen_peak) && seen_peak.median * real_peak.median > 0.0 {
                    *scale = (*scale * real_peak.median / seen_peak.median).clamp(MIN_YAW_SCALE, MAX_YAW_SCALE);
                }
            }
        }
    }
    let r3 = |x: f64| (x * 1000.0).round() / 1000.0;
    let round = |d: DurationDist| DurationDist { mean_s: r3(d.mean_s), sd_s: r3(d.sd_s), min_s: r3(d.min_s), max_s: r3(d.max_s) };
    for &m in &CLASSES {
        if let Some(spec) = spec_mut(&mut profile, m) {
            spec.fixation = round(spec.fixation);
            spec.gap = round(spec.gap);
            spec.repeat_probability = r3(spec.repeat_probability);
            spec.omit_probability = r3(spec.omit_probability);
            spec.left_yaw_scale = r3(spec.left_yaw_scale);
            spec.right_yaw_scale = r3(spec.right_yaw_scale);
        }
    }
    profile
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(p: &mut DriverProfile, c: usize, fixation_s: f64, gap_s: f64, repeat: f64) {
        let s = spec_mut(p, CLASSES[c]).unwrap();
        s.fixation = DurationDist { mean_s: fixation_s, sd_s: 0.3, min_s: (fixation_s - 0.3).max(0.12), max_s: fixation_s + 1.0 };
        s.gap = DurationDist { mean_s: gap_s, sd_s: 0.2, min_s: (gap_s - 0.3).max(0.12), max_s: gap_s + 0.6 };
        s.repeat_probability = repeat;
    }

    /// The fitted default as calibrate fits the glances on it: before the
    /// sweeps (the bend that turns a left turn's last window back merged
    /// its glances: a fixation median 0.48 s long), and here at one glance
    /// speed: over the 40 maneuvers a class of one simulated drive, the
    /// fitted spread of speeds (0.566) leaves some slow glances under the
    /// detector's threshold, enough to blur what these tests read back (a
    /// right change's omission of 0.49 read the same share with a glance,
    /// 0.65, as the 0.7 that made it).
    fn one_speed_default() -> DriverProfile {
        let mut p = DriverProfile::fitted_default().unwrap();
        p.head.glance_speed_log_sd = 0.0;
        for c in CLASSES {
            spec_mut(&mut p, c).unwrap().sweep = crate::head::params::Sweep::default();
        }
        p
    }

    #[test]
    fn the_fit_recovers_the_glances_a_drive_was_made_with() {
        let mut p = one_speed_default();
        let made = [(0.5, 1.0, 0.4), (0.6, 0.9, 0.5), (0.7, 1.0, 0.3), (0.5, 0.8, 0.4)];
        for (c, &(f, g, q)) in made.iter().enumerate() {
            set(&mut p, c, f, g, q);
        }
        let target = simulated_cue_glances(&p);
        for c in 0..4 {
            set(&mut p, c, 1.1, 0.5, 0.0);
            let s = spec_mut(&mut p, CLASSES[c]).unwrap();
            (s.left_yaw_scale, s.right_yaw_scale) = (1.4, 0.7);
        }
        let fitted = fit_cue_glances(p, &target, &[None; 4]);
        let again = simulated_cue_glances(&fitted);
        for c in 0..4 {
            let (t, a) = (&target[c], &again[c]);
            // One seed's figures are over about 40 maneuvers a class: what
            // the fit must give back is what the detector reads. The count
            // is the loosest: passes cut at the maneuver start make it
            // saturate, so the geometric step undershoots a three-cue turn.
            // A right turn's glances merge over its short road looks (2.3
            // a maneuver), so its median moves by pairs of them: 0.28 s off
            // on the profile fitted at the tracked-whole omission.
            assert!((t.fixation_s.median - a.fixation_s.median).abs() < 0.3, "{c}: {t:?} {a:?}");
            assert!((t.glances_per_event - a.glances_per_event).abs() < 0.5, "{c}: {t:?} {a:?}");
            for (tp, ap) in [(&t.peak_left_rad, &a.peak_left_rad), (&t.peak_right_rad, &a.peak_right_rad)] {
                // The tracker's yaw drift (0.05 rad) moves one drive's
                // median largest glance over some 35 events by up to 0.11.
                if tp.n >= MIN_GLANCES {
                    assert!((tp.median - ap.median).abs() < 0.12, "{c}: largest glance {} against {}", ap.median, tp.median);
                }
            }
        }
        let q = fitted.cues.rchange.repeat_probability;
        assert!(q > 0.2, "a drive that looked again is fitted with repeats: {q}");
    }

    #[test]
    fn a_lane_changes_omission_is_fitted_to_its_share_with_a_glance() {
        let mut p = one_speed_default();
        p.cues.rchange.omit_probability = 0.7;
        let made = simulated_cue_glances(&p);
        let share = |s: &CueGlancesSeen| s.with_glance as f64 / s.events as f64;
        let target = share(&made[1]);
        assert!(target < 0.75, "half the right changes go without a look: {target}");
        p.cues.rchange.omit_probability = 0.1;
        let turns = (p.cues.lturn.omit_probability, p.cues.rturn.omit_probability);
        let fitted = fit_cue_glances(p, &made, &[None, Some(target), Some(0.2), Some(0.2)]);
        // One drive's share is over about 40 right changes (sd about
        // 0.08): the omission must come back near the one that made it.
        let got = share(&simulated_cue_glances(&fitted)[1]);
        let omit = fitted.cues.rchange.omit_probability;
        assert!((omit - 0.7).abs() < 0.2, "omission {omit}, share with a glance {got} against {target}");
        // The turns' looks to the side come with their sweeps too: their
        // omission is not fitted.
        assert_eq!((fitted.cues.lturn.omit_probability, fitted.cues.rturn.omit_probability), turns);
    }

    #[test]
    fn too_few_real_glances_leave_the_cues_alone() {
        let p = DriverProfile::fitted_default().unwrap();
        let none = CueGlancesSeen::default();
        let fitted = fit_cue_glances(p.clone(), &[none; 4], &[None; 4]);
        assert_eq!(fitted.cues, p.cues);
    }
}
