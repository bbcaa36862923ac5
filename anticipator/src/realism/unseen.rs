//! The real events of drives a model was never trained on: the yardstick
//! a synthetic drive should be held to. Every synthetic drive is new to a
//! real-trained model, while the published test fold shares drives with
//! its training side (the folds were cut by event), so the model's test
//! figures are those of drives it has half seen.
//!
//! A published training set holds no event ids, only feature sequences:
//! an event is in it when its first window is the first window of a
//! training sequence (the augmentation keeps every sequence's first
//! window, PROTOCOL.md section 1.3), to [`SAME_EVENT_TOLERANCE`].

use serde::Serialize;

use crate::episode::drive_id_of;
use crate::reference_check::SAME_EVENT_TOLERANCE;
use crate::train::data::LabelledSequence;

/// How the real events fall against a training set.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TrainingOverlap {
    /// Real events whose first window opens a training sequence.
    pub trained_events: usize,
    /// Drives with at least one such event.
    pub seen_drives: usize,
    /// Events of the other drives (none of them trained on).
    pub unseen_events: usize,
    pub unseen_drives: usize,
}

/// First windows of the training sequences (their padding dropped), sorted
/// by their first value so a lookup scans only the near ones.
struct FirstWindows(Vec<Vec<f32>>);

impl FirstWindows {
    fn new(training: &[LabelledSequence]) -> Self {
        let mut w: Vec<Vec<f32>> = training.iter().filter_map(|s| s.unpadded().features.into_iter().next()).collect();
        w.retain(|v| v.first().is_some_and(|x| x.is_finite()));
        w.sort_by(|a, b| a[0].total_cmp(&b[0]));
        w.dedup();
        FirstWindows(w)
    }

    fn contains(&self, window: &[f32]) -> bool {
        let Some(&x0) = window.first() else { return false };
        let tol = SAME_EVENT_TOLERANCE as f32;
        let from = self.0.partition_point(|v| v[0] < x0 - tol);
        self.0[from..]
            .iter()
            .take_while(|v| v[0] <= x0 + tol)
            .any(|v| v.len() == window.len() && v.iter().zip(window).all(|(a, b)| (a - b).abs() <= tol))
    }
}

/// The ids of `events` (id, first window) whose drive has no event in
/// `training`, in the order given, and the counts behind them.
pub fn unseen_drive_events<'a>(events: &[(&'a str, &[f32])], training: &[LabelledSequence]) -> (Vec<&'a str>, TrainingOverlap) {
    let firsts = FirstWindows::new(training);
    let trained: Vec<bool> = events.iter().map(|(_, w)| firsts.contains(w)).collect();
    let seen: std::collections::BTreeSet<&str> =
        events.iter().zip(&trained).filter(|(_, &t)| t).map(|((id, _), _)| drive_id_of(id)).collect();
    let unseen: Vec<&'a str> = events.iter().map(|(id, _)| *id).filter(|id| !seen.contains(drive_id_of(id))).collect();
    let unseen_drives: std::collections::BTreeSet<&str> = unseen.iter().map(|id| drive_id_of(id)).collect();
    let overlap = TrainingOverlap {
        trained_events: trained.iter().filter(|&&t| t).count(),
        seen_drives: seen.len(),
        unseen_events: unseen.len(),
        unseen_drives: unseen_drives.len(),
    };
    (unseen, overlap)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A training sequence: `len` windows of width 3 from `first`,
    /// left-padded to 5 steps as the published folds pad them.
    fn seq(first: [f32; 3], len: usize) -> LabelledSequence {
        let mut features = vec![vec![0.0; 3]; 5 - len];
        let mut labels = vec![0u8; 5 - len];
        for t in 0..len {
            features.push(first.iter().map(|x| x + t as f32).collect());
            labels.push(1);
        }
        LabelledSequence { features, labels }
    }

    #[test]
    fn a_drive_with_one_trained_event_is_seen_with_all_its_events() {
        let training = [seq([0.1, 0.2, 0.3], 5), seq([0.1, 0.2, 0.3], 4), seq([5.0, 5.0, 5.0], 2)];
        let a = [0.1f32, 0.2, 0.3];
        let a_near = [0.1005f32, 0.2, 0.3];
        let b = [0.7f32, 0.2, 0.3];
        let c = [5.0f32, 5.0, 5.01];
        let events: Vec<(&str, &[f32])> = vec![
            ("20141019_091035_1_2", &a),      // trained
            ("20141019_091035_3_4", &b),      // not, but its drive is seen
            ("20141020_100000_1_2", &a_near), // within tolerance: trained
            ("20141105_120000_1_2", &c),      // 0.01 off: another event
            ("20141105_120000_5_6", &b),
        ];
        let (unseen, o) = unseen_drive_events(&events, &training);
        assert_eq!(unseen, vec!["20141105_120000_1_2", "20141105_120000_5_6"]);
        assert_eq!(o, TrainingOverlap { trained_events: 2, seen_drives: 2, unseen_events: 2, unseen_drives: 1 });
    }

    #[test]
    fn without_training_every_drive_is_unseen() {
        let w = [1.0f32, 2.0];
        let events: Vec<(&str, &[f32])> = vec![("a_b_1_2", &w), ("a_c_1_2", &w)];
        let (unseen, o) = unseen_drive_events(&events, &[]);
        assert_eq!(unseen.len(), 2);
        assert_eq!((o.trained_events, o.unseen_drives), (0, 2));
    }
}
