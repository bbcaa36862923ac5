//! The SVM and random-forest input, as Morris et al. and the paper: the
//! context concatenated into one vector. Our data holds 7 windows of D
//! features per event (the paper concatenated 5 s of per-frame features into
//! 3840 dims; the per-frame tracks are not in the folds), so a vector is
//! the 7 x D windows, oldest first.
//!
//! Prefixes: at step t a model sees the t windows so far, left-padded with
//! zero windows to 7, exactly as the train folds pad their shorter
//! (augmented) sequences, so train and test vectors share one layout.

use super::{step_error, BaselineError};
use crate::sequence_model::{StepError, StepState};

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

/// A stream's last `WINDOWS` windows and its latest output row: the state
/// of the models on concatenated windows.
pub struct WindowState {
    /// The window width of the model that made the state.
    dim: usize,
    kept: Vec<Vec<f32>>,
    pub probs: Vec<f32>,
}

impl WindowState {
    pub fn new(dim: usize) -> WindowState {
        WindowState { dim, kept: Vec::with_capacity(WINDOWS), probs: Vec::new() }
    }

    /// Whether a model of window width `dim` made it.
    pub fn fits(&self, dim: usize) -> bool {
        self.dim == dim
    }

    /// Checks `window` (the state's width, finite), keeps it, and returns
    /// the concatenated vector of the stream so far.
    pub fn push(&mut self, window: &[f32]) -> Result<Vec<f64>, BaselineError> {
        let dim = self.dim;
        check_window(window, dim)?;
        if self.kept.len() == WINDOWS {
            self.kept.remove(0);
        }
        self.kept.push(window.to_vec());
        Ok(concat_prefix(&self.kept, dim))
    }
}

/// One online step of a model that scores the concatenated windows
/// (`class_probs`: the model's class probabilities of a vector): the step
/// of every windowed baseline, so they check their state and report a
/// failed score alike.
pub fn window_step<'s>(
    name: &str,
    dim: usize,
    state: &'s mut StepState,
    window: &[f32],
    class_probs: impl FnOnce(&[f64]) -> Result<Vec<f64>, BaselineError>,
) -> Result<&'s [f32], StepError> {
    let state: &mut WindowState = state.get_mut(name)?;
    if !state.fits(dim) {
        return Err(StepError::ForeignState { model: name.to_string() });
    }
    let scored = state.push(window).and_then(|v| class_probs(&v));
    state.probs = scored.map(|p| output_row(&p)).map_err(|e| step_error(name, e))?;
    Ok(&state.probs)
}

/// An error unless `window` has `dim` finite values: the smartcore models
/// would otherwise score a misshapen vector or fail without saying why.
pub fn check_window(window: &[f32], dim: usize) -> Result<(), BaselineError> {
    if window.len() != dim {
        return Err(BaselineError::Dimension { expected: dim, found: window.len() });
    }
    if window.iter().any(|v| !v.is_finite()) {
        return Err(BaselineError::NonFinite);
    }
    Ok(())
}

/// `[0, p_1, ..., p_K]`: class probabilities as an output row.
pub fn output_row(class_probs: &[f64]) -> Vec<f32> {
    std::iter::once(0.0f32).chain(class_probs.iter().map(|&x| x as f32)).collect()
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
        let mut state = WindowState::new(2);
        let v0 = state.push(&[1.0, 2.0]).unwrap();
        assert_eq!(v0.len(), 14);
        assert_eq!(&v0[12..], &[1.0, 2.0]);
        assert!(v0[..12].iter().all(|&x| x == 0.0));
        let v1 = state.push(&[3.0, 4.0]).unwrap();
        assert_eq!(&v1[10..], &[1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn the_stream_keeps_the_last_seven_windows() {
        let seq: Vec<Vec<f32>> = (0..10).map(|i| vec![i as f32]).collect();
        let mut state = WindowState::new(1);
        for t in 0..seq.len() {
            assert_eq!(state.push(&seq[t]).unwrap(), concat_prefix(&seq[..=t], 1), "step {t}");
        }
        assert_eq!(state.push(&[1.0, 2.0]), Err(BaselineError::Dimension { expected: 1, found: 2 }));
        assert_eq!(state.push(&[f32::NAN]), Err(BaselineError::NonFinite));
    }
}
