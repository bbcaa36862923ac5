//! Real against synthetic sequences: how well a classifier trained on
//! summary vectors ([`super::summary`]) tells the domains apart on held-out
//! ones. Two classifiers on the same drive-grouped folds: an L2 logistic
//! regression (what a linear combination of small differences reaches) and
//! a random forest (interactions and thresholds a linear model misses).
//! Synthetic is the positive class; 0.5 means the domains cannot be told
//! apart.

use std::collections::BTreeMap;

use serde::Serialize;
use smartcore::ensemble::random_forest_classifier::{RandomForestClassifier, RandomForestClassifierParameters};
use smartcore::linalg::basic::arrays::Array;
use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::linear::logistic_regression::{LogisticRegression, LogisticRegressionParameters};

use super::{auc, mean_sd, RealismError, Sequences};
use crate::rng::SplitMix64;

/// How well one classifier tells real from synthetic sequences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DomainAuc {
    pub classifier: String,
    pub folds: usize,
    pub real_sequences: usize,
    pub synthetic_sequences: usize,
    pub auc_mean: f64,
    /// Standard error of the mean over folds.
    pub auc_se: f64,
    pub per_fold: Vec<f64>,
}

/// One cross-validation fold: training rows (label 1 = synthetic) and the
/// held-out rows of each domain.
struct CvFold {
    train_x: Vec<Vec<f64>>,
    train_y: Vec<i32>,
    test_synthetic: Vec<Vec<f64>>,
    test_real: Vec<Vec<f64>>,
}

/// Fold of each item, whole drives at a time: the drives in a seeded
/// order, each into the fold holding the fewest items so far (ties to the
/// lower fold), so folds stay near equal in size.
fn deal(drives: &[String], folds: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut size: BTreeMap<&str, usize> = BTreeMap::new();
    for d in drives {
        *size.entry(d.as_str()).or_default() += 1;
    }
    let mut order: Vec<(&str, usize)> = size.into_iter().collect();
    rng.shuffle(&mut order);
    let mut filled = vec![0usize; folds];
    let mut fold_of: BTreeMap<&str, usize> = BTreeMap::new();
    for (drive, n) in order {
        let f = (0..folds).min_by_key(|&f| (filled[f], f)).unwrap_or(0);
        filled[f] += n;
        fold_of.insert(drive, f);
    }
    drives.iter().map(|d| fold_of.get(d.as_str()).copied().unwrap_or(0)).collect()
}

fn drive_count(drives: &[String]) -> usize {
    drives.iter().collect::<std::collections::BTreeSet<_>>().len()
}

/// Folds grouped by drive and dealt per domain (so each fold holds both);
/// the same seed gives both classifiers the same folds.
fn cv_folds(seq: &Sequences, folds: usize, seed: u64) -> Result<Vec<CvFold>, RealismError> {
    let (real_drives, synthetic_drives) = (drive_count(&seq.real_drives), drive_count(&seq.synthetic_drives));
    if real_drives < folds || synthetic_drives < folds {
        return Err(RealismError::TooFew { folds, real: real_drives, synthetic: synthetic_drives });
    }
    let mut rng = SplitMix64::new(seed ^ 0x0a0c_5ea1);
    let real_fold = deal(&seq.real_drives, folds, &mut rng);
    let synth_fold = deal(&seq.synthetic_drives, folds, &mut rng);
    let part = |rows: &[Vec<f64>], of: &[usize], f: usize, held: bool| -> Vec<Vec<f64>> {
        rows.iter().zip(of).filter(|(_, &k)| (k == f) == held).map(|(x, _)| x.clone()).collect()
    };
    Ok((0..folds)
        .map(|f| {
            let (train_real, train_synth) = (part(&seq.real, &real_fold, f, false), part(&seq.synthetic, &synth_fold, f, false));
            let train_y = std::iter::repeat_n(0, train_real.len()).chain(std::iter::repeat_n(1, train_synth.len())).collect();
            CvFold {
                train_x: train_real.into_iter().chain(train_synth).collect(),
                train_y,
                test_synthetic: part(&seq.synthetic, &synth_fold, f, true),
                test_real: part(&seq.real, &real_fold, f, true),
            }
        })
        .collect())
}

fn summarise(classifier: String, seq: &Sequences, per_fold: Vec<f64>) -> DomainAuc {
    let folds = per_fold.len();
    let (m, sd) = mean_sd(&per_fold);
    let se = if folds > 1 { sd * (folds as f64 / (folds as f64 - 1.0)).sqrt() / (folds as f64).sqrt() } else { 0.0 };
    DomainAuc { classifier, folds, real_sequences: seq.real.len(), synthetic_sequences: seq.synthetic.len(), auc_mean: m, auc_se: se, per_fold }
}

