//! The stress-test knobs: a few named dials over the driver profile and the
//! scenario (`cue-lead-s=2.5`, `distraction-rate-per-min=4`), the same names
//! on `b4c run --set`, `b4c generate --set` and `b4c stress --sweep`.
//!
//! A knob is a shorthand: each one writes several profile or scenario
//! values at once (every cue kind's lead time, every tracker noise), so a
//! sweep moves one thing a reader can name. Finer control stays with the
//! profile's dotted-key overrides.

use std::fmt;
use std::str::FromStr;

use crate::head::sample::DurationDist;
use crate::driver::DriverProfile;
use super::Scenario;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Knob {
    /// Mean lead time of every cue sequence before its maneuver (s).
    CueLeadS,
    /// Probability that each cue of a sequence is left out.
    CueOmitP,
    /// Distraction glances per minute.
    DistractionRatePerMin,
    /// Mean duration of one distraction glance (s).
    DistractionDurationS,
    /// Factor on every tracker noise (landmark and shape jitter, pose
    /// noise, loss rates); 1 is the profile as fitted.
    TrackerNoise,
    /// Factor on the traffic demand (random trips and every flow).
    TrafficDensity,
}

impl Knob {
    pub const ALL: [Knob; 6] = [
        Knob::CueLeadS,
        Knob::CueOmitP,
        Knob::DistractionRatePerMin,
        Knob::DistractionDurationS,
        Knob::TrackerNoise,
        Knob::TrafficDensity,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Knob::CueLeadS => "cue-lead-s",
            Knob::CueOmitP => "cue-omit-p",
            Knob::DistractionRatePerMin => "distraction-rate-per-min",
            Knob::DistractionDurationS => "distraction-duration-s",
            Knob::TrackerNoise => "tracker-noise",
            Knob::TrafficDensity => "traffic-density",
        }
    }

    /// Accepted aliases besides [`Knob::name`]: the short forms the issue
    /// texts and users write (`cue-lead`, `distraction-rate`).
    fn aliases(self) -> &'static [&'static str] {
        match self {
            Knob::CueLeadS => &["cue-lead"],
            Knob::CueOmitP => &["cue-omit", "cue-omission"],
            Knob::DistractionRatePerMin => &["distraction-rate"],
            Knob::DistractionDurationS => &["distraction-duration"],
            Knob::TrackerNoise => &[],
            Knob::TrafficDensity => &["density"],
        }
    }

    /// The closed range of values the knob takes.
    pub fn range(self) -> (f64, f64) {
        match self {
            Knob::CueLeadS => (0.0, 10.0),
            Knob::CueOmitP => (0.0, 1.0),
            Knob::DistractionRatePerMin => (0.0, 120.0),
            Knob::DistractionDurationS => (0.04, 30.0),
            Knob::TrackerNoise => (0.0, 20.0),
            Knob::TrafficDensity => (0.0, 10.0),
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            Knob::CueLeadS | Knob::DistractionDurationS => "s",
            Knob::CueOmitP => "probability",
            Knob::DistractionRatePerMin => "per min",
            Knob::TrackerNoise | Knob::TrafficDensity => "factor",
        }
    }
}

impl fmt::Display for Knob {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KnobError {
    #[error("unknown knob `{0}`; the knobs are {known}", known = Knob::ALL.map(Knob::name).join(", "))]
    Unknown(String),
    #[error("`{0}`: expected KNOB=VALUE")]
    Syntax(String),
    #[error("{knob}: `{value}` is not a number")]
    NotANumber { knob: Knob, value: String },
    #[error("{knob}: {value} is outside [{lo}, {hi}] ({unit})")]
    OutOfRange { knob: Knob, value: f64, lo: f64, hi: f64, unit: &'static str },
    #[error("{knob}: the resulting driver profile is invalid: `{key}` {message}")]
    Profile { knob: Knob, key: String, message: String },
}

impl FromStr for Knob {
    type Err = KnobError;
    fn from_str(s: &str) -> Result<Knob, KnobError> {
        let s = s.trim();
        Knob::ALL
            .into_iter()
            .find(|k| k.name() == s || k.aliases().contains(&s))
            .ok_or_else(|| KnobError::Unknown(s.to_string()))
    }
}

/// One knob at one value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnobSetting {
    pub knob: Knob,
    pub value: f64,
}

impl KnobSetting {
    pub fn new(knob: Knob, value: f64) -> Result<KnobSetting, KnobError> {
        let (lo, hi) = knob.range();
        if !(value.is_finite() && (lo..=hi).contains(&value)) {
            return Err(KnobError::OutOfRange { knob, value, lo, hi, unit: knob.unit() });
        }
        Ok(KnobSetting { knob, value })
    }
}

impl fmt::Display for KnobSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.knob, self.value)
    }
}

impl FromStr for KnobSetting {
    type Err = KnobError;
    /// `KNOB=VALUE`, e.g. `cue-lead-s=2.5`.
    fn from_str(s: &str) -> Result<KnobSetting, KnobError> {
        let (k, v) = s.split_once('=').ok_or_else(|| KnobError::Syntax(s.to_string()))?;
        let knob: Knob = k.parse()?;
        let value: f64 = v.trim().parse().map_err(|_| KnobError::NotANumber { knob, value: v.trim().to_string() })?;
        KnobSetting::new(knob, value)
    }
}

