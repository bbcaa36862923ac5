//! Fits a [`DriverPopulation`] to real `params` events: for each driver
//! trait, one number per event (its face size, its jitter, the size and
//! lead of its glances, ...), grouped by drive (the `<date>_<time>` prefix
//! of the event id), and the spread between drives that those numbers show.
//!
//! Why a hierarchical fit and not per-drive fits: a drive has 1 to 6
//! events, and often one or none of the events a trait is measured on (a
//! lead time needs a maneuver with a glance). The spread of per-drive fits
//! would be mostly the spread of single events, so an empirical population
//! of them would be far too wide; per-date groups (11) would lump drivers
//! together and hide their spread. The one-way random-effects estimator
//! (ANOVA, method of moments, unbalanced groups) takes the between-drive
//! variance as what the spread of drive means has beyond the within-drive
//! (event-to-event) variance: unbiased, closed form, no iteration, and 0
//! when the drives do not differ more than events do. The centre stays the
//! pooled profile (partial pooling at its limit: every driver is shrunk to
//! the pooled fit except by the estimated between-drive spread).
//!
//! Each trait is measured on the scale its spread acts on: logs for
//! factors, so a spread of 0.2 is about 20 % between drivers. The mapping
//! from a measured trait to the profile key it moves is first order (a
//! driver whose glances peak 20 % further gets targets 20 % further).
//!
//! Pure computation over [`Episode`]s.

use std::collections::{BTreeMap, BTreeSet};

use anticipator::features::{episode_windows, WINDOW_FRAMES};
use anticipator::episode::drive_id_of;
use anticipator::{Episode, Maneuver};
use serde::Serialize;

use super::calibrate::{glances, mean_dx, population_sd, robust_sd, yaw_deviation, FPS, STEADY_YAW_STEP_RAD, STILL_MOTION_PX};
use super::population::{DriverPopulation, Spread, SpreadKind, TrackStart, FULL_WINDOWS};

/// Events with fewer steady frames than this give no jitter measure.
const MIN_STEADY_FRAMES: usize = 30;

/// Fewest drives with a measure for a spread to be estimated.
const MIN_DRIVES: usize = 10;

/// Fewest drives of each setup (with and without a speed sensor) for the
/// setups' difference of a trait to be estimated.
const MIN_SETUP_DRIVES: usize = 10;

/// The between-drive estimate of one trait.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TraitFit {
    pub what: String,
    pub drives: usize,
    pub events: usize,
    /// Between-drive sd (on the trait's scale, the setups' difference
    /// taken out) and the within-drive sd.
    pub between_sd: f64,
    pub within_sd: f64,
    /// Mean of the drives without a speed sensor less that of the others
    /// (drive means, on the trait's scale); 0 with too few of either.
    pub setup_difference: f64,
}

/// The numbers behind a fitted population.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct PopulationReport {
    pub drives: usize,
    pub events: usize,
    /// Drives recorded without the speed sensor (most of their events
    /// have no known speed).
    pub drives_without_speed: usize,
    pub traits: Vec<TraitFit>,
    /// Per class: events with 0..=7 windows.
    pub window_counts: BTreeMap<String, Vec<usize>>,
}

/// Between- and within-group sd by the one-way random-effects estimator:
/// tau^2 = (MSB - MSW) / n0 with n0 = (N - sum n_i^2 / N) / (k - 1), not
/// below 0. `None` with fewer than two groups or no replicate in any.
pub fn between_within_sd(groups: &[Vec<f64>]) -> Option<(f64, f64)> {
    let groups: Vec<&Vec<f64>> = groups.iter().filter(|g| !g.is_empty()).collect();
    let k = groups.len();
    let n: usize = groups.iter().map(|g| g.len()).sum();
    if k < 2 || n <= k {
        return None;
    }
    let grand = groups.iter().flat_map(|g| g.iter()).sum::<f64>() / n as f64;
    let means: Vec<f64> = groups.iter().map(|g| g.iter().sum::<f64>() / g.len() as f64).collect();
    let ssb: f64 = groups.iter().zip(&means).map(|(g, m)| g.len() as f64 * (m - grand).powi(2)).sum();
    let ssw: f64 = groups.iter().zip(&means).map(|(g, m)| g.iter().map(|x| (x - m).powi(2)).sum::<f64>()).sum();
    let msb = ssb / (k - 1) as f64;
    let msw = ssw / (n - k) as f64;
    let n0 = (n as f64 - groups.iter().map(|g| (g.len() * g.len()) as f64).sum::<f64>() / n as f64) / (k - 1) as f64;
    let tau2 = if n0 > 0.0 { ((msb - msw) / n0).max(0.0) } else { 0.0 };
    Some((tau2.sqrt(), msw.sqrt()))
}

