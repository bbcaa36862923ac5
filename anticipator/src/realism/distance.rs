//! Per class and per feature, real against synthetic windows: Wasserstein-1
//! (scaled by the real spread) and Kolmogorov-Smirnov.

use serde::Serialize;

use super::{feature_names, mean_sd, windows_of, RealismError};
use crate::features::FeatureLayout;
use crate::{Episode, Maneuver};

/// One feature's distributions for one class, real against synthetic,
/// pooled over windows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeatureDistance {
    pub class: Maneuver,
    pub feature: String,
    pub real_windows: usize,
    pub synthetic_windows: usize,
    pub real_mean: f64,
    pub synthetic_mean: f64,
    pub real_sd: f64,
    pub synthetic_sd: f64,
    /// Wasserstein-1 distance divided by the real standard deviation (raw
    /// W1 when that is 0): comparable across features of any scale.
    pub wasserstein_per_sd: f64,
    /// Kolmogorov-Smirnov statistic, in [0, 1].
    pub ks: f64,
}

/// W1 and KS between two samples, both sorted ascending: one sweep over the
/// merged values, integrating |F_a - F_b| between consecutive values.
fn w1_and_ks(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j) = (0, 0);
    let (mut w1, mut ks) = (0.0f64, 0.0f64);
    let mut prev: Option<f64> = None;
    while i < a.len() || j < b.len() {
        let x = match (a.get(i), b.get(j)) {
            (Some(&x), Some(&y)) => x.min(y),
            (Some(&x), None) => x,
            (None, Some(&y)) => y,
            (None, None) => break,
        };
        let gap = (i as f64 / na - j as f64 / nb).abs();
        if let Some(p) = prev {
            w1 += gap * (x - p);
        }
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        ks = ks.max((i as f64 / na - j as f64 / nb).abs());
        prev = Some(x);
    }
    (w1, ks)
}

type ClassWindows<'a> = Vec<(&'a str, Maneuver, Vec<Vec<f32>>)>;

/// Finite values of dimension `d` over the windows of one class, sorted.
fn column(set: &ClassWindows<'_>, class: Maneuver, d: usize) -> Vec<f64> {
    let mut v: Vec<f64> = set
        .iter()
        .filter(|(_, m, _)| *m == class)
        .flat_map(|(_, _, w)| w.iter().map(move |row| f64::from(row[d])))
        .filter(|x| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Per class present in both domains and per feature: the distances.
pub fn feature_distances(real: &[Episode], synthetic: &[Episode], layout: FeatureLayout) -> Result<Vec<FeatureDistance>, RealismError> {
    let real_w = windows_of(real, layout);
    let synth_w = windows_of(synthetic, layout);
    if real_w.is_empty() {
        return Err(RealismError::NoWindows { domain: "real" });
    }
    if synth_w.is_empty() {
        return Err(RealismError::NoWindows { domain: "synthetic" });
    }
    let names = feature_names(layout);
    let mut out = Vec::new();
    for class in [Maneuver::EndAction, Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn] {
        for (d, name) in names.iter().enumerate() {
            let (r, s) = (column(&real_w, class, d), column(&synth_w, class, d));
            if r.is_empty() || s.is_empty() {
                continue;
            }
            let (rm, rsd) = mean_sd(&r);
            let (sm, ssd) = mean_sd(&s);
            let (w1, ks) = w1_and_ks(&r, &s);
            out.push(FeatureDistance {
                class,
                feature: name.clone(),
                real_windows: r.len(),
                synthetic_windows: s.len(),
                real_mean: rm,
                synthetic_mean: sm,
                real_sd: rsd,
                synthetic_sd: ssd,
                wasserstein_per_sd: if rsd > 0.0 { w1 / rsd } else { w1 },
                ks,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wasserstein_and_ks_of_known_samples() {
        // A shift by 1 of the same sample: W1 = 1, KS = 1/2 for two points.
        let (w1, ks) = w1_and_ks(&[0.0, 1.0], &[1.0, 2.0]);
        assert!((w1 - 1.0).abs() < 1e-12, "{w1}");
        assert!((ks - 0.5).abs() < 1e-12, "{ks}");
        let (w1, ks) = w1_and_ks(&[0.0, 1.0, 2.0], &[0.0, 1.0, 2.0]);
        assert_eq!((w1, ks), (0.0, 0.0));
        // Disjoint: KS is 1, W1 the distance of the means here.
        let (w1, ks) = w1_and_ks(&[0.0], &[5.0]);
        assert_eq!((w1, ks), (5.0, 1.0));
    }
}
