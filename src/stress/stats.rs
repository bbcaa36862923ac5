//! Scores of one grid point with percentile-bootstrap confidence intervals:
//! the episodes are resampled with replacement and rescored by the one
//! scorer (`anticipator::scoring::score`), so every interval is of the same
//! macro metric the point estimate is, ties and empty classes included.

use anticipator::episode_eval::EpisodeEval;
use anticipator::rng::SplitMix64;
use anticipator::scoring::{score, Report, ScoreError};
use anticipator::Maneuver;
use serde::Serialize;

/// A point estimate and its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

/// The metrics the report follows, in its order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    Pr,
    Re,
    F1,
    TtmS,
    Fpp,
}

impl Metric {
    pub const ALL: [Metric; 5] = [Metric::Pr, Metric::Re, Metric::F1, Metric::TtmS, Metric::Fpp];

    pub fn key(self) -> &'static str {
        match self {
            Metric::Pr => "pr",
            Metric::Re => "re",
            Metric::F1 => "f1",
            Metric::TtmS => "ttm_s",
            Metric::Fpp => "fpp",
        }
    }

    pub fn of(self, r: &Report) -> f64 {
        match self {
            Metric::Pr => r.pr_macro,
            Metric::Re => r.re_macro,
            Metric::F1 => r.f1_macro,
            Metric::TtmS => r.ttm_s,
            Metric::Fpp => r.fpp,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct PointScores {
    /// Scored episodes (of the model's classes, with at least one window).
    pub events: u64,
    pub too_short: usize,
    pub other_class: usize,
    pub pr: Estimate,
    pub re: Estimate,
    pub f1: Estimate,
    pub ttm_s: Estimate,
    pub fpp: Estimate,
    /// Episodes per class among the scored.
    pub class_counts: std::collections::BTreeMap<String, usize>,
}

impl PointScores {
    pub fn get(&self, m: Metric) -> Estimate {
        match m {
            Metric::Pr => self.pr,
            Metric::Re => self.re,
            Metric::F1 => self.f1,
            Metric::TtmS => self.ttm_s,
            Metric::Fpp => self.fpp,
        }
    }
}

/// The `q`-quantile (0..=1) of sorted values, linearly interpolated.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    let next = sorted[(i + 1).min(sorted.len() - 1)];
    sorted[i] + frac * (next - sorted[i])
}

#[derive(Debug, Clone, Copy)]
pub struct Bootstrap {
    pub resamples: usize,
    /// Two-sided coverage, e.g. 0.95.
    pub level: f64,
    pub seed: u64,
}

/// Point estimates from `eval` and bootstrap intervals over its episodes.
pub fn point_scores(eval: &EpisodeEval, classes: &[Maneuver], b: Bootstrap) -> Result<PointScores, ScoreError> {
    let events: Vec<(Vec<Vec<f32>>, Maneuver)> = eval.scored.iter().map(|e| (e.step_probs.clone(), e.actual)).collect();
    let threshold = eval.report.threshold;
    let mut rng = SplitMix64::new(b.seed);
    let mut draws: Vec<Vec<f64>> = vec![Vec::with_capacity(b.resamples); Metric::ALL.len()];
    let mut sample = Vec::with_capacity(events.len());
    for _ in 0..b.resamples {
        sample.clear();
        for _ in 0..events.len() {
            sample.push(events[rng.below(events.len())].clone());
        }
        let r = score(&sample, classes, threshold)?;
        for (d, m) in draws.iter_mut().zip(Metric::ALL) {
            d.push(m.of(&r));
        }
    }
    let alpha = (1.0 - b.level) / 2.0;
    let est = |i: usize, m: Metric| {
        let mut d = draws[i].clone();
        d.sort_by(f64::total_cmp);
        let value = m.of(&eval.report);
        // With no resamples the interval is the point itself.
        if d.is_empty() {
            return Estimate { value, lo: value, hi: value };
        }
        Estimate { value, lo: quantile(&d, alpha), hi: quantile(&d, 1.0 - alpha) }
    };
    let mut class_counts = std::collections::BTreeMap::new();
    for e in &eval.scored {
        *class_counts.entry(e.actual.name().to_string()).or_insert(0) += 1;
    }
    Ok(PointScores {
        events: eval.report.events,
        too_short: eval.too_short,
        other_class: eval.other_class,
        pr: est(0, Metric::Pr),
        re: est(1, Metric::Re),
        f1: est(2, Metric::F1),
        ttm_s: est(3, Metric::TtmS),
        fpp: est(4, Metric::Fpp),
        class_counts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate() {
        let v = [0.0, 1.0, 2.0, 3.0];
        assert_eq!(quantile(&v, 0.0), 0.0);
        assert_eq!(quantile(&v, 1.0), 3.0);
        assert_eq!(quantile(&v, 0.5), 1.5);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
