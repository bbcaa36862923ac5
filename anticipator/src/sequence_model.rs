//! The one interface every anticipation model offers (the RNNs of
//! [`crate::model`] and every baseline of [`crate::baselines`]): a stream's
//! [`SequenceModel::zero_state`], one [`SequenceModel::step`] per 0.8 s
//! window (online), and [`SequenceModel::sequence`] for a whole sequence
//! (batch), which is defined as the fold of `step`. So the scorer, the
//! paper's report, the episode evaluation, the suites, the stress sweeps and
//! the Rerun view serve any model alike.
//!
//! The trait is object safe (commands pick a model at run time), so a
//! stream's state is a [`StepState`]: a box holding whatever the model that
//! made it keeps (an RNN's activations, an HMM's forward variables, a
//! windowed model's last windows), checked when it is handed back.

use std::any::Any;

use crate::features::FeatureLayout;
use crate::setting::Setting;

/// A model's own error, kept whole (its message and source chain): the
/// trait does not know its implementors' error types.
pub type ModelFailure = Box<dyn std::error::Error + Send + Sync>;

/// Why a model could not score a window.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// An RNN's error (`crate::model::ModelError`).
    #[error(transparent)]
    Rnn(ModelFailure),
    /// A baseline's error (`crate::baselines::BaselineError`), with the
    /// baseline's name.
    #[error("{model}: {source}")]
    Baseline { model: String, source: ModelFailure },
    /// A state made by another model (or another kind of model) was handed
    /// to `step`: a caller's mistake, reported rather than trusted.
    #[error("{model}: the stream state was made by another model")]
    ForeignState { model: String },
}

/// One stream's state between steps, made by [`SequenceModel::zero_state`]
/// of the model that steps it.
pub struct StepState(Box<dyn Any + Send>);

impl std::fmt::Debug for StepState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StepState(..)")
    }
}

impl StepState {
    pub fn new<T: Any + Send>(state: T) -> StepState {
        StepState(Box::new(state))
    }

    /// The model's own state type, or [`StepError::ForeignState`] naming
    /// `model` when the state came from elsewhere.
    pub fn get_mut<T: Any>(&mut self, model: &str) -> Result<&mut T, StepError> {
        self.0.downcast_mut::<T>().ok_or_else(|| StepError::ForeignState { model: model.to_string() })
    }
}

/// A trained model for one setting.
///
/// Outputs per step: `setting.output_count()` probabilities (K+1), output 0
/// being the padding label and output `i` (1..=K) the setting's class
/// `setting.classes()[i - 1]`; each row sums to 1. Step `t`'s row depends
/// on steps `0..=t` only (causal), because the anticipator runs online.
/// A window the model cannot score is an error, never a guessed row.
pub trait SequenceModel {
    /// A short name for reports (`f-rnn-el`, `hmm-e+f`, ...).
    fn name(&self) -> &str;
    fn setting(&self) -> Setting;
    /// The feature layout of the windows it reads.
    fn layout(&self) -> FeatureLayout {
        self.setting().feature_layout()
    }
    /// How many windows after step `t` the model reads to give step `t`'s
    /// row: 0 for every model that can run online. A model that smooths
    /// over or looks ahead declares it here, and the online interface
    /// ([`crate::causality`]) refuses it.
    fn lookahead_windows(&self) -> usize {
        0
    }
    /// An owned copy, for a fitter that keeps a candidate after handing it
    /// over (a blend's members, [`crate::blend`]); `None` for a model
    /// that does not offer one.
    fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
        None
    }
    /// A stream before its first window.
    fn zero_state(&self) -> StepState;
    /// One window of a stream: the output probabilities after it, from the
    /// stream's state, which advances.
    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError>;
    /// Per-step probabilities of one sequence (`T x D`, time order, no
    /// padding steps): the fold of [`SequenceModel::step`] from a zero
    /// state. A model may override it with a faster batch path only if it
    /// gives the same bits (each such model has a test saying so).
    fn sequence(&self, sequence: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, StepError> {
        let mut state = self.zero_state();
        sequence.iter().map(|w| self.step(&mut state, w).map(<[f32]>::to_vec)).collect()
    }
}
