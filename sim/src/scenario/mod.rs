//! Scenarios: one TOML file each, every key optional over a documented
//! default (HighwayEnv-style), validated while parsing so every error names
//! the file, line and column.
//!
//! The schema is documented in the README (section "Scenarios"); the
//! embedded [`DEFAULT_SCENARIO`] is `scenarios/default.toml`. The stress
//! knobs ([`knobs`]) are named dials over a scenario and its driver.

pub mod knobs;

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize};

use crate::ego::cruise::WanderSpec;
use crate::ego::speed_sensor::SpeedSensorSpec;
use crate::ego::turn_approach::TurnApproachSpec;

/// `scenarios/default.toml`, run when no scenario is given.
pub const DEFAULT_SCENARIO: &str = include_str!("../../../scenarios/default.toml");

/// The simulation clock: SUMO steps and outside frames at 25 Hz.
pub const STEP_S: f64 = 0.04;

/// A scenario file could not be used. Displays as `file:line:column: message`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{origin}:{line}:{column}: {message}")]
pub struct ScenarioError {
    pub origin: String,
    /// 1-based; 0 when the error concerns no place in the text.
    pub line: usize,
    pub column: usize,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Name recorded in episodes (`Source::Synthetic`).
    #[serde(deserialize_with = "de_name")]
    pub name: String,
    /// Seed of SUMO, demand and the ego's choices.
    pub seed: u64,
    /// Simulated duration in seconds.
    #[serde(deserialize_with = "de_duration")]
    pub duration_s: f64,
    /// Must be 0.04 (25 Hz, the data's frame rate); present so a file says it.
    #[serde(deserialize_with = "de_step")]
    pub step_s: f64,
    /// Driver profile of the head model (`drivers/<name>.toml`): the one
    /// driver of every drive, or with `driver_population` the centre of the
    /// population each drive draws its driver from.
    #[serde(deserialize_with = "de_name")]
    pub driver_profile: String,
    /// Population of drivers (`drivers/<name>.population.toml`) each drive
    /// draws one driver from, seeded by `seed`; absent: every drive has the
    /// profile as it is (pinned).
    #[serde(deserialize_with = "de_opt_name", skip_serializing_if = "Option::is_none")]
    pub driver_population: Option<String>,
    pub network: NetworkSpec,
    pub traffic: TrafficSpec,
    pub ego: EgoSpec,
    /// Overrides of the driver profile's values, by the profile's own keys
    /// (`[driver]` with `distraction.rate_per_min = 4`, or nested tables);
    /// checked against the profile schema while parsing.
    #[serde(skip_serializing_if = "toml::Table::is_empty")]
    pub driver: toml::Table,
    /// The directory of the scenario file (profiles are looked up in its
    /// `drivers/`); none for the embedded default.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "unnamed".into(),
            seed: 1,
            duration_s: 120.0,
            step_s: STEP_S,
            driver_profile: "default".into(),
            driver_population: None,
            network: NetworkSpec::default(),
            traffic: TrafficSpec::default(),
            ego: EgoSpec::default(),
            driver: toml::Table::new(),
            dir: None,
        }
    }
}

/// The road network: generated from parameters, or a user's `.net.xml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkSpec {
    /// `freeway`, `grid`, `mixed` (freeway with ramps into a grid) or `file`.
    pub kind: NetworkKind,
    /// For `file`: the `.net.xml`, relative to the scenario file.
    pub file: Option<PathBuf>,
    #[serde(deserialize_with = "de_lanes")]
    pub freeway_lanes: u32,
    #[serde(deserialize_with = "de_length")]
    pub freeway_length_m: f64,
    #[serde(deserialize_with = "de_speed")]
    pub freeway_speed_kmh: f64,
    /// Off-ramps of a `freeway` network (a `mixed` one has its own two).
    #[serde(deserialize_with = "de_exits")]
    pub freeway_exits: u32,
    /// Junctions per side of the grid.
    #[serde(deserialize_with = "de_grid")]
    pub grid_size: u32,
    #[serde(deserialize_with = "de_length")]
    pub grid_block_m: f64,
    #[serde(deserialize_with = "de_lanes")]
    pub grid_lanes: u32,
    #[serde(deserialize_with = "de_speed")]
    pub grid_speed_kmh: f64,
    /// Signalised grid junctions (else priority junctions).
    pub grid_traffic_lights: bool,
}

