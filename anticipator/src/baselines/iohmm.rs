//! IOHMM and AIO-HMM (paper, Appendix A): one model per maneuver of the face
//! features `z` given the outside features `x`.
//!
//! - Transitions are log-linear in the inputs:
//!   `P(h_t = j | h_{t-1} = i, x_t) = softmax_j(w_ij . [x_t; 1])` (a bias
//!   term is appended to `x`). The first state has a plain distribution `pi`
//!   (the paper does not say; an input-free start keeps the M-step closed).
//! - Emissions are `N(z_t | mu_it, Sigma_i)` with full covariance, where
//!   `mu_it = mu_i` (IOHMM) or `(1 + a_i . x_t + b_i . z_{t-1}) mu_i`
//!   (AIO-HMM; `z_0` before the first step is taken as 0).
//! - EM: log-space forward-backward; the M-step is closed form for `pi`,
//!   `mu_i`, `(a_i, b_i)` and `Sigma_i` (coordinate-wise, each an exact
//!   maximiser of the expected complete log-likelihood given the others) and
//!   backtracking gradient ascent for `w` (a step is kept only when it raises
//!   its part of that objective), so the likelihood never decreases.

use super::em::{check_sequences, converged, kmeans_assign, log_normalise, weighted_moments, EmConfig, EmTrace};
use super::forward_backward::{forward_start, forward_step, posteriors};
use super::gaussian::Gaussian;
use super::hmm::sample_gaussian;
use super::linalg::{add_outer, dot, log_sum_exp, mat_vec, solve_psd, zeros, Matrix};
use crate::rng::SplitMix64;
use super::BaselineError;

/// One training or test sequence: inputs `x_t` and outputs `z_t`.
#[derive(Debug, Clone, PartialEq)]
pub struct IoSequence {
    pub inputs: Vec<Vec<f64>>,
    pub outputs: Vec<Vec<f64>>,
}

/// The emission parameters of one hidden state.
#[derive(Debug, Clone, PartialEq)]
pub struct IoState {
    /// `mu_i` and `Sigma_i`.
    pub emission: Gaussian,
    /// `a_i` (input dim), zero for the IOHMM.
    pub a: Vec<f64>,
    /// `b_i` (output dim), zero for the IOHMM.
    pub b: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct IoHmm {
    pub autoregressive: bool,
    pub log_init: Vec<f64>,
    /// `weights[i][j]`: `w_ij`, input dim + 1 (the bias is last).
    pub weights: Vec<Matrix>,
    pub states: Vec<IoState>,
}

fn with_bias(x: &[f64]) -> Vec<f64> {
    let mut u = x.to_vec();
    u.push(1.0);
    u
}

/// `[x_t; z_{t-1}]`, the regressors of the autoregressive mean scale.
fn regressors(seq: &IoSequence, t: usize) -> Vec<f64> {
    let mut u = seq.inputs[t].clone();
    match t.checked_sub(1) {
        Some(p) => u.extend_from_slice(&seq.outputs[p]),
        None => u.extend(std::iter::repeat_n(0.0, seq.outputs[t].len())),
    }
    u
}

/// Log-softmax of `w_i . u` over `j`.
fn log_softmax_row(weights_i: &Matrix, u: &[f64]) -> Vec<f64> {
    let scores: Vec<f64> = weights_i.iter().map(|w| dot(w, u)).collect();
    let norm = log_sum_exp(scores.iter().copied());
    scores.iter().map(|s| s - norm).collect()
}

impl IoHmm {
    pub fn state_count(&self) -> usize {
        self.log_init.len()
    }

    /// The mean scale `1 + a . x_t + b . z_{t-1}` (1 for the IOHMM).
    fn scale(&self, state: &IoState, seq: &IoSequence, t: usize) -> f64 {
        self.scale_at(state, &seq.inputs[t], t.checked_sub(1).map(|p| seq.outputs[p].as_slice()))
    }

    /// The scale at a step with inputs `x` after outputs `z_prev` (`None`
    /// at the first step, where `z_0` is taken as 0).
    fn scale_at(&self, state: &IoState, x: &[f64], z_prev: Option<&[f64]>) -> f64 {
        if !self.autoregressive {
            return 1.0;
        }
        let prev = z_prev.map(|z| dot(&state.b, z)).unwrap_or(0.0);
        1.0 + dot(&state.a, x) + prev
    }

    /// The transition into a step with inputs `x`.
    fn log_trans_at(&self, x: &[f64]) -> Matrix {
        let u = with_bias(x);
        self.weights.iter().map(|w_i| log_softmax_row(w_i, &u)).collect()
    }

