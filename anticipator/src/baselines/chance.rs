//! Chance: "uniformly randomly anticipates a maneuver". Each event gets one
//! class drawn uniformly over the setting's K classes (straight driving
//! included, so recall is 1/K per class in expectation, the paper's 33.3 /
//! 20.0), fixed from the first step. The draw is seeded by the event's
//! first window, so it is deterministic and causal.

use super::window_hash::hash_window;
use crate::rng::SplitMix64;
use crate::setting::Setting;
use crate::sequence_model::{SequenceModel, StepError, StepState};

#[derive(Debug, Clone, PartialEq)]
pub struct Chance {
    pub setting: Setting,
    pub seed: u64,
}

/// The class drawn from the stream's first window, as a row.
struct ChanceState {
    row: Option<Vec<f32>>,
}

impl SequenceModel for Chance {
    fn name(&self) -> &str {
        "chance"
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn zero_state(&self) -> StepState {
        StepState::new(ChanceState { row: None })
    }

    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        let state: &mut ChanceState = state.get_mut(self.name())?;
        let k = self.setting.classes().len();
        if state.row.as_ref().is_some_and(|r| r.len() != k + 1) {
            return Err(StepError::ForeignState { model: self.name().to_string() });
        }
        let row = state.row.get_or_insert_with(|| {
            let mut rng = SplitMix64::new(hash_window(window) ^ self.seed);
            let class = (rng.next_u64() % k as u64) as usize;
            let mut row = vec![0.0f32; k + 1];
            row[class + 1] = 1.0;
            row
        });
        Ok(row)
    }
}
