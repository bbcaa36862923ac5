//! Classifying by likelihood: one generative model per class, and at each
//! step the posterior over classes of the prefix seen so far with a uniform
//! prior (paper, eq. "Inference of Maneuvers"). Causal by construction: the
//! forward pass of step t reads steps 0..=t only.

use super::hmm::GaussianHmm;
use super::iohmm::{IoHmm, IoSequence};
use super::{FeatureView, Scaler};
use crate::setting::Setting;
use crate::sequence_model::SequenceModel;

/// One class's generative model.
#[derive(Debug, Clone, PartialEq)]
pub enum ClassModel {
    Hmm(GaussianHmm),
    /// IOHMM or AIO-HMM (its `autoregressive` flag).
    Io(IoHmm),
}

/// How windows become model inputs.
#[derive(Debug, Clone, PartialEq)]
pub enum Encoding {
    /// An HMM over one view of the window.
    Joint { view: FeatureView, scaler: Scaler },
    /// Outside features as inputs, face features as outputs.
    InputOutput { inputs: Scaler, outputs: Scaler },
}

impl Encoding {
    pub fn hmm_sequence(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f64>> {
        match self {
            Encoding::Joint { view, scaler } => sequence.iter().map(|w| scaler.apply(&view.select(w))).collect(),
            Encoding::InputOutput { .. } => Vec::new(),
        }
    }

    pub fn io_sequence(&self, sequence: &[Vec<f32>]) -> IoSequence {
        match self {
            Encoding::InputOutput { inputs, outputs } => IoSequence {
                inputs: sequence.iter().map(|w| inputs.apply(&FeatureView::Outside.select(w))).collect(),
                outputs: sequence.iter().map(|w| outputs.apply(&FeatureView::Face.select(w))).collect(),
            },
            Encoding::Joint { .. } => IoSequence { inputs: Vec::new(), outputs: Vec::new() },
        }
    }
}

/// One model per class of the setting, in the setting's class order.
#[derive(Debug, Clone, PartialEq)]
pub struct LikelihoodClassifier {
    pub name: String,
    pub setting: Setting,
    pub encoding: Encoding,
    pub models: Vec<ClassModel>,
    /// Input-output models only: a per-class HMM over the inputs, giving
    /// the `P(x | M)` of the paper's inference `P(z, x | M)`. Training
    /// drops it (for a fixed class it does not depend on the IOHMM's
    /// parameters), but across classes it differs. `None` scores by
    /// `P(z | x, M)` alone.
    pub input_models: Option<Vec<GaussianHmm>>,
}

impl LikelihoodClassifier {
    /// `[class][t]` prefix log-likelihoods.
    pub fn prefix_log_likelihoods(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f64>> {
        let io = matches!(self.encoding, Encoding::InputOutput { .. }).then(|| self.encoding.io_sequence(sequence));
        self.models
            .iter()
            .enumerate()
            .map(|(c, m)| {
                let mut ll = match (m, &io) {
                    (ClassModel::Io(model), Some(seq)) => model.prefix_log_likelihoods(seq),
                    (ClassModel::Hmm(h), _) => h.prefix_log_likelihoods(&self.encoding.hmm_sequence(sequence)),
                    (ClassModel::Io(_), None) => vec![f64::NEG_INFINITY; sequence.len()],
                };
                if let (Some(inputs), Some(seq)) = (self.input_models.as_ref().and_then(|v| v.get(c)), &io) {
                    ll.iter_mut().zip(inputs.prefix_log_likelihoods(&seq.inputs)).for_each(|(a, b)| *a += b);
                }
                ll
            })
            .collect()
    }
}

impl SequenceModel for LikelihoodClassifier {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn step_probs(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let ll = self.prefix_log_likelihoods(sequence);
        (0..sequence.len())
            .map(|t| {
                let col: Vec<f64> = ll.iter().map(|c| c[t]).collect();
                let mut row = vec![0.0f32];
                row.extend(posterior(&col).into_iter().map(|p| p as f32));
                row
            })
            .collect()
    }
}

/// Softmax of log-likelihoods (uniform prior). Classes at `-inf` get 0; if
/// every class is at `-inf` (or NaN) the posterior is uniform rather than NaN.
pub fn posterior(log_likelihoods: &[f64]) -> Vec<f64> {
    let max = log_likelihoods.iter().copied().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        let k = log_likelihoods.len().max(1) as f64;
        return vec![1.0 / k; log_likelihoods.len()];
    }
    let e: Vec<f64> = log_likelihoods.iter().map(|&l| if l.is_finite() { (l - max).exp() } else { 0.0 }).collect();
    let total: f64 = e.iter().sum();
    e.iter().map(|x| x / total).collect()
}