    /// Each state's log emission of `z` at a step with inputs `x`.
    fn log_emit_at(&self, x: &[f64], z: &[f64], z_prev: Option<&[f64]>) -> Vec<f64> {
        self.states
            .iter()
            .map(|st| {
                let c = self.scale_at(st, x, z_prev);
                let mean: Vec<f64> = st.emission.mean.iter().map(|m| c * m).collect();
                st.emission.log_density_with_mean(z, &mean)
            })
            .collect()
    }

    fn log_trans(&self, seq: &IoSequence) -> Vec<Matrix> {
        (1..seq.inputs.len()).map(|t| self.log_trans_at(&seq.inputs[t])).collect()
    }

    fn log_emit(&self, seq: &IoSequence) -> Vec<Vec<f64>> {
        (0..seq.outputs.len())
            .map(|t| self.log_emit_at(&seq.inputs[t], &seq.outputs[t], t.checked_sub(1).map(|p| seq.outputs[p].as_slice())))
            .collect()
    }

    /// One forward-filter update: the log forward variables after inputs
    /// `x` and outputs `z`, from the previous ones (`None` before the first
    /// step) and the previous outputs. Their log-sum-exp is
    /// `log p(z_1..z_t | x_1..x_t)`.
    pub fn filter(&self, alpha: Option<&[f64]>, x: &[f64], z: &[f64], z_prev: Option<&[f64]>) -> Vec<f64> {
        let emit = self.log_emit_at(x, z, z_prev);
        match alpha {
            None => forward_start(&self.log_init, &emit),
            Some(prev) => forward_step(prev, &self.log_trans_at(x), &emit),
        }
    }

