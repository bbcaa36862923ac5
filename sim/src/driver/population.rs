//! A population of drivers (`scenarios/drivers/<name>.population.toml`):
//! how real drivers differ from the fitted profile, and how late the
//! tracker finds the face in a real event. A drive draws one driver from it
//! ([`DriverPopulation::draw`]), seeded by the drive's seed, around the
//! scenario's `driver_profile`.
//!
//! The model is hierarchical: the profile is the population's centre (the
//! pooled fit), and each [`Spread`] is a normal random effect per driver on
//! the scale its [`SpreadKind`] names, with the between-drive sd that
//! `b4c calibrate` estimates by the one-way random-effects (ANOVA)
//! estimator over the real drives, which removes the event-to-event noise
//! within a drive ([`crate::driver::spread`]). A driver's keys under one
//! spread share one draw (a driver who looks further looks further at every
//! mirror).

use std::path::Path;

use anticipator::rng::SplitMix64;
use anticipator::{Episode, Maneuver};
use serde::{Deserialize, Serialize};

use crate::driver::profile::{line_column, number_at, one_line, DriverProfile, ProfileError};
use crate::head::sample::normal;

/// Draws beyond this many sd are redrawn: a population tail that far out
/// (a face half the size, a glance twice as wide) is more likely the
/// estimator's error than a driver.
pub const TRUNCATE_SD: f64 = 2.5;

/// Mixes a drive's seed into the population draw's stream, so the driver
/// is independent of the drive's other draws from the same seed.
const DRAW_SALT: u64 = 0xD21E_E5ED_0F0B_5EED;
const TRACK_START_SALT: u64 = 0x7AC4_57A2_7000_0001;
const SETUP_SALT: u64 = 0x5E7C_0B5E_ED00_0001;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverPopulation {
    pub name: String,
    /// Real drives and events the spreads were estimated from.
    #[serde(default)]
    pub drives: usize,
    #[serde(default)]
    pub events: usize,
    /// Share of drives recorded without the speed sensor, a recording
    /// setup that also moves the drivers' traits (each spread's
    /// `setup_shift`); 0 where not fitted.
    #[serde(default)]
    pub speed_missing_share: f64,
    #[serde(default, rename = "spread")]
    pub spreads: Vec<Spread>,
    pub track_start: TrackStart,
}

/// One random effect: every key in `keys` moves by the same standard
/// normal draw z (truncated at [`TRUNCATE_SD`]), scaled by `sd`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spread {
    /// What the data measured, for a reader.
    pub what: String,
    pub kind: SpreadKind,
    pub sd: f64,
    /// Dotted profile keys of numbers (a whole-number part indexes an array).
    pub keys: Vec<String>,
    /// How far (on the spread's scale) the drives without a speed sensor
    /// sit from those with one: such a drive moves by (1 - s) times it,
    /// the others by -s times it (s the [`DriverPopulation`]'s
    /// `speed_missing_share`), so the centre stays the pooled fit.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub setup_shift: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpreadKind {
    /// value * exp(sd z): a positive scale (sizes, noise levels, rates).
    Factor,
    /// value + sd z, in the key's own unit.
    Shift,
    /// logit(value) + sd z: a probability.
    Odds,
}

/// How many windows the tracked frames of an event allow, per class: the
/// share of events with 1, 2, ..., 7 windows (a later first tracked frame
/// gives fewer). Events with none are left out: the extractor skips them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackStart {
    pub end_action: Vec<f64>,
    pub lchange: Vec<f64>,
    pub rchange: Vec<f64>,
    pub lturn: Vec<f64>,
    pub rturn: Vec<f64>,
}

/// Windows of a full 6 s event (151 frames, the maneuver at frame 150).
pub const FULL_WINDOWS: usize = 7;

impl TrackStart {
    pub fn shares(&self, m: Maneuver) -> &[f64] {
        match m {
            Maneuver::EndAction => &self.end_action,
            Maneuver::LChange => &self.lchange,
            Maneuver::RChange => &self.rchange,
            Maneuver::LTurn => &self.lturn,
            Maneuver::RTurn => &self.rturn,
        }
    }

    fn problem(&self) -> Option<(&'static str, String)> {
        for (name, m) in [("end_action", Maneuver::EndAction), ("lchange", Maneuver::LChange), ("rchange", Maneuver::RChange), ("lturn", Maneuver::LTurn), ("rturn", Maneuver::RTurn)] {
            let s = self.shares(m);
            if s.len() != FULL_WINDOWS {
                return Some((name, format!("needs {FULL_WINDOWS} shares (1 to {FULL_WINDOWS} windows), got {}", s.len())));
            }
            if s.iter().any(|x| !(x.is_finite() && *x >= 0.0)) || s.iter().sum::<f64>() <= 0.0 {
                return Some((name, "shares must be finite, not negative, and not all zero".into()));
            }
        }
        None
    }
}

