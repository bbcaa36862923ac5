//! The online interface's guard: the anticipator runs while the drive
//! happens, so a model or a feature set that needs later windows or frames
//! is refused with an error naming it, never silently handed the future.
//!
//! Two checks: what the model and its feature layout declare
//! ([`SequenceModel::lookahead_windows`], [`FeatureLayout::lookahead_frames`]),
//! and what the model does ([`verify_causal`]): each row of a probe
//! sequence must be the same bits whether the windows after it are given
//! or not, which catches a `sequence` override that reads ahead whatever it
//! declares.

use crate::features::FeatureLayout;
use crate::sequence_model::{SequenceModel, StepError};

#[derive(Debug, thiserror::Error)]
pub enum NotCausal {
    #[error("{model}: not causal, it reads {windows} window(s) after the one it scores; the online anticipator cannot be given the future")]
    ModelLooksAhead { model: String, windows: usize },
    #[error("{model}: its feature set {layout} reads {frames} frame(s) after a window's end; the online anticipator cannot be given the future")]
    LayoutLooksAhead { model: String, layout: &'static str, frames: usize },
    #[error("{model}: not causal, its row for window {step} changes when window {later} is given (online it cannot be)")]
    RowDependsOnLater { model: String, step: usize, later: usize },
    #[error("{model}: could not score the causality probe: {source}")]
    Probe { model: String, source: StepError },
}

/// The declared check: the model and its layout need nothing later.
pub fn require_causal(model: &dyn SequenceModel) -> Result<(), NotCausal> {
    let windows = model.lookahead_windows();
    if windows > 0 {
        return Err(NotCausal::ModelLooksAhead { model: model.name().to_string(), windows });
    }
    let layout: FeatureLayout = model.layout();
    let frames = layout.lookahead_frames();
    if frames > 0 {
        return Err(NotCausal::LayoutLooksAhead { model: model.name().to_string(), layout: layout.name(), frames });
    }
    Ok(())
}

/// The declared check, then the behaviour on `probe` (a real sequence of
/// the model's layout): row `t` of every prefix `probe[..=t]` must equal
/// row `t` of the whole, bit for bit.
pub fn verify_causal(model: &dyn SequenceModel, probe: &[Vec<f32>]) -> Result<(), NotCausal> {
    require_causal(model)?;
    let probe_err = |source| NotCausal::Probe { model: model.name().to_string(), source };
    let whole = model.sequence(probe).map_err(probe_err)?;
    for t in 0..probe.len() {
        let prefix = model.sequence(&probe[..=t]).map_err(probe_err)?;
        let same = match (prefix.get(t), whole.get(t)) {
            (Some(a), Some(b)) => a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
            _ => false,
        };
        if !same {
            return Err(NotCausal::RowDependsOnLater { model: model.name().to_string(), step: t, later: probe.len() - 1 });
        }
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sequence_model::StepState;
    use crate::setting::Setting;

    /// Scores each window by the mean of it and the next: a smoother, the
    /// kind of model that looks fine offline and cannot run online.
    pub(crate) struct Smoother {
        pub declares: usize,
    }

    impl SequenceModel for Smoother {
        fn name(&self) -> &str {
            "smoother"
        }
        fn setting(&self) -> Setting {
            Setting::Lane
        }
        fn lookahead_windows(&self) -> usize {
            self.declares
        }
        fn zero_state(&self) -> StepState {
            StepState::new(vec![0.0f32; 4])
        }
        fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
            let row: &mut Vec<f32> = state.get_mut("smoother")?;
            let p = window[0].clamp(0.0, 1.0);
            row.copy_from_slice(&[0.0, 1.0 - p, p, 0.0]);
            Ok(row)
        }
        fn sequence(&self, seq: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, StepError> {
            Ok((0..seq.len())
                .map(|t| {
                    let next = seq.get(t + 1).unwrap_or(&seq[t]);
                    let p = ((seq[t][0] + next[0]) / 2.0).clamp(0.0, 1.0);
                    vec![0.0, 1.0 - p, p, 0.0]
                })
                .collect())
        }
    }

    fn probe() -> Vec<Vec<f32>> {
        (0..5).map(|i| vec![0.2 * i as f32; 13]).collect()
    }

    #[test]
    fn a_model_declaring_lookahead_is_refused_by_name() {
        let err = require_causal(&Smoother { declares: 1 }).unwrap_err().to_string();
        assert!(err.contains("smoother: not causal, it reads 1 window(s) after"), "{err}");
    }

    #[test]
    fn a_model_that_reads_ahead_without_declaring_it_is_caught() {
        let err = verify_causal(&Smoother { declares: 0 }, &probe()).unwrap_err().to_string();
        assert!(err.contains("row for window 0 changes when window 4 is given"), "{err}");
    }

    #[test]
    fn causal_models_pass() {
        let probe16: Vec<Vec<f32>> = (0..6).map(|i| (0..16).map(|k| ((i * 16 + k) as f32 * 0.37).sin()).collect()).collect();
        let shape = crate::tcn::TcnShape { input_dims: 16, hidden: 4, outputs: 6 };
        let tcn = crate::tcn::TcnModel {
            name: "tcn".into(),
            setting: Setting::AllNewFeatures,
            layout: FeatureLayout::HeadPose16,
            normalisation: crate::model::Normalisation { mean: vec![0.0; 16], std: vec![1.0; 16] },
            members: vec![crate::tcn::TcnNet::init(shape, 1)],
        };
        verify_causal(&tcn, &probe16).expect("the TCN is causal");
        let kind = crate::model::ModelKind::FRnnEl;
        let net = crate::model::Net::init(kind.shape(Setting::AllNewFeatures), 3);
        let card = crate::model::io::new_card(kind, Setting::AllNewFeatures, kind.shape(Setting::AllNewFeatures), 3);
        let rnn = crate::model::Model::new(card, vec![net]).expect("model");
        verify_causal(&rnn, &probe16).expect("F-RNN-EL is causal");
        for layout in [FeatureLayout::Face13, FeatureLayout::HeadPose16, FeatureLayout::Motion24] {
            assert_eq!(layout.lookahead_frames(), 0);
        }
    }
}