fn failed(e: smartcore::error::Failed) -> RealismError {
    RealismError::Classifier(e.to_string())
}

/// Per-entry mean and spread of the training rows (spread 1 where constant).
struct Standardiser {
    mean: Vec<f64>,
    sd: Vec<f64>,
}

impl Standardiser {
    fn fit(rows: &[Vec<f64>]) -> Standardiser {
        let d = rows.first().map_or(0, Vec::len);
        let (mean, sd) = (0..d)
            .map(|k| {
                let (m, s) = mean_sd(&rows.iter().map(|x| x[k]).collect::<Vec<_>>());
                (m, if s > 1e-12 { s } else { 1.0 })
            })
            .unzip();
        Standardiser { mean, sd }
    }

    fn apply(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(self.mean.iter().zip(&self.sd)).map(|(v, (m, s))| (v - m) / s).collect()
    }
}

/// The held-out AUC of one logistic fit (standardised on its training part).
fn logistic_fold(fold: &CvFold) -> Result<f64, RealismError> {
    let st = Standardiser::fit(&fold.train_x);
    let rows: Vec<Vec<f64>> = fold.train_x.iter().map(|x| st.apply(x)).collect();
    let xm = DenseMatrix::from_2d_vec(&rows).map_err(failed)?;
    let lr = LogisticRegression::fit(&xm, &fold.train_y, LogisticRegressionParameters::default().with_alpha(1.0)).map_err(failed)?;
    let (coef, intercept) = (lr.coefficients(), *lr.intercept().get((0, 0)));
    let score = |x: &[f64]| -> f64 { intercept + st.apply(x).iter().enumerate().map(|(k, z)| *coef.get((0, k)) * z).sum::<f64>() };
    let pos: Vec<f64> = fold.test_synthetic.iter().map(|x| score(x)).collect();
    let neg: Vec<f64> = fold.test_real.iter().map(|x| score(x)).collect();
    Ok(auc(&pos, &neg))
}

