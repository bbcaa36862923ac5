//! Draws from the few distributions the driver model needs, on top of the
//! crate's seeded [`Rng`], so every draw is reproducible per seed.

use serde::{Deserialize, Serialize};

use anticipator::rng::SplitMix64 as Rng;

/// Standard normal by Box-Muller (one of the pair; simplicity over speed).
pub fn normal(rng: &mut Rng) -> f64 {
    // 1 - u keeps the logarithm finite: uniform() is in [0, 1).
    let u1 = 1.0 - rng.uniform();
    let u2 = rng.uniform();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Exponential with the given mean.
pub fn exponential(rng: &mut Rng, mean: f64) -> f64 {
    -mean * (1.0 - rng.uniform()).ln()
}

/// A duration in seconds: normal with `mean_s` and `sd_s`, truncated to
/// `[min_s, max_s]` by redrawing (then clamping, so it always ends).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DurationDist {
    pub mean_s: f64,
    pub sd_s: f64,
    pub min_s: f64,
    pub max_s: f64,
}

impl DurationDist {
    pub fn fixed(s: f64) -> DurationDist {
        DurationDist { mean_s: s, sd_s: 0.0, min_s: s, max_s: s }
    }

    pub fn sample(&self, rng: &mut Rng) -> f64 {
        for _ in 0..16 {
            let x = self.mean_s + self.sd_s * normal(rng);
            if (self.min_s..=self.max_s).contains(&x) {
                return x;
            }
        }
        self.mean_s.clamp(self.min_s, self.max_s)
    }

    /// Why the distribution is unusable, if it is.
    pub fn problem(&self) -> Option<String> {
        let all = [self.mean_s, self.sd_s, self.min_s, self.max_s];
        if all.iter().any(|x| !x.is_finite()) {
            return Some("every value must be finite".into());
        }
        if self.sd_s < 0.0 || self.min_s < 0.0 {
            return Some("sd_s and min_s must not be negative".into());
        }
        if self.min_s > self.max_s {
            return Some(format!("min_s {} is above max_s {}", self.min_s, self.max_s));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_has_unit_moments() {
        let mut rng = Rng::new(7);
        let xs: Vec<f64> = (0..20_000).map(|_| normal(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
    }

    #[test]
    fn durations_stay_in_range() {
        let d = DurationDist { mean_s: 1.0, sd_s: 5.0, min_s: 0.5, max_s: 1.2 };
        let mut rng = Rng::new(3);
        assert!((0..1000).map(|_| d.sample(&mut rng)).all(|x| (0.5..=1.2).contains(&x)));
    }
}
