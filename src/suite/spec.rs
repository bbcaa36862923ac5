//! Suite files (`scenarios/suites/*.toml`): cases (a scenario, its seeds,
//! overrides) and metric bounds, validated while parsing so every error
//! names `file:line:column`, as scenario files do.
//!
//! ```toml
//! [defaults]                 # optional, for every case
//! duration_s = 90
//! knobs = { "tracker-noise" = 1.0 }
//!
//! [bounds]                   # checked on every run of every case
//! ego_collisions = "<= 0"
//!
//! [[case]]
//! name = "mixed"             # optional: the scenario's file stem
//! scenario = "default"       # or a path relative to this file
//! seeds = [1, 2]
//! [case.bounds]              # checked on this case's runs only
//! "maneuvers.rchange" = ">= 1"
//! "anticipator.f1" = [">= 0.2", "<= 1"]
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use sim::scenario::knobs::{Knob, KnobSetting};
use toml::Spanned;

use super::metrics;

/// A suite file could not be used. Displays as `file:line:column: message`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError {
    pub origin: String,
    /// 1-based; 0 when the error concerns no place in the text.
    pub line: usize,
    pub column: usize,
    pub message: String,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: {}", self.origin, self.line, self.column, self.message)
    }
}

impl std::error::Error for SpecError {}

impl SpecError {
    fn at(origin: &str, text: &str, span: Option<Range<usize>>, message: impl Into<String>) -> SpecError {
        let (line, column) = span.map_or((0, 0), |s| line_col(text, s.start));
        SpecError { origin: origin.to_string(), line, column, message: message.into() }
    }
}

/// 1-based line and column (in characters) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    AtLeast,
    AtMost,
}

impl Op {
    pub fn symbol(self) -> &'static str {
        match self {
            Op::AtLeast => ">=",
            Op::AtMost => "<=",
        }
    }
}

/// `>= value` or `<= value`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    pub op: Op,
    pub value: f64,
}

impl Bound {
    pub fn holds(self, x: f64) -> bool {
        match self.op {
            Op::AtLeast => x >= self.value,
            Op::AtMost => x <= self.value,
        }
    }

    pub fn parse(s: &str) -> Result<Bound, String> {
        let s = s.trim();
        let (op, rest) = if let Some(r) = s.strip_prefix(">=") {
            (Op::AtLeast, r)
        } else if let Some(r) = s.strip_prefix("<=") {
            (Op::AtMost, r)
        } else {
            return Err(format!("bound `{s}` must start with `>=` or `<=`"));
        };
        let value: f64 = rest.trim().parse().map_err(|_| format!("bound `{s}`: `{}` is not a number", rest.trim()))?;
        if !value.is_finite() {
            return Err(format!("bound `{s}` is not finite"));
        }
        Ok(Bound { op, value })
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.op.symbol(), self.value)
    }
}

