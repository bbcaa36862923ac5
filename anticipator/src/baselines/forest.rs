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

use super::concat::{concat_prefix, window_step, WindowState};
use super::BaselineError;
use crate::setting::Setting;
use crate::sequence_model::{SequenceModel, StepError, StepState};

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

    /// Vote fractions (K, the setting's order) of one concatenated vector.
    fn class_probs(&self, vector: &[f64]) -> Result<Vec<f64>, BaselineError> {
        let k = self.setting.classes().len();
        let x = DenseMatrix::from_2d_vec(&vec![vector.to_vec()]).map_err(smartcore_error)?;
        let mut votes = vec![0.0; k];
        for tree in &self.trees {
            let pred = tree.predict(&x).map_err(smartcore_error)?;
            let class = pred.first().copied().ok_or_else(|| BaselineError::Score("a tree predicted nothing".into()))?;
            // A class outside the setting is a broken tree, not a vote to drop.
            let vote = usize::try_from(class)
                .ok()
                .and_then(|c| votes.get_mut(c))
                .ok_or_else(|| BaselineError::Score(format!("a tree predicted class {class} of {k}")))?;
            *vote += 1.0;
        }
        let n = self.trees.len().max(1) as f64;
        Ok(votes.into_iter().map(|v| v / n).collect())
    }
}

impl SequenceModel for Forest {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn zero_state(&self) -> StepState {
        StepState::new(WindowState::new(self.dim))
    }

    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        window_step(&self.name, self.dim, state, window, |v| self.class_probs(v))
    }
}
