//! How far synthetic episodes are from real ones, in the one feature space
//! both share: per-feature distribution distances per class, and how well
//! a classifier tells the two domains apart (cross-validated AUC).
//!
//! Values in, values out: the caller reads the episodes and writes the
//! report; TSTR and TRTS are training and scoring runs the caller makes
//! with [`crate::paper::evaluate`] and
//! [`crate::episode_eval::evaluate_episodes`].

use serde::Serialize;
use smartcore::linalg::basic::arrays::Array;
use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::linear::logistic_regression::{LogisticRegression, LogisticRegressionParameters};

use crate::features::{extract_f32, FeatureLayout};
use crate::rng::SplitMix64;
use crate::{Episode, Maneuver};

#[derive(Debug, thiserror::Error)]
pub enum RealismError {
    #[error("{domain}: no episode has a complete feature window")]
    NoWindows { domain: &'static str },
    #[error("too few sequences for {folds}-fold cross-validation: {real} real, {synthetic} synthetic (need at least {folds} of each)")]
    TooFew { folds: usize, real: usize, synthetic: usize },
    #[error("the domain classifier failed: {0}")]
    Classifier(String),
}

/// Names of the dimensions of a layout, in order (PROTOCOL.md section 2).
pub fn feature_names(layout: FeatureLayout) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    if layout == FeatureLayout::HeadPose16 {
        names.extend(["euler_x", "euler_y", "euler_z"].map(String::from));
    }
    names.extend((0..4).map(|i| format!("motion_hist_{i}")));
    names.extend((0..4).map(|i| format!("angle_hist_{i}")));
    names.extend(["mean_motion_px", "left_lane_exists", "right_lane_exists", "intersection", "speed"].map(String::from));
    names
}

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

fn windows_of(episodes: &[Episode], layout: FeatureLayout) -> Vec<(Maneuver, Vec<Vec<f32>>)> {
    episodes
        .iter()
        .map(|ep| (ep.maneuver, extract_f32(ep, layout)))
        .filter(|(_, w)| !w.is_empty())
        .collect()
}

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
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
    let column = |set: &[(Maneuver, Vec<Vec<f32>>)], class: Maneuver, d: usize| -> Vec<f64> {
        let mut v: Vec<f64> = set
            .iter()
            .filter(|(m, _)| *m == class)
            .flat_map(|(_, w)| w.iter().map(move |row| f64::from(row[d])))
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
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

/// How well a classifier tells real from synthetic sequences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DomainAuc {
    pub classifier: String,
    pub folds: usize,
    pub real_sequences: usize,
    pub synthetic_sequences: usize,
    pub auc_mean: f64,
    pub auc_se: f64,
    pub per_fold: Vec<f64>,
}

/// A sequence as one vector: per dimension its mean and standard deviation
/// over windows and its last window, so the classifier sees both levels
/// and dynamics; the maneuver class is not given.
fn summary_vector(windows: &[Vec<f32>]) -> Vec<f64> {
    let d = windows[0].len();
    let mut v = Vec::with_capacity(3 * d);
    for k in 0..d {
        let col: Vec<f64> = windows.iter().map(|w| f64::from(w[k])).collect();
        let (m, sd) = mean_sd(&col);
        v.push(m);
        v.push(sd);
        v.push(col[col.len() - 1]);
    }
    v
}

/// Probability that a random positive scores above a random negative
/// (ties count half): the Mann-Whitney form of the ROC AUC.
pub fn auc(positive: &[f64], negative: &[f64]) -> f64 {
    if positive.is_empty() || negative.is_empty() {
        return 0.5;
    }
    let mut all: Vec<(f64, bool)> = positive.iter().map(|&s| (s, true)).chain(negative.iter().map(|&s| (s, false))).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Average ranks over ties.
    let mut rank_sum_pos = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let avg_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum_pos += avg_rank * all[i..=j].iter().filter(|e| e.1).count() as f64;
        i = j + 1;
    }
    let (np, nn) = (positive.len() as f64, negative.len() as f64);
    (rank_sum_pos - np * (np + 1.0) / 2.0) / (np * nn)
}