/// One trait measured per event, grouped by drive.
struct Trait {
    what: &'static str,
    kind: SpreadKind,
    keys: Vec<String>,
    by_drive: BTreeMap<String, Vec<f64>>,
    /// Divides the between-drive sd into the spread's scale (an omission
    /// share's sd into log-odds), set after the measures.
    per_unit: f64,
}

impl Trait {
    fn new(what: &'static str, kind: SpreadKind, keys: &[&str]) -> Trait {
        Trait { what, kind, keys: keys.iter().map(|k| k.to_string()).collect(), by_drive: BTreeMap::new(), per_unit: 1.0 }
    }

    fn push(&mut self, drive: &str, x: f64) {
        if x.is_finite() {
            self.by_drive.entry(drive.to_string()).or_default().push(x);
        }
    }

    /// The spread between drives. The recording setups differ (the drives
    /// without a speed sensor were filmed with smaller faces, half the
    /// frame-to-frame motion), so the setups' difference of drive means is
    /// estimated first, each drive's values moved by its setup's part of
    /// it ((1 - share) or -share times it, as the draw puts it back), and
    /// the between-drive sd estimated on what is left: a spread that is
    /// the setups' difference is not counted twice.
    fn fit(&self, lacking: &BTreeSet<String>, share: f64) -> Option<(TraitFit, Spread)> {
        if self.by_drive.len() < MIN_DRIVES {
            return None;
        }
        let drive_mean = |v: &Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
        let (without, with): (Vec<(&String, &Vec<f64>)>, Vec<(&String, &Vec<f64>)>) = self.by_drive.iter().partition(|(d, _)| lacking.contains(*d));
        let mean_of = |g: &[(&String, &Vec<f64>)]| g.iter().map(|(_, v)| drive_mean(v)).sum::<f64>() / g.len() as f64;
        let difference = if without.len() >= MIN_SETUP_DRIVES && with.len() >= MIN_SETUP_DRIVES { mean_of(&without) - mean_of(&with) } else { 0.0 };
        let groups: Vec<Vec<f64>> = self
            .by_drive
            .iter()
            .map(|(d, v)| {
                let part = if lacking.contains(d) { 1.0 - share } else { -share } * difference;
                v.iter().map(|x| x - part).collect()
            })
            .collect();
        let (between, within) = between_within_sd(&groups)?;
        let fit = TraitFit {
            what: self.what.into(),
            drives: groups.len(),
            events: groups.iter().map(Vec::len).sum(),
            between_sd: round(between, 4),
            within_sd: round(within, 4),
            setup_difference: round(difference, 4),
        };
        let spread = Spread {
            what: self.what.into(),
            kind: self.kind,
            sd: round(between / self.per_unit, 4),
            keys: self.keys.clone(),
            setup_shift: round(difference / self.per_unit, 4),
        };
        Some((fit, spread))
    }
}

const CUE_CLASSES: [(Maneuver, &str, Option<bool>); 4] = [
    (Maneuver::LChange, "lchange", Some(true)),
    (Maneuver::RChange, "rchange", Some(false)),
    (Maneuver::LTurn, "lturn", None),
    (Maneuver::RTurn, "rturn", None),
];

