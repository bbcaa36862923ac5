//! Forward-backward in log space for chains whose transition matrix may
//! change every step (IOHMM, AIO-HMM) or not (HMM). Log space because a
//! 13-dimensional Gaussian density over 7 steps easily underflows f64 when
//! the variance floor is small.

use super::linalg::{log_sum_exp, Matrix};

/// What the E-step needs from one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Posteriors {
    /// `log p(observations)` of the whole sequence.
    pub log_likelihood: f64,
    /// `gamma[t][i] = P(h_t = i | observations)`.
    pub gamma: Vec<Vec<f64>>,
    /// `xi[t][i][j] = P(h_t = i, h_{t+1} = j | observations)`, `T - 1` steps.
    pub xi: Vec<Matrix>,
}

/// The transition into step `t` (`t >= 1`): `log_trans[t - 1]`, or the one
/// shared matrix when `log_trans` has length 1.
fn trans_into(log_trans: &[Matrix], t: usize) -> &Matrix {
    if log_trans.len() == 1 {
        &log_trans[0]
    } else {
        &log_trans[t - 1]
    }
}

/// Log forward variables `alpha[t][j] = log p(o_1..o_t, h_t = j)`.
/// `log_emit` is `T x S`; `log_trans` holds `T - 1` matrices (`[i][j]` =
/// `log P(h_t = j | h_{t-1} = i)`) or one shared matrix.
pub fn log_forward(log_init: &[f64], log_trans: &[Matrix], log_emit: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut alpha: Vec<Vec<f64>> = Vec::with_capacity(log_emit.len());
    for (t, emit) in log_emit.iter().enumerate() {
        let row = match t.checked_sub(1) {
            None => forward_start(log_init, emit),
            Some(p) => forward_step(&alpha[p], trans_into(log_trans, t), emit),
        };
        alpha.push(row);
    }
    alpha
}

/// The first forward variables: `log_init[j] + log_emit[j]`.
pub fn forward_start(log_init: &[f64], emit: &[f64]) -> Vec<f64> {
    (0..log_init.len()).map(|j| log_init[j] + emit[j]).collect()
}

/// One forward-filter update: `alpha_t` from `alpha_{t-1}`, the transition
/// into step `t` and step `t`'s log emissions. The online baselines call it
/// once a window; [`log_forward`] folds it, so both give the same bits.
pub fn forward_step(prev: &[f64], log_trans: &Matrix, emit: &[f64]) -> Vec<f64> {
    let s = prev.len();
    (0..s).map(|j| log_sum_exp((0..s).map(|i| prev[i] + log_trans[i][j])) + emit[j]).collect()
}

/// Forward-backward on one sequence (non-empty).
pub fn posteriors(log_init: &[f64], log_trans: &[Matrix], log_emit: &[Vec<f64>]) -> Posteriors {
    let s = log_init.len();
    let n = log_emit.len();
    let alpha = log_forward(log_init, log_trans, log_emit);
    let log_likelihood = alpha.last().map(|row| log_sum_exp(row.iter().copied())).unwrap_or(0.0);
    let mut beta = vec![vec![0.0; s]; n];
    for t in (0..n.saturating_sub(1)).rev() {
        let a = trans_into(log_trans, t + 1);
        for i in 0..s {
            beta[t][i] = log_sum_exp((0..s).map(|j| a[i][j] + log_emit[t + 1][j] + beta[t + 1][j]));
        }
    }
    let gamma = (0..n)
        .map(|t| (0..s).map(|i| (alpha[t][i] + beta[t][i] - log_likelihood).exp()).collect())
        .collect();
    let xi = (0..n.saturating_sub(1))
        .map(|t| {
            let a = trans_into(log_trans, t + 1);
            (0..s)
                .map(|i| {
                    (0..s)
                        .map(|j| (alpha[t][i] + a[i][j] + log_emit[t + 1][j] + beta[t + 1][j] - log_likelihood).exp())
                        .collect()
                })
                .collect()
        })
        .collect();
    Posteriors { log_likelihood, gamma, xi }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every hidden path of a tiny chain, enumerated.
    fn brute_force(init: &[f64], trans: &[Matrix], emit: &[Vec<f64>]) -> (f64, Vec<Vec<f64>>, Vec<Matrix>) {
        let s = init.len();
        let n = emit.len();
        let mut total = 0.0;
        let mut gamma = vec![vec![0.0; s]; n];
        let mut xi = vec![vec![vec![0.0; s]; s]; n - 1];
        let paths = s.pow(n as u32);
        for code in 0..paths {
            let path: Vec<usize> = (0..n).map(|t| (code / s.pow(t as u32)) % s).collect();
            let mut p = init[path[0]] * emit[0][path[0]];
            for t in 1..n {
                p *= trans[t - 1][path[t - 1]][path[t]] * emit[t][path[t]];
            }
            total += p;
            for t in 0..n {
                gamma[t][path[t]] += p;
            }
            for t in 0..n - 1 {
                xi[t][path[t]][path[t + 1]] += p;
            }
        }
        for row in gamma.iter_mut() {
            row.iter_mut().for_each(|g| *g /= total);
        }
        for m in xi.iter_mut() {
            m.iter_mut().flatten().for_each(|x| *x /= total);
        }
        (total.ln(), gamma, xi)
    }

    #[test]
    fn forward_backward_matches_enumeration() {
        // 3 states, 4 steps, a different transition matrix every step.
        let init = vec![0.5, 0.3, 0.2];
        let trans: Vec<Matrix> = (0..3)
            .map(|t| {
                let f = t as f64 * 0.1;
                vec![
                    vec![0.6 - f, 0.3, 0.1 + f],
                    vec![0.2, 0.5 + f, 0.3 - f],
                    vec![0.25, 0.25, 0.5],
                ]
            })
            .collect();
        let emit = vec![
            vec![0.9, 0.1, 0.3],
            vec![0.2, 0.7, 0.05],
            vec![0.4, 0.4, 0.6],
            vec![0.01, 0.8, 0.3],
        ];
        let (ll, gamma, xi) = brute_force(&init, &trans, &emit);
        let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<_>>();
        let log_trans: Vec<Matrix> = trans.iter().map(|m| m.iter().map(|r| ln(r)).collect()).collect();
        let log_emit: Vec<Vec<f64>> = emit.iter().map(|r| ln(r)).collect();
        let post = posteriors(&ln(&init), &log_trans, &log_emit);
        assert!((post.log_likelihood - ll).abs() < 1e-12, "{} vs {}", post.log_likelihood, ll);
        for t in 0..4 {
            for i in 0..3 {
                assert!((post.gamma[t][i] - gamma[t][i]).abs() < 1e-12);
            }
        }
        for t in 0..3 {
            for i in 0..3 {
                for j in 0..3 {
                    assert!((post.xi[t][i][j] - xi[t][i][j]).abs() < 1e-12);
                }
            }
        }
        // Prefix likelihoods: the enumeration on each prefix.
        let prefixes: Vec<f64> = log_forward(&ln(&init), &log_trans, &log_emit).iter().map(|row| log_sum_exp(row.iter().copied())).collect();
        for t in 1..=4 {
            let expected = if t == 1 {
                (0..3).map(|i| init[i] * emit[0][i]).sum::<f64>().ln()
            } else {
                brute_force(&init, &trans[..t - 1], &emit[..t]).0
            };
            assert!((prefixes[t - 1] - expected).abs() < 1e-12);
        }
    }
}
