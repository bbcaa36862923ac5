//! The random-forest baseline: 150 trees of depth 10 (the paper's) on the
//! concatenated windows, with smartcore.
//!
//! smartcore's forest only returns the majority class, and the scorer
//! needs probabilities to threshold, so the forest is grown as 150
//! one-tree smartcore forests (each a bootstrap sample with sqrt(D)
//! candidate features per split, seeded `seed + i`, which is how smartcore
//! seeds its own trees) and the probability of a class is its vote fraction.

use smartcore::ensemble::random_forest_classifier::{RandomForestClassifier, RandomForestClassifierParameters};
use smartcore::linalg::basic::matrix::DenseMatrix;

use super::concat::{concat_prefix, prefix_vectors};
use super::BaselineError;
use crate::setting::Setting;
use crate::sequence_model::SequenceModel;

type Tree = RandomForestClassifier<f64, i32, DenseMatrix<f64>, Vec<i32>>;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForestConfig {
    pub trees: u16,
    pub max_depth: u16,
    pub seed: u64,
}

impl Default for ForestConfig {
    fn default() -> Self {
        ForestConfig { trees: 150, max_depth: 10, seed: 0 }
    }
}

pub struct Forest {
    name: String,
    setting: Setting,
    dim: usize,
    trees: Vec<Tree>,
}

impl std::fmt::Debug for Forest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Forest").field("name", &self.name).field("trees", &self.trees.len()).finish_non_exhaustive()
    }
}

fn smartcore_error(e: smartcore::error::Failed) -> BaselineError {
    BaselineError::Smartcore(e.to_string())
}

impl Forest {
    /// Trees split on raw values, so no standardisation.
    pub fn fit(name: &str, setting: Setting, sequences: &[(&[Vec<f32>], usize)], config: &ForestConfig) -> Result<Forest, BaselineError> {
        let dim = sequences.iter().find_map(|(s, _)| s.first()).map(Vec::len).ok_or(BaselineError::NoTrainingData)?;
        let rows: Vec<Vec<f64>> = sequences.iter().map(|(s, _)| concat_prefix(s, dim)).collect();
        let y: Vec<i32> = sequences.iter().map(|(_, c)| *c as i32).collect();
        let x = DenseMatrix::from_2d_vec(&rows).map_err(smartcore_error)?;
        let trees = (0..config.trees)
            .map(|i| {
                let params = RandomForestClassifierParameters::default()
                    .with_n_trees(1)
                    .with_max_depth(config.max_depth)
                    .with_seed(config.seed.wrapping_add(u64::from(i)));
                Tree::fit(&x, &y, params)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(smartcore_error)?;
        Ok(Forest { name: name.to_string(), setting, dim, trees })
    }

    /// Vote fractions (K, the setting's order) of each prefix.
    pub fn prefix_class_probs(&self, sequence: &[Vec<f32>]) -> Result<Vec<Vec<f64>>, BaselineError> {
        if sequence.is_empty() {
            return Ok(Vec::new());
        }
        let k = self.setting.classes().len();
        let rows = prefix_vectors(sequence, self.dim);
        let x = DenseMatrix::from_2d_vec(&rows).map_err(smartcore_error)?;
        let mut votes = vec![vec![0.0; k]; rows.len()];
        for tree in &self.trees {
            let pred = tree.predict(&x).map_err(smartcore_error)?;
            for (row, &c) in votes.iter_mut().zip(&pred) {
                if let Some(v) = usize::try_from(c).ok().and_then(|c| row.get_mut(c)) {
                    *v += 1.0;
                }
            }
        }
        let n = self.trees.len().max(1) as f64;
        Ok(votes.into_iter().map(|r| r.into_iter().map(|v| v / n).collect()).collect())
    }
}

impl SequenceModel for Forest {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn step_probs(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let k = self.setting.classes().len();
        let probs = self.prefix_class_probs(sequence).unwrap_or_else(|_| vec![vec![1.0 / k as f64; k]; sequence.len()]);
        probs
            .into_iter()
            .map(|p| std::iter::once(0.0f32).chain(p.into_iter().map(|x| x as f32)).collect())
            .collect()
    }
}