/// Fits the population's spreads and track starts to the episodes.
pub fn fit_population(episodes: &[Episode], name: &str) -> (DriverPopulation, PopulationReport) {
    let cue_keys = |field: &str| -> Vec<String> { CUE_CLASSES.iter().map(|(_, c, _)| format!("cues.{c}.{field}")).collect() };
    let as_refs = |v: &[String]| -> Vec<String> { v.to_vec() };
    let mut face = Trait::new("face size in the image (log box width)", SpreadKind::Factor, &["camera.focal_px"]);
    let mut place_x = Trait::new("face centre, x (px)", SpreadKind::Shift, &["camera.face_centre_px.0"]);
    let mut place_y = Trait::new("face centre, y (px)", SpreadKind::Shift, &["camera.face_centre_px.1"]);
    let mut landmark = Trait::new("landmark jitter (log sd of still frames' residuals)", SpreadKind::Factor, &["tracker.landmark_jitter_px"]);
    let mut motion = Trait::new(
        "frame-to-frame face motion with the head steady (log robust sd)",
        SpreadKind::Factor,
        &["tracker.shape_jitter_px", "tracker.shape_jitter_per_rad_px"],
    );
    let mut pitch = Trait::new("pitch wander (log sd of window means)", SpreadKind::Factor, &["tracker.euler_drift_sd_rad.0"]);
    let mut roll = Trait::new("roll wander (log sd of window means)", SpreadKind::Factor, &["tracker.euler_drift_sd_rad.2"]);
    let mut cue_size = Trait::new(
        "glance size before maneuvers (log largest |peak| toward the maneuver)",
        SpreadKind::Factor,
        &[
            "targets.left_mirror.yaw_rad",
            "targets.left_shoulder.yaw_rad",
            "targets.right_mirror.yaw_rad",
            "targets.right_shoulder.yaw_rad",
            "targets.cross_left.yaw_rad",
            "targets.cross_right.yaw_rad",
        ],
    );
    let mut lead = Trait { keys: as_refs(&cue_keys("lead_time.mean_s")), ..Trait::new("lead of the first glance (s, less its class mean)", SpreadKind::Shift, &[]) };
    let mut fixation = Trait { keys: as_refs(&cue_keys("fixation.mean_s")), ..Trait::new("glance duration before maneuvers (log, less its class mean)", SpreadKind::Factor, &[]) };
    let mut omit = Trait { keys: as_refs(&cue_keys("omit_probability")), ..Trait::new("no glance before a maneuver (share, less its class share)", SpreadKind::Odds, &[]) };
    let mut distraction_size = Trait::new("glance size driving straight (log largest |peak|)", SpreadKind::Factor, &["distraction.yaw_scale"]);
    let mut distraction_rate = Trait::new("glances per minute driving straight (relative to the mean)", SpreadKind::Factor, &["distraction.rate_per_min"]);

    let mut window_counts: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    // Class means to centre the cue traits on, and the omission share.
    let mut class_leads: BTreeMap<&str, Vec<(String, f64)>> = BTreeMap::new();
    let mut class_fix: BTreeMap<&str, Vec<(String, f64)>> = BTreeMap::new();
    let mut class_omit: BTreeMap<&str, Vec<(String, f64)>> = BTreeMap::new();
    let mut rates: Vec<(String, f64)> = Vec::new();
    let mut drives = BTreeSet::new();
    // Per drive: events, and events with a known speed somewhere.
    let mut speed_known: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for ep in episodes {
        let known = speed_known.entry(drive_id_of(&ep.id).to_string()).or_default();
        known.0 += 1;
        known.1 += usize::from(ep.outside.iter().any(|o| o.speed_kmh.is_some()));
        let counts = window_counts.entry(ep.maneuver.name().to_string()).or_insert_with(|| vec![0; FULL_WINDOWS + 1]);
        counts[episode_windows(ep).len().min(FULL_WINDOWS)] += 1;
        if ep.inside.len() <= ep.maneuver_start_frame || ep.first_tracked_frame >= ep.maneuver_start_frame {
            continue;
        }
        let drive = drive_id_of(&ep.id).to_string();
        drives.insert(drive.clone());
        let frames = &ep.inside[ep.first_tracked_frame..=ep.maneuver_start_frame];
        let mut widths: Vec<f64> = frames.iter().filter(|f| f.head_euler_rad.is_some()).filter_map(|f| f.face_box_px.map(|b| b[2])).collect();
        if widths.len() >= WINDOW_FRAMES {
            face.push(&drive, median(&mut widths).ln());
            let mut xs: Vec<f64> = frames.iter().filter(|f| f.head_euler_rad.is_some()).filter_map(|f| f.face_box_px.map(|b| b[0] + b[2] / 2.0)).collect();
            let mut ys: Vec<f64> = frames.iter().filter(|f| f.head_euler_rad.is_some()).filter_map(|f| f.face_box_px.map(|b| b[1] + b[3] / 2.0)).collect();
            place_x.push(&drive, median(&mut xs));
            place_y.push(&drive, median(&mut ys));
        }
        let (mut steady, mut resid) = (Vec::new(), Vec::new());
        for i in 0..frames.len().saturating_sub(1) {
            let (Some(e), Some(n)) = (frames[i].head_euler_rad, frames[i + 1].head_euler_rad) else { continue };
            let Some(m) = mean_dx(frames, i) else { continue };
            if (n[1] - e[1]).abs() < STEADY_YAW_STEP_RAD {
                steady.push(m);
            }
            let before = i.checked_sub(1).and_then(|p| mean_dx(frames, p));
            let after = mean_dx(frames, i + 1);
            if before.is_some_and(|b| b.abs() < STILL_MOTION_PX) && m.abs() < STILL_MOTION_PX && after.is_some_and(|a| a.abs() < STILL_MOTION_PX) {
                resid.extend(frames[i].match_next_px.iter().zip(&frames[i + 1].match_prev_px).map(|(p, q)| q[0] - p[0] - m));
            }
        }
        if steady.len() >= MIN_STEADY_FRAMES {
            motion.push(&drive, robust_sd(&mut steady).ln());
        }
        if resid.len() >= 68 * 5 {
            landmark.push(&drive, robust_sd(&mut resid).ln());
        }
        for (k, t) in [(0usize, &mut pitch), (2, &mut roll)] {
            let v: Vec<f64> = frames.iter().filter_map(|f| f.head_euler_rad.map(|e| e[k])).collect();
            let means: Vec<f64> = v.chunks_exact(WINDOW_FRAMES).map(|c| c.iter().sum::<f64>() / WINDOW_FRAMES as f64).collect();
            if means.len() >= 3 {
                let sd = population_sd(&means);
                if sd > 0.0 {
                    t.push(&drive, sd.ln());
                }
            }
        }
        let dev = yaw_deviation(ep);
        let g = glances(&dev);
        if ep.maneuver == Maneuver::EndAction {
            if let Some(p) = g.iter().map(|g| g.peak_rad.abs()).reduce(f64::max) {
                distraction_size.push(&drive, p.ln());
            }
            let away_s: f64 = g.iter().map(|g| (g.end - g.start) as f64 / FPS).sum();
            let road_s = dev.len() as f64 / FPS - away_s;
            if road_s >= 2.0 {
                rates.push((drive.clone(), g.len() as f64 / road_s * 60.0));
            }
            continue;
        }
        let Some(&(_, class, left)) = CUE_CLASSES.iter().find(|(m, _, _)| *m == ep.maneuver) else { continue };
        let toward: Vec<_> = g.iter().filter(|g| left.is_none_or(|l| (g.peak_rad > 0.0) == l)).collect();
        // As the profile's share: over the events tracked whole.
        if super::calibrate::tracked_whole(ep) {
            class_omit.entry(class).or_default().push((drive.clone(), if toward.is_empty() { 1.0 } else { 0.0 }));
        }
        let Some(first) = toward.first() else { continue };
        class_leads.entry(class).or_default().push((drive.clone(), (dev.len() - first.start) as f64 / FPS));
        let mean_fix = toward.iter().map(|g| (g.end - g.start) as f64 / FPS).sum::<f64>() / toward.len() as f64;
        class_fix.entry(class).or_default().push((drive.clone(), mean_fix.ln()));
        if let Some(p) = toward.iter().map(|g| g.peak_rad.abs()).reduce(f64::max) {
            cue_size.push(&drive, p.ln());
        }
    }
    let centred = |by_class: &BTreeMap<&str, Vec<(String, f64)>>, t: &mut Trait| {
        for v in by_class.values() {
            let m = v.iter().map(|x| x.1).sum::<f64>() / v.len().max(1) as f64;
            for (d, x) in v {
                t.push(d, x - m);
            }
        }
    };
    centred(&class_leads, &mut lead);
    centred(&class_fix, &mut fixation);
    centred(&class_omit, &mut omit);
    // An omission share's sd in log-odds: d logit / dp = 1 / (p (1 - p))
    // at the pooled share.
    let all_omit: Vec<f64> = class_omit.values().flatten().map(|x| x.1).collect();
    let p = (all_omit.iter().sum::<f64>() / all_omit.len().max(1) as f64).clamp(0.05, 0.95);
    omit.per_unit = p * (1.0 - p);
    // A rate's sd relative to the mean rate is its factor's log sd.
    let mean_rate = rates.iter().map(|x| x.1).sum::<f64>() / rates.len().max(1) as f64;
    for (d, x) in &rates {
        distraction_rate.push(d, *x);
    }
    distraction_rate.per_unit = mean_rate.max(1e-9);

    // A drive without the speed sensor: most of its events know no speed
    // (the real drives are all one or the other but for 9 of 354); counted
    // over the drives the traits are measured on.
    let lacking: BTreeSet<String> = speed_known.iter().filter(|(d, &(n, k))| 2 * k < n && drives.contains(*d)).map(|(d, _)| d.clone()).collect();
    let both_setups = lacking.len() >= MIN_SETUP_DRIVES && drives.len() - lacking.len() >= MIN_SETUP_DRIVES;
    let share = if both_setups { round(lacking.len() as f64 / drives.len() as f64, 4) } else { 0.0 };
    let lacking = if both_setups { lacking } else { BTreeSet::new() };
    let mut report = PopulationReport {
        drives: drives.len(),
        events: episodes.len(),
        drives_without_speed: lacking.len(),
        traits: Vec::new(),
        window_counts: window_counts.clone(),
    };
    let mut spreads = Vec::new();
    for t in [&face, &place_x, &place_y, &landmark, &motion, &pitch, &roll, &cue_size, &lead, &fixation, &omit, &distraction_size, &distraction_rate] {
        if let Some((fit, spread)) = t.fit(&lacking, share) {
            report.traits.push(fit);
            spreads.push(spread);
        }
    }
    let shares = |m: Maneuver| -> Vec<f64> {
        let c = window_counts.get(m.name()).cloned().unwrap_or_default();
        let with: usize = c.iter().skip(1).sum();
        if with == 0 {
            // No events of the class: every event full length.
            return (1..=FULL_WINDOWS).map(|w| if w == FULL_WINDOWS { 1.0 } else { 0.0 }).collect();
        }
        (1..=FULL_WINDOWS).map(|w| round(c.get(w).copied().unwrap_or(0) as f64 / with as f64, 4)).collect()
    };
    let track_start = TrackStart {
        end_action: shares(Maneuver::EndAction),
        lchange: shares(Maneuver::LChange),
        rchange: shares(Maneuver::RChange),
        lturn: shares(Maneuver::LTurn),
        rturn: shares(Maneuver::RTurn),
    };
    let population = DriverPopulation { name: name.into(), drives: drives.len(), events: episodes.len(), speed_missing_share: share, spreads, track_start };
    (population, report)
}

fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn round(x: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (x * k).round() / k
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::sample::normal;

    #[test]
    fn the_setups_difference_is_estimated_and_not_counted_as_spread() {
        // 300 drives of 1-4 events; a quarter without the speed sensor sit
        // 0.5 lower; drive effect sd 0.2, event noise sd 0.3.
        let mut rng = anticipator::rng::SplitMix64::new(5);
        let mut t = Trait::new("x", SpreadKind::Factor, &["camera.focal_px"]);
        let mut lacking = BTreeSet::new();
        for d in 0..300 {
            let drive = format!("d{d}");
            let without = d % 4 == 0;
            if without {
                lacking.insert(drive.clone());
            }
            let effect = 0.2 * normal(&mut rng) - if without { 0.5 } else { 0.0 };
            for _ in 0..1 + d % 4 {
                t.push(&drive, effect + 0.3 * normal(&mut rng));
            }
        }
        let (fit, spread) = t.fit(&lacking, 0.25).unwrap();
        assert!((fit.setup_difference + 0.5).abs() < 0.06, "{fit:?}");
        assert!((fit.between_sd - 0.2).abs() < 0.05, "{fit:?}");
        assert_eq!(spread.setup_shift, fit.setup_difference);
        // Ignoring the setups, their difference shows up as spread.
        let (blind, spread) = t.fit(&BTreeSet::new(), 0.0).unwrap();
        assert!(blind.between_sd > 0.25 && blind.setup_difference == 0.0 && spread.setup_shift == 0.0, "{blind:?}");
    }

    #[test]
    fn between_within_sd_separates_drive_and_event_spread() {
        // 400 drives of 1-6 events: drive effect sd 0.5, event noise sd 1.
        let mut rng = anticipator::rng::SplitMix64::new(11);
        let groups: Vec<Vec<f64>> = (0..400)
            .map(|d| {
                let effect = 0.5 * normal(&mut rng);
                (0..1 + d % 6).map(|_| effect + normal(&mut rng)).collect()
            })
            .collect();
        let (between, within) = between_within_sd(&groups).unwrap();
        assert!((between - 0.5).abs() < 0.1 && (within - 1.0).abs() < 0.05, "{between} {within}");
        // No drive effect: the estimate is near 0, never negative.
        let flat: Vec<Vec<f64>> = (0..400).map(|d| (0..1 + d % 6).map(|_| normal(&mut rng)).collect()).collect();
        assert!(between_within_sd(&flat).unwrap().0 < 0.15);
        assert_eq!(between_within_sd(&[vec![1.0], vec![2.0]]), None, "no replicate, no estimate");
    }
}