/// Where a bound is written, so bless can rewrite it in place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// The top-level `[bounds]`: every run.
    Suite,
    /// `[case.bounds]` of the case at this index.
    Case(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub struct BoundSpec {
    pub scope: Scope,
    pub metric: String,
    /// Position in the value's array, `None` for a single string.
    pub index: Option<usize>,
    pub bound: Bound,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioRef {
    /// The embedded default scenario (`b4c run` without a file).
    Default,
    /// A scenario file, resolved against the suite's directory.
    File(PathBuf),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub name: String,
    pub scenario: ScenarioRef,
    pub seeds: Vec<u64>,
    pub duration_s: Option<f64>,
    pub knobs: Vec<KnobSetting>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Suite {
    pub name: String,
    pub path: PathBuf,
    pub cases: Vec<Case>,
    pub bounds: Vec<BoundSpec>,
}

impl Suite {
    /// The bounds that apply to runs of case `case`: the suite's, then the
    /// case's own (both are checked).
    pub fn bounds_for(&self, case: usize) -> impl Iterator<Item = &BoundSpec> {
        self.bounds.iter().filter(move |b| b.scope == Scope::Suite || b.scope == Scope::Case(case))
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawBound {
    One(String),
    Many(Vec<String>),
}

type RawBounds = BTreeMap<Spanned<String>, Spanned<RawBound>>;
type RawKnobs = BTreeMap<Spanned<String>, Spanned<f64>>;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawDefaults {
    duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    knobs: RawKnobs,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: Option<Spanned<String>>,
    scenario: Spanned<String>,
    seeds: Spanned<Vec<u64>>,
    duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    knobs: RawKnobs,
    #[serde(default)]
    bounds: RawBounds,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: Option<Spanned<String>>,
    #[serde(default)]
    defaults: RawDefaults,
    #[serde(default)]
    bounds: RawBounds,
    #[serde(default)]
    case: Vec<Spanned<RawCase>>,
}

fn valid_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

struct Ctx<'a> {
    origin: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn err<T>(&self, span: Range<usize>, msg: impl Into<String>) -> Result<T, SpecError> {
        Err(SpecError::at(self.origin, self.text, Some(span), msg))
    }

    fn duration(&self, d: &Option<Spanned<f64>>) -> Result<Option<f64>, SpecError> {
        match d {
            // The same range `b4c run --duration-s` accepts.
            Some(d) if !(d.get_ref().is_finite() && (1.0..=86_400.0).contains(d.get_ref())) => {
                self.err(d.span(), "duration_s must be between 1 and 86400")
            }
            Some(d) => Ok(Some(*d.get_ref())),
            None => Ok(None),
        }
    }

    fn knobs(&self, raw: &RawKnobs) -> Result<Vec<KnobSetting>, SpecError> {
        raw.iter()
            .map(|(k, v)| {
                let knob: Knob = k.get_ref().parse().or_else(|e: sim::scenario::knobs::KnobError| self.err(k.span(), e.to_string()))?;
                KnobSetting::new(knob, *v.get_ref()).or_else(|e| self.err(v.span(), e.to_string()))
            })
            .collect()
    }

    fn bounds(&self, raw: &RawBounds, scope: Scope, out: &mut Vec<BoundSpec>) -> Result<(), SpecError> {
        for (metric, value) in raw {
            let name = metric.get_ref();
            if metrics::lookup(name).is_none() {
                return self.err(metric.span(), format!("unknown metric `{name}`; the metrics are {}", metrics::known_names()));
            }
            let items: Vec<(Option<usize>, &String)> = match value.get_ref() {
                RawBound::One(s) => vec![(None, s)],
                RawBound::Many(v) if v.is_empty() => return self.err(value.span(), "an empty list of bounds"),
                RawBound::Many(v) => v.iter().enumerate().map(|(i, s)| (Some(i), s)).collect(),
            };
            for (index, s) in items {
                let bound = Bound::parse(s).or_else(|m| self.err(value.span(), format!("{name}: {m}")))?;
                out.push(BoundSpec { scope, metric: name.clone(), index, bound });
            }
        }
        Ok(())
    }
}

impl Suite {
    /// Parse and validate; `path` names the text in errors and resolves
    /// relative scenario paths.
    pub fn parse(text: &str, path: &Path) -> Result<Suite, SpecError> {
        let origin = path.display().to_string();
        let cx = Ctx { origin: &origin, text };
        let raw: RawSuite = toml::from_str(text).map_err(|e| SpecError::at(&origin, text, e.span(), e.message()))?;
        let name = match &raw.name {
            Some(n) if !valid_name(n.get_ref()) => return cx.err(n.span(), "name: letters, digits, `-`, `_`, `.` only"),
            Some(n) => n.get_ref().clone(),
            None => path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "suite".into()),
        };
        if raw.case.is_empty() {
            return Err(SpecError { origin, line: 0, column: 0, message: "a suite needs at least one [[case]]".into() });
        }
        let default_duration = cx.duration(&raw.defaults.duration_s)?;
        let default_knobs = cx.knobs(&raw.defaults.knobs)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut bounds = Vec::new();
        cx.bounds(&raw.bounds, Scope::Suite, &mut bounds)?;
        let mut cases: Vec<Case> = Vec::new();
        for (i, rc) in raw.case.iter().enumerate() {
            let rc = rc.get_ref();
            let scenario = if rc.scenario.get_ref() == "default" {
                ScenarioRef::Default
            } else {
                let file = dir.join(rc.scenario.get_ref());
                if !file.is_file() {
                    return cx.err(rc.scenario.span(), format!("scenario file {} does not exist", file.display()));
                }
                ScenarioRef::File(file)
            };
            let name = match &rc.name {
                Some(n) if !valid_name(n.get_ref()) => return cx.err(n.span(), "name: letters, digits, `-`, `_`, `.` only"),
                Some(n) => n.get_ref().clone(),
                None => match &scenario {
                    ScenarioRef::Default => "default".to_string(),
                    ScenarioRef::File(f) => f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
                },
            };
            let name_span = rc.name.as_ref().map_or(rc.scenario.span(), |n| n.span());
            if !valid_name(&name) {
                return cx.err(name_span, format!("case name `{name}`: letters, digits, `-`, `_`, `.` only (give `name`)"));
            }
            if cases.iter().any(|c| c.name == name) {
                return cx.err(name_span, format!("a second case named `{name}` (give each case its own `name`)"));
            }
            let seeds = rc.seeds.get_ref().clone();
            if seeds.is_empty() {
                return cx.err(rc.seeds.span(), "seeds: at least one seed");
            }
            if let Some(dup) = seeds.iter().enumerate().find(|(j, s)| seeds[..*j].contains(s)) {
                return cx.err(rc.seeds.span(), format!("seed {} is listed twice", dup.1));
            }
            let mut knobs = default_knobs.clone();
            for k in cx.knobs(&rc.knobs)? {
                // The case's value replaces the default's for the same knob.
                knobs.retain(|d| d.knob != k.knob);
                knobs.push(k);
            }
            knobs.sort_by_key(|k| k.knob);
            cx.bounds(&rc.bounds, Scope::Case(i), &mut bounds)?;
            let duration_s = cx.duration(&rc.duration_s)?.or(default_duration);
            cases.push(Case { name, scenario, seeds, duration_s, knobs });
        }
        Ok(Suite { name, path: path.to_path_buf(), cases, bounds })
    }

    pub fn load(path: &Path) -> Result<Suite, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|e| SpecError {
            origin: path.display().to_string(),
            line: 0,
            column: 0,
            message: format!("cannot read: {e}"),
        })?;
        Suite::parse(&text, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Suite, SpecError> {
        Suite::parse(text, Path::new("t.toml"))
    }

    const OK: &str = r#"
[defaults]
duration_s = 60
knobs = { "cue-lead-s" = 2 }

[bounds]
ego_collisions = "<= 0"

[[case]]
scenario = "default"
seeds = [1, 2]
knobs = { "cue-lead" = 3.5, "tracker-noise" = 1 }
[case.bounds]
"maneuvers.rchange" = ">= 1"
"anticipator.f1" = [">= 0.2", "<= 1"]
"#;

    #[test]
    fn parses_a_suite() {
        let s = parse(OK).unwrap();
        assert_eq!(s.name, "t");
        assert_eq!(s.cases.len(), 1);
        let c = &s.cases[0];
        assert_eq!((c.name.as_str(), c.seeds.as_slice(), c.duration_s), ("default", &[1u64, 2][..], Some(60.0)));
        assert_eq!(c.knobs.len(), 2);
        assert_eq!(c.knobs[0], KnobSetting { knob: Knob::CueLeadS, value: 3.5 });
        assert_eq!(s.bounds.len(), 4);
        assert_eq!(s.bounds_for(0).count(), 4);
        let f1: Vec<_> = s.bounds.iter().filter(|b| b.metric == "anticipator.f1").collect();
        assert_eq!(f1[1].index, Some(1));
        assert_eq!(f1[1].bound, Bound { op: Op::AtMost, value: 1.0 });
    }

    #[test]
    fn errors_name_line_and_column() {
        let cases = [
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\n[case.bounds]\nvehicls = \">= 1\"\n", 5, 1, "unknown metric"),
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\n[case.bounds]\nvehicles = \"> 1\"\n", 5, 12, "must start with"),
            ("[[case]]\nscenario = \"default\"\nseeds = []\n", 3, 9, "at least one seed"),
            ("[[case]]\nscenario = \"nope.toml\"\nseeds = [1]\n", 2, 12, "does not exist"),
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\nknobs = { \"cue-lead-s\" = 99 }\n", 4, 26, "outside"),
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\nknobs = { wobble = 1 }\n", 4, 11, "unknown knob"),
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\ncolour = 3\n", 4, 1, "unknown field"),
            ("[[case]]\nscenario = \"default\"\nseeds = [1]\n[[case]]\nscenario = \"default\"\nseeds = [2]\n", 5, 12, "second case"),
        ];
        for (text, line, column, what) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!((e.line, e.column), (line, column), "{e}");
            assert!(e.message.contains(what), "{e}");
            assert!(e.to_string().starts_with(&format!("t.toml:{line}:{column}: ")), "{e}");
        }
        assert!(parse("name = \"x\"\n").unwrap_err().message.contains("at least one [[case]]"));
    }

    #[test]
    fn bounds_hold() {
        assert!(Bound::parse(">= 1").unwrap().holds(1.0));
        assert!(!Bound::parse("<=0").unwrap().holds(0.5));
        assert!(Bound::parse("= 1").is_err());
        assert!(Bound::parse(">= inf").is_err());
    }
}
