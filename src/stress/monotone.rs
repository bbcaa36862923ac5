//! Which curves must be monotone in which knob, and whether the measured
//! ones are, within their confidence intervals.
//!
//! A reversal is a pair of points, lower knob value first, whose estimates
//! move against the expected direction. It is significant when the two
//! intervals do not overlap (the later one lies wholly on the wrong side),
//! a conservative test: overlapping 95 % intervals can still differ.

use serde::Serialize;
use sim::scenario::knobs::Knob;

use super::stats::{Estimate, Metric};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Increasing,
    Decreasing,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Expectation {
    pub metric: Metric,
    /// As the knob's value grows.
    pub direction: Direction,
    pub why: &'static str,
}

/// The curves the anticipator's design says must be monotone. Other
/// knob/metric pairs have no stated expectation and are only plotted.
pub fn expectations(knob: Knob) -> Vec<Expectation> {
    use Direction::*;
    match knob {
        Knob::CueLeadS => vec![
            Expectation {
                metric: Metric::Re,
                direction: Increasing,
                why: "a larger cue lead puts the mirror and shoulder glances earlier, in more of the windows before the maneuver; \
                      later cues (shorter lead) leave fewer, so recall falls as cues come later",
            },
            Expectation {
                metric: Metric::TtmS,
                direction: Increasing,
                why: "the model can only fire once the cues have begun, so the time to maneuver shrinks as cues come later",
            },
        ],
        Knob::CueOmitP => vec![Expectation {
            metric: Metric::Re,
            direction: Decreasing,
            why: "each omitted cue removes evidence of the coming maneuver, so recall falls as omission rises",
        }],
        Knob::DistractionRatePerMin => vec![Expectation {
            metric: Metric::Fpp,
            direction: Increasing,
            why: "distraction glances on straight drives look like mirror checks, so false alarms on straight driving rise with their rate",
        }],
        Knob::DistractionDurationS | Knob::TrackerNoise | Knob::TrafficDensity => vec![],
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reversal {
    pub from_value: f64,
    pub to_value: f64,
    pub from: Estimate,
    pub to: Estimate,
    /// The intervals do not overlap.
    pub significant: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every step moves the expected way (or not at all).
    Monotone,
    /// Some estimates move the wrong way, but never beyond the intervals.
    MonotoneWithinCi,
    /// At least one significant reversal.
    NotMonotone,
}

impl Verdict {
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Monotone => "monotone",
            Verdict::MonotoneWithinCi => "monotone within the confidence intervals",
            Verdict::NotMonotone => "NOT monotone (a reversal beyond the confidence intervals)",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Assessment {
    #[serde(flatten)]
    pub expectation: Expectation,
    pub verdict: Verdict,
    /// The lowest and highest knob value's intervals are disjoint and in the
    /// expected order: the knob measurably moves the metric. When false, a
    /// "monotone" verdict says little (the curve may be flat in its noise).
    pub clear_trend: bool,
    pub reversals: Vec<Reversal>,
}

fn wrong_way(d: Direction, from: f64, to: f64) -> bool {
    match d {
        Direction::Increasing => to < from,
        Direction::Decreasing => to > from,
    }
}

fn beyond(d: Direction, from: Estimate, to: Estimate) -> bool {
    match d {
        Direction::Increasing => to.hi < from.lo,
        Direction::Decreasing => to.lo > from.hi,
    }
}

/// `curve`: (knob value, estimate), knob values ascending.
pub fn assess(e: Expectation, curve: &[(f64, Estimate)]) -> Assessment {
    let d = e.direction;
    let mut reversals = Vec::new();
    let mut step_reversal = false;
    for i in 0..curve.len() {
        for j in i + 1..curve.len() {
            let ((xa, a), (xb, b)) = (curve[i], curve[j]);
            if wrong_way(d, a.value, b.value) {
                step_reversal |= j == i + 1;
                let significant = beyond(d, a, b);
                // Every adjacent reversal is listed; other pairs only when
                // significant (a slow drift across several points).
                if j == i + 1 || significant {
                    reversals.push(Reversal { from_value: xa, to_value: xb, from: a, to: b, significant });
                }
            }
        }
    }
    let verdict = if reversals.iter().any(|r| r.significant) {
        Verdict::NotMonotone
    } else if step_reversal {
        Verdict::MonotoneWithinCi
    } else {
        Verdict::Monotone
    };
    let clear_trend = match (curve.first(), curve.last()) {
        (Some(&(_, a)), Some(&(_, b))) if curve.len() >= 2 => match d {
            Direction::Increasing => b.lo > a.hi,
            Direction::Decreasing => b.hi < a.lo,
        },
        _ => false,
    };
    Assessment { expectation: e, verdict, clear_trend, reversals }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(value: f64, half: f64) -> Estimate {
        Estimate { value, lo: value - half, hi: value + half }
    }

    const UP: Expectation = Expectation { metric: Metric::Re, direction: Direction::Increasing, why: "" };

    #[test]
    fn verdicts() {
        let a = assess(UP, &[(0.0, est(0.1, 0.05)), (1.0, est(0.5, 0.05)), (2.0, est(0.9, 0.05))]);
        assert_eq!((a.verdict, a.clear_trend), (Verdict::Monotone, true));
        let a = assess(UP, &[(0.0, est(0.1, 0.2)), (1.0, est(0.5, 0.2)), (2.0, est(0.45, 0.2))]);
        assert_eq!(a.verdict, Verdict::MonotoneWithinCi);
        assert_eq!(a.reversals.len(), 1);
        assert!(!a.clear_trend);
        let a = assess(UP, &[(0.0, est(0.9, 0.05)), (1.0, est(0.5, 0.05))]);
        assert_eq!(a.verdict, Verdict::NotMonotone);
        let down = Expectation { direction: Direction::Decreasing, ..UP };
        assert_eq!(assess(down, &[(0.0, est(0.9, 0.05)), (1.0, est(0.5, 0.05))]).verdict, Verdict::Monotone);
        assert_eq!(assess(UP, &[(0.0, est(0.5, 0.1))]).verdict, Verdict::Monotone);
    }
}
