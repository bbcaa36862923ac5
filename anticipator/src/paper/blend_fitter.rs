//! A [`Blend`] as a [`Fitter`]: each member family trains on the fold as
//! it would alone, its checkpoints handed to the harness as candidates
//! too; the member's candidate with the best validation F1 is kept, and the
//! blends of the kept members under a few weightings are the last
//! candidates. Members come in families (one model at several seeds, say):
//! a weighting weighs families, each split evenly among its members, so a
//! family's seeds average out its run-to-run variance without outweighing
//! the other families. Everything is picked on the validation events, never
//! on the test fold: members by the F1 the harness reports for them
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
    /// The families' members, trained in order (family by family); a
    /// family is one or more members weighed as one.
    pub families: Vec<Vec<Box<dyn Fitter + 'a>>>,
    /// Stop a member's training after this many of its own candidates in a
    /// row without a gain in validation F1, as the harness does for a
    /// model alone (the harness's own count runs across members, so a
    /// later member would be stopped for not beating an earlier one).
    pub patience: Option<usize>,
    /// The row's pick is one of the blends, never a member's checkpoint
    /// (each family alone is then one of the blends): a member hands over
    /// dozens of checkpoints, and the best of dozens on the same hundred
    /// validation events is the one that fits them by chance; the blends
    /// are a handful. Without it every candidate may be picked.
    pub blends_only: bool,
    /// Each member is the equal average of its `top_k` checkpoints with
    /// the best validation F1 (1: its best one alone): neighbouring
    /// checkpoints disagree where the validation events cannot tell them
    /// apart, and their average does not bet on one.
    pub top_k: usize,
}

/// How the blends' labels start; [`Fitter::may_pick`] tells them from the
/// members' by it (a member's label starts with the member's name).
const BLEND_LABEL: &str = "blend ";

/// The weightings tried, one weight per member (families in order, each
/// family's members in order): families equal, then each family counted
/// twice; a family's weight is split evenly among its members.
pub fn weightings(family_sizes: &[usize]) -> Vec<Vec<f32>> {
    let per_member = |family_weights: &[f32]| -> Vec<f32> {
        family_sizes.iter().zip(family_weights).flat_map(|(&n, &w)| std::iter::repeat_n(w / n.max(1) as f32, n)).collect()
    };
    let families = family_sizes.len();
    let mut out = vec![per_member(&vec![1.0; families])];
    if families > 1 {
        for k in 0..families {
            out.push(per_member(&(0..families).map(|j| if j == k { 2.0 } else { 1.0 }).collect::<Vec<f32>>()));
        }
    }
    out
}

