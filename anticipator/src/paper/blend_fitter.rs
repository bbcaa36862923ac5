//! A [`Blend`] as a [`Fitter`]: each member family trains on the fold as
//! it would alone, its checkpoints handed to the harness as candidates
//! too; the member's candidate with the best validation F1 is kept, and the
//! blends of the kept members under a few weightings are the last
//! candidates. Everything is picked on the validation events, never on the
//! test fold: members by the F1 the harness reports for them
//! ([`super::Verdict::validation_f1`]), the blend's weights and threshold
//! by the harness like any candidate.

use super::{CandidateSink, Fitter, Flow, PaperError, Verdict};
use crate::blend::Blend;
use crate::sequence_model::SequenceModel;
use crate::setting::Setting;
use crate::train::data::LabelledSequence;

pub struct BlendFitter<'a> {
    /// The row's name.
    pub name: String,
    /// The member families, trained in order.
    pub members: Vec<Box<dyn Fitter + 'a>>,
    /// Stop a member's training after this many of its own candidates in a
    /// row without a gain in validation F1, as the harness does for a
    /// model alone (the harness's own count runs across members, so a
    /// later member would be stopped for not beating an earlier one).
    pub patience: Option<usize>,
}

/// The member weightings tried: equal, then each member counted twice.
pub fn weightings(members: usize) -> Vec<Vec<f32>> {
    let mut out = vec![vec![1.0; members]];
    if members > 1 {
        for k in 0..members {
            out.push((0..members).map(|j| if j == k { 2.0 } else { 1.0 }).collect());
        }
    }
    out
}

/// One member's best candidate so far.
struct Kept {
    label: String,
    validation_f1: f64,
    model: Box<dyn SequenceModel>,
}

