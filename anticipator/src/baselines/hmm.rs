//! The HMM baselines (HMM E, HMM F, HMM E+F): one ergodic HMM per maneuver,
//! full-covariance Gaussian emissions, trained by Baum-Welch.

use super::em::{check_sequences, converged, kmeans_assign, log_normalise, weighted_moments, EmConfig, EmTrace};
use super::forward_backward::{forward_start, forward_step, posteriors};
use super::gaussian::Gaussian;
use super::linalg::{zeros, Matrix};
use crate::rng::SplitMix64;
use super::BaselineError;

#[derive(Debug, Clone, PartialEq)]
pub struct GaussianHmm {
    pub log_init: Vec<f64>,
    /// `log_trans[i][j] = log P(h_t = j | h_{t-1} = i)`.
    pub log_trans: Matrix,
    pub emissions: Vec<Gaussian>,
}

impl GaussianHmm {
    pub fn states(&self) -> usize {
        self.log_init.len()
    }

    fn log_emit(&self, sequence: &[Vec<f64>]) -> Vec<Vec<f64>> {
        sequence.iter().map(|x| self.emissions.iter().map(|g| g.log_density(x)).collect()).collect()
    }

    /// One forward-filter update: the log forward variables after `x`,
    /// from the previous ones (`None` before the first observation).
    /// Their log-sum-exp is `log p(x_1..x_t)`.
    pub fn filter(&self, alpha: Option<&[f64]>, x: &[f64]) -> Vec<f64> {
        let emit: Vec<f64> = self.emissions.iter().map(|g| g.log_density(x)).collect();
        match alpha {
            None => forward_start(&self.log_init, &emit),
            Some(prev) => forward_step(prev, &self.log_trans, &emit),
        }
    }

    /// Baum-Welch from a k-means start. Deterministic for `config.seed`.
    pub fn fit(sequences: &[&[Vec<f64>]], config: &EmConfig) -> Result<(GaussianHmm, EmTrace), BaselineError> {
        let dim = check_sequences(sequences, config)?;
        let s = config.states;
        let frames: Vec<&[f64]> = sequences.iter().flat_map(|q| q.iter().map(Vec::as_slice)).collect();
        let assign = kmeans_assign(&frames, s, config.seed);
        let mut model = Self::from_assignment(sequences, &frames, &assign, dim, config);
        let mut trace = EmTrace::default();
        for _iteration in 0..config.max_iterations {
            let (next, log_likelihood) = model.em_step(sequences, &frames, config);
            trace.log_likelihoods.push(log_likelihood);
            if converged(&trace, sequences.len(), config) {
                break;
            }
            model = next;
        }
        if !trace.log_likelihoods.iter().all(|l| l.is_finite()) {
            return Err(BaselineError::NonFinite);
        }
        Ok((model, trace))
    }

    /// The start: emissions from the k-means clusters, transitions from the
    /// hard path, both smoothed so no transition starts at probability 0.
    fn from_assignment(sequences: &[&[Vec<f64>]], frames: &[&[f64]], assign: &[usize], dim: usize, config: &EmConfig) -> GaussianHmm {
        let s = config.states;
        let mut init = vec![1.0; s];
        let mut trans = vec![vec![1.0; s]; s];
        let mut offset = 0;
        for q in sequences {
            init[assign[offset]] += 1.0;
            for t in 1..q.len() {
                trans[assign[offset + t - 1]][assign[offset + t]] += 1.0;
            }
            offset += q.len();
        }
        let pooled = weighted_moments(frames, &vec![1.0; frames.len()]).unwrap_or((vec![0.0; dim], zeros(dim)));
        let emissions = (0..s)
            .map(|k| {
                let w: Vec<f64> = assign.iter().map(|&a| if a == k { 1.0 } else { 0.0 }).collect();
                let (mean, cov) = weighted_moments(frames, &w).unwrap_or_else(|| pooled.clone());
                Gaussian::new(mean, &cov, config.variance_floor)
            })
            .collect();
        GaussianHmm {
            log_init: log_normalise(&init).unwrap_or_else(|| vec![-(s as f64).ln(); s]),
            log_trans: trans.iter().map(|r| log_normalise(r).unwrap_or_else(|| vec![-(s as f64).ln(); s])).collect(),
            emissions,
        }
    }

    /// One E-step at the current parameters and the M-step after it:
    /// `(updated model, log-likelihood at the current parameters)`.
    fn em_step(&self, sequences: &[&[Vec<f64>]], frames: &[&[f64]], config: &EmConfig) -> (GaussianHmm, f64) {
        let s = self.states();
        let mut init = vec![0.0; s];
        let mut trans = zeros(s);
        let mut weights = vec![vec![0.0; frames.len()]; s];
        let mut total = 0.0;
        let mut offset = 0;
        for q in sequences {
            let post = posteriors(&self.log_init, std::slice::from_ref(&self.log_trans), &self.log_emit(q));
            total += post.log_likelihood;
            for (i, g) in post.gamma[0].iter().enumerate() {
                init[i] += g;
            }
            for xi in &post.xi {
                for (row, xrow) in trans.iter_mut().zip(xi) {
                    row.iter_mut().zip(xrow).for_each(|(a, b)| *a += b);
                }
            }
            for (t, g) in post.gamma.iter().enumerate() {
                for (i, &gi) in g.iter().enumerate() {
                    weights[i][offset + t] = gi;
                }
            }
            offset += q.len();
        }
        let emissions = (0..s)
            .map(|i| match weighted_moments(frames, &weights[i]) {
                Some((mean, cov)) => Gaussian::new(mean, &cov, config.variance_floor),
                None => self.emissions[i].clone(),
            })
            .collect();
        let next = GaussianHmm {
            log_init: log_normalise(&init).unwrap_or_else(|| self.log_init.clone()),
            log_trans: trans
                .iter()
                .zip(&self.log_trans)
                .map(|(row, old)| log_normalise(row).unwrap_or_else(|| old.clone()))
                .collect(),
            emissions,
        };
        (next, total)
    }

    /// A sequence drawn from the model (for tests and simulations).
    pub fn sample(&self, len: usize, rng: &mut SplitMix64) -> (Vec<usize>, Vec<Vec<f64>>) {
        let mut states: Vec<usize> = Vec::with_capacity(len);
        let mut out = Vec::with_capacity(len);
        let probs: fn(&[f64]) -> Vec<f64> = |logs: &[f64]| logs.iter().map(|l| l.exp()).collect::<Vec<f64>>();
        for t in 0..len {
            let h = if t == 0 {
                rng.categorical(&probs(&self.log_init))
            } else {
                rng.categorical(&probs(&self.log_trans[states[t - 1]]))
            };
            states.push(h);
            out.push(sample_gaussian(&self.emissions[h], &self.emissions[h].mean, rng));
        }
        (states, out)
    }
}

/// `mean + L e` with `L L^T` the covariance (Cholesky), `e` standard normal.
pub(crate) fn sample_gaussian(g: &Gaussian, mean: &[f64], rng: &mut SplitMix64) -> Vec<f64> {
    let n = g.dim();
    let c = &g.covariance;
    let mut l = zeros(n);
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i][k] * l[j][k]).sum();
            if i == j {
                l[i][j] = (c[i][i] - s).max(0.0).sqrt();
            } else if l[j][j] > 0.0 {
                l[i][j] = (c[i][j] - s) / l[j][j];
            }
        }
    }
    let e: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
    (0..n).map(|i| mean[i] + (0..=i).map(|k| l[i][k] * e[k]).sum::<f64>()).collect()
}
