//! What every anticipation model offers the scorer: per-step probabilities
//! over a setting's outputs for each prefix of a feature sequence. The deep
//! models and the baselines all implement it, so one scorer and one report
//! serve them all.

use crate::setting::Setting;

/// A trained model for one setting.
///
/// Outputs per step: `setting.output_count()` probabilities (K+1), output 0
/// being the padding label and output `i` (1..=K) the setting's class
/// `setting.classes()[i - 1]`; each row sums to 1. Step `t`'s row may only
/// depend on steps `0..=t` (causal), because the anticipator runs online.
pub trait SequenceModel {
    /// A short name for reports (`f-rnn-el`, `hmm-e+f`, ...).
    fn name(&self) -> &str;
    fn setting(&self) -> Setting;
    /// Per-step output probabilities for one sequence (`T x D` features, time
    /// order, no padding steps).
    fn step_probs(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f32>>;
}
