//! Each summary entry alone as a real-vs-synthetic score: its AUC over all
//! sequences (no fitting, so no cross-validation; only the direction is
//! chosen after the fact, by reporting max(AUC, 1 - AUC) as the separation).

use serde::Serialize;

use super::{auc, mean_sd, Sequences};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SingleFeatureAuc {
    pub feature: String,
    /// AUC with synthetic as the positive class: above 0.5 when synthetic
    /// sequences tend to have the larger value.
    pub auc: f64,
    /// max(auc, 1 - auc): how well the entry alone separates, either way.
    pub separation: f64,
    pub real_mean: f64,
    pub real_sd: f64,
    pub synthetic_mean: f64,
    pub synthetic_sd: f64,
}

/// One figure per summary entry, in the entries' order.
pub fn single_feature_aucs(seq: &Sequences) -> Vec<SingleFeatureAuc> {
    seq.names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let (real, synthetic) = seq.column(k);
            let a = auc(&synthetic, &real);
            let ((rm, rsd), (sm, ssd)) = (mean_sd(&real), mean_sd(&synthetic));
            SingleFeatureAuc { feature: name.clone(), auc: a, separation: a.max(1.0 - a), real_mean: rm, real_sd: rsd, synthetic_mean: sm, synthetic_sd: ssd }
        })
        .collect()
}

/// The `n` entries that separate best alone, best first (ties by name).
pub fn top_separating(aucs: &[SingleFeatureAuc], n: usize) -> Vec<SingleFeatureAuc> {
    let mut sorted = aucs.to_vec();
    sorted.sort_by(|a, b| b.separation.total_cmp(&a.separation).then_with(|| a.feature.cmp(&b.feature)));
    sorted.truncate(n);
    sorted
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_entries_are_at_chance_disjoint_ones_fully_apart_either_way() {
        let seq = Sequences::ungrouped(
            vec!["same".into(), "higher".into(), "lower".into()],
            (0..10).map(|i| vec![f64::from(i), f64::from(i), f64::from(i) + 100.0]).collect(),
            (0..10).map(|i| vec![f64::from(i), f64::from(i) + 100.0, f64::from(i)]).collect(),
        );
        let a = single_feature_aucs(&seq);
        assert_eq!((a[0].auc, a[0].separation), (0.5, 0.5));
        assert_eq!((a[1].auc, a[1].separation), (1.0, 1.0));
        assert_eq!((a[2].auc, a[2].separation), (0.0, 1.0));
        let top: Vec<String> = top_separating(&a, 2).into_iter().map(|s| s.feature).collect();
        assert_eq!(top, ["higher", "lower"]);
    }
}