impl Default for NetworkSpec {
    fn default() -> Self {
        NetworkSpec {
            kind: NetworkKind::Mixed,
            file: None,
            freeway_lanes: 3,
            freeway_length_m: 6000.0,
            freeway_speed_kmh: 120.0,
            freeway_exits: 2,
            grid_size: 4,
            grid_block_m: 200.0,
            grid_lanes: 2,
            grid_speed_kmh: 50.0,
            grid_traffic_lights: true,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkKind {
    Freeway,
    Grid,
    Mixed,
    File,
}

/// Traffic demand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrafficSpec {
    /// Random trips between random edges, per hour (0 for none).
    #[serde(deserialize_with = "de_rate")]
    pub random_trips_per_hour: f64,
    /// Flows between two edges.
    pub flows: Vec<FlowSpec>,
    /// Each signal starts its plan at a point of its cycle drawn from the
    /// drive's seed. With the plans of the network file alone, drives of
    /// one rhythm (a scripted drive's blocks and slots) met the same
    /// lights in the same phase: six seeds of a city drive, three turns
    /// each, and not one red light.
    #[serde(skip_serializing_if = "is_false")]
    pub signals_random_start: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Default for TrafficSpec {
    fn default() -> Self {
        TrafficSpec {
            random_trips_per_hour: 600.0,
            flows: Vec::new(),
            signals_random_start: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    pub from: String,
    pub to: String,
    #[serde(deserialize_with = "de_rate")]
    pub per_hour: f64,
}

/// The ego car: where it starts, how it picks its way and maneuvers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgoSpec {
    /// Edges the ego drives first (consecutive, connected); empty: start on
    /// the network's first edge. The route continues by `policy` after them.
    pub route: Vec<String>,
    /// Lane index at the start, 0 = rightmost.
    pub start_lane: u32,
    /// Position on the first edge (m from its start).
    #[serde(deserialize_with = "de_nonneg")]
    pub start_pos_m: f64,
    #[serde(deserialize_with = "de_speed")]
    pub start_speed_kmh: f64,
    /// `sumo`: lane changes are SUMO's wishes, turns a seeded random choice
    /// at each junction; `script`: only the scripted maneuvers.
    pub policy: Policy,
    /// Seconds from an intention to the maneuver's start.
    #[serde(deserialize_with = "de_lead")]
    pub lead_time_s: f64,
    /// Seconds the lateral move of a lane change takes.
    #[serde(deserialize_with = "de_lane_change")]
    pub lane_change_s: f64,
    /// Share of junctions with a choice where the `sumo` policy turns.
    #[serde(deserialize_with = "de_share")]
    pub turn_share: f64,
    /// Scripted maneuvers (used by the `script` policy, and on top of the
    /// `sumo` policy's own).
    pub script: Vec<ScriptStep>,
    /// How the driver's desired speed drifts (`sd_ms`, `tau_s`, `smooth_s`);
    /// absent: SUMO's steady desired speed.
    #[serde(deserialize_with = "de_wander", skip_serializing_if = "Option::is_none")]
    pub speed_wander: Option<WanderSpec>,
    /// The receiver that reports the speed to the outside stream
    /// (`tick_s`, `report_after_m`, `report_after_sd_m`, `hold_ticks`,
    /// `min_move_m`; every key optional over the real data's receiver);
    /// absent: the exact speed every frame.
    #[serde(deserialize_with = "de_speed_sensor", skip_serializing_if = "Option::is_none")]
    pub speed_sensor: Option<SpeedSensorSpec>,
    /// How the driver slows for a turn ahead (`left_median_kmh`,
    /// `right_median_kmh`, `log_sd`, `hold_min_m`, `hold_max_m`,
    /// `decel_ms2`; every key optional over the real turns' fit); absent:
    /// SUMO's own approach, braking late for the junction's turn speed.
    #[serde(deserialize_with = "de_turn_approach", skip_serializing_if = "Option::is_none")]
    pub turn_approach: Option<TurnApproachSpec>,
}

impl Default for EgoSpec {
    fn default() -> Self {
        EgoSpec {
            route: Vec::new(),
            start_lane: 0,
            start_pos_m: 10.0,
            start_speed_kmh: 50.0,
            policy: Policy::Sumo,
            lead_time_s: 3.0,
            lane_change_s: 4.0,
            turn_share: 0.6,
            script: Vec::new(),
            speed_wander: None,
            speed_sensor: None,
            turn_approach: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    Sumo,
    Script,
}

/// One scripted maneuver. Lane changes start at `at_s` (the intention comes
/// `lead_time_s` earlier); a turn is decided at `at_s` and taken at the
/// first junction on the route, a lead time's drive or more ahead, where it
/// is possible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptStep {
    #[serde(deserialize_with = "de_nonneg")]
    pub at_s: f64,
    pub action: ScriptAction,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScriptAction {
    ChangeLeft,
    ChangeRight,
    TurnLeft,
    TurnRight,
}

impl Scenario {
    /// The embedded default scenario.
    pub fn default_scenario() -> Scenario {
        // The embedded file is tested; a failure here is a build defect.
        Scenario::parse(DEFAULT_SCENARIO, "scenarios/default.toml")
            .unwrap_or_else(|e| panic!("embedded default scenario: {e}"))
    }

    /// Parse and validate; `origin` names the text in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let sc: Scenario = toml::from_str(text).map_err(|e| ScenarioError::at(
            origin,
            text,
            e.span(),
            e.message(),
        ))?;
        sc.check(text, origin)?;
        Ok(sc)
    }

    /// Read, parse and validate a file; a `file` network path is resolved
    /// against the file's directory and must exist.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            origin: origin.clone(),
            line: 0,
            column: 0,
            message: format!("cannot read: {e}"),
        })?;
        let mut sc = Scenario::parse(&text, &origin)?;
        if let Some(file) = &sc.network.file {
            let resolved = match path.parent() {
                Some(dir) if file.is_relative() => dir.join(file),
                _ => file.clone(),
            };
            if !resolved.is_file() {
                return Err(ScenarioError::at_key(
                    &origin,
                    &text,
                    "file",
                    &format!("network file {} does not exist", resolved.display()),
                ));
            }
            sc.network.file = Some(resolved);
        }
        sc.dir = path.parent().map(Path::to_path_buf);
        Ok(sc)
    }

