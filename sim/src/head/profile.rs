//! Driver profiles: every parameter of the head model, the cue and
//! distraction processes, the cabin camera and the tracker, in one TOML file
//! (`scenarios/drivers/<name>.toml`). Every key is optional over
//! [`DriverProfile::default`]; the committed `default.toml` is fitted to the
//! real data by `b4c calibrate`.
//!
//! Angles are in the driver frame: yaw positive to the driver's left, pitch
//! positive up.

use std::path::Path;

use anticipator::Maneuver;
use serde::{Deserialize, Serialize};

use super::sample::DurationDist;
use super::target::GazeTarget;
use crate::cabin::spec::{CameraSpec, FaceSpec, TrackerSpec};

/// A profile could not be used. Displays as `file:line:column: message`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{origin}:{line}:{column}: {message}")]
pub struct ProfileError {
    pub origin: String,
    /// 1-based; 0 when the error concerns no place in the text.
    pub line: usize,
    pub column: usize,
    pub message: String,
}

/// Where the driver looks for each target, and how much one glance there
/// scatters around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Direction {
    pub yaw_rad: f64,
    pub pitch_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Targets {
    pub road: Direction,
    pub left_mirror: Direction,
    pub right_mirror: Direction,
    pub rear_mirror: Direction,
    pub left_shoulder: Direction,
    pub right_shoulder: Direction,
    pub cross_left: Direction,
    pub cross_right: Direction,
    pub passenger: Direction,
    pub infotainment: Direction,
    pub phone: Direction,
    pub scenery_left: Direction,
    pub scenery_right: Direction,
    /// Per-glance scatter of the yaw around the target (people do not hit
    /// the same angle twice).
    pub yaw_sd_rad: f64,
    pub pitch_sd_rad: f64,
}

impl Default for Targets {
    fn default() -> Self {
        let d = |yaw_rad: f64, pitch_rad: f64| Direction { yaw_rad, pitch_rad };
        Targets {
            road: d(0.0, 0.0),
            left_mirror: d(0.70, -0.05),
            right_mirror: d(-0.95, -0.10),
            rear_mirror: d(-0.35, 0.15),
            left_shoulder: d(1.30, 0.0),
            right_shoulder: d(-1.40, 0.0),
            cross_left: d(0.90, 0.0),
            cross_right: d(-0.90, 0.0),
            passenger: d(-0.80, -0.10),
            infotainment: d(-0.45, -0.45),
            phone: d(-0.10, -0.70),
            scenery_left: d(0.60, 0.05),
            scenery_right: d(-0.60, 0.05),
            yaw_sd_rad: 0.08,
            pitch_sd_rad: 0.03,
        }
    }
}

impl Targets {
    pub fn direction(&self, t: GazeTarget) -> Direction {
        match t {
            GazeTarget::Road => self.road,
            GazeTarget::LeftMirror => self.left_mirror,
            GazeTarget::RightMirror => self.right_mirror,
            GazeTarget::RearMirror => self.rear_mirror,
            GazeTarget::LeftShoulder => self.left_shoulder,
            GazeTarget::RightShoulder => self.right_shoulder,
            GazeTarget::CrossLeft => self.cross_left,
            GazeTarget::CrossRight => self.cross_right,
            GazeTarget::Passenger => self.passenger,
            GazeTarget::Infotainment => self.infotainment,
            GazeTarget::Phone => self.phone,
            GazeTarget::SceneryLeft => self.scenery_left,
            GazeTarget::SceneryRight => self.scenery_right,
        }
    }
}

/// Head motion: a second-order system toward the current target, with a
/// velocity limit, plus slow sway while fixating.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadDynamics {
    /// Undamped natural frequency; 10 rad/s settles a glance in about 0.5 s,
    /// the duration of a real head turn of 40-60 degrees.
    pub natural_frequency_rad_s: f64,
    pub damping_ratio: f64,
    /// Peak head angular speed (people rarely exceed 3-4 rad/s).
    pub max_rate_rad_s: f64,
    /// Sway: an Ornstein-Uhlenbeck drift of the fixation point.
    pub sway_sd_rad: f64,
    pub sway_time_constant_s: f64,
    /// Roll that comes with yaw (the head tilts slightly into a turn).
    pub roll_per_yaw: f64,
}

