//! What the EM-trained models share: settings, the per-iteration trace, and
//! the k-means start.

use super::linalg::{add_outer, zeros, Matrix};
use crate::rng::SplitMix64;
use super::BaselineError;

/// EM settings of one model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmConfig {
    /// Hidden states |S|.
    pub states: usize,
    pub max_iterations: usize,
    /// Stop when the log-likelihood gains less than this per sequence.
    pub tolerance_per_sequence: f64,
    /// Lower bound on every covariance eigenvalue (features are divided by
    /// their training standard deviation first, so this is in those units).
    pub variance_floor: f64,
    /// Gradient steps on the transition weights per M-step (IOHMMs only).
    pub gradient_steps: usize,
    pub seed: u64,
}

impl Default for EmConfig {
    fn default() -> Self {
        EmConfig {
            states: 3,
            max_iterations: 50,
            tolerance_per_sequence: 1e-4,
            variance_floor: 0.01,
            gradient_steps: 10,
            seed: 0,
        }
    }
}

/// The training log-likelihood before each M-step (iteration 0 is the
/// start), so `log_likelihoods[k + 1] >= log_likelihoods[k]` is EM's
/// guarantee.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EmTrace {
    pub log_likelihoods: Vec<f64>,
}

pub(crate) fn check_sequences(sequences: &[&[Vec<f64>]], config: &EmConfig) -> Result<usize, BaselineError> {
    if config.states == 0 {
        return Err(BaselineError::Config("EM needs at least one hidden state".into()));
    }
    let first = sequences
        .iter()
        .find_map(|s| s.first())
        .ok_or(BaselineError::NoTrainingData)?;
    let dim = first.len();
    for s in sequences {
        if s.is_empty() {
            return Err(BaselineError::NoTrainingData);
        }
        if s.iter().any(|x| x.len() != dim) {
            return Err(BaselineError::Dimension { expected: dim, found: s.iter().map(Vec::len).find(|&d| d != dim).unwrap_or(dim) });
        }
        if s.iter().flatten().any(|x| !x.is_finite()) {
            return Err(BaselineError::NonFinite);
        }
    }
    Ok(dim)
}

/// Hard state assignments of every frame by a few rounds of k-means, seeded
/// from distinct frames: a start for EM that does not depend on sequence
/// length (the folds hold sub-sequences of varying length).
pub(crate) fn kmeans_assign(frames: &[&[f64]], k: usize, seed: u64) -> Vec<usize> {
    let mut rng = SplitMix64::new(seed);
    let n = frames.len();
    if n == 0 {
        return Vec::new();
    }
    // k-means++ seeding.
    let mut centres: Vec<Vec<f64>> = vec![frames[(rng.next_u64() % n as u64) as usize].to_vec()];
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    while centres.len() < k {
        let d: Vec<f64> = frames
            .iter()
            .map(|f| centres.iter().map(|c| dist(f, c)).fold(f64::INFINITY, f64::min))
            .collect();
        let pick = if d.iter().sum::<f64>() > 0.0 { rng.categorical(&d) } else { (rng.next_u64() % n as u64) as usize };
        centres.push(frames[pick].to_vec());
    }
    let mut assign = vec![0usize; n];
    for _round in 0..10 {
        for (a, f) in assign.iter_mut().zip(frames) {
            *a = (0..k)
                .min_by(|&i, &j| dist(f, &centres[i]).total_cmp(&dist(f, &centres[j])))
                .unwrap_or(0);
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&[f64]> = frames.iter().zip(&assign).filter(|(_, &a)| a == c).map(|(f, _)| *f).collect();
            if !members.is_empty() {
                for (d, x) in centre.iter_mut().enumerate() {
                    *x = members.iter().map(|m| m[d]).sum::<f64>() / members.len() as f64;
                }
            }
        }
    }
    assign
}

/// Weighted mean and covariance; `None` when the weights sum to ~0.
pub(crate) fn weighted_moments(points: &[&[f64]], weights: &[f64]) -> Option<(Vec<f64>, Matrix)> {
    let dim = points.first()?.len();
    let total: f64 = weights.iter().sum();
    if total <= 1e-10 {
        return None;
    }
    let mut mean = vec![0.0; dim];
    for (p, &w) in points.iter().zip(weights) {
        for (m, x) in mean.iter_mut().zip(p.iter()) {
            *m += w * x;
        }
    }
    mean.iter_mut().for_each(|m| *m /= total);
    let mut cov = zeros(dim);
    for (p, &w) in points.iter().zip(weights) {
        let d: Vec<f64> = p.iter().zip(&mean).map(|(x, m)| x - m).collect();
        add_outer(&mut cov, &d, w / total);
    }
    Some((mean, cov))
}

/// Normalised logs of non-negative counts (`-inf` for a zero count). A row
/// without any mass is `None` (the caller keeps its old values).
pub(crate) fn log_normalise(counts: &[f64]) -> Option<Vec<f64>> {
    let total: f64 = counts.iter().sum();
    if total <= 0.0 {
        return None;
    }
    Some(counts.iter().map(|&c| if c > 0.0 { (c / total).ln() } else { f64::NEG_INFINITY }).collect())
}

/// True when the gain is below the stopping tolerance.
pub(crate) fn converged(trace: &EmTrace, sequences: usize, config: &EmConfig) -> bool {
    match trace.log_likelihoods.as_slice() {
        [.., a, b] => (b - a) < config.tolerance_per_sequence * sequences as f64,
        _ => false,
    }
}