/// Stratified `folds`-fold cross-validated AUC of an L2 logistic regression
/// (smartcore) on standardised sequence summaries; synthetic is the
/// positive class. 0.5 means the domains cannot be told apart.
pub fn domain_auc(real: &[Episode], synthetic: &[Episode], layout: FeatureLayout, folds: usize, seed: u64) -> Result<DomainAuc, RealismError> {
    let real_x: Vec<Vec<f64>> = windows_of(real, layout).iter().map(|(_, w)| summary_vector(w)).collect();
    let synth_x: Vec<Vec<f64>> = windows_of(synthetic, layout).iter().map(|(_, w)| summary_vector(w)).collect();
    let folds = folds.max(2);
    if real_x.len() < folds || synth_x.len() < folds {
        return Err(RealismError::TooFew { folds, real: real_x.len(), synthetic: synth_x.len() });
    }
    let mut rng = SplitMix64::new(seed ^ 0x0a0c_5ea1);
    let assign = |n: usize, rng: &mut SplitMix64| -> Vec<usize> {
        let mut idx: Vec<usize> = (0..n).collect();
        rng.shuffle(&mut idx);
        let mut fold = vec![0; n];
        for (pos, &i) in idx.iter().enumerate() {
            fold[i] = pos % folds;
        }
        fold
    };
    let real_fold = assign(real_x.len(), &mut rng);
    let synth_fold = assign(synth_x.len(), &mut rng);
    let mut per_fold = Vec::with_capacity(folds);
    for f in 0..folds {
        let mut train_x = Vec::new();
        let mut train_y = Vec::new();
        for (x, _) in real_x.iter().zip(&real_fold).filter(|(_, &k)| k != f) {
            train_x.push(x.clone());
            train_y.push(0i32);
        }
        for (x, _) in synth_x.iter().zip(&synth_fold).filter(|(_, &k)| k != f) {
            train_x.push(x.clone());
            train_y.push(1i32);
        }
        // Standardise on the training part only.
        let d = train_x[0].len();
        let mut mean = vec![0.0; d];
        let mut sd = vec![0.0; d];
        for k in 0..d {
            let col: Vec<f64> = train_x.iter().map(|x| x[k]).collect();
            let (m, s) = mean_sd(&col);
            mean[k] = m;
            sd[k] = if s > 1e-12 { s } else { 1.0 };
        }
        let norm = |x: &[f64]| -> Vec<f64> { x.iter().enumerate().map(|(k, v)| (v - mean[k]) / sd[k]).collect() };
        let rows: Vec<Vec<f64>> = train_x.iter().map(|x| norm(x)).collect();
        let xm = DenseMatrix::from_2d_vec(&rows).map_err(|e| RealismError::Classifier(e.to_string()))?;
        let params = LogisticRegressionParameters::default().with_alpha(1.0);
        let lr = LogisticRegression::fit(&xm, &train_y, params).map_err(|e| RealismError::Classifier(e.to_string()))?;
        let coef = lr.coefficients();
        let intercept = *lr.intercept().get((0, 0));
        let score = |x: &[f64]| -> f64 {
            let z = norm(x);
            intercept + (0..d).map(|k| *coef.get((0, k)) * z[k]).sum::<f64>()
        };
        let pos: Vec<f64> = synth_x.iter().zip(&synth_fold).filter(|(_, &k)| k == f).map(|(x, _)| score(x)).collect();
        let neg: Vec<f64> = real_x.iter().zip(&real_fold).filter(|(_, &k)| k == f).map(|(x, _)| score(x)).collect();
        per_fold.push(auc(&pos, &neg));
    }
    let (m, sd) = mean_sd(&per_fold);
    let se = if folds > 1 { sd * (folds as f64 / (folds as f64 - 1.0)).sqrt() / (folds as f64).sqrt() } else { 0.0 };
    Ok(DomainAuc {
        classifier: "L2 logistic regression (smartcore, alpha 1) on per-sequence mean, sd and last window of each feature".into(),
        folds,
        real_sequences: real_x.len(),
        synthetic_sequences: synth_x.len(),
        auc_mean: m,
        auc_se: se,
        per_fold,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_of_separated_tied_and_reversed_scores() {
        assert_eq!(auc(&[3.0, 4.0], &[1.0, 2.0]), 1.0);
        assert_eq!(auc(&[1.0, 2.0], &[3.0, 4.0]), 0.0);
        assert_eq!(auc(&[1.0, 1.0], &[1.0, 1.0]), 0.5);
        assert!((auc(&[2.0, 0.0], &[1.0]) - 0.5).abs() < 1e-12);
    }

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
