//! The paper's recurrent anticipators (S-RNN, F-RNN-UL, F-RNN-EL) and our
//! F-RNN-EL+, on hand-written f32 kernels.
//!
//! A [`Model`] is one or more [`net::Net`]s (an ensemble averages their
//! probabilities), the input normalisation they were trained with, and a
//! [`ModelCard`]: what the model expects and where it came from. It runs
//! through the [`SequenceModel`] trait, online one window at a time and
//! offline over whole sequences; both go through the same
//! [`net::Net::step`] that training uses.
//!
//! On disk a model is `NAME.safetensors` (the weights) and `NAME.json` (the
//! card); see [`io`].

pub mod io;
pub mod kernels;
pub mod net;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::features::{FeatureLayout, OUTSIDE_DIMS};
use crate::setting::Setting;
use crate::sequence_model::{SequenceModel, StepError, StepState};
pub use io::{load, save, shipped_model_path, ModelCard, Provenance, TrainingRecord, CARD_FORMAT, CARD_FORMAT_VERSION};
pub use net::{Arch, Net, Shape};

/// LSTM units, as in the paper.
pub const HIDDEN: usize = 64;
/// Fusion-layer units, as in the paper.
pub const FUSION: usize = 64;

/// The model families b4c trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelKind {
    /// Both streams concatenated into one LSTM, uniform loss.
    #[serde(rename = "s-rnn")]
    SRnn,
    /// Fusion network, uniform loss.
    #[serde(rename = "f-rnn-ul")]
    FRnnUl,
    /// Fusion network, exponential loss: the paper's final model.
    #[serde(rename = "f-rnn-el")]
    FRnnEl,
    /// F-RNN-EL with standardised inputs, weight decay and an ensemble of
    /// independently seeded members. Still causal: every member is.
    #[serde(rename = "f-rnn-el+")]
    FRnnElPlus,
}

impl ModelKind {
    pub const ALL: [ModelKind; 4] = [ModelKind::SRnn, ModelKind::FRnnUl, ModelKind::FRnnEl, ModelKind::FRnnElPlus];

    pub fn name(self) -> &'static str {
        match self {
            ModelKind::SRnn => "s-rnn",
            ModelKind::FRnnUl => "f-rnn-ul",
            ModelKind::FRnnEl => "f-rnn-el",
            ModelKind::FRnnElPlus => "f-rnn-el+",
        }
    }

    pub fn arch(self) -> Arch {
        match self {
            ModelKind::SRnn => Arch::Simple,
            _ => Arch::Fusion,
        }
    }

    /// The exponential loss of the paper (weight `exp(-(T - 1 - t))`), or
    /// the uniform one.
    pub fn exponential_loss(self) -> bool {
        matches!(self, ModelKind::FRnnEl | ModelKind::FRnnElPlus)
    }

    /// The network for a setting.
    pub fn shape(self, setting: Setting) -> Shape {
        Shape {
            arch: self.arch(),
            input_dims: setting.feature_layout().dims(),
            outside_dims: OUTSIDE_DIMS,
            hidden: HIDDEN,
            fusion: FUSION,
            outputs: setting.output_count(),
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown model {0:?}: expected s-rnn, f-rnn-ul, f-rnn-el or f-rnn-el+")]
pub struct UnknownModel(pub String);

impl FromStr for ModelKind {
    type Err = UnknownModel;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ModelKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| UnknownModel(s.to_string()))
    }
}

/// Per-dimension standardisation `(x - mean) / std`, fitted on training
/// data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normalisation {
    /// Mean and standard deviation over the given feature rows; a constant
    /// dimension keeps std 1 so it passes through shifted, not blown up.
    pub fn fit<'a>(rows: impl Iterator<Item = &'a [f32]>, dims: usize) -> Normalisation {
        let (mut sum, mut sq, mut n) = (vec![0.0f64; dims], vec![0.0f64; dims], 0usize);
        for row in rows {
            for (k, &v) in row.iter().enumerate().take(dims) {
                sum[k] += f64::from(v);
                sq[k] += f64::from(v) * f64::from(v);
            }
            n += 1;
        }
        let n = n.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| {
                let var = (q / n - m * m).max(0.0);
                if var.sqrt() < 1e-6 { 1.0 } else { var.sqrt() as f32 }
            })
            .collect();
        Normalisation { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        for (((o, &v), &m), &s) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.std) {
            *o = (v - m) / s;
        }
    }
}

