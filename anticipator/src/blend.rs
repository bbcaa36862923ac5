//! A blend: the weighted average of several causal models' per-window
//! probabilities (an F-RNN-EL and a TCN, say), itself a [`SequenceModel`].
//! Every member steps on the same window, so the blend reads no later
//! window than its members do, and the online guard
//! ([`crate::causality`]) checks it like any model.

use crate::features::FeatureLayout;
use crate::sequence_model::{SequenceModel, StepError, StepState};
use crate::setting::Setting;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BlendError {
    #[error("a blend needs at least one member")]
    NoMembers,
    #[error("member {index} ({member}) is for {got}, the blend for {expected}")]
    Mismatch { index: usize, member: String, expected: String, got: String },
    #[error("member weights {0:?} must be finite, non-negative and not all zero")]
    Weights(Vec<f32>),
}

pub struct Blend {
    name: String,
    setting: Setting,
    layout: FeatureLayout,
    /// Each member with its weight; the weights sum to 1.
    members: Vec<(f32, Box<dyn SequenceModel>)>,
}

struct BlendState {
    members: Vec<StepState>,
    probs: Vec<f32>,
}

impl Blend {
    /// Members with their weights (normalised to sum to 1); all of one
    /// setting and one feature layout, since they read the same windows.
    pub fn new(name: &str, members: Vec<(f32, Box<dyn SequenceModel>)>) -> Result<Blend, BlendError> {
        let Some((_, first)) = members.first() else { return Err(BlendError::NoMembers) };
        let (setting, layout) = (first.setting(), first.layout());
        for (index, (_, m)) in members.iter().enumerate() {
            let mismatch = |expected: String, got: String| BlendError::Mismatch { index, member: m.name().to_string(), expected, got };
            if m.setting() != setting {
                return Err(mismatch(format!("setting {setting}"), format!("setting {}", m.setting())));
            }
            if m.layout() != layout {
                return Err(mismatch(format!("layout {}", layout.name()), format!("layout {}", m.layout().name())));
            }
        }
        let weights: Vec<f32> = members.iter().map(|(w, _)| *w).collect();
        let total: f32 = weights.iter().sum();
        if weights.iter().any(|w| !w.is_finite() || *w < 0.0) || !(total > 0.0) {
            return Err(BlendError::Weights(weights));
        }
        let members = members.into_iter().map(|(w, m)| (w / total, m)).collect();
        Ok(Blend { name: name.to_string(), setting, layout, members })
    }

    /// The members' names and normalised weights.
    pub fn weights(&self) -> Vec<(&str, f32)> {
        self.members.iter().map(|(w, m)| (m.name(), *w)).collect()
    }

    /// `out = sum_k w_k rows_k`, in member order (the same sum the online
    /// step makes, so batch and online rows agree bit for bit).
    fn mix(&self, rows: &[&[f32]], out: &mut [f32]) {
        out.fill(0.0);
        for ((w, _), row) in self.members.iter().zip(rows) {
            for (o, &p) in out.iter_mut().zip(row.iter()) {
                *o += w * p;
            }
        }
    }
}

impl SequenceModel for Blend {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn layout(&self) -> FeatureLayout {
        self.layout
    }

    /// A copy when every member offers one (a blend of blends keeps its
    /// members that way).
    fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
        let members = self.members.iter().map(|(w, m)| m.boxed_clone().map(|c| (*w, c))).collect::<Option<Vec<_>>>()?;
        Some(Box::new(Blend { name: self.name.clone(), setting: self.setting, layout: self.layout, members }))
    }

    fn lookahead_windows(&self) -> usize {
        self.members.iter().map(|(_, m)| m.lookahead_windows()).max().unwrap_or(0)
    }

    fn zero_state(&self) -> StepState {
        StepState::new(BlendState {
            members: self.members.iter().map(|(_, m)| m.zero_state()).collect(),
            probs: vec![0.0; self.setting.output_count()],
        })
    }

    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        let st: &mut BlendState = state.get_mut(&self.name)?;
        if st.members.len() != self.members.len() {
            return Err(StepError::ForeignState { model: self.name.clone() });
        }
        let mut rows: Vec<Vec<f32>> = Vec::with_capacity(self.members.len());
        for ((_, m), s) in self.members.iter().zip(&mut st.members) {
            rows.push(m.step(s, window)?.to_vec());
        }
        let borrowed: Vec<&[f32]> = rows.iter().map(Vec::as_slice).collect();
        let mut probs = std::mem::take(&mut st.probs);
        self.mix(&borrowed, &mut probs);
        st.probs = probs;
        Ok(&st.probs)
    }

    /// Each member's own (batch) sequence, mixed row by row: the same bits
    /// as folding [`Blend::step`], since each member's batch rows are its
    /// online rows.
    fn sequence(&self, sequence: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, StepError> {
        let per_member: Vec<Vec<Vec<f32>>> = self.members.iter().map(|(_, m)| m.sequence(sequence)).collect::<Result<_, _>>()?;
        let outputs = self.setting.output_count();
        (0..sequence.len())
            .map(|t| {
                let rows: Vec<&[f32]> = per_member.iter().map(|m| m.get(t).map_or(&[][..], Vec::as_slice)).collect();
                let mut out = vec![0.0; outputs];
                self.mix(&rows, &mut out);
                Ok(out)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