    /// Checks across fields, after the per-value checks of deserialization.
    fn check(&self, text: &str, origin: &str) -> Result<(), ScenarioError> {
        let err = |key: &str, msg: String| Err(ScenarioError::at_key(origin, text, key, &msg));
        match (self.network.kind, &self.network.file) {
            (NetworkKind::File, None) => {
                return err("kind", "network kind \"file\" needs `file = \"...net.xml\"`".into())
            }
            (k, Some(_)) if k != NetworkKind::File => {
                return err("file", "`file` is only for network kind \"file\"".into())
            }
            _ => {}
        }
        let max_lanes = match self.network.kind {
            NetworkKind::Grid => self.network.grid_lanes,
            _ => self.network.freeway_lanes.max(self.network.grid_lanes),
        };
        if self.network.kind != NetworkKind::File && self.ego.start_lane >= max_lanes {
            return err(
                "start_lane",
                format!("start_lane {} but the roads have at most {max_lanes} lanes", self.ego.start_lane),
            );
        }
        for step in &self.ego.script {
            if step.at_s >= self.duration_s {
                return err(
                    "at_s",
                    format!("script step at {} s is not before the end ({} s)", step.at_s, self.duration_s),
                );
            }
            let lane_change = matches!(step.action, ScriptAction::ChangeLeft | ScriptAction::ChangeRight);
            if lane_change && step.at_s < self.ego.lead_time_s {
                return err(
                    "at_s",
                    format!(
                        "a scripted lane change at {} s leaves no room for its intention {} s before",
                        step.at_s, self.ego.lead_time_s
                    ),
                );
            }
        }
        for flow in &self.traffic.flows {
            if flow.from.is_empty() || flow.to.is_empty() {
                return err("from", "a flow needs `from` and `to` edges".into());
            }
        }
        // Every profile has the default's keys: check the overrides on it.
        let overrides = self.driver_overrides();
        if !overrides.is_empty() {
            let base = crate::driver::DriverProfile::fitted_default().map_err(|e| ScenarioError {
                origin: origin.to_string(),
                line: 0,
                column: 0,
                message: format!("the default driver profile: {e}"),
            })?;
            for (key, value) in &overrides {
                if let Err(e) = base.with_overrides(&[(key.clone(), value.clone())]) {
                    let last = key.rsplit('.').next().unwrap_or(key);
                    let at = find_key_after(text, "[driver", last);
                    return Err(ScenarioError::at(origin, text, at.map(|o| o..o), &format!("[driver] {key}: {}", e.message)));
                }
            }
        }
        Ok(())
    }