/// The embedded `scenarios/drivers/default.population.toml`.
pub const DEFAULT_POPULATION_TOML: &str = include_str!("../../../scenarios/drivers/default.population.toml");

impl DriverPopulation {
    pub fn fitted_default() -> Result<DriverPopulation, ProfileError> {
        DriverPopulation::from_toml_str(DEFAULT_POPULATION_TOML, "scenarios/drivers/default.population.toml")
    }

    pub fn load(path: &Path) -> Result<DriverPopulation, ProfileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ProfileError { origin: origin.clone(), line: 0, column: 0, message: format!("cannot read: {e}") })?;
        DriverPopulation::from_toml_str(&text, &origin)
    }

    /// Parses and checks (every key must be a number of every profile);
    /// errors name `origin`, the line and the column.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<DriverPopulation, ProfileError> {
        let pop: DriverPopulation = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
            ProfileError { origin: origin.into(), line, column, message: one_line(e.message()) }
        })?;
        let at = |needle: &str, message: String| {
            let (line, column) = text.find(needle).map_or((0, 0), |o| line_column(text, o));
            ProfileError { origin: origin.into(), line, column, message }
        };
        let schema = DriverProfile::default().to_value().map_err(|m| at("", m))?;
        for s in &pop.spreads {
            // On a log or log-odds scale, 3 is a factor of 20 per sd.
            let most = if s.kind == SpreadKind::Shift { f64::MAX } else { 3.0 };
            if !(s.sd.is_finite() && (0.0..=most).contains(&s.sd)) {
                return Err(at(&format!("what = {:?}", s.what), format!("spread {:?}: sd must be finite, not negative, and at most 3 for a factor or odds, got {}", s.what, s.sd)));
            }
            if s.keys.is_empty() {
                return Err(at(&format!("what = {:?}", s.what), format!("spread {:?}: no keys", s.what)));
            }
            for key in &s.keys {
                number_at(&mut schema.clone(), key).map_err(|m| at(&format!("\"{key}\""), format!("spread {:?}: {m}", s.what)))?;
            }
        }
        if !(pop.speed_missing_share.is_finite() && (0.0..1.0).contains(&pop.speed_missing_share)) {
            return Err(at("speed_missing_share =", format!("speed_missing_share must be at least 0 and under 1, got {}", pop.speed_missing_share)));
        }
        if let Some(s) = pop.spreads.iter().find(|s| !s.setup_shift.is_finite()) {
            return Err(at(&format!("what = {:?}", s.what), format!("spread {:?}: setup_shift must be finite", s.what)));
        }
        if let Some((class, message)) = pop.track_start.problem() {
            return Err(at(&format!("{class} ="), format!("track_start.{class}: {message}")));
        }
        Ok(pop)
    }

    pub fn to_toml(&self) -> Result<String, ProfileError> {
        toml::to_string(self).map_err(|e| ProfileError { origin: "population".into(), line: 0, column: 0, message: e.to_string() })
    }

    /// The driver of the drive with `seed`: `centre` with every spread's
    /// draw applied. Same seed, same driver.
    pub fn draw(&self, centre: &DriverProfile, seed: u64) -> Result<DriverProfile, String> {
        let mut rng = SplitMix64::new(seed ^ DRAW_SALT);
        let mut value = centre.to_value()?;
        let share = self.speed_missing_share;
        let setup = if self.lacks_speed(seed) { 1.0 - share } else { -share };
        for s in &self.spreads {
            let z = truncated_normal(&mut rng);
            let moved = s.sd * z + setup * s.setup_shift;
            for key in &s.keys {
                let x = number_at(&mut value, key)?;
                *x = match s.kind {
                    SpreadKind::Factor => *x * moved.exp(),
                    SpreadKind::Shift => *x + moved,
                    SpreadKind::Odds => {
                        let p = x.clamp(1e-4, 1.0 - 1e-4);
                        1.0 / (1.0 + (-((p / (1.0 - p)).ln() + moved)).exp())
                    }
                };
            }
        }
        let mut driver = DriverProfile::from_value(value).map_err(|m| format!("population {:?}, seed {seed}: {m}", self.name))?;
        driver.name = format!("{}/{}#{seed}", centre.name, self.name);
        Ok(driver)
    }

    /// The drive's place in the recording setups: a uniform draw from its
    /// seed (its own stream), under `speed_missing_share` for a drive
    /// recorded without the speed sensor. The generator drops the speed of
    /// an episode of class c where it is under c's share of unknown speeds,
    /// so the classes keep their shares and a drive keeps its setup.
    pub fn setup_draw(&self, seed: u64) -> f64 {
        SplitMix64::new(seed ^ SETUP_SALT).uniform()
    }

    /// Whether the drive with `seed` is one recorded without the speed
    /// sensor ([`DriverPopulation::setup_draw`]).
    pub fn lacks_speed(&self, seed: u64) -> bool {
        self.setup_draw(seed) < self.speed_missing_share
    }

    /// Starts the tracker late in a cut episode as the real clips do: the
    /// window count is drawn from the class's [`TrackStart`] shares
    /// (seeded by the drive's seed and the episode's id), and the frames
    /// before the drawn first tracked frame become lost frames. An episode
    /// whose face is found later already is left so.
    pub fn start_track_late(&self, ep: &mut Episode, drive_seed: u64) {
        let key = ep.id.bytes().fold(0u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01B3));
        let mut rng = SplitMix64::new(drive_seed ^ TRACK_START_SALT ^ key);
        let windows = rng.categorical(self.track_start.shares(ep.maneuver)) + 1;
        let first = first_tracked_for(windows, ep.maneuver_start_frame, &mut rng);
        if first <= ep.first_tracked_frame {
            return;
        }
        for f in &mut ep.inside[..first] {
            f.landmarks_px.clear();
            f.match_prev_px.clear();
            f.match_next_px.clear();
            f.head_euler_rad = None;
        }
        // The first tracked frame has no match before it.
        if let Some(f) = ep.inside.get_mut(first) {
            f.match_prev_px.clear();
        }
        ep.first_tracked_frame = first;
    }
}

