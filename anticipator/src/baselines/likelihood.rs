//! Classifying by likelihood: one generative model per class, and at each
//! step the posterior over classes of the prefix seen so far with a uniform
//! prior (paper, eq. "Inference of Maneuvers"). Causal by construction: the
//! forward pass of step t reads steps 0..=t only.

use super::hmm::GaussianHmm;
use super::iohmm::{IoHmm, IoSequence};
use super::concat::check_window;
use super::linalg::log_sum_exp;
use super::{step_error, BaselineError, FeatureView, Scaler};
use crate::setting::Setting;
use crate::sequence_model::{SequenceModel, StepError, StepState};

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
    /// The width of the windows it was trained on.
    pub dim: usize,
    pub encoding: Encoding,
    pub models: Vec<ClassModel>,
    /// Input-output models only: a per-class HMM over the inputs, giving
    /// the `P(x | M)` of the paper's inference `P(z, x | M)`. Training
    /// drops it (for a fixed class it does not depend on the IOHMM's
    /// parameters), but across classes it differs. `None` scores by
    /// `P(z | x, M)` alone.
    pub input_models: Option<Vec<GaussianHmm>>,
}

/// A stream's forward variables: per class, its model's and (input-output
/// models) its input model's; the previous encoded outputs for the
/// autoregressive mean; the latest output row.
struct LikelihoodState {
    alphas: Vec<Option<Vec<f64>>>,
    input_alphas: Vec<Option<Vec<f64>>>,
    z_prev: Option<Vec<f64>>,
    probs: Vec<f32>,
}

impl LikelihoodClassifier {
    /// Whether this classifier made `state`: one slot per class, each
    /// filter (when started) as wide as its model's hidden states.
    fn fits(&self, state: &LikelihoodState) -> bool {
        let width = |a: &Option<Vec<f64>>, states: usize| a.as_ref().is_none_or(|a| a.len() == states);
        let inputs_fit = match &self.input_models {
            Some(m) => state.input_alphas.len() == m.len() && state.input_alphas.iter().zip(m).all(|(a, h)| width(a, h.states())),
            None => true,
        };
        state.alphas.len() == self.models.len()
            && state.alphas.iter().zip(&self.models).all(|(a, m)| {
                width(
                    a,
                    match m {
                        ClassModel::Hmm(h) => h.states(),
                        ClassModel::Io(io) => io.state_count(),
                    },
                )
            })
            && inputs_fit
    }

    /// Filters one window into `state` and sets its output row: the
    /// posterior over classes of the prefix so far.
    fn advance(&self, state: &mut LikelihoodState, window: &[f32]) -> Result<(), BaselineError> {
        check_window(window, self.dim)?;
        // Checked by `step` first: the state is this classifier's.
        let (x, z) = match &self.encoding {
            Encoding::Joint { view, scaler } => (scaler.apply(&view.select(window)), Vec::new()),
            Encoding::InputOutput { inputs, outputs } => {
                (inputs.apply(&FeatureView::Outside.select(window)), outputs.apply(&FeatureView::Face.select(window)))
            }
        };
        let joint = matches!(self.encoding, Encoding::Joint { .. });
        let mut log_likelihoods = Vec::with_capacity(self.models.len());
        for (c, model) in self.models.iter().enumerate() {
            let prev = state.alphas[c].as_deref();
            let alpha = match model {
                ClassModel::Hmm(h) if joint => h.filter(prev, &x),
                ClassModel::Io(m) if !joint => m.filter(prev, &x, &z, state.z_prev.as_deref()),
                _ => return Err(BaselineError::Config(format!("{}: class model {c} does not match the encoding", self.name))),
            };
            let mut ll = log_sum_exp(alpha.iter().copied());
            state.alphas[c] = Some(alpha);
            if let Some(input_model) = self.input_models.as_ref().and_then(|v| v.get(c)) {
                let input_alpha = input_model.filter(state.input_alphas[c].as_deref(), &x);
                ll += log_sum_exp(input_alpha.iter().copied());
                state.input_alphas[c] = Some(input_alpha);
            }
            log_likelihoods.push(ll);
        }
        if !joint {
            state.z_prev = Some(z);
        }
        let p = posterior(&log_likelihoods).ok_or(BaselineError::NonFinite)?;
        state.probs = std::iter::once(0.0f32).chain(p.into_iter().map(|v| v as f32)).collect();
        Ok(())
    }
}

impl SequenceModel for LikelihoodClassifier {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn zero_state(&self) -> StepState {
        let k = self.models.len();
        let inputs = self.input_models.as_ref().map_or(0, Vec::len);
        StepState::new(LikelihoodState { alphas: vec![None; k], input_alphas: vec![None; inputs], z_prev: None, probs: Vec::new() })
    }

    /// The forward filter of every class model, one window on.
    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        let state: &mut LikelihoodState = state.get_mut(&self.name)?;
        if !self.fits(state) {
            return Err(StepError::ForeignState { model: self.name.clone() });
        }
        self.advance(state, window).map_err(|e| step_error(&self.name, e))?;
        Ok(&state.probs)
    }
}

/// Softmax of log-likelihoods (uniform prior). Classes at `-inf` get 0;
/// `None` when every class is at `-inf` (or NaN): no class explains the
/// input, and a uniform row would hide it.
pub fn posterior(log_likelihoods: &[f64]) -> Option<Vec<f64>> {
    let max = log_likelihoods.iter().copied().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return None;
    }
    let e: Vec<f64> = log_likelihoods.iter().map(|&l| if l.is_finite() { (l - max).exp() } else { 0.0 }).collect();
    let total: f64 = e.iter().sum();
    Some(e.iter().map(|x| x / total).collect())
}
