//! A dilated causal temporal convolution (TCN) anticipator: a second model
//! family behind the one [`SequenceModel`] interface, beside the RNNs.
//!
//! Three residual layers, each `h_t = relu(A x_t + B x_{t-d} + b)` (+ `x_t`
//! after the first) with dilations 1, 2, 4, so step `t` sees windows
//! `t-7 ..= t` (5.6 s of history) and nothing later; a softmax head per
//! step. History before a stream's first window is zero, in training and
//! online alike, so the online step (a ring of each layer's last inputs) and
//! the training forward give the same rows.
//!
//! Why a convolution: the RNN's state must carry everything it needs through
//! every step, while the convolution reads the recent windows directly; on
//! 600 events the smaller, shallower credit path is the bet.

pub mod fitter;
pub mod gemm;
pub mod train;

use serde::{Deserialize, Serialize};

use crate::features::FeatureLayout;
use crate::model::Normalisation;
use crate::sequence_model::{SequenceModel, StepError, StepState};
use crate::setting::Setting;

/// The dilation of each layer, in windows.
pub const DILATIONS: [usize; 3] = [1, 2, 4];

/// Windows of history step `t` reads besides its own: the receptive field
/// minus one.
pub const HISTORY_WINDOWS: usize = DILATIONS[0] + DILATIONS[1] + DILATIONS[2];

/// The network's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TcnShape {
    pub input_dims: usize,
    pub hidden: usize,
    pub outputs: usize,
}

/// Where one layer's parameters sit in the flat vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LayerAt {
    pub inputs: usize,
    /// `A` (`hidden x inputs`, row-major), the current step's weights.
    pub a: usize,
    /// `B`, the weights of the step `dilation` back.
    pub b: usize,
    pub bias: usize,
    pub dilation: usize,
}

impl TcnShape {
    pub(crate) fn layers(&self) -> [LayerAt; 3] {
        let mut at = 0;
        let mut out = [LayerAt { inputs: 0, a: 0, b: 0, bias: 0, dilation: 0 }; 3];
        for (l, slot) in out.iter_mut().enumerate() {
            let inputs = if l == 0 { self.input_dims } else { self.hidden };
            let m = self.hidden * inputs;
            *slot = LayerAt { inputs, a: at, b: at + m, bias: at + 2 * m, dilation: DILATIONS[l] };
            at += 2 * m + self.hidden;
        }
        out
    }

    /// Offset of the head's weights (`outputs x hidden`) and bias.
    pub(crate) fn head(&self) -> (usize, usize) {
        let last = self.layers()[2];
        let w = last.bias + self.hidden;
        (w, w + self.outputs * self.hidden)
    }

    pub fn param_count(&self) -> usize {
        let (_, c) = self.head();
        c + self.outputs
    }

    /// Which parameters are matrix entries (weight decay applies to them,
    /// not to biases).
    pub(crate) fn matrix_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.param_count()];
        for l in self.layers() {
            mask[l.a..l.bias].iter_mut().for_each(|m| *m = true);
        }
        let (w, c) = self.head();
        mask[w..c].iter_mut().for_each(|m| *m = true);
        mask
    }
}

/// One network's weights.
#[derive(Debug, Clone, PartialEq)]
pub struct TcnNet {
    pub shape: TcnShape,
    pub params: Vec<f32>,
}

impl TcnNet {
    /// Seeded weights: uniform in `±1/sqrt(fan_in)`, zero biases.
    pub fn init(shape: TcnShape, seed: u64) -> TcnNet {
        let mut rng = crate::rng::SplitMix64::new(seed ^ 0x7c11_0c0e_5eed);
        let mut params = vec![0.0f32; shape.param_count()];
        for l in shape.layers() {
            let s = 1.0 / ((2 * l.inputs) as f64).sqrt();
            for p in &mut params[l.a..l.bias] {
                *p = ((rng.uniform() * 2.0 - 1.0) * s) as f32;
            }
        }
        let (w, c) = shape.head();
        let s = 1.0 / (shape.hidden as f64).sqrt();
        for p in &mut params[w..c] {
            *p = ((rng.uniform() * 2.0 - 1.0) * s) as f32;
        }
        TcnNet { shape, params }
    }
}

/// A trained TCN anticipator: members (an ensemble averages their
/// probabilities) and the input standardisation they were trained with.
#[derive(Debug, Clone, PartialEq)]
pub struct TcnModel {
    pub name: String,
    pub setting: Setting,
    pub layout: FeatureLayout,
    pub normalisation: Normalisation,
    pub members: Vec<TcnNet>,
}

