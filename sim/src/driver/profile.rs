//! Driver profiles: every parameter of the head model, the cue and
//! distraction processes, the cabin camera and the tracker, in one TOML file
//! (`scenarios/drivers/<name>.toml`). Every key is optional over
//! [`DriverProfile::default`]; the committed `default.toml` is fitted to the
//! real data by `b4c calibrate`.
//!
//! Angles are in the driver frame: yaw positive to the driver's left, pitch
//! positive up.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::cabin::spec::{CameraSpec, FaceSpec, TrackerSpec};
use crate::head::params::{Cues, Distraction, GazeParams, HeadDynamics, Targets, MAX_REPEAT_PROBABILITY};
use crate::head::GazeTarget;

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
    /// The sections the gaze planner reads.
    pub fn gaze(&self) -> GazeParams<'_> {
        GazeParams { targets: &self.targets, cues: &self.cues, distraction: &self.distraction }
    }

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

    /// The profile as a TOML value, for reading and writing numbers by key
    /// ([`number_at`]).
    pub fn to_value(&self) -> Result<toml::Value, String> {
        toml::Value::try_from(self).map_err(|e| e.to_string())
    }

    /// The profile a TOML value holds, checked.
    pub fn from_value(value: toml::Value) -> Result<DriverProfile, String> {
        let p: DriverProfile = value.try_into().map_err(|e: toml::de::Error| one_line(e.message()))?;
        p.validate().map_err(|(k, m)| format!("`{k}`: {m}"))?;
        Ok(p)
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
        if !(h.glance_speed_log_sd.is_finite() && (0.0..=2.0).contains(&h.glance_speed_log_sd)) {
            return bad("head.glance_speed_log_sd", "must be in [0, 2]");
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
            if !(c.left_yaw_scale.is_finite() && (0.1..=5.0).contains(&c.left_yaw_scale) && c.right_yaw_scale.is_finite() && (0.1..=5.0).contains(&c.right_yaw_scale)) {
                return bad(&format!("cues.{name}.left_yaw_scale / right_yaw_scale"), "must be in [0.1, 5]");
            }
            if !(0.0..=MAX_REPEAT_PROBABILITY).contains(&c.repeat_probability) {
                return bad(&format!("cues.{name}.repeat_probability"), &format!("must be in [0, {MAX_REPEAT_PROBABILITY}]"));
            }
            let w = c.sweep;
            if !(w.from_yaw_rad.abs() <= 1.5 && w.to_yaw_rad.abs() <= 1.5 && (0.0..=30.0).contains(&w.duration_s)) {
                return bad(&format!("cues.{name}.sweep"), "yaws must be within 1.5 rad and duration_s in [0, 30]");
            }
            if !w.bend_yaw_rad.iter().all(|x| x.abs() <= 1.5) {
                return bad(&format!("cues.{name}.sweep.bend_yaw_rad"), "every offset must be within 1.5 rad");
            }
        }
        let d = &self.distraction;
        if !(d.rate_per_min.is_finite() && (0.0..=120.0).contains(&d.rate_per_min)) {
            return bad("distraction.rate_per_min", "must be in [0, 120]");
        }
        if !(d.intersection_rate_factor.is_finite() && (0.0..=20.0).contains(&d.intersection_rate_factor)) {
            return bad("distraction.intersection_rate_factor", "must be in [0, 20]");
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
        if r.euler_bias_pool_rad.iter().flatten().any(|x| !(x.is_finite() && x.abs() <= std::f64::consts::PI)) {
            return bad("tracker.euler_bias_pool_rad", "every entry must be a finite angle in [-pi, pi]");
        }
        if [r.landmark_jitter_px, r.shape_jitter_px, r.shape_jitter_per_rad_px, r.loss_rate_per_min, r.loss_rate_turned_per_min, r.likelihood_sd].iter().any(|x| *x < 0.0)
            || r.euler_sd_rad.iter().chain(&r.euler_bias_sd_rad).chain(&r.euler_drift_sd_rad).any(|x| *x < 0.0)
        {
            return bad("tracker", "noise levels and loss rates must not be negative");
        }
        if r.shift_velocity_corr.is_some_and(|c| !(0.0..1.0).contains(&c)) {
            return bad("tracker.shift_velocity_corr", "must be in [0, 1)");
        }
        if r.shift_return_s.is_some_and(|t| !(t.is_finite() && (0.04..=30.0).contains(&t))) {
            return bad("tracker.shift_return_s", "must be in [0.04, 30] s");
        }
        if r.shift_drift_share.is_some_and(|f| !(0.0..=1.0).contains(&f)) {
            return bad("tracker.shift_drift_share", "must be in [0, 1]");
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

/// The number at a dotted key of a profile's TOML value; a part that is
/// a whole number indexes an array (`tracker.euler_drift_sd_rad.2`).
pub fn number_at<'v>(value: &'v mut toml::Value, key: &str) -> Result<&'v mut f64, String> {
    let mut slot = value;
    for part in key.split('.') {
        slot = match slot {
            toml::Value::Table(t) => t.get_mut(part),
            toml::Value::Array(a) => part.parse::<usize>().ok().and_then(|i| a.get_mut(i)),
            _ => None,
        }
        .ok_or_else(|| format!("no key `{part}` in the profile"))?;
    }
    match slot {
        toml::Value::Float(x) => Ok(x),
        _ => Err(format!("`{key}` is not a number")),
    }
}

pub(crate) fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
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
    fn a_bias_pool_round_trips_and_a_pool_angle_out_of_range_is_named_with_its_line() {
        let mut p = DriverProfile::default();
        p.tracker.euler_bias_pool_rad = vec![[0.1, -0.2, 0.05], [0.0, 0.3, -0.1]];
        let text = p.to_toml().unwrap();
        assert_eq!(DriverProfile::from_toml_str(&text, "x").unwrap(), p);
        let bad = text.replace("0.3, -0.1", "7.0, -0.1");
        let e = DriverProfile::from_toml_str(&bad, "x.toml").unwrap_err();
        assert!(e.message.contains("euler_bias_pool_rad"), "{}", e.message);
        let line = bad.lines().position(|l| l.contains("euler_bias_pool_rad")).map(|i| i + 1);
        assert_eq!(Some(e.line), line);
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("a\nbc\n", 3), (2, 2));
        assert_eq!(line_column("abc", 0), (1, 1));
    }
}