/// Cross-validated AUC of an L2 logistic regression (smartcore, alpha 1).
pub fn logistic_auc(seq: &Sequences, folds: usize, seed: u64) -> Result<DomainAuc, RealismError> {
    let per_fold = cv_folds(seq, folds.max(2), seed)?.iter().map(logistic_fold).collect::<Result<Vec<_>, _>>()?;
    Ok(summarise("L2 logistic regression (smartcore, alpha 1) on standardised per-sequence summaries".into(), seq, per_fold))
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForestConfig {
    pub trees: u16,
    /// `None`: grown until leaves are pure.
    pub max_depth: Option<u16>,
    pub seed: u64,
}

impl Default for ForestConfig {
    fn default() -> Self {
        ForestConfig { trees: 100, max_depth: None, seed: 1 }
    }
}

/// How much the forest's held-out AUC falls when one summary entry is
/// shuffled among the held-out sequences (mean over folds): what the forest
/// relies on, interactions included.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Importance {
    pub feature: String,
    pub auc_drop: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForestAuc {
    #[serde(flatten)]
    pub auc: DomainAuc,
    pub config: ForestConfig,
    /// Largest drop first.
    pub permutation_importance: Vec<Importance>,
}

type Tree = RandomForestClassifier<f64, i32, DenseMatrix<f64>, Vec<i32>>;

/// smartcore's forest only votes a class; the AUC needs a score, so the
/// forest is grown as one-tree forests (bootstrap sample, sqrt(D) candidate
/// entries per split, seeded `seed + i` as smartcore seeds its own trees)
/// and the score is the share of trees voting synthetic.
struct Forest(Vec<Tree>);

impl Forest {
    fn fit(x: &[Vec<f64>], y: &[i32], cfg: &ForestConfig) -> Result<Forest, RealismError> {
        let xm = DenseMatrix::from_2d_vec(&x.to_vec()).map_err(failed)?;
        let y = y.to_vec();
        let trees = (0..cfg.trees)
            .map(|i| {
                let mut p = RandomForestClassifierParameters::default().with_n_trees(1).with_seed(cfg.seed.wrapping_add(u64::from(i)));
                p.max_depth = cfg.max_depth;
                Tree::fit(&xm, &y, p)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(failed)?;
        Ok(Forest(trees))
    }

    fn scores(&self, rows: &[Vec<f64>]) -> Result<Vec<f64>, RealismError> {
        let xm = DenseMatrix::from_2d_vec(&rows.to_vec()).map_err(failed)?;
        let mut votes = vec![0.0; rows.len()];
        for tree in &self.0 {
            for (v, class) in votes.iter_mut().zip(tree.predict(&xm).map_err(failed)?) {
                *v += f64::from(class);
            }
        }
        let n = self.0.len().max(1) as f64;
        Ok(votes.into_iter().map(|v| v / n).collect())
    }

    /// AUC of held-out rows, the first `positives` of them synthetic.
    fn auc_of(&self, rows: &[Vec<f64>], positives: usize) -> Result<f64, RealismError> {
        let s = self.scores(rows)?;
        Ok(auc(&s[..positives], &s[positives..]))
    }
}

/// One forest fold: its held-out AUC and the AUC drop per shuffled entry.
fn forest_fold(fold: &CvFold, cfg: &ForestConfig, fold_index: usize) -> Result<(f64, Vec<f64>), RealismError> {
    let forest = Forest::fit(&fold.train_x, &fold.train_y, cfg)?;
    let positives = fold.test_synthetic.len();
    let held: Vec<Vec<f64>> = fold.test_synthetic.iter().chain(&fold.test_real).cloned().collect();
    let base = forest.auc_of(&held, positives)?;
    let d = held.first().map_or(0, Vec::len);
    let mut drops = Vec::with_capacity(d);
    for k in 0..d {
        let mut column: Vec<f64> = held.iter().map(|x| x[k]).collect();
        SplitMix64::new(cfg.seed ^ ((fold_index as u64) << 32) ^ (k as u64).wrapping_mul(0x9e37_79b9)).shuffle(&mut column);
        let shuffled: Vec<Vec<f64>> = held.iter().zip(&column).map(|(x, &v)| { let mut x = x.clone(); x[k] = v; x }).collect();
        drops.push(base - forest.auc_of(&shuffled, positives)?);
    }
    Ok((base, drops))
}

/// Cross-validated AUC of a random forest (smartcore trees, Gini, on raw
/// summaries: trees split on thresholds, so no standardisation), on the
/// same folds as [`logistic_auc`] for the same seed, and its permutation
/// importances.
pub fn forest_auc(seq: &Sequences, folds: usize, seed: u64, cfg: &ForestConfig) -> Result<ForestAuc, RealismError> {
    let cv = cv_folds(seq, folds.max(2), seed)?;
    let results = cv.iter().enumerate().map(|(i, f)| forest_fold(f, cfg, i)).collect::<Result<Vec<_>, _>>()?;
    let per_fold: Vec<f64> = results.iter().map(|(a, _)| *a).collect();
    let n = results.len() as f64;
    let mut permutation_importance: Vec<Importance> = seq
        .names
        .iter()
        .enumerate()
        .map(|(k, name)| Importance { feature: name.clone(), auc_drop: results.iter().map(|(_, d)| d[k]).sum::<f64>() / n })
        .collect();
    permutation_importance.sort_by(|a, b| b.auc_drop.total_cmp(&a.auc_drop).then_with(|| a.feature.cmp(&b.feature)));
    let depth = cfg.max_depth.map_or("unlimited".to_string(), |d| d.to_string());
    let name = format!("random forest (smartcore trees, {} trees, depth {depth}, Gini, sqrt(D) entries per split) on per-sequence summaries", cfg.trees);
    Ok(ForestAuc { auc: summarise(name, seq, per_fold), config: *cfg, permutation_importance })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two domains over `d` entries of seeded noise; entry 0 of the
    /// synthetic ones shifted by `shift`, entry 1 (when `xor`) a sign
    /// interaction no single entry shows.
    fn planted(n: usize, d: usize, shift: f64, xor: bool, seed: u64) -> Sequences {
        let mut rng = SplitMix64::new(seed);
        let mut row = |synthetic: bool| -> Vec<f64> {
            let mut x: Vec<f64> = (0..d).map(|_| rng.uniform() - 0.5).collect();
            if synthetic {
                x[0] += shift;
                if xor {
                    // Synthetic: entries 1 and 2 share a sign; real: they do not.
                    x[2] = x[2].abs() * x[1].signum();
                }
            } else if xor {
                x[2] = -x[2].abs() * x[1].signum();
            }
            x
        };
        let real = (0..n).map(|_| row(false)).collect();
        let synthetic = (0..n).map(|_| row(true)).collect();
        Sequences::ungrouped((0..d).map(|k| format!("f{k}")).collect(), real, synthetic)
    }

    #[test]
    fn identical_domains_are_near_chance_and_a_shift_is_found() {
        let same = planted(150, 4, 0.0, false, 3);
        let lr = logistic_auc(&same, 5, 1).unwrap();
        let rf = forest_auc(&same, 5, 1, &ForestConfig { trees: 30, ..Default::default() }).unwrap();
        // No difference to find: at most chance (held-out AUC under the null
        // sits a little below 0.5, as each held-out part mirrors its
        // training part's chance difference).
        assert!(lr.auc_mean < 0.6, "{lr:?}");
        assert!(rf.auc.auc_mean < 0.6, "{:?}", rf.auc);
        let apart = planted(150, 4, 3.0, false, 3);
        assert!(logistic_auc(&apart, 5, 1).unwrap().auc_mean > 0.99);
        let rf = forest_auc(&apart, 5, 1, &ForestConfig { trees: 30, ..Default::default() }).unwrap();
        assert!(rf.auc.auc_mean > 0.99, "{:?}", rf.auc);
        assert_eq!(rf.permutation_importance[0].feature, "f0", "{:?}", rf.permutation_importance);
    }

    #[test]
    fn the_forest_finds_an_interaction_the_logistic_model_cannot() {
        let xor = planted(200, 4, 0.0, true, 5);
        let lr = logistic_auc(&xor, 5, 1).unwrap().auc_mean;
        let rf = forest_auc(&xor, 5, 1, &ForestConfig { trees: 50, ..Default::default() }).unwrap();
        assert!(lr < 0.65, "logistic {lr}");
        assert!(rf.auc.auc_mean > 0.85, "forest {:?}", rf.auc);
        let top: Vec<&str> = rf.permutation_importance[..2].iter().map(|i| i.feature.as_str()).collect();
        assert!(top.contains(&"f1") && top.contains(&"f2"), "{top:?}");
    }

    #[test]
    fn same_seed_same_figures() {
        let s = planted(80, 3, 0.3, true, 7);
        let cfg = ForestConfig { trees: 20, ..Default::default() };
        assert_eq!(forest_auc(&s, 4, 2, &cfg).unwrap(), forest_auc(&s, 4, 2, &cfg).unwrap());
        assert_eq!(logistic_auc(&s, 4, 2).unwrap(), logistic_auc(&s, 4, 2).unwrap());
    }

    /// `drives` drives per domain of `per_drive` sequences each, a drive
    /// being a random point in 3 dimensions plus small noise: the domains
    /// draw their drives alike, so only drive identity tells them apart.
    fn clustered(drives: usize, per_drive: usize, grouped: bool) -> Sequences {
        let mut rng = SplitMix64::new(9);
        let mut domain = |tag: &str| -> (Vec<Vec<f64>>, Vec<String>) {
            let mut rows = Vec::new();
            let mut ids = Vec::new();
            for d in 0..drives {
                let centre: Vec<f64> = (0..3).map(|_| 2.0 * rng.uniform() - 1.0).collect();
                for i in 0..per_drive {
                    rows.push(centre.iter().map(|c| c + 0.02 * (rng.uniform() - 0.5)).collect());
                    ids.push(if grouped { format!("{tag}{d}") } else { format!("{tag}{d}_{i}") });
                }
            }
            (rows, ids)
        };
        let (real, real_drives) = domain("r");
        let (synthetic, synthetic_drives) = domain("s");
        Sequences { names: vec!["a".into(), "b".into(), "c".into()], real, synthetic, real_drives, synthetic_drives }
    }

    #[test]
    fn grouped_folds_keep_a_classifier_from_winning_by_recognising_drives() {
        let cfg = ForestConfig { trees: 30, ..Default::default() };
        let split_drives = forest_auc(&clustered(20, 8, false), 5, 1, &cfg).unwrap().auc.auc_mean;
        let whole_drives = forest_auc(&clustered(20, 8, true), 5, 1, &cfg).unwrap().auc.auc_mean;
        assert!(split_drives > 0.9, "drives on both sides: {split_drives}");
        assert!(whole_drives < 0.7, "whole drives held out: {whole_drives}");
    }

    #[test]
    fn too_few_sequences_is_an_error() {
        let s = planted(3, 2, 0.0, false, 1);
        assert!(matches!(logistic_auc(&s, 5, 1), Err(RealismError::TooFew { folds: 5, real: 3, synthetic: 3 })));
    }
}