/// [`weightings`], then each family alone (weight 0 for the others), so
/// that a blend limited to its blends can still pick one family.
pub fn weightings_with_each_alone(family_sizes: &[usize]) -> Vec<Vec<f32>> {
    let families = family_sizes.len();
    let mut out = weightings(family_sizes);
    if families > 1 {
        for k in 0..families {
            let sizes = family_sizes.iter().enumerate();
            out.push(sizes.flat_map(|(j, &n)| std::iter::repeat_n(if j == k { 1.0 / n.max(1) as f32 } else { 0.0 }, n)).collect());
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

impl BlendFitter<'_> {
    /// One member from its best checkpoints: the best alone, or their
    /// equal average; `None` when there are none.
    fn average(&self, member_name: &str, mut best: Vec<Kept>) -> Option<Result<Kept, PaperError>> {
        if best.len() <= 1 {
            return best.pop().map(Ok);
        }
        let labels: Vec<&str> = best.iter().map(|k| k.label.strip_prefix(member_name).unwrap_or(&k.label).trim_start()).collect();
        let label = format!("{member_name} top {} ({})", best.len(), labels.join(" & "));
        let validation_f1 = best[0].validation_f1;
        let models: Vec<(f32, Box<dyn SequenceModel>)> = best.into_iter().map(|k| (1.0, k.model)).collect();
        Some(Blend::new(member_name, models).map(|b| Kept { label, validation_f1, model: Box::new(b) }).map_err(|e| PaperError::Fit(format!("{}: {e}", self.name))))
    }
}

impl Fitter for BlendFitter<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn may_pick(&self, candidate: &str) -> bool {
        !self.blends_only || candidate.starts_with(BLEND_LABEL)
    }

    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        let family_sizes: Vec<usize> = self.families.iter().map(Vec::len).collect();
        if family_sizes.is_empty() || family_sizes.contains(&0) {
            return Err(PaperError::Fit(format!("{}: a blend without members (family sizes {family_sizes:?})", self.name)));
        }
        let mut kept: Vec<Kept> = Vec::with_capacity(family_sizes.iter().sum());
        // A family's members are one model at several seeds: numbered, so
        // the candidates' labels tell them apart.
        let numbered = self.families.iter().flat_map(|f| {
            let several = f.len() > 1;
            f.iter().enumerate().map(move |(k, m)| (if several { format!("{}[{}]", m.name(), k + 1) } else { m.name() }, m))
        });
        let top_k = self.top_k.max(1);
        for (member_name, member) in numbered {
            // The member's best checkpoints so far, best first (ties: the
            // earlier first).
            let mut best: Vec<Kept> = Vec::with_capacity(top_k + 1);
            let mut since_gain = 0usize;
            let mut inner = |label: &str, model: &dyn SequenceModel| -> Result<Verdict, PaperError> {
                let label = format!("{member_name} {label}");
                let verdict = sink(&label, model)?;
                let Some(f1) = verdict.validation_f1 else {
                    return Err(PaperError::Fit(format!("{}: a blend picks its members on validation events; run it under the validation protocol", self.name)));
                };
                let rank = best.iter().take_while(|b| b.validation_f1 >= f1).count();
                if rank < top_k {
                    let model = model.boxed_clone().ok_or_else(|| PaperError::Fit(format!("{}: member {} cannot be kept", self.name, model.name())))?;
                    best.insert(rank, Kept { label, validation_f1: f1, model });
                    best.truncate(top_k);
                }
                if rank == 0 {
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
            kept.push(self.average(&member_name, best).ok_or(PaperError::NoCandidate { fold })??);
        }
        let all_weightings = if self.blends_only { weightings_with_each_alone(&family_sizes) } else { weightings(&family_sizes) };
        for weights in all_weightings {
            // Members weighted 0 are left out, not stepped for nothing.
            let weighted: Vec<(&Kept, f32)> = kept.iter().zip(weights).filter(|(_, w)| *w > 0.0).collect();
            let members = weighted
                .iter()
                .map(|(k, w)| k.model.boxed_clone().map(|m| (*w, m)).ok_or_else(|| PaperError::Fit(format!("{}: member {} cannot be kept", self.name, k.model.name()))))
                .collect::<Result<Vec<_>, _>>()?;
            let blend = Blend::new(&self.name, members).map_err(|e| PaperError::Fit(format!("{}: {e}", self.name)))?;
            let shown: Vec<String> = blend.weights().iter().map(|(_, w)| format!("{w:.2}")).collect();
            let chosen: Vec<&str> = weighted.iter().map(|(k, _)| k.label.as_str()).collect();
            sink(&format!("{BLEND_LABEL}{} of {}", shown.join("/"), chosen.join(" + ")), &blend)?;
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
        BlendFitter { name: "blend".into(), families: members.into_iter().map(|m| vec![Box::new(m) as Box<dyn Fitter>]).collect(), patience, blends_only: false, top_k: 1 }
    }

    /// The validation F1 the harness would report: a's peaks at epoch 2,
    /// b's at epoch 3; the harness itself says Stop throughout, which the
    /// blend must not pass on to a member.
    fn harness(seen: &mut Vec<String>) -> impl FnMut(&str, &dyn SequenceModel) -> Result<Verdict, PaperError> + '_ {
        move |label, model| {
            seen.push(format!("{label} [{}]", model.name()));
            let f1 = match label {
                "a epoch 2" | "a[1] epoch 2" => 0.8,
                "b epoch 3" | "b[2] epoch 3" => 0.7,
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
    fn weightings_are_families_equal_then_each_family_doubled() {
        assert_eq!(weightings(&[1]), [vec![1.0]]);
        assert_eq!(weightings(&[1, 1]), [vec![1.0, 1.0], vec![2.0, 1.0], vec![1.0, 2.0]]);
        // A family of four seeds weighs as one member: each seed a quarter.
        assert_eq!(weightings(&[4]), [vec![0.25; 4]]);
        assert_eq!(weightings(&[2, 1]), [vec![0.5, 0.5, 1.0], vec![1.0, 1.0, 1.0], vec![0.5, 0.5, 2.0]]);
    }

    #[test]
    fn limited_to_its_blends_a_blend_may_pick_each_family_alone_but_no_member_checkpoint() {
        assert_eq!(weightings_with_each_alone(&[1]), [vec![1.0]]);
        assert_eq!(weightings_with_each_alone(&[2, 1])[3..], [vec![0.5, 0.5, 0.0], vec![0.0, 0.0, 1.0]]);
        let mut f = blend(vec![Member { name: "a", candidates: 3, keepable: true }, Member { name: "b", candidates: 3, keepable: true }], None);
        f.blends_only = true;
        let mut seen = Vec::new();
        f.fit(Setting::Lane, &[], 1, &mut harness(&mut seen)).unwrap();
        assert_eq!(seen[6..], [
            "blend 0.50/0.50 of a epoch 2 + b epoch 3 [blend]",
            "blend 0.67/0.33 of a epoch 2 + b epoch 3 [blend]",
            "blend 0.33/0.67 of a epoch 2 + b epoch 3 [blend]",
            "blend 1.00 of a epoch 2 [blend]",
            "blend 1.00 of b epoch 3 [blend]",
        ]);
        assert!(seen[6..].iter().all(|l| f.may_pick(l)));
        assert!(seen[..6].iter().all(|l| !f.may_pick(l)), "{seen:?}");
        f.blends_only = false;
        assert!(f.may_pick("a epoch 2"));
    }

    #[test]
    fn with_top_k_a_member_is_the_average_of_its_best_checkpoints() {
        let mut f = blend(vec![Member { name: "a", candidates: 4, keepable: true }, Member { name: "b", candidates: 4, keepable: true }], None);
        f.top_k = 2;
        let mut seen = Vec::new();
        f.fit(Setting::Lane, &[], 1, &mut harness(&mut seen)).unwrap();
        // a: epoch 2 (0.8) first, then epoch 1 (0.5, the earliest of the ties).
        assert_eq!(seen[8], "blend 0.50/0.50 of a top 2 (epoch 2 & epoch 1) + b top 2 (epoch 3 & epoch 1) [blend]");
        assert_eq!(seen.len(), 8 + 3);
    }

    #[test]
    fn a_family_of_seeds_is_kept_member_by_member_and_weighed_as_one() {
        let families = vec![
            vec![Box::new(Member { name: "a", candidates: 3, keepable: true }) as Box<dyn Fitter>, Box::new(Member { name: "b", candidates: 3, keepable: true })],
            vec![Box::new(Member { name: "c", candidates: 3, keepable: true }) as Box<dyn Fitter>],
        ];
        let f = BlendFitter { name: "blend".into(), families, patience: None, blends_only: false, top_k: 1 };
        let mut seen = Vec::new();
        f.fit(Setting::Lane, &[], 1, &mut harness(&mut seen)).unwrap();
        assert_eq!(
            seen[9..],
            [
                "blend 0.25/0.25/0.50 of a[1] epoch 2 + b[2] epoch 3 + c epoch 1 [blend]",
                "blend 0.33/0.33/0.33 of a[1] epoch 2 + b[2] epoch 3 + c epoch 1 [blend]",
                "blend 0.17/0.17/0.67 of a[1] epoch 2 + b[2] epoch 3 + c epoch 1 [blend]",
            ]
        );
        let empty_family = BlendFitter { name: "blend".into(), families: vec![vec![]], patience: None, blends_only: false, top_k: 1 };
        assert!(empty_family.fit(Setting::Lane, &[], 1, &mut |_, _| Ok(Verdict::CONTINUE)).is_err());
    }
}
