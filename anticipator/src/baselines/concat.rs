//! The SVM and random-forest input, as Morris et al. and the paper: the
//! context concatenated into one vector. Our data holds 7 windows of D
//! features per event (the paper concatenated 5 s of per-frame features into
//! 3840 dims; the per-frame tracks are not in the folds), so a vector is
//! the 7 x D windows, oldest first.
//!
//! Prefixes: at step t a model sees the t windows so far, left-padded with
//! zero windows to 7, exactly as the train folds pad their shorter
//! (augmented) sequences, so train and test vectors share one layout.

/// Windows per concatenated vector (the folds' T).
pub const WINDOWS: usize = 7;

/// The last `WINDOWS` windows of `prefix`, zero-padded on the left.
pub fn concat_prefix(prefix: &[Vec<f32>], dim: usize) -> Vec<f64> {
    let start = prefix.len().saturating_sub(WINDOWS);
    let kept = &prefix[start..];
    let mut v = vec![0.0; (WINDOWS - kept.len()) * dim];
    for w in kept {
        v.extend(w.iter().map(|&x| f64::from(x)));
    }
    v
}

/// One vector per prefix of `sequence`: row t sees windows 0..=t.
pub fn prefix_vectors(sequence: &[Vec<f32>], dim: usize) -> Vec<Vec<f64>> {
    (1..=sequence.len()).map(|t| concat_prefix(&sequence[..t], dim)).collect()
}

/// Per-column z-scores fitted on the training vectors; the RBF and
/// polynomial kernels need comparable scales.
#[derive(Debug, Clone, PartialEq)]
pub struct Standardizer {
    pub mean: Vec<f64>,
    pub inv_std: Vec<f64>,
}

impl Standardizer {
    pub fn fit(vectors: &[Vec<f64>]) -> Standardizer {
        let dim = vectors.first().map(Vec::len).unwrap_or(0);
        let n = vectors.len().max(1) as f64;
        let mut mean = vec![0.0; dim];
        for v in vectors {
            mean.iter_mut().zip(v).for_each(|(m, x)| *m += x / n);
        }
        let mut var = vec![0.0; dim];
        for v in vectors {
            var.iter_mut().zip(v.iter().zip(&mean)).for_each(|(s, (x, m))| *s += (x - m) * (x - m) / n);
        }
        let inv_std = var.iter().map(|&v| if v > 1e-12 { 1.0 / v.sqrt() } else { 1.0 }).collect();
        Standardizer { mean, inv_std }
    }

    pub fn apply(&self, v: &[f64]) -> Vec<f64> {
        v.iter().zip(self.mean.iter().zip(&self.inv_std)).map(|(x, (m, s))| (x - m) * s).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_left_padded() {
        let seq = vec![vec![1.0f32, 2.0], vec![3.0, 4.0]];
        let v = prefix_vectors(&seq, 2);
        assert_eq!(v[0].len(), 14);
        assert_eq!(&v[0][12..], &[1.0, 2.0]);
        assert!(v[0][..12].iter().all(|&x| x == 0.0));
        assert_eq!(&v[1][10..], &[1.0, 2.0, 3.0, 4.0]);
    }
}
