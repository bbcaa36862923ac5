//! A trained anticipator run over episodes, real or synthetic, and scored
//! against their labels: the one path from episodes to figures that
//! `b4c eval --episodes`, the demo, the stress sweeps and the suites share.
//!
//! Any model of the one interface ([`SequenceModel`]: an RNN or a
//! baseline) serves. Each episode goes through the one feature extractor
//! ([`crate::features::extract`]) and the model's `step`, one 0.8 s window
//! at a time, exactly as online; the scorer then applies the paper's rule
//! (the first step above the threshold is the prediction).

use serde::Serialize;

use crate::features::extract_f32;
use crate::scoring::{score, Report, ScoreError};
use crate::sequence_model::{SequenceModel, StepError};
use crate::{Episode, Maneuver};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("episode {id}: {source}")]
    Model { id: String, source: StepError },
    #[error(transparent)]
    Score(#[from] ScoreError),
    #[error("no episode could be scored ({too_short} too short for a window, {other_class} of classes the model does not predict)")]
    Nothing { too_short: usize, other_class: usize },
    #[error(transparent)]
    NotCausal(crate::causality::NotCausal),
}

/// What the model said about one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeProbs {
    pub id: String,
    pub actual: Maneuver,
    /// Per window, in time order: the model's `K + 1` outputs.
    pub step_probs: Vec<Vec<f32>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EpisodeEval {
    pub report: Report,
    pub scored: Vec<EpisodeProbs>,
    /// Episodes with no complete window before their maneuver.
    pub too_short: usize,
    /// Episodes of a class outside the model's setting (a turn for a lane
    /// model): left out, as the paper's per-setting tables do.
    pub other_class: usize,
}

/// Runs `model` over every episode and scores it at `threshold`.
pub fn evaluate_episodes(model: &dyn SequenceModel, episodes: &[Episode], threshold: f32) -> Result<EpisodeEval, EvalError> {
    crate::causality::require_causal(model).map_err(EvalError::NotCausal)?;
    let classes = model.setting().classes();
    let layout = model.layout();
    let (mut too_short, mut other_class) = (0, 0);
    let mut scored = Vec::with_capacity(episodes.len());
    for ep in episodes {
        if !classes.contains(&ep.maneuver) {
            other_class += 1;
            continue;
        }
        let features = extract_f32(ep, layout);
        if features.is_empty() {
            too_short += 1;
            continue;
        }
        let step_probs = model
            .sequence(&features)
            .map_err(|source| EvalError::Model { id: ep.id.clone(), source })?;
        scored.push(EpisodeProbs { id: ep.id.clone(), actual: ep.maneuver, step_probs });
    }
    if scored.is_empty() {
        return Err(EvalError::Nothing { too_short, other_class });
    }
    let events: Vec<(Vec<Vec<f32>>, Maneuver)> = scored.iter().map(|e| (e.step_probs.clone(), e.actual)).collect();
    let report = score(&events, classes, threshold)?;
    Ok(EpisodeEval { report, scored, too_short, other_class })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::{BaselineConfig, BaselineFitter, BaselineKind};
    use crate::train::data::LabelledSequence;
    use crate::rng::SplitMix64;
    use crate::setting::Setting;
    use crate::{InsideFrame, OutsideFrame, Source};

    fn episode() -> Episode {
        Episode {
            id: "unit_lchange_0".into(),
            source: Source::Synthetic { scenario: "unit".into(), seed: 0 },
            maneuver: Maneuver::LChange,
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: 150,
            inside: vec![InsideFrame::default(); 151],
            outside: vec![OutsideFrame::default(); 151],
        }
    }

    /// Windows of `dim` features, every class of `all` present.
    fn training(dim: usize) -> Vec<LabelledSequence> {
        let mut rng = SplitMix64::new(5);
        (0..40)
            .map(|i| {
                let class = (i % 5 + 1) as u8;
                let features = (0..5).map(|_| (0..dim).map(|k| (rng.normal() + if k == usize::from(class) { 2.0 } else { 0.0 }) as f32).collect()).collect();
                LabelledSequence { features, labels: vec![class; 5] }
            })
            .collect()
    }

    #[test]
    fn a_baseline_that_cannot_score_an_episode_names_the_episode_and_the_model() {
        // Fitted on 12 features; the `all` layout gives episodes 13.
        let fitter = BaselineFitter::new(BaselineKind::HmmE, BaselineConfig { states: vec![2], ..BaselineConfig::default() });
        let model = fitter.train(Setting::All, &training(12), &fitter.candidates()[0], 1).expect("train");
        let err = evaluate_episodes(model.as_ref(), &[episode()], 0.5).expect_err("13 features into a 12-feature model");
        let text = err.to_string();
        assert!(matches!(err, EvalError::Model { .. }), "{text}");
        assert!(text.contains("unit_lchange_0") && text.contains("hmm-e") && text.contains("expected 12"), "{text}");
    }

    #[test]
    fn any_model_of_the_interface_is_scored_the_same_way() {
        let fitter = BaselineFitter::new(BaselineKind::HmmE, BaselineConfig { states: vec![2], ..BaselineConfig::default() });
        let model = fitter.train(Setting::All, &training(13), &fitter.candidates()[0], 1).expect("train");
        let eval = evaluate_episodes(model.as_ref(), &[episode()], 0.5).expect("scores");
        assert_eq!(eval.scored.len(), 1);
        assert_eq!(eval.scored[0].step_probs, model.sequence(&extract_f32(&episode(), model.layout())).expect("scores"));
    }

    #[test]
    fn a_model_that_reads_ahead_is_refused_before_any_episode() {
        let smoother = crate::causality::tests::Smoother { declares: 2 };
        let err = evaluate_episodes(&smoother, &[episode()], 0.5).unwrap_err().to_string();
        assert!(err.contains("smoother: not causal, it reads 2 window(s) after"), "{err}");
    }
}