/// A first tracked frame, uniform among those that leave `windows`
/// windows before `last_frame` (the extractor's placement: k = e, e-20,
/// ... while k - 20 > s).
fn first_tracked_for(windows: usize, last_frame: usize, rng: &mut SplitMix64) -> usize {
    use anticipator::features::WINDOW_FRAMES;
    // n windows need s < e - 20 n, and n + 1 would need s < e - 20 (n + 1).
    let hi = last_frame.saturating_sub(WINDOW_FRAMES * windows); // exclusive
    let lo = last_frame.saturating_sub(WINDOW_FRAMES * (windows + 1));
    if windows >= FULL_WINDOWS || hi <= lo {
        return 0;
    }
    lo + rng.below(hi - lo)
}

fn truncated_normal(rng: &mut SplitMix64) -> f64 {
    for _ in 0..32 {
        let z = normal(rng);
        if z.abs() <= TRUNCATE_SD {
            return z;
        }
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use anticipator::features::window_placement;

    #[test]
    fn drives_draw_their_own_driver_and_a_seed_its_same_one() {
        let pop = DriverPopulation::fitted_default().unwrap();
        let centre = DriverProfile::fitted_default().unwrap();
        let (a, b) = (pop.draw(&centre, 1).unwrap(), pop.draw(&centre, 2).unwrap());
        assert_ne!(a.camera.focal_px, b.camera.focal_px, "two drives, two faces");
        assert_ne!(a.tracker.shape_jitter_px, b.tracker.shape_jitter_px);
        assert_eq!(pop.draw(&centre, 1).unwrap(), a, "same seed, same driver");
        // A factor moves its keys together, from the centre.
        let k = a.tracker.shape_jitter_px / centre.tracker.shape_jitter_px;
        assert!((a.tracker.shape_jitter_per_rad_px / centre.tracker.shape_jitter_per_rad_px - k).abs() < 1e-9);
        // The face sizes spread as fitted (log sd, truncated, with the
        // setups' two-point spread on top).
        let logs: Vec<f64> = (0..400).map(|s| (pop.draw(&centre, s).unwrap().camera.focal_px / centre.camera.focal_px).ln()).collect();
        let sd = (logs.iter().map(|x| x * x).sum::<f64>() / logs.len() as f64).sqrt();
        let face = pop.spreads.iter().find(|s| s.keys == ["camera.focal_px"]).unwrap();
        let share = pop.speed_missing_share;
        let want = (face.sd.powi(2) + share * (1.0 - share) * face.setup_shift.powi(2)).sqrt();
        assert!((sd - want).abs() < 0.15 * want, "{sd} vs {want}");
    }

    #[test]
    fn drives_without_the_speed_sensor_carry_their_setup() {
        let pop = DriverPopulation::fitted_default().unwrap();
        let centre = DriverProfile::fitted_default().unwrap();
        let share = pop.speed_missing_share;
        assert!(share > 0.1 && share < 0.4, "fitted share {share}");
        let face = pop.spreads.iter().find(|s| s.keys == ["camera.focal_px"]).unwrap();
        assert!(face.setup_shift < -0.1, "the drives without speed were filmed with smaller faces: {}", face.setup_shift);
        let (mut lacking, mut others) = (Vec::new(), Vec::new());
        for seed in 0..2000 {
            let log = (pop.draw(&centre, seed).unwrap().camera.focal_px / centre.camera.focal_px).ln();
            if pop.lacks_speed(seed) { lacking.push(log) } else { others.push(log) }
            assert_eq!(pop.lacks_speed(seed), pop.setup_draw(seed) < share);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let got_share = lacking.len() as f64 / 2000.0;
        assert!((got_share - share).abs() < 0.03, "{got_share} vs {share}");
        // The setups sit setup_shift apart, and the centre stays the pooled fit.
        let apart = mean(&lacking) - mean(&others);
        assert!((apart - face.setup_shift).abs() < 0.03, "{apart} vs {}", face.setup_shift);
        let all: Vec<f64> = lacking.iter().chain(&others).copied().collect();
        assert!(mean(&all).abs() < 0.02, "centre moved: {}", mean(&all));
        // Without setups (an older file): no shift, nobody lacks the sensor.
        let mut flat = pop.clone();
        flat.speed_missing_share = 0.0;
        assert!((0..200).all(|s| !flat.lacks_speed(s)));
        let mut plain = flat.clone();
        plain.spreads.iter_mut().for_each(|s| s.setup_shift = 0.0);
        assert_eq!(flat.draw(&centre, 5).unwrap(), plain.draw(&centre, 5).unwrap());
    }

    #[test]
    fn a_bad_population_file_names_its_line() {
        let good = DEFAULT_POPULATION_TOML;
        let e = DriverPopulation::from_toml_str(&good.replacen("keys = [\"camera.focal_px\"]", "keys = [\"camera.focal_mm\"]", 1), "p.toml").unwrap_err();
        let line = good.lines().position(|l| l.contains("\"camera.focal_px\"")).unwrap() + 1;
        assert_eq!((e.origin.as_str(), e.line), ("p.toml", line), "{e}");
        assert!(e.message.contains("focal_mm"), "{e}");
        let e = DriverPopulation::from_toml_str(&good.replacen("kind = \"factor\"", "kind = \"double\"", 1), "p.toml").unwrap_err();
        assert!(e.line > 0 && e.to_string().starts_with("p.toml:"), "{e}");
        let e = DriverPopulation::from_toml_str(&good.replacen("speed_missing_share = ", "speed_missing_share = 1", 1), "p.toml").unwrap_err();
        let line = good.lines().position(|l| l.starts_with("speed_missing_share")).unwrap() + 1;
        assert_eq!(e.line, line, "{e}");
        assert!(e.message.contains("speed_missing_share"), "{e}");
        let e = DriverPopulation::from_toml_str(&format!("{good}\nextra = 1\n"), "p.toml").unwrap_err();
        assert!(e.line > 0 && e.message.contains("extra"), "{e}");
    }

    #[test]
    fn late_track_starts_follow_the_class_shares() {
        let mut pop = DriverPopulation::fitted_default().unwrap();
        // Every right change keeps 3 windows.
        pop.track_start.rchange = vec![0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let frame = anticipator::InsideFrame {
            landmarks_px: vec![[1.0, 2.0]; 68],
            match_prev_px: vec![[1.0, 2.0]; 68],
            match_next_px: vec![[1.0, 2.0]; 68],
            head_euler_rad: Some([0.0; 3]),
            ..Default::default()
        };
        let mut ep = Episode {
            id: "sim1_x_0_150".into(),
            source: anticipator::Source::Synthetic { scenario: "x".into(), seed: 1 },
            maneuver: Maneuver::RChange,
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: 150,
            inside: vec![frame; 151],
            outside: vec![anticipator::OutsideFrame::default(); 151],
        };
        pop.start_track_late(&mut ep, 7);
        assert_eq!(anticipator::features::episode_windows(&ep).len(), 3);
        assert!(ep.inside[..ep.first_tracked_frame].iter().all(|f| f.landmarks_px.is_empty() && f.head_euler_rad.is_none()));
        assert!(ep.validate().is_ok());
    }

    #[test]
    fn a_first_tracked_frame_leaves_the_drawn_window_count() {
        let mut rng = SplitMix64::new(3);
        for windows in 1..=FULL_WINDOWS {
            for _ in 0..50 {
                let s = first_tracked_for(windows, 150, &mut rng);
                assert_eq!(window_placement(s, 150).len(), windows, "s {s}");
            }
        }
    }
}