    /// The `[driver]` table as dotted keys and TOML values, in key order.
    pub fn driver_overrides(&self) -> Vec<(String, String)> {
        fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<(String, String)>) {
            for (k, v) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                match v {
                    toml::Value::Table(inner) => walk(&key, inner, out),
                    other => out.push((key, other.to_string())),
                }
            }
        }
        let mut out = Vec::new();
        walk("", &self.driver, &mut out);
        out
    }

    /// The canonical TOML of this scenario (recorded in the run file).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

impl ScenarioError {
    fn at(origin: &str, text: &str, span: Option<Range<usize>>, message: &str) -> ScenarioError {
        let (line, column) = span.map_or((0, 0), |s| line_column(text, s.start));
        ScenarioError {
            origin: origin.to_string(),
            line,
            column,
            message: message.trim().replace('\n', " "),
        }
    }

    /// Points at the first `key =` in the text (the cross-field checks have
    /// no spans of their own).
    fn at_key(origin: &str, text: &str, key: &str, message: &str) -> ScenarioError {
        let offset = find_key(text, key);
        ScenarioError::at(origin, text, offset.map(|o| o..o), message)
    }
}

/// `key` after the first line starting with `section` (else anywhere).
fn find_key_after(text: &str, section: &str, key: &str) -> Option<usize> {
    // Offsets from the lines as they are, terminators included: `lines()`
    // drops a `\r\n` as one byte, which drifts the offset into the line
    // before and, past a multi-byte character, off a char boundary.
    let start = text.split_inclusive('\n').scan(0, |o, l| {
        let here = *o;
        *o += l.len();
        Some((here, l))
    })
    .find(|(_, l)| l.trim_start().starts_with(section))
    .map_or(0, |(o, _)| o);
    // Dotted keys (`a.b = 1`) end in `key =` too.
    let rest = &text[start.min(text.len())..];
    find_key(rest, key)
        .or_else(|| rest.find(&format!(".{key}")).map(|i| i + 1))
        .map(|o| o + start)
        .or_else(|| find_key(text, key))
}

fn find_key(text: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        // `key =` at a line start, or inside an inline table `{ key = ...`.
        if let Some(rest) = trimmed.strip_prefix(key) {
            if rest.trim_start().starts_with('=') {
                return Some(offset + indent);
            }
        }
        for (i, _) in line.match_indices(key) {
            let before = line[..i].trim_end();
            let after = line[i + key.len()..].trim_start();
            if (before.ends_with('{') || before.ends_with(',')) && after.starts_with('=') {
                return Some(offset + i);
            }
        }
        offset += line.len();
    }
    None
}

/// 1-based line and column (in characters) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let mut start = offset;
    while !text.is_char_boundary(start) {
        start -= 1;
    }
    let before = &text[..start];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

// --- per-value checks: errors raised here carry the value's span ---------

fn ranged<'de, D: Deserializer<'de>>(d: D, lo: f64, hi: f64, what: &str) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if !(v.is_finite() && v >= lo && v <= hi) {
        return Err(serde::de::Error::custom(format!("{what} must be between {lo} and {hi}, got {v}")));
    }
    Ok(v)
}

fn ranged_u32<'de, D: Deserializer<'de>>(d: D, lo: u32, hi: u32, what: &str) -> Result<u32, D::Error> {
    let v = i64::deserialize(d)?;
    if v < i64::from(lo) || v > i64::from(hi) {
        return Err(serde::de::Error::custom(format!("{what} must be between {lo} and {hi}, got {v}")));
    }
    Ok(v as u32)
}