impl Fitter for BlendFitter<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        if self.members.is_empty() {
            return Err(PaperError::Fit(format!("{}: a blend without members", self.name)));
        }
        let mut kept: Vec<Kept> = Vec::with_capacity(self.members.len());
        for member in &self.members {
            let member_name = member.name();
            let mut best: Option<Kept> = None;
            let mut since_gain = 0usize;
            let mut inner = |label: &str, model: &dyn SequenceModel| -> Result<Verdict, PaperError> {
                let label = format!("{member_name} {label}");
                let verdict = sink(&label, model)?;
                let Some(f1) = verdict.validation_f1 else {
                    return Err(PaperError::Fit(format!("{}: a blend picks its members on validation events; run it under the validation protocol", self.name)));
                };
                if best.as_ref().is_none_or(|b| f1 > b.validation_f1) {
                    let model = model.boxed_clone().ok_or_else(|| PaperError::Fit(format!("{}: member {} cannot be kept", self.name, model.name())))?;
                    best = Some(Kept { label, validation_f1: f1, model });
                    since_gain = 0;
                } else {
                    since_gain += 1;
                }
                let flow = match self.patience {
                    Some(p) if since_gain >= p => Flow::Stop,
                    _ => Flow::Continue,
                };
                Ok(Verdict { flow, validation_f1: Some(f1) })
            };
            member.fit(setting, train, fold, &mut inner)?;
            kept.push(best.ok_or(PaperError::NoCandidate { fold })?);
        }
        let chosen: Vec<&str> = kept.iter().map(|k| k.label.as_str()).collect();
        for weights in weightings(kept.len()) {
            let members = kept
                .iter()
                .zip(&weights)
                .map(|(k, &w)| k.model.boxed_clone().map(|m| (w, m)).ok_or_else(|| PaperError::Fit(format!("{}: member {} cannot be kept", self.name, k.model.name()))))
                .collect::<Result<Vec<_>, _>>()?;
            let blend = Blend::new(&self.name, members).map_err(|e| PaperError::Fit(format!("{}: {e}", self.name)))?;
            let shown: Vec<String> = blend.weights().iter().map(|(_, w)| format!("{w:.2}")).collect();
            sink(&format!("blend {} of {}", shown.join("/"), chosen.join(" + ")), &blend)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence_model::{StepError, StepState};

    /// Always the same row; `keepable` says whether it offers a copy.
    #[derive(Clone)]
    struct Constant {
        name: String,
        keepable: bool,
    }

    impl SequenceModel for Constant {
        fn name(&self) -> &str {
            &self.name
        }
        fn setting(&self) -> Setting {
            Setting::Lane
        }
        fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
            self.keepable.then(|| Box::new(self.clone()) as Box<dyn SequenceModel>)
        }
        fn zero_state(&self) -> StepState {
            StepState::new([0.25f32; 4])
        }
        fn step<'s>(&self, state: &'s mut StepState, _: &[f32]) -> Result<&'s [f32], StepError> {
            Ok(state.get_mut::<[f32; 4]>(&self.name)?)
        }
    }

    /// Hands `candidates` checkpoints over, stopping when told (as the RNN
    /// fitter does).
    struct Member {
        name: &'static str,
        candidates: usize,
        keepable: bool,
    }

    impl Fitter for Member {
        fn name(&self) -> String {
            self.name.into()
        }
        fn fit(&self, _: Setting, _: &[LabelledSequence], _: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
            for e in 1..=self.candidates {
                let model = Constant { name: format!("{} {e}", self.name), keepable: self.keepable };
                if sink(&format!("epoch {e}"), &model)?.flow == Flow::Stop {
                    break;
                }
            }
            Ok(())
        }
    }

    fn blend(members: Vec<Member>, patience: Option<usize>) -> BlendFitter<'static> {
        BlendFitter { name: "blend".into(), members: members.into_iter().map(|m| Box::new(m) as Box<dyn Fitter>).collect(), patience }
    }

    /// The validation F1 the harness would report: a's peaks at epoch 2,
    /// b's at epoch 3; the harness itself says Stop throughout, which the
    /// blend must not pass on to a member.
    fn harness(seen: &mut Vec<String>) -> impl FnMut(&str, &dyn SequenceModel) -> Result<Verdict, PaperError> + '_ {
        move |label, model| {
            seen.push(format!("{label} [{}]", model.name()));
            let f1 = match label {
                "a epoch 2" => 0.8,
                "b epoch 3" => 0.7,
                l if l.starts_with("blend") => 0.9,
                _ => 0.5,
            };
            Ok(Verdict { flow: Flow::Stop, validation_f1: Some(f1) })
        }
    }

    #[test]
    fn members_are_picked_on_validation_and_stopped_on_their_own_curve() {
        let f = blend(vec![Member { name: "a", candidates: 9, keepable: true }, Member { name: "b", candidates: 9, keepable: true }], Some(2));
        let mut seen = Vec::new();
        f.fit(Setting::Lane, &[], 1, &mut harness(&mut seen)).unwrap();
        let expected_members = ["a epoch 1 [a 1]", "a epoch 2 [a 2]", "a epoch 3 [a 3]", "a epoch 4 [a 4]", "b epoch 1 [b 1]", "b epoch 2 [b 2]", "b epoch 3 [b 3]", "b epoch 4 [b 4]", "b epoch 5 [b 5]"];
        assert_eq!(seen[..9], expected_members);
        assert_eq!(
            seen[9..],
            [
                "blend 0.50/0.50 of a epoch 2 + b epoch 3 [blend]",
                "blend 0.67/0.33 of a epoch 2 + b epoch 3 [blend]",
                "blend 0.33/0.67 of a epoch 2 + b epoch 3 [blend]",
            ]
        );
    }

    #[test]
    fn without_validation_or_a_copy_a_blend_is_an_error() {
        let f = blend(vec![Member { name: "a", candidates: 2, keepable: true }], None);
        let err = f.fit(Setting::Lane, &[], 1, &mut |_, _| Ok(Verdict::CONTINUE)).unwrap_err();
        assert!(err.to_string().contains("validation protocol"), "{err}");
        let f = blend(vec![Member { name: "a", candidates: 2, keepable: false }], None);
        let err = f.fit(Setting::Lane, &[], 1, &mut |_, _| Ok(Verdict { flow: Flow::Continue, validation_f1: Some(0.5) })).unwrap_err();
        assert!(err.to_string().contains("cannot be kept"), "{err}");
        assert!(blend(vec![], None).fit(Setting::Lane, &[], 1, &mut |_, _| Ok(Verdict::CONTINUE)).is_err());
    }

    #[test]
    fn weightings_are_equal_then_each_member_doubled() {
        assert_eq!(weightings(1), [vec![1.0]]);
        assert_eq!(weightings(2), [vec![1.0, 1.0], vec![2.0, 1.0], vec![1.0, 2.0]]);
    }
}