impl Default for HeadDynamics {
    fn default() -> Self {
        HeadDynamics {
            natural_frequency_rad_s: 10.0,
            damping_ratio: 0.9,
            max_rate_rad_s: 3.0,
            sway_sd_rad: 0.015,
            sway_time_constant_s: 1.5,
            roll_per_yaw: 0.05,
        }
    }
}

/// The cues before one maneuver class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CueSpec {
    /// Targets glanced at, in order, each followed by a look back at the road.
    pub sequence: Vec<GazeTarget>,
    /// Time from the first cue's onset to the maneuver start.
    pub lead_time: DurationDist,
    /// Probability that one cue of the sequence is left out.
    pub omit_probability: f64,
    /// How long each glance holds its target.
    pub fixation: DurationDist,
    /// Road fixation between two cues.
    pub gap: DurationDist,
    /// Probability that the last cue given is held until the maneuver
    /// starts (the driver keeps looking into a turn as it begins).
    pub hold_probability: f64,
}

/// Cue specs as written: every key optional, filled from the kind's default.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CueSpecFile {
    sequence: Option<Vec<GazeTarget>>,
    lead_time: Option<DurationDist>,
    omit_probability: Option<f64>,
    fixation: Option<DurationDist>,
    gap: Option<DurationDist>,
    hold_probability: Option<f64>,
}