fn de_duration<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 1.0, 86_400.0, "duration_s")
}
fn de_step<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if v != STEP_S {
        return Err(serde::de::Error::custom(format!(
            "step_s must be {STEP_S} (25 Hz, the frame rate of the data), got {v}"
        )));
    }
    Ok(v)
}
fn de_length<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 50.0, 50_000.0, "a length in metres")
}
fn de_speed<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 0.0, 250.0, "a speed in km/h")
}
fn de_nonneg<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 0.0, 1e7, "the value")
}
fn de_rate<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 0.0, 20_000.0, "a rate per hour")
}
fn de_lead<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 0.5, 10.0, "lead_time_s")
}
fn de_lane_change<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 1.5, 10.0, "lane_change_s")
}
fn de_share<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    ranged(d, 0.0, 1.0, "turn_share")
}
fn de_wander<'de, D: Deserializer<'de>>(d: D) -> Result<Option<WanderSpec>, D::Error> {
    let w = WanderSpec::deserialize(d)?;
    w.check().map_err(serde::de::Error::custom)?;
    Ok(Some(w))
}
fn de_speed_sensor<'de, D: Deserializer<'de>>(d: D) -> Result<Option<SpeedSensorSpec>, D::Error> {
    let s = SpeedSensorSpec::deserialize(d)?;
    s.check().map_err(serde::de::Error::custom)?;
    Ok(Some(s))
}
fn de_turn_approach<'de, D: Deserializer<'de>>(d: D) -> Result<Option<TurnApproachSpec>, D::Error> {
    let s = TurnApproachSpec::deserialize(d)?;
    s.check().map_err(serde::de::Error::custom)?;
    Ok(Some(s))
}
fn de_lanes<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    ranged_u32(d, 1, 6, "a lane count")
}
fn de_exits<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    ranged_u32(d, 0, 10, "freeway_exits")
}
fn de_grid<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    ranged_u32(d, 2, 12, "grid_size")
}
fn de_name<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    let s = String::deserialize(d)?;
    let ok = !s.is_empty()
        && s.len() <= 64
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.');
    if !ok {
        return Err(serde::de::Error::custom(format!(
            "{s:?}: names are 1 to 64 characters of letters, digits, '-' and '.'"
        )));
    }
    Ok(s)
}

fn de_opt_name<'de, D: Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    de_name(d).map(Some)
}