/// Why a model cannot answer, load or be saved.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("feature vector of {got} dimensions; the model takes {expected} ({layout})")]
    WrongDims { expected: usize, got: usize, layout: &'static str },
    #[error("feature {dim} is not finite ({value}); the model does not guess")]
    NonFinite { dim: usize, value: f32 },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: the model card (JSON sidecar) is missing; every model file needs its {expected}")]
    MissingCard { path: String, expected: String },
    #[error("{path}: {problem}")]
    BadCard { path: String, problem: String },
    #[error("{path}: the weights do not match the card: {problem}")]
    Mismatch { path: String, problem: String },
    #[error("{path}: safetensors: {source}")]
    Safetensors { path: String, source: safetensors::SafeTensorError },
    #[error("an ensemble needs at least one member with the card's shape")]
    NoMembers,
}

/// An RNN's error as the model interface's.
impl From<ModelError> for StepError {
    fn from(e: ModelError) -> StepError {
        StepError::Rnn(Box::new(e))
    }
}

/// A trained anticipator.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    card: ModelCard,
    members: Vec<Net>,
}

/// One stream's recurrent state and scratch: what the RNN's
/// [`StepState`] holds.
#[derive(Debug, Clone)]
struct StreamState {
    /// Per member: the previous step's activations (`None` before the first
    /// step) and the current step's.
    prev: Vec<Option<net::StepActs>>,
    cur: Vec<net::StepActs>,
    x_norm: Vec<f32>,
    probs: Vec<f32>,
}

impl Model {
    /// A model from its card and members; checks that they agree.
    pub fn new(card: ModelCard, members: Vec<Net>) -> Result<Model, ModelError> {
        if members.is_empty() || members.iter().any(|m| *m.shape() != card.shape) {
            return Err(ModelError::NoMembers);
        }
        Ok(Model { card, members })
    }

    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    pub fn card_mut(&mut self) -> &mut ModelCard {
        &mut self.card
    }

    pub fn members(&self) -> &[Net] {
        &self.members
    }

    pub fn threshold(&self) -> f32 {
        self.card.threshold
    }

    fn check_input(&self, features: &[f32]) -> Result<(), ModelError> {
        let expected = self.card.shape.input_dims;
        if features.len() != expected {
            return Err(ModelError::WrongDims { expected, got: features.len(), layout: self.card.feature_layout.name() });
        }
        match features.iter().position(|v| !v.is_finite()) {
            Some(dim) => Err(ModelError::NonFinite { dim, value: features[dim] }),
            None => Ok(()),
        }
    }
}

impl SequenceModel for Model {
    fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
        Some(Box::new(self.clone()))
    }

    fn name(&self) -> &str {
        &self.card.name
    }

    fn setting(&self) -> Setting {
        self.card.setting
    }

    fn layout(&self) -> FeatureLayout {
        self.card.feature_layout
    }

    fn zero_state(&self) -> StepState {
        StepState::new(StreamState {
            prev: vec![None; self.members.len()],
            cur: self.members.iter().map(|m| m.acts(1)).collect(),
            x_norm: vec![0.0; self.card.shape.input_dims],
            probs: vec![0.0; self.card.shape.outputs],
        })
    }

    /// The members' [`Net::step`] (the one training uses) at batch 1,
    /// averaged. Incremental: O(1) in the stream's length.
    fn step<'s>(&self, state: &'s mut StepState, features: &[f32]) -> Result<&'s [f32], StepError> {
        let state: &mut StreamState = state.get_mut(&self.card.name)?;
        let shape = &self.card.shape;
        let fits = state.prev.len() == self.members.len()
            && state.x_norm.len() == shape.input_dims
            && state.probs.len() == shape.outputs
            && state.cur.iter().all(|a| a.h.len() == shape.hidden);
        if !fits {
            return Err(StepError::ForeignState { model: self.card.name.clone() });
        }
        self.check_input(features)?;
        match &self.card.normalisation {
            Some(n) => n.apply(features, &mut state.x_norm),
            None => state.x_norm.copy_from_slice(features),
        }
        state.probs.fill(0.0);
        let scale = 1.0 / self.members.len() as f32;
        for (k, net) in self.members.iter().enumerate() {
            let prev = state.prev[k].as_ref().map(|a| (a.h.as_slice(), a.c.as_slice()));
            net.step(&state.x_norm, prev, None, &mut state.cur[k], 1);
            for (p, &q) in state.probs.iter_mut().zip(&state.cur[k].p) {
                *p += q * scale;
            }
            // The current activations become the previous ones; the old
            // previous buffer is reused next step.
            let mut spare = state.prev[k].take().unwrap_or_else(|| net.acts(1));
            std::mem::swap(&mut spare, &mut state.cur[k]);
            state.prev[k] = Some(spare);
        }
        Ok(&state.probs)
    }
}
