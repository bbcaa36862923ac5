//! How far synthetic episodes are from real ones, in the one feature space
//! both share: per-feature distribution distances per class
//! ([`distance`]), how well classifiers tell the two domains apart from
//! per-sequence summaries ([`summary`], [`domain`]: cross-validated AUC of a
//! logistic regression and of a random forest), how well each summary
//! feature does alone ([`single`]), and the real events of one drive-grouped
//! fold ([`real_fold`]) so that a population fitted on the other folds can be
//! measured against drives it never saw, and the real events of drives a
//! model was never trained on ([`unseen_drive_events`]), the yardstick of
//! the model on synthetic drives.
//!
//! Values in, values out: the caller reads the episodes and writes the
//! report; TSTR and TRTS are training and scoring runs the caller makes
//! with [`crate::paper::evaluate`] and
//! [`crate::episode_eval::evaluate_episodes`].

mod distance;
mod domain;
mod real_fold;
mod single;
mod summary;
mod unseen;

pub use distance::{feature_distances, FeatureDistance};
pub use domain::{forest_auc, logistic_auc, DomainAuc, ForestAuc, ForestConfig, Importance};
pub use real_fold::{fold_members, real_fold, RealFold};
pub use single::{single_feature_aucs, top_separating, SingleFeatureAuc};
pub use summary::{summary_names, Sequences};
pub use unseen::{unseen_drive_events, TrainingOverlap};

use crate::features::{extract_f32, FeatureLayout};
use crate::{Episode, Maneuver};

#[derive(Debug, thiserror::Error)]
pub enum RealismError {
    #[error("{domain}: no episode has a complete feature window")]
    NoWindows { domain: &'static str },
    #[error("{domain} episode `{episode}`: summary feature {feature} is not finite")]
    NotFinite { domain: &'static str, episode: String, feature: String },
    #[error("too few drives for {folds}-fold cross-validation: {real} real, {synthetic} synthetic (need at least {folds} of each)")]
    TooFew { folds: usize, real: usize, synthetic: usize },
    #[error("the domain classifier failed: {0}")]
    Classifier(String),
    #[error("real fold {fold} of {folds}: folds are numbered 1 to {folds}")]
    NoSuchFold { fold: usize, folds: usize },
    #[error("the drive-grouped split of the real events: {0}")]
    Split(#[from] crate::splits::SplitError),
}

/// Names of the dimensions of a layout, in order (PROTOCOL.md section 2).
pub fn feature_names(layout: FeatureLayout) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    if layout == FeatureLayout::Motion24 {
        names.extend(crate::features_motion::MOTION_NAMES.map(String::from));
    }
    if matches!(layout, FeatureLayout::HeadPose16 | FeatureLayout::Motion24) {
        names.extend(["euler_x", "euler_y", "euler_z"].map(String::from));
    }
    names.extend((0..4).map(|i| format!("motion_hist_{i}")));
    names.extend((0..4).map(|i| format!("angle_hist_{i}")));
    names.extend(["mean_motion_px", "left_lane_exists", "right_lane_exists", "intersection", "speed"].map(String::from));
    names
}

/// Episodes with at least one window: their id, class and windows.
fn windows_of(episodes: &[Episode], layout: FeatureLayout) -> Vec<(&str, Maneuver, Vec<Vec<f32>>)> {
    episodes
        .iter()
        .map(|ep| (ep.id.as_str(), ep.maneuver, extract_f32(ep, layout)))
        .filter(|(_, _, w)| !w.is_empty())
        .collect()
}

/// Mean and population standard deviation; (0, 0) for no values.
fn mean_sd(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (0.0, 0.0);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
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
}