impl fmt::Display for NetworkKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            NetworkKind::Freeway => "freeway",
            NetworkKind::Grid => "grid",
            NetworkKind::Mixed => "mixed",
            NetworkKind::File => "file",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scenario_parses() {
        let sc = Scenario::default_scenario();
        assert!(sc.duration_s >= 590.0);
        assert_eq!(sc.network.kind, NetworkKind::Mixed);
    }

    #[test]
    fn errors_name_line_and_column() {
        let text = "name = \"x\"\nduration_s = -3\n";
        let e = Scenario::parse(text, "a.toml").unwrap_err();
        assert_eq!((e.line, e.column), (2, 14), "{e}");
        assert!(e.to_string().starts_with("a.toml:2:14: "), "{e}");

        let e = Scenario::parse("[ego]\npolicy = \"wild\"\n", "b.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        let e = Scenario::parse("[network]\nlanes = 3\n", "c.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        assert!(e.message.contains("lanes"), "{e}");
        let e = Scenario::parse("step_s = 0.1\n", "d.toml").unwrap_err();
        assert!(e.message.contains("25 Hz"), "{e}");
        let e = Scenario::parse("[network]\nkind = \"file\"\n", "e.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        let e = Scenario::parse(
            "duration_s = 60\n[[ego.script]]\nat_s = 80\naction = \"turn_left\"\n",
            "f.toml",
        )
        .unwrap_err();
        assert_eq!((e.line, e.column), (3, 1), "{e}");
    }

    #[test]
    fn a_speed_sensor_parses_over_its_defaults_round_trips_and_is_checked() {
        let sc = Scenario::parse("[ego.speed_sensor]\nreport_after_m = 40\n", "s.toml").unwrap();
        let s = sc.ego.speed_sensor.expect("sensor");
        assert_eq!((s.tick_s, s.report_after_m, s.hold_ticks), (1.2, 40.0, 2));
        assert_eq!(Scenario::parse(&sc.to_toml(), "again.toml").unwrap(), sc);
        let e = Scenario::parse("name = \"x\"\n[ego.speed_sensor]\ntick_s = 0\n", "bad.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        assert!(e.message.contains("tick_s"), "{e}");
        let e = Scenario::parse("[ego.speed_sensor]\nhold = 2\n", "unknown.toml").unwrap_err();
        assert!(e.message.contains("hold"), "{e}");
    }

    #[test]
    fn a_turn_approach_parses_over_its_defaults_round_trips_and_is_checked() {
        let sc = Scenario::parse("[ego.turn_approach]\nleft_median_kmh = 12\n", "s.toml").unwrap();
        let a = sc.ego.turn_approach.expect("approach");
        assert_eq!((a.left_median_kmh, a.right_median_kmh, a.decel_ms2), (12.0, 30.0, 1.0));
        assert_eq!(Scenario::parse(&sc.to_toml(), "again.toml").unwrap(), sc);
        assert!(Scenario::parse("name = \"x\"\n", "plain.toml").unwrap().ego.turn_approach.is_none());
        let e = Scenario::parse("name = \"x\"\n[ego.turn_approach]\nhold_min_m = 60\n", "bad.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        assert!(e.message.contains("hold_min_m"), "{e}");
        let e = Scenario::parse("[ego.turn_approach]\nspeed = 2\n", "unknown.toml").unwrap_err();
        assert!(e.message.contains("speed"), "{e}");
    }

    #[test]
    fn a_speed_wander_and_random_signals_parse_round_trip_and_are_checked() {
        let text = "[traffic]\nsignals_random_start = true\n[ego.speed_wander]\nsd_ms = 2.5\ntau_s = 5\n";
        let sc = Scenario::parse(text, "w.toml").unwrap();
        assert!(sc.traffic.signals_random_start);
        let w = sc.ego.speed_wander.expect("wander");
        assert_eq!((w.sd_ms, w.tau_s, w.smooth_s, w.response_s), (2.5, 5.0, 0.7, 1.2));
        assert_eq!(Scenario::parse(&sc.to_toml(), "again.toml").unwrap(), sc);
        // Absent, they stay out of the canonical text (older datasets' scenarios read the same).
        let plain = Scenario::default_scenario().to_toml();
        assert!(!plain.contains("speed_wander") && !plain.contains("signals_random_start"), "{plain}");
        let e = Scenario::parse("name = \"x\"\n[ego.speed_wander]\nsd_ms = -1\ntau_s = 5\n", "bad.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        assert!(e.message.contains("sd_ms"), "{e}");
        let e = Scenario::parse("[ego.speed_wander]\nsd_ms = 1\n", "short.toml").unwrap_err();
        assert!(e.message.contains("tau_s"), "{e}");
        let e = Scenario::parse("[ego.speed_wander]\nsd_ms = 1\ntau_s = 5\nfree_accel_ms2 = 9\n", "fast.toml").unwrap_err();
        assert!(e.message.contains("free_accel_ms2"), "{e}");
    }

    #[test]
    fn a_bad_driver_override_after_crlf_lines_is_placed_without_panic() {
        // Fuzz crasher (fuzz/artifacts/scenario_toml): CRLF lines with
        // multi-byte text before `[driver]` once sliced `text` mid-character.
        let text = "#\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\r\n".repeat(3) + "[driver]\r\ndistraction.no_key = 4\r\n";
        let e = Scenario::parse(&text, "crlf.toml").unwrap_err();
        assert_eq!((e.line, e.column), (5, 13), "{e}");
        assert!(e.message.contains("distraction.no_key"), "{e}");
    }

    #[test]
    fn driver_overrides_are_checked_with_a_place() {
        let sc = Scenario::parse("[driver]\ndistraction.rate_per_min = 4\n", "g.toml").unwrap();
        assert_eq!(sc.driver_overrides(), vec![("distraction.rate_per_min".to_string(), "4".to_string())]);
        let e = Scenario::parse("name = \"x\"\n[driver]\ndistraction.no_key = 4\n", "h.toml").unwrap_err();
        assert_eq!(e.line, 3, "{e}");
        assert!(e.message.contains("no_key"), "{e}");
        let e = Scenario::parse("[driver]\ndistraction.rate_per_min = \"often\"\n", "i.toml").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
    }

    /// Mutations of the default scenario (every prefix, and every byte
    /// replaced by a few troublemakers) give a scenario or an error with a
    /// place, never a panic.
    #[test]
    fn mutated_scenarios_never_panic() {
        let text = DEFAULT_SCENARIO;
        let bytes = text.as_bytes();
        let mut checked = 0;
        for cut in (0..bytes.len()).step_by(7) {
            if let Ok(prefix) = std::str::from_utf8(&bytes[..cut]) {
                let _ = Scenario::parse(prefix, "m.toml");
                checked += 1;
            }
        }
        for i in (0..bytes.len()).step_by(3) {
            for b in [b'"', b'=', b'[', b'-', b'9', b'\n', b'x', b'.'] {
                let mut m = bytes.to_vec();
                m[i] = b;
                if let Ok(s) = std::str::from_utf8(&m) {
                    if let Err(e) = Scenario::parse(s, "m.toml") {
                        assert!(!e.message.is_empty());
                        assert!(!e.to_string().contains('\n'), "{e}");
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000);
    }
}