#[derive(Debug, thiserror::Error)]
pub enum TcnError {
    #[error("feature vector of {got} dimensions; the model takes {expected} ({layout})")]
    WrongDims { expected: usize, got: usize, layout: &'static str },
    #[error("feature {dim} is not finite ({value}); the model does not guess")]
    NonFinite { dim: usize, value: f32 },
}

/// One stream: per member and layer the inputs of the last `dilation` steps
/// (a ring indexed by step modulo the dilation), and the step count.
struct TcnState {
    step: usize,
    history: Vec<[Vec<Vec<f32>>; 3]>,
    x: Vec<f32>,
    probs: Vec<f32>,
}

impl TcnModel {
    fn shape(&self) -> TcnShape {
        self.members[0].shape
    }

    fn check(&self, window: &[f32]) -> Result<(), TcnError> {
        let expected = self.shape().input_dims;
        if window.len() != expected {
            return Err(TcnError::WrongDims { expected, got: window.len(), layout: self.layout.name() });
        }
        match window.iter().position(|v| !v.is_finite()) {
            Some(dim) => Err(TcnError::NonFinite { dim, value: window[dim] }),
            None => Ok(()),
        }
    }
}

/// `out = bias + A x (+ B past)` for one step; `A`, `B` are `rows x x.len()`.
fn affine(params: &[f32], l: &LayerAt, rows: usize, x: &[f32], past: Option<&[f32]>, out: &mut [f32]) {
    let n = l.inputs;
    for (j, o) in out.iter_mut().enumerate().take(rows) {
        let a = &params[l.a + j * n..l.a + (j + 1) * n];
        let mut z = params[l.bias + j] + a.iter().zip(x).map(|(w, v)| w * v).sum::<f32>();
        if let Some(p) = past {
            let b = &params[l.b + j * n..l.b + (j + 1) * n];
            z += b.iter().zip(p).map(|(w, v)| w * v).sum::<f32>();
        }
        *o = z;
    }
}

/// Softmax of `logits` in place.
pub(crate) fn softmax(v: &mut [f32]) {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for x in v.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    for x in v.iter_mut() {
        *x /= sum;
    }
}

impl SequenceModel for TcnModel {
    fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
        Some(Box::new(self.clone()))
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn layout(&self) -> FeatureLayout {
        self.layout
    }

    fn zero_state(&self) -> StepState {
        let shape = self.shape();
        let ring = |l: &LayerAt| vec![vec![0.0f32; l.inputs]; l.dilation];
        StepState::new(TcnState {
            step: 0,
            history: self.members.iter().map(|_| shape.layers().map(|l| ring(&l))).collect(),
            x: vec![0.0; shape.input_dims],
            probs: vec![0.0; shape.outputs],
        })
    }

    /// O(1) per window: each layer reads its own input and the ring slot
    /// `dilation` steps back, then overwrites that slot with the input.
    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        let st: &mut TcnState = state.get_mut(&self.name)?;
        let shape = self.shape();
        if st.history.len() != self.members.len() || st.x.len() != shape.input_dims || st.probs.len() != shape.outputs {
            return Err(StepError::ForeignState { model: self.name.clone() });
        }
        self.check(window).map_err(|e| StepError::Baseline { model: self.name.clone(), source: Box::new(e) })?;
        self.normalisation.apply(window, &mut st.x);
        st.probs.fill(0.0);
        let scale = 1.0 / self.members.len() as f32;
        let (h, o) = (shape.hidden, shape.outputs);
        let mut cur = st.x.clone();
        let mut z = vec![0.0f32; h];
        let mut logits = vec![0.0f32; o];
        for (net, hist) in self.members.iter().zip(&mut st.history) {
            cur.clear();
            cur.extend_from_slice(&st.x);
            for (index, (l, ring)) in shape.layers().iter().zip(hist.iter_mut()).enumerate() {
                let slot = st.step % l.dilation;
                let past = (st.step >= l.dilation).then(|| ring[slot].as_slice());
                affine(&net.params, l, h, &cur, past, &mut z);
                ring[slot].copy_from_slice(&cur);
                let next: Vec<f32> = if index == 0 {
                    z.iter().map(|&zv| zv.max(0.0)).collect()
                } else {
                    z.iter().zip(&cur).map(|(&zv, &c)| zv.max(0.0) + c).collect()
                };
                cur = next;
            }
            let (w, c) = shape.head();
            for (k, lg) in logits.iter_mut().enumerate() {
                *lg = net.params[c + k] + net.params[w + k * h..w + (k + 1) * h].iter().zip(&cur).map(|(a, b)| a * b).sum::<f32>();
            }
            softmax(&mut logits);
            for (p, &q) in st.probs.iter_mut().zip(&logits) {
                *p += q * scale;
            }
        }
        st.step += 1;
        Ok(&st.probs)
    }
}

#[cfg(test)]
mod tests;