impl CueSpecFile {
    fn over(self, d: CueSpec) -> CueSpec {
        CueSpec {
            sequence: self.sequence.unwrap_or(d.sequence),
            lead_time: self.lead_time.unwrap_or(d.lead_time),
            omit_probability: self.omit_probability.unwrap_or(d.omit_probability),
            fixation: self.fixation.unwrap_or(d.fixation),
            gap: self.gap.unwrap_or(d.gap),
            hold_probability: self.hold_probability.unwrap_or(d.hold_probability),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CuesFile {
    lchange: Option<CueSpecFile>,
    rchange: Option<CueSpecFile>,
    lturn: Option<CueSpecFile>,
    rturn: Option<CueSpecFile>,
}

impl<'de> Deserialize<'de> for Cues {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Cues, D::Error> {
        let f = CuesFile::deserialize(d)?;
        let base = Cues::default();
        let merge = |x: Option<CueSpecFile>, b: CueSpec| match x {
            Some(x) => x.over(b),
            None => b,
        };
        Ok(Cues {
            lchange: merge(f.lchange, base.lchange),
            rchange: merge(f.rchange, base.rchange),
            lturn: merge(f.lturn, base.lturn),
            rturn: merge(f.rturn, base.rturn),
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cues {
    pub lchange: CueSpec,
    pub rchange: CueSpec,
    pub lturn: CueSpec,
    pub rturn: CueSpec,
}

impl Default for Cues {
    fn default() -> Self {
        use GazeTarget::*;
        let spec = |sequence: Vec<GazeTarget>, lead_mean_s: f64| CueSpec {
            sequence,
            lead_time: DurationDist { mean_s: lead_mean_s, sd_s: 1.0, min_s: 0.8, max_s: 5.5 },
            omit_probability: 0.15,
            fixation: DurationDist { mean_s: 0.8, sd_s: 0.3, min_s: 0.3, max_s: 2.0 },
            gap: DurationDist { mean_s: 0.5, sd_s: 0.2, min_s: 0.2, max_s: 1.2 },
            hold_probability: 0.0,
        };
        Cues {
            lchange: spec(vec![LeftMirror, LeftShoulder], 3.5),
            rchange: spec(vec![RightMirror, RightShoulder], 3.5),
            lturn: spec(vec![CrossLeft, CrossRight, CrossLeft], 4.0),
            rturn: spec(vec![CrossLeft, CrossRight], 4.0),
        }
    }
}

impl Cues {
    pub fn for_maneuver(&self, m: Maneuver) -> Option<&CueSpec> {
        match m {
            Maneuver::LChange => Some(&self.lchange),
            Maneuver::RChange => Some(&self.rchange),
            Maneuver::LTurn => Some(&self.lturn),
            Maneuver::RTurn => Some(&self.rturn),
            Maneuver::EndAction => None,
        }
    }
}

/// Glances not followed by a maneuver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Distraction {
    /// Onsets per minute of eyes-on-road time (a Poisson process on the
    /// road-looking clock, so the rate is exact whatever the durations).
    pub rate_per_min: f64,
    pub duration: DurationDist,
    /// Relative weights of the distraction targets (need not sum to 1).
    pub mix: DistractionMix,
    /// How far toward its drawn direction (target plus scatter) a
    /// distraction glance turns the head: the targets' directions are shared
    /// with the maneuver cues, while glances on straight drives are smaller
    /// (fitted by `b4c calibrate`).
    pub yaw_scale: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DistractionMix {
    pub passenger: f64,
    pub infotainment: f64,
    pub phone: f64,
    pub scenery_left: f64,
    pub scenery_right: f64,
    /// Mirror checks while driving on: the glances that make lane keeping
    /// look like a lane change.
    pub left_mirror: f64,
    pub right_mirror: f64,
}

impl Default for DistractionMix {
    fn default() -> Self {
        DistractionMix {
            passenger: 0.15,
            infotainment: 0.2,
            phone: 0.1,
            scenery_left: 0.15,
            scenery_right: 0.15,
            left_mirror: 0.125,
            right_mirror: 0.125,
        }
    }
}

impl DistractionMix {
    pub fn weights(&self) -> [(GazeTarget, f64); 7] {
        [
            (GazeTarget::Passenger, self.passenger),
            (GazeTarget::Infotainment, self.infotainment),
            (GazeTarget::Phone, self.phone),
            (GazeTarget::SceneryLeft, self.scenery_left),
            (GazeTarget::SceneryRight, self.scenery_right),
            (GazeTarget::LeftMirror, self.left_mirror),
            (GazeTarget::RightMirror, self.right_mirror),
        ]
    }
}

impl Default for Distraction {
    fn default() -> Self {
        Distraction {
            rate_per_min: 2.0,
            duration: DurationDist { mean_s: 0.9, sd_s: 0.4, min_s: 0.3, max_s: 2.5 },
            mix: DistractionMix::default(),
            yaw_scale: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverProfile {
    pub name: String,
    pub head: HeadDynamics,
    pub targets: Targets,
    pub cues: Cues,
    pub distraction: Distraction,
    pub camera: CameraSpec,
    pub face: FaceSpec,
    pub tracker: TrackerSpec,
}

impl Default for DriverProfile {
    fn default() -> Self {
        DriverProfile {
            name: "builtin".into(),
            head: HeadDynamics::default(),
            targets: Targets::default(),
            cues: Cues::default(),
            distraction: Distraction::default(),
            camera: CameraSpec::default(),
            face: FaceSpec::default(),
            tracker: TrackerSpec::default(),
        }
    }
}

/// `scenarios/drivers/default.toml`, the fitted default.
pub const DEFAULT_PROFILE_TOML: &str = include_str!("../../../scenarios/drivers/default.toml");

impl DriverProfile {
    /// The committed default profile (fitted to the real data).
    pub fn fitted_default() -> Result<DriverProfile, ProfileError> {
        DriverProfile::from_toml_str(DEFAULT_PROFILE_TOML, "scenarios/drivers/default.toml")
    }

    pub fn load(path: &Path) -> Result<DriverProfile, ProfileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ProfileError {
            origin: origin.clone(),
            line: 0,
            column: 0,
            message: format!("cannot read: {e}"),
        })?;
        DriverProfile::from_toml_str(&text, &origin)
    }

    /// Parses and validates; errors name `origin`, the line and the column.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<DriverProfile, ProfileError> {
        let profile: DriverProfile = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
            ProfileError { origin: origin.into(), line, column, message: one_line(e.message()) }
        })?;
        if let Err((key, message)) = profile.validate() {
            let (line, column) = locate_key(text, &key);
            return Err(ProfileError { origin: origin.into(), line, column, message: format!("`{key}`: {message}") });
        }
        Ok(profile)
    }

    /// The profile with dotted keys set (`distraction.rate_per_min=4`,
    /// `cues.lchange.omit_probability=1`): the stress-test knobs, from a
    /// scenario or the command line. Values are TOML (`4`, `"phone"`, `[1,2]`).
    pub fn with_overrides(&self, overrides: &[(String, String)]) -> Result<DriverProfile, ProfileError> {
        let mut value = toml::Value::try_from(self).map_err(|e| ProfileError {
            origin: "profile".into(),
            line: 0,
            column: 0,
            message: e.to_string(),
        })?;
        for (key, raw) in overrides {
            let origin = format!("override {key}={raw}");
            let err = |message: String| ProfileError { origin: origin.clone(), line: 0, column: 0, message };
            let parsed: toml::Table = toml::from_str(&format!("v = {raw}"))
                .map_err(|e| err(format!("the value is not TOML: {}", one_line(e.message()))))?;
            let new = parsed.get("v").cloned().ok_or_else(|| err("no value".into()))?;
            let mut slot = &mut value;
            for part in key.split('.') {
                slot = slot
                    .as_table_mut()
                    .and_then(|t| t.get_mut(part))
                    .ok_or_else(|| err(format!("no key `{part}` in the profile")))?;
            }
            // Integers where floats are expected are what people type.
            *slot = match (&*slot, new) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (_, v) => v,
            };
            let check: DriverProfile = value.clone().try_into().map_err(|e: toml::de::Error| err(one_line(e.message())))?;
            check.validate().map_err(|(k, m)| err(format!("`{k}`: {m}")))?;
        }
        value.try_into().map_err(|e: toml::de::Error| ProfileError {
            origin: "overrides".into(),
            line: 0,
            column: 0,
            message: one_line(e.message()),
        })
    }

    pub fn to_toml(&self) -> Result<String, ProfileError> {
        toml::to_string(self).map_err(|e| ProfileError { origin: "profile".into(), line: 0, column: 0, message: e.to_string() })
    }

    /// The first unusable value: its dotted key and why.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: &str| Err((k.to_string(), m.to_string()));
        let finite_all = |k: &str, xs: &[f64]| -> Result<(), (String, String)> {
            if xs.iter().all(|x| x.is_finite()) { Ok(()) } else { bad(k, "must be finite") }
        };
        let h = &self.head;
        finite_all("head", &[h.natural_frequency_rad_s, h.damping_ratio, h.max_rate_rad_s, h.sway_sd_rad, h.sway_time_constant_s, h.roll_per_yaw])?;
        if h.natural_frequency_rad_s <= 0.0 || h.natural_frequency_rad_s > 100.0 {
            return bad("head.natural_frequency_rad_s", "must be in (0, 100]");
        }
        if h.damping_ratio <= 0.0 || h.max_rate_rad_s <= 0.0 || h.sway_time_constant_s <= 0.0 || h.sway_sd_rad < 0.0 {
            return bad("head", "damping_ratio, max_rate_rad_s and sway_time_constant_s must be positive, sway_sd_rad not negative");
        }
        let t = &self.targets;
        for g in GazeTarget::ALL {
            let d = t.direction(g);
            if !(d.yaw_rad.is_finite() && d.pitch_rad.is_finite()) || d.yaw_rad.abs() > 2.5 || d.pitch_rad.abs() > 1.5 {
                return bad(&format!("targets.{}", g.name()), "yaw must be within 2.5 rad and pitch within 1.5 rad");
            }
        }
        if !(t.yaw_sd_rad >= 0.0 && t.pitch_sd_rad >= 0.0 && t.yaw_sd_rad < 1.0 && t.pitch_sd_rad < 1.0) {
            return bad("targets.yaw_sd_rad", "spreads must be in [0, 1)");
        }
        for (name, c) in [("lchange", &self.cues.lchange), ("rchange", &self.cues.rchange), ("lturn", &self.cues.lturn), ("rturn", &self.cues.rturn)] {
            for (what, d) in [("lead_time", c.lead_time), ("fixation", c.fixation), ("gap", c.gap)] {
                if let Some(p) = d.problem() {
                    return bad(&format!("cues.{name}.{what}"), &p);
                }
            }
            if c.fixation.min_s < 0.04 {
                return bad(&format!("cues.{name}.fixation"), "min_s must be at least one frame (0.04 s)");
            }
            if !(0.0..=1.0).contains(&c.omit_probability) {
                return bad(&format!("cues.{name}.omit_probability"), "must be in [0, 1]");
            }
            if !(0.0..=1.0).contains(&c.hold_probability) {
                return bad(&format!("cues.{name}.hold_probability"), "must be in [0, 1]");
            }
        }
        let d = &self.distraction;
        if !(d.rate_per_min.is_finite() && (0.0..=120.0).contains(&d.rate_per_min)) {
            return bad("distraction.rate_per_min", "must be in [0, 120]");
        }
        if !(d.yaw_scale.is_finite() && d.yaw_scale > 0.0 && d.yaw_scale <= 2.0) {
            return bad("distraction.yaw_scale", "must be in (0, 2]");
        }
        if let Some(p) = d.duration.problem() {
            return bad("distraction.duration", &p);
        }
        if d.duration.min_s < 0.04 {
            return bad("distraction.duration", "min_s must be at least one frame (0.04 s)");
        }
        let w = d.mix.weights();
        if w.iter().any(|(_, x)| !(x.is_finite() && *x >= 0.0)) || (d.rate_per_min > 0.0 && w.iter().all(|(_, x)| *x == 0.0)) {
            return bad("distraction.mix", "weights must be finite, not negative, and not all zero");
        }
        let c = &self.camera;
        finite_all("camera", &[c.image_width_px, c.image_height_px, c.focal_px, c.distance_m, c.azimuth_rad, c.elevation_rad, c.face_centre_px[0], c.face_centre_px[1], c.frame_rate_hz])?;
        if c.image_width_px < 16.0 || c.image_height_px < 16.0 || c.focal_px <= 0.0 || c.distance_m < 0.2 || c.frame_rate_hz <= 0.0 {
            return bad("camera", "image size, focal length, distance (at least 0.2 m) and frame rate must be positive");
        }
        if c.azimuth_rad.abs() > 1.2 || c.elevation_rad.abs() > 1.0 {
            return bad("camera.azimuth_rad", "the camera must face the driver (|azimuth| <= 1.2, |elevation| <= 1.0)");
        }
        let f = &self.face;
        finite_all("face", &[f.scale, f.pivot_behind_m, f.pivot_below_m])?;
        if !(0.5..=2.0).contains(&f.scale) || !(0.0..=0.3).contains(&f.pivot_behind_m) || f.pivot_below_m.abs() > 0.3 {
            return bad("face", "scale must be in [0.5, 2], pivot_behind_m in [0, 0.3], |pivot_below_m| <= 0.3");
        }
        let r = &self.tracker;
        let mut all = vec![r.landmark_jitter_px, r.shape_jitter_px, r.shape_jitter_per_rad_px, r.lost_likelihood_mean, r.loss_rate_per_min, r.loss_yaw_rad, r.loss_rate_turned_per_min, r.likelihood_mean, r.likelihood_sd, r.likelihood_per_yaw];
        all.extend(r.euler_sd_rad);
        all.extend(r.euler_gain);
        all.extend(r.euler_offset_rad);
        all.extend(r.euler_bias_sd_rad);
        all.extend(r.euler_drift_sd_rad);
        all.push(r.euler_drift_time_constant_s);
        finite_all("tracker", &all)?;
        if [r.landmark_jitter_px, r.shape_jitter_px, r.shape_jitter_per_rad_px, r.loss_rate_per_min, r.loss_rate_turned_per_min, r.likelihood_sd].iter().any(|x| *x < 0.0)
            || r.euler_sd_rad.iter().chain(&r.euler_bias_sd_rad).chain(&r.euler_drift_sd_rad).any(|x| *x < 0.0)
        {
            return bad("tracker", "noise levels and loss rates must not be negative");
        }
        if r.loss_yaw_rad <= 0.0 {
            return bad("tracker.loss_yaw_rad", "must be positive");
        }
        if r.euler_drift_time_constant_s <= 0.0 {
            return bad("tracker.euler_drift_time_constant_s", "must be positive");
        }
        if let Some(p) = r.loss_duration.problem() {
            return bad("tracker.loss_duration", &p);
        }
        Ok(())
    }
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Best effort: the line where the last part of a dotted key is assigned
/// (after the header of its table, when the key has one).
fn locate_key(text: &str, key: &str) -> (usize, usize) {
    let parts: Vec<&str> = key.split('.').collect();
    let Some(last) = parts.last() else { return (0, 0) };
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        if trimmed.starts_with(last) && trimmed[last.len()..].trim_start().starts_with(['=', '.']) {
            return line_column(text, offset + indent);
        }
        offset += line.len();
    }
    // The key was not written: point at its table's header, if any.
    let header = format!("[{}]", parts[..parts.len().saturating_sub(1)].join("."));
    text.find(&header).map_or((0, 0), |o| line_column(text, o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_default_is_valid_and_round_trips() {
        let p = DriverProfile::default();
        assert_eq!(p.validate(), Ok(()));
        let text = p.to_toml().unwrap();
        assert_eq!(DriverProfile::from_toml_str(&text, "x").unwrap(), p);
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("a\nbc\n", 3), (2, 2));
        assert_eq!(line_column("abc", 0), (1, 1));
    }
}