    /// EM from a k-means start on the outputs. Deterministic for the seed.
    pub fn fit(sequences: &[IoSequence], autoregressive: bool, config: &EmConfig) -> Result<(IoHmm, EmTrace), BaselineError> {
        let outputs: Vec<&[Vec<f64>]> = sequences.iter().map(|q| q.outputs.as_slice()).collect();
        let inputs: Vec<&[Vec<f64>]> = sequences.iter().map(|q| q.inputs.as_slice()).collect();
        let dz = check_sequences(&outputs, config)?;
        let dx = check_sequences(&inputs, config)?;
        if sequences.iter().any(|q| q.inputs.len() != q.outputs.len()) {
            return Err(BaselineError::Config("inputs and outputs differ in length".into()));
        }
        let s = config.states;
        let frames: Vec<&[f64]> = outputs.iter().flat_map(|q| q.iter().map(Vec::as_slice)).collect();
        let assign = kmeans_assign(&frames, s, config.seed);
        let mut init = vec![1.0; s];
        let mut offset = 0;
        for q in &outputs {
            init[assign[offset]] += 1.0;
            offset += q.len();
        }
        let pooled = weighted_moments(&frames, &vec![1.0; frames.len()]).unwrap_or((vec![0.0; dz], zeros(dz)));
        let states = (0..s)
            .map(|k| {
                let w: Vec<f64> = assign.iter().map(|&a| if a == k { 1.0 } else { 0.0 }).collect();
                let (mean, cov) = weighted_moments(&frames, &w).unwrap_or_else(|| pooled.clone());
                IoState { emission: Gaussian::new(mean, &cov, config.variance_floor), a: vec![0.0; dx], b: vec![0.0; dz] }
            })
            .collect();
        // Transitions start input-free, favouring staying (the k-means
        // clusters are not ordered in time, so no other prior is implied).
        let weights = (0..s)
            .map(|i| (0..s).map(|j| {
                let mut w = vec![0.0; dx + 1];
                w[dx] = if i == j { 1.0 } else { 0.0 };
                w
            }).collect())
            .collect();
        let mut model = IoHmm {
            autoregressive,
            log_init: log_normalise(&init).unwrap_or_else(|| vec![-(s as f64).ln(); s]),
            weights,
            states,
        };
        let mut trace = EmTrace::default();
        for _iteration in 0..config.max_iterations {
            let (next, log_likelihood) = model.em_step(sequences, config);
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

    fn em_step(&self, sequences: &[IoSequence], config: &EmConfig) -> (IoHmm, f64) {
        let s = self.state_count();
        let mut total = 0.0;
        let mut init = vec![0.0; s];
        // Per state: (u_t with bias, xi_t(i, .)) for the transition M-step.
        let du = self.weights.first().and_then(|w| w.first()).map_or(1, Vec::len);
        let mut trans_data: Vec<TransitionData> = vec![TransitionData { du, s, ..TransitionData::default() }; s];
        // Per state: the frames' (sequence, step, gamma).
        let mut gammas: Vec<Vec<(usize, usize, f64)>> = vec![Vec::new(); s];
        for (n, q) in sequences.iter().enumerate() {
            let post = posteriors(&self.log_init, &self.log_trans(q), &self.log_emit(q));
            total += post.log_likelihood;
            init.iter_mut().zip(&post.gamma[0]).for_each(|(a, g)| *a += g);
            for (t, xi) in post.xi.iter().enumerate() {
                let u = with_bias(&q.inputs[t + 1]);
                for (i, row) in xi.iter().enumerate() {
                    if row.iter().sum::<f64>() > 1e-12 {
                        trans_data[i].u.extend_from_slice(&u);
                        trans_data[i].xi.extend_from_slice(row);
                    }
                }
            }
            for (t, g) in post.gamma.iter().enumerate() {
                for (i, &gi) in g.iter().enumerate() {
                    if gi > 1e-12 {
                        gammas[i].push((n, t, gi));
                    }
                }
            }
        }
        let states = (0..s)
            .map(|i| self.update_state(i, &gammas[i], sequences, config))
            .collect();
        let weights = (0..s)
            .map(|i| ascend_transition_weights(&self.weights[i], &trans_data[i], config.gradient_steps))
            .collect();
        let next = IoHmm {
            autoregressive: self.autoregressive,
            log_init: log_normalise(&init).unwrap_or_else(|| self.log_init.clone()),
            weights,
            states,
        };
        (next, total)
    }

    /// Closed-form emission update of one state, coordinate-wise:
    /// `mu` given the scales `c_t`; then `(a, b)` given `mu` and the old
    /// precision (a weighted least-squares problem); then `Sigma`.
    fn update_state(&self, i: usize, gammas: &[(usize, usize, f64)], sequences: &[IoSequence], config: &EmConfig) -> IoState {
        let old = &self.states[i];
        let weight: f64 = gammas.iter().map(|g| g.2).sum();
        if weight <= 1e-10 {
            return old.clone();
        }
        let dz = old.emission.dim();
        let z = |n: usize, t: usize| &sequences[n].outputs[t];
        // mu = sum g c z / sum g c^2 (independent of Sigma).
        let scales: Vec<f64> = gammas.iter().map(|&(n, t, _)| self.scale(old, &sequences[n], t)).collect();
        let den: f64 = gammas.iter().zip(&scales).map(|(g, c)| g.2 * c * c).sum();
        let mut mu = old.emission.mean.clone();
        if den > 1e-12 {
            mu = vec![0.0; dz];
            for (&(n, t, g), c) in gammas.iter().zip(&scales) {
                mu.iter_mut().zip(z(n, t)).for_each(|(m, x)| *m += g * c * x);
            }
            mu.iter_mut().for_each(|m| *m /= den);
        }
        let (mut a, mut b) = (old.a.clone(), old.b.clone());
        if self.autoregressive {
            // c_t = 1 + theta . u_t; minimise sum g (r_t - (theta . u_t) mu)^T P (...)
            // with r_t = z_t - mu: m (sum g u u^T) theta = sum g (mu^T P r_t) u.
            let p = old.emission.precision();
            let p_mu = mat_vec(p, &mu);
            let m = dot(&mu, &p_mu);
            let dim = a.len() + b.len();
            let mut lhs = zeros(dim);
            let mut rhs = vec![0.0; dim];
            for &(n, t, g) in gammas {
                let u = regressors(&sequences[n], t);
                add_outer(&mut lhs, &u, g * m);
                let r: Vec<f64> = z(n, t).iter().zip(&mu).map(|(x, m)| x - m).collect();
                let s = dot(&p_mu, &r);
                rhs.iter_mut().zip(&u).for_each(|(acc, ui)| *acc += g * s * ui);
            }
            if m > 1e-12 {
                let theta = solve_psd(&lhs, &rhs);
                a = theta[..a.len()].to_vec();
                b = theta[a.len()..].to_vec();
            }
        }
        let probe = IoState { emission: old.emission.clone(), a: a.clone(), b: b.clone() };
        let mut cov = zeros(dz);
        for &(n, t, g) in gammas {
            let c = self.scale(&probe, &sequences[n], t);
            let d: Vec<f64> = z(n, t).iter().zip(&mu).map(|(x, m)| x - c * m).collect();
            add_outer(&mut cov, &d, g / weight);
        }
        IoState { emission: Gaussian::new(mu, &cov, config.variance_floor), a, b }
    }

    /// A sequence of outputs drawn given the inputs (for tests).
    pub fn sample(&self, inputs: &[Vec<f64>], rng: &mut SplitMix64) -> (Vec<usize>, IoSequence) {
        let mut seq = IoSequence { inputs: inputs.to_vec(), outputs: Vec::with_capacity(inputs.len()) };
        let mut hidden: Vec<usize> = Vec::with_capacity(inputs.len());
        for t in 0..inputs.len() {
            let h = match hidden.last() {
                None => rng.categorical(&self.log_init.iter().map(|l| l.exp()).collect::<Vec<_>>()),
                Some(&prev) => {
                    let row = log_softmax_row(&self.weights[prev], &with_bias(&inputs[t]));
                    rng.categorical(&row.iter().map(|l| l.exp()).collect::<Vec<_>>())
                }
            };
            hidden.push(h);
            let st = &self.states[h];
            // The scale only reads outputs before t, which exist already.
            let c = self.scale(st, &seq, t);
            let mean: Vec<f64> = st.emission.mean.iter().map(|m| c * m).collect();
            seq.outputs.push(sample_gaussian(&st.emission, &mean, rng));
        }
        (hidden, seq)
    }
}

/// One state's transition data, flat: row `n` has regressors
/// `u[n * du..]` (inputs and bias) and targets `xi[n * s..]` = `xi_t(i, .)`.
#[derive(Debug, Clone, Default)]
struct TransitionData {
    du: usize,
    s: usize,
    u: Vec<f64>,
    xi: Vec<f64>,
}

impl TransitionData {
    fn rows(&self) -> usize {
        self.xi.len() / self.s.max(1)
    }

    /// Scores `w_ij . u` into `scores` and returns their log-sum-exp.
    fn scores(&self, w: &[f64], n: usize, scores: &mut [f64]) -> f64 {
        let u = &self.u[n * self.du..(n + 1) * self.du];
        let mut max = f64::NEG_INFINITY;
        for (j, sc) in scores.iter_mut().enumerate() {
            *sc = dot(&w[j * self.du..(j + 1) * self.du], u);
            max = max.max(*sc);
        }
        max + scores.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
    }

    /// `sum_t sum_j xi_t(i, j) log softmax_j(w_i . u_t)`; `w` flat `s x du`.
    fn objective(&self, w: &[f64], scores: &mut [f64]) -> f64 {
        let mut total = 0.0;
        for n in 0..self.rows() {
            let norm = self.scores(w, n, scores);
            let xi = &self.xi[n * self.s..(n + 1) * self.s];
            for (x, sc) in xi.iter().zip(scores.iter()) {
                if *x > 0.0 {
                    total += x * (sc - norm);
                }
            }
        }
        total
    }

    fn gradient(&self, w: &[f64], scores: &mut [f64], grad: &mut [f64]) {
        grad.iter_mut().for_each(|g| *g = 0.0);
        for n in 0..self.rows() {
            let norm = self.scores(w, n, scores);
            let xi = &self.xi[n * self.s..(n + 1) * self.s];
            let mass: f64 = xi.iter().sum();
            let u = &self.u[n * self.du..(n + 1) * self.du];
            for j in 0..self.s {
                let coef = xi[j] - mass * (scores[j] - norm).exp();
                grad[j * self.du..(j + 1) * self.du].iter_mut().zip(u).for_each(|(g, uk)| *g += coef * uk);
            }
        }
    }
}

/// Gradient ascent with backtracking on one state's transition weights; a
/// step is taken only if it raises the objective, so EM stays monotone.
fn ascend_transition_weights(w_i: &Matrix, data: &TransitionData, steps: usize) -> Matrix {
    if data.rows() == 0 || steps == 0 {
        return w_i.clone();
    }
    let du = data.du;
    let mut w: Vec<f64> = w_i.iter().flatten().copied().collect();
    let mut scores = vec![0.0; data.s];
    let mut grad = vec![0.0; w.len()];
    let mut candidate = vec![0.0; w.len()];
    let mass: f64 = data.xi.iter().sum();
    let mut value = data.objective(&w, &mut scores);
    // Step size per unit of mass: the objective's curvature grows with it.
    let mut rate = 1.0 / mass.max(1e-12);
    for _ in 0..steps {
        data.gradient(&w, &mut scores, &mut grad);
        let mut improved = false;
        for _try in 0..30 {
            candidate.iter_mut().zip(w.iter().zip(&grad)).for_each(|(c, (a, g))| *c = a + rate * g);
            let v = data.objective(&candidate, &mut scores);
            if v > value {
                std::mem::swap(&mut w, &mut candidate);
                value = v;
                rate *= 1.5;
                improved = true;
                break;
            }
            rate *= 0.5;
        }
        if !improved {
            break;
        }
    }
    w.chunks(du).map(<[f64]>::to_vec).collect()
}
