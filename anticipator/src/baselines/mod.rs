//! The paper's baselines (Tables I and II): Chance, SVM and random forest on
//! concatenated windows, HMM E / F / E+F, IOHMM and AIO-HMM, each behind
//! [`SequenceModel`](crate::sequence_model::SequenceModel), online and
//! batch, so the common scorer, the `b4c paper` report and every command
//! that takes `--model` serve them as the deep models.
//!
//! Features: the first `D - 4` dims of a window are the face ("F", `z`),
//! the last 4 the outside context ("E", `x`), as in every published fold.

pub mod bench;
pub mod chance;
pub mod concat;
pub mod deploy;
pub mod em;
pub mod fitter;
pub mod forest;
pub mod forward_backward;
pub mod gaussian;
pub mod hmm;
pub mod iohmm;
pub mod likelihood;
pub mod linalg;
pub mod window_hash;
pub mod svm;
#[cfg(test)]
mod tests;

pub use fitter::{BaselineConfig, BaselineFitter, BaselineKind, Candidate};

/// Outside features per window in every published fold.
pub const OUTSIDE_DIM: usize = 4;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaselineError {
    #[error("no training data (or an empty sequence)")]
    NoTrainingData,
    #[error("feature dimension {found}, expected {expected}")]
    Dimension { expected: usize, found: usize },
    #[error("non-finite feature value or log-likelihood")]
    NonFinite,
    #[error("bad configuration: {0}")]
    Config(String),
    #[error("class {0} has no training sequence")]
    MissingClass(String),
    #[error("smartcore: {0}")]
    Smartcore(String),
    #[error("scoring: {0}")]
    Score(String),
}

/// A baseline's scoring error as the model interface's, naming the model.
pub(crate) fn step_error(model: &str, source: BaselineError) -> crate::sequence_model::StepError {
    crate::sequence_model::StepError::Baseline { model: model.to_string(), source: Box::new(source) }
}

/// Which part of a window a model sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureView {
    /// Outside (E): the last 4 dims.
    Outside,
    /// Face (F): the first `D - 4` dims.
    Face,
    /// Both (E+F), the window as it is.
    Both,
}

impl FeatureView {
    pub fn select(self, window: &[f32]) -> Vec<f64> {
        let split = window.len().saturating_sub(OUTSIDE_DIM);
        let part = match self {
            FeatureView::Outside => &window[split..],
            FeatureView::Face => &window[..split],
            FeatureView::Both => window,
        };
        part.iter().map(|&x| f64::from(x)).collect()
    }
}

/// Divides each dim by its training standard deviation (no centring, so the
/// AIO-HMM's multiplicative mean keeps its meaning), making one variance
/// floor fit every dim. Constant dims keep scale 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Scaler {
    pub inv_std: Vec<f64>,
}

impl Scaler {
    pub fn fit<'a>(frames: impl Iterator<Item = &'a [f64]>) -> Scaler {
        let mut n = 0.0;
        let mut sum: Vec<f64> = Vec::new();
        let mut sq: Vec<f64> = Vec::new();
        for f in frames {
            if sum.is_empty() {
                sum = vec![0.0; f.len()];
                sq = vec![0.0; f.len()];
            }
            n += 1.0;
            for (i, &x) in f.iter().enumerate() {
                sum[i] += x;
                sq[i] += x * x;
            }
        }
        let inv_std = sum
            .iter()
            .zip(&sq)
            .map(|(s, q)| {
                let var = q / n - (s / n) * (s / n);
                if var > 1e-12 { 1.0 / var.sqrt() } else { 1.0 }
            })
            .collect();
        Scaler { inv_std }
    }

    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.inv_std).map(|(v, s)| v * s).collect()
    }
}
