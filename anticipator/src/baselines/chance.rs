//! Chance: "uniformly randomly anticipates a maneuver". Each event gets one
//! class drawn uniformly over the setting's K classes (straight driving
//! included, so recall is 1/K per class in expectation, the paper's 33.3 /
//! 20.0), fixed from the first step. The draw is seeded by the event's
//! first window, so it is deterministic and causal.

use super::window_hash::hash_window;
use crate::rng::SplitMix64;
use crate::setting::Setting;
use crate::sequence_model::SequenceModel;

#[derive(Debug, Clone, PartialEq)]
pub struct Chance {
    pub setting: Setting,
    pub seed: u64,
}

impl SequenceModel for Chance {
    fn name(&self) -> &str {
        "chance"
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn step_probs(&self, sequence: &[Vec<f32>]) -> Vec<Vec<f32>> {
        let k = self.setting.classes().len();
        let key = sequence.first().map(|w| hash_window(w)).unwrap_or(0);
        let mut rng = SplitMix64::new(key ^ self.seed);
        let class = (rng.next_u64() % k as u64) as usize;
        let mut row = vec![0.0f32; k + 1];
        row[class + 1] = 1.0;
        vec![row; sequence.len()]
    }
}
