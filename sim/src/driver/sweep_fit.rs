//! Fits each maneuver class's road sweep ([`crate::head::params::Sweep`]):
//! the slow turn of the head into a maneuver that the real mean yaw shows
//! beyond its glances. The real time course is the mean over the class's
//! full-length events of each window's mean yaw, less the rest yaw; the
//! fitted profile's own simulated drive, with a maneuver of the class
//! every 15 s, gives the course its cues and distraction already make; the
//! sweep is the least-squares line through the difference, over the last
//! 6 s. A second pass simulates with that sweep and corrects it by the
//! difference left (the head lags a ramp a little). What the line leaves,
//! window by window, goes into the sweep's bend (two more passes).

use anticipator::features::{episode_windows, WINDOW_FRAMES};
use anticipator::{Episode, InsideFrame, Maneuver};

use crate::driver::simulate_inside;
use crate::driver::DriverProfile;
use crate::head::params::Sweep;
use crate::head::CueIntention;

/// Windows of a full event, the course's length.
const WINDOWS: usize = 7;
// The bend has a point per window, at its centre.
const _: () = assert!(WINDOWS == crate::head::params::BEND_POINTS);
/// Length of the fitted sweeps: the events' 6 s.
const SWEEP_S: f64 = 6.0;
/// Simulated frames per fit (about 27 minutes, 108 maneuvers).
const SIM_FRAMES: usize = 40_000;
const MANEUVER_EVERY_S: f64 = 15.0;
const FEW_EVENTS: usize = 10;

/// Mean yaw of frames [k - 20, k) (tracked ones), `None` if fewer than half.
pub(super) fn window_yaw(frames: &[InsideFrame], k: usize) -> Option<f64> {
    let ys: Vec<f64> = frames.get(k.checked_sub(WINDOW_FRAMES)?..k)?.iter().filter_map(|f| f.head_euler_rad.map(|e| e[1])).collect();
    (ys.len() * 2 >= WINDOW_FRAMES).then(|| ys.iter().sum::<f64>() / ys.len() as f64)
}

/// Mean over maneuvers (their start frames in `frames`) of each window's
/// mean yaw less `rest`, in the driver frame (left positive: the tracker's
/// yaw falls as the driver looks left).
fn course(frames_and_starts: &[(&[InsideFrame], usize)], rest_yaw: f64) -> Option<[f64; WINDOWS]> {
    let mut sum = [0.0; WINDOWS];
    let mut n = [0usize; WINDOWS];
    for (frames, e) in frames_and_starts {
        for w in 0..WINDOWS {
            let Some(k) = e.checked_sub(WINDOW_FRAMES * (WINDOWS - 1 - w)) else { continue };
            if let Some(y) = window_yaw(frames, k) {
                sum[w] += -(y - rest_yaw);
                n[w] += 1;
            }
        }
    }
    if n.iter().any(|&c| c < FEW_EVENTS) {
        return None;
    }
    Some(std::array::from_fn(|w| sum[w] / n[w] as f64))
}

/// The real course of a class: its events with all 7 windows.
pub fn real_course(episodes: &[Episode], m: Maneuver, rest_yaw: f64) -> Option<[f64; WINDOWS]> {
    let full: Vec<(&[InsideFrame], usize)> = episodes
        .iter()
        .filter(|ep| ep.maneuver == m && episode_windows(ep).len() == WINDOWS && ep.inside.len() > ep.maneuver_start_frame)
        .map(|ep| (ep.inside.as_slice(), ep.maneuver_start_frame))
        .collect();
    course(&full, rest_yaw)
}

/// The course of `profile`'s simulated drive with a maneuver of class `m`
/// every 15 s, decided 6 s ahead; its rest is the median yaw of the
/// stretches between maneuvers (which also cancels the drive's drawn
/// pose bias).
fn simulated_course(profile: &DriverProfile, m: Maneuver) -> Option<[f64; WINDOWS]> {
    let fps = profile.camera.frame_rate_hz;
    let duration_s = SIM_FRAMES as f64 / fps;
    let intentions: Vec<CueIntention> = (1..)
        .map(|k| k as f64 * MANEUVER_EVERY_S)
        .take_while(|t| t + SWEEP_S + 1.0 < duration_s)
        .map(|t| CueIntention { maneuver: m, intention_time_s: t, maneuver_start_s: t + SWEEP_S })
        .collect();
    let trace = simulate_inside(SIM_FRAMES, &intentions, profile, 0x5EE9);
    let starts: Vec<usize> = intentions.iter().map(|i| (i.maneuver_start_s * fps).round() as usize).collect();
    let mut between: Vec<f64> = starts
        .iter()
        .flat_map(|&e| {
            let (lo, hi) = (e + fps as usize, (e + ((MANEUVER_EVERY_S - SWEEP_S - 1.0) * fps) as usize).min(trace.frames.len()));
            trace.frames[lo.min(hi)..hi].iter().filter_map(|f| f.head_euler_rad.map(|e| e[1]))
        })
        .collect();
    if between.is_empty() {
        return None;
    }
    between.sort_by(f64::total_cmp);
    let rest = between[between.len() / 2];
    let pairs: Vec<(&[InsideFrame], usize)> = starts.iter().map(|&e| (trace.frames.as_slice(), e)).collect();
    course(&pairs, rest)
}