/// A lead-time distribution moved to `mean_s`, its spread kept and its
/// bounds following the mean, so a sweep shifts the glances without
/// reshaping them.
/// `floor_s` is the least the profile accepts (one frame for a glance).
fn shifted(d: DurationDist, mean_s: f64, floor_s: f64) -> DurationDist {
    let below = (d.mean_s - d.min_s).max(0.0);
    let above = (d.max_s - d.mean_s).max(0.0);
    let mean_s = mean_s.max(floor_s);
    DurationDist { mean_s, sd_s: d.sd_s, min_s: (mean_s - below).max(floor_s), max_s: mean_s + above }
}

/// Applies `settings` in order (a later setting of the same knob wins):
/// scenario knobs in place, profile knobs on a copy of `profile`, which is
/// returned validated.
pub fn apply(settings: &[KnobSetting], scenario: &mut Scenario, profile: &DriverProfile) -> Result<DriverProfile, KnobError> {
    let mut p = profile.clone();
    for s in settings {
        let v = s.value;
        match s.knob {
            Knob::CueLeadS => {
                for c in [&mut p.cues.lchange, &mut p.cues.rchange, &mut p.cues.lturn, &mut p.cues.rturn] {
                    c.lead_time = shifted(c.lead_time, v, 0.0);
                }
            }
            Knob::CueOmitP => {
                for c in [&mut p.cues.lchange, &mut p.cues.rchange, &mut p.cues.lturn, &mut p.cues.rturn] {
                    c.omit_probability = v;
                }
            }
            Knob::DistractionRatePerMin => p.distraction.rate_per_min = v,
            Knob::DistractionDurationS => p.distraction.duration = shifted(p.distraction.duration, v, 0.04),
            Knob::TrackerNoise => {
                // Relative to the fitted profile, not compounding across
                // repeated settings: scale the caller's values.
                let base = &profile.tracker;
                let t = &mut p.tracker;
                t.landmark_jitter_px = base.landmark_jitter_px * v;
                t.shape_jitter_px = base.shape_jitter_px * v;
                t.loss_rate_per_min = base.loss_rate_per_min * v;
                t.loss_rate_turned_per_min = base.loss_rate_turned_per_min * v;
                for i in 0..3 {
                    t.euler_sd_rad[i] = base.euler_sd_rad[i] * v;
                }
            }
            Knob::TrafficDensity => {
                let t = &mut scenario.traffic;
                t.random_trips_per_hour *= v;
                for f in &mut t.flows {
                    f.per_hour *= v;
                }
            }
        }
        if let Err((key, message)) = p.validate() {
            return Err(KnobError::Profile { knob: s.knob, key, message });
        }
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_aliases_and_rejects_bad_input() {
        let s: KnobSetting = "cue-lead=2.5".parse().unwrap();
        assert_eq!(s, KnobSetting { knob: Knob::CueLeadS, value: 2.5 });
        assert_eq!("distraction-rate-per-min=4".parse::<KnobSetting>().unwrap().knob, Knob::DistractionRatePerMin);
        for bad in ["cue-lead", "nope=1", "cue-omit-p=1.5", "cue-lead-s=abc", "tracker-noise=NaN", "=3", ""] {
            assert!(bad.parse::<KnobSetting>().is_err(), "{bad} parsed");
        }
        for k in Knob::ALL {
            assert_eq!(k.name().parse::<Knob>().unwrap(), k);
        }
    }

    #[test]
    fn knobs_move_what_they_name() {
        let profile = DriverProfile::default();
        let mut sc = Scenario::default_scenario();
        let trips_before = sc.traffic.random_trips_per_hour;
        let settings: Vec<KnobSetting> = ["cue-lead-s=5", "cue-omit-p=1", "distraction-rate-per-min=6", "tracker-noise=2", "traffic-density=0.5"]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        let p = apply(&settings, &mut sc, &profile).unwrap();
        for c in [&p.cues.lchange, &p.cues.rchange, &p.cues.lturn, &p.cues.rturn] {
            assert_eq!(c.lead_time.mean_s, 5.0);
            assert!(c.lead_time.min_s <= 5.0 && c.lead_time.max_s >= 5.0);
            assert_eq!(c.omit_probability, 1.0);
        }
        assert_eq!(p.distraction.rate_per_min, 6.0);
        assert_eq!(p.tracker.landmark_jitter_px, 2.0 * profile.tracker.landmark_jitter_px);
        assert_eq!(sc.traffic.random_trips_per_hour, 0.5 * trips_before);
        // Short glances keep their one-frame floor.
        let short = [KnobSetting::new(Knob::DistractionDurationS, 0.5).unwrap()];
        let p = apply(&short, &mut Scenario::default_scenario(), &profile).unwrap();
        assert_eq!(p.distraction.duration.mean_s, 0.5);
        assert!(p.distraction.duration.min_s >= 0.04);
        // Repeating a factor knob does not compound.
        let twice = [KnobSetting::new(Knob::TrackerNoise, 3.0).unwrap(), KnobSetting::new(Knob::TrackerNoise, 3.0).unwrap()];
        let p = apply(&twice, &mut Scenario::default_scenario(), &profile).unwrap();
        assert_eq!(p.tracker.landmark_jitter_px, 3.0 * profile.tracker.landmark_jitter_px);
    }
}