/// Least-squares line through a residual course over the windows' centre
/// times (s before the maneuver start), as a sweep over the last 6 s.
fn line_sweep(residual: &[f64; WINDOWS]) -> Sweep {
    let t: Vec<f64> = (0..WINDOWS).map(window_centre_s).collect();
    let mt = t.iter().sum::<f64>() / WINDOWS as f64;
    let my = residual.iter().sum::<f64>() / WINDOWS as f64;
    let sxy: f64 = t.iter().zip(residual).map(|(a, b)| (a - mt) * (b - my)).sum();
    let sxx: f64 = t.iter().map(|a| (a - mt).powi(2)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let at = |x: f64| my + slope * (x - mt);
    Sweep { from_yaw_rad: at(-SWEEP_S), to_yaw_rad: at(0.0), duration_s: SWEEP_S, ..Sweep::default() }
}

/// `profile` with each class's sweep fitted; a class with too few full
/// events keeps its sweep. The real courses are returned for the report.
///
/// The simulated course follows a sweep by a gain near 1 (the head lags
/// a ramp a little, the tracker's yaw is the true one through its gain):
/// the first pass measures the gain, and the later passes divide the
/// difference left by it.
pub fn fit_sweeps(mut profile: DriverProfile, episodes: &[Episode], rest_yaw: f64) -> (DriverProfile, Vec<(Maneuver, [f64; WINDOWS])>) {
    let mut courses = Vec::new();
    for m in [Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn] {
        let Some(real) = real_course(episodes, m, rest_yaw) else { continue };
        courses.push((m, real));
        set_sweep(&mut profile, m, Sweep::default());
        let Some(mut sim) = simulated_course(&profile, m) else { continue };
        let mut gain = 1.0;
        for pass in 0..PASSES {
            let residual: [f64; WINDOWS] = std::array::from_fn(|w| real[w] - sim[w]);
            let step = line_sweep(&residual);
            let now = sweep_of(&profile, m);
            let next = Sweep {
                from_yaw_rad: clamp_yaw(now.from_yaw_rad + step.from_yaw_rad / gain),
                to_yaw_rad: clamp_yaw(now.to_yaw_rad + step.to_yaw_rad / gain),
                duration_s: SWEEP_S,
                ..Sweep::default()
            };
            set_sweep(&mut profile, m, next);
            let Some(after) = simulated_course(&profile, m) else { break };
            if pass == 0 {
                // Gain: the course's change along the sweep's change.
                let ramp: [f64; WINDOWS] = std::array::from_fn(|w| sweep_value(&next, w) - sweep_value(&now, w));
                let moved: f64 = (0..WINDOWS).map(|w| (after[w] - sim[w]) * ramp[w]).sum();
                let norm: f64 = ramp.iter().map(|x| x * x).sum();
                if norm > 0.0 {
                    gain = (moved / norm).clamp(0.2, 1.0);
                }
            }
            sim = after;
        }
        // Then the shape the ramp leaves: each window's difference goes
        // into the bend at its centre (the bend's points are the windows').
        for _ in 0..BEND_PASSES {
            let mut next = sweep_of(&profile, m);
            for w in 0..WINDOWS {
                next.bend_yaw_rad[w] = clamp_yaw(next.bend_yaw_rad[w] + (real[w] - sim[w]) / gain);
            }
            set_sweep(&mut profile, m, next);
            let Some(after) = simulated_course(&profile, m) else { break };
            sim = after;
        }
    }
    (profile, courses)
}

/// Passes of the sweep fit's ramp, then of its bend (each one simulation).
const PASSES: usize = 3;
const BEND_PASSES: usize = 2;

fn clamp_yaw(x: f64) -> f64 {
    (x * 1000.0).round().clamp(-1500.0, 1500.0) / 1000.0
}

/// A sweep's yaw at the centre of window `w`.
fn sweep_value(s: &Sweep, w: usize) -> f64 {
    let t = window_centre_s(w);
    s.to_yaw_rad + (s.to_yaw_rad - s.from_yaw_rad) * t / s.duration_s
}

/// Centre of window `w` of a full event, in s before the maneuver start.
fn window_centre_s(w: usize) -> f64 {
    -((WINDOW_FRAMES * (WINDOWS - 1 - w)) as f64 + WINDOW_FRAMES as f64 / 2.0) / 25.0
}

fn sweep_of(p: &DriverProfile, m: Maneuver) -> Sweep {
    p.cues.for_maneuver(m).map_or(Sweep::default(), |c| c.sweep)
}

fn set_sweep(p: &mut DriverProfile, m: Maneuver, s: Sweep) {
    if let Some(spec) = p.cues.for_maneuver_mut(m) {
        spec.sweep = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::params::BEND_POINTS;

    #[test]
    fn line_sweep_recovers_a_ramp() {
        // A ramp from 0.1 to 0.5 rad over the last 6 s, sampled at the
        // windows' centres.
        let residual: [f64; WINDOWS] = std::array::from_fn(|w| {
            let t = -((WINDOW_FRAMES * (WINDOWS - 1 - w)) as f64 + 10.0) / 25.0;
            0.5 + (0.5 - 0.1) / 6.0 * t
        });
        let s = line_sweep(&residual);
        assert!((s.from_yaw_rad - 0.1).abs() < 1e-9 && (s.to_yaw_rad - 0.5).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn the_bend_takes_up_a_course_the_ramp_cannot() {
        // "Real" left turns: the fitted default's, under a sweep that climbs
        // and falls back over the last 2 s, cut as 6 s events from their
        // own drive (another seed than the fit's).
        let mut made = DriverProfile::fitted_default().unwrap();
        made.cues.lturn.sweep = Sweep { from_yaw_rad: 0.0, to_yaw_rad: 0.3, duration_s: SWEEP_S, bend_yaw_rad: [0.0, 0.05, 0.1, 0.15, 0.1, -0.1, -0.3] };
        let fps = made.camera.frame_rate_hz;
        let intentions: Vec<CueIntention> =
            (1..=80).map(|k| k as f64 * MANEUVER_EVERY_S).map(|t| CueIntention { maneuver: Maneuver::LTurn, intention_time_s: t, maneuver_start_s: t + SWEEP_S }).collect();
        let frames = ((81.0 * MANEUVER_EVERY_S) * fps) as usize;
        let trace = simulate_inside(frames, &intentions, &made, 0xBE7D);
        let episodes: Vec<Episode> = intentions
            .iter()
            .map(|i| {
                let start = (i.maneuver_start_s * fps).round() as usize;
                Episode {
                    id: format!("t_{start}"),
                    source: anticipator::Source::Synthetic { scenario: "bend".into(), seed: 1 },
                    maneuver: Maneuver::LTurn,
                    frame_rate_hz: fps,
                    first_tracked_frame: 0,
                    maneuver_start_frame: 150,
                    inside: trace.frames[start - 150..=start].to_vec(),
                    outside: vec![anticipator::OutsideFrame::default(); 151],
                }
            })
            .collect();
        // Their rest: the yaw between the maneuvers, as the fit's own drive reads it.
        let mut between: Vec<f64> = intentions
            .iter()
            .flat_map(|i| {
                let e = (i.maneuver_start_s * fps) as usize;
                trace.frames[e + 25..e + 175].iter().filter_map(|f| f.head_euler_rad.map(|x| x[1]))
            })
            .collect();
        between.sort_by(f64::total_cmp);
        let rest = between[between.len() / 2];
        let real = real_course(&episodes, Maneuver::LTurn, rest).expect("80 full events");
        let mut start = made.clone();
        start.cues.lturn.sweep = Sweep::default();
        let (fitted, _) = fit_sweeps(start, &episodes, rest);
        let sim = simulated_course(&fitted, Maneuver::LTurn).expect("a course");
        let worst = (0..WINDOWS).map(|w| (sim[w] - real[w]).abs()).fold(0.0, f64::max);
        assert!(worst < 0.06, "fitted course {sim:?} against {real:?}");
        // The ramp alone misses the fall of the last windows.
        let mut ramp = fitted.clone();
        ramp.cues.lturn.sweep.bend_yaw_rad = [0.0; BEND_POINTS];
        let line = simulated_course(&ramp, Maneuver::LTurn).expect("a course");
        let line_worst = (0..WINDOWS).map(|w| (line[w] - real[w]).abs()).fold(0.0, f64::max);
        assert!((line[WINDOWS - 1] - real[WINDOWS - 1]).abs() > 0.1 && worst < 0.5 * line_worst, "ramp {line:?} against {real:?}");
        assert!(fitted.cues.lturn.sweep.bend_yaw_rad[WINDOWS - 1] < -0.1, "{:?}", fitted.cues.lturn.sweep);
    }
}
