//! Fixed-horizon metrics, as the later Brain4Cars works report them: the
//! accuracy and macro F1 of the model's K-class decision made `h` seconds
//! before the maneuver starts, beside the paper's first-alarm Pr/Re/TTM.
//!
//! Time: an event's windows are 0.8 s ([`WINDOW_S`]) long and its last
//! window ends at the maneuver start (`features::episode_windows`), so the
//! window `k` places from the end ends `k * 0.8 s` before it. Horizon `h`
//! maps to the latest window ending at least `h` before the maneuver,
//! `k = ceil(h / 0.8)` ([`window_offset`]): the decision never sees data
//! from later than `h` (0, 1, 2, 3, 4 s use windows ending 0, 1.6, 2.4,
//! 3.2, 4.0 s before). Events with fewer than `k + 1` windows have no
//! decision at that horizon and are left out of it (`events` says how
//! many were scored).
//!
//! The decision at a window is the argmax of the model's output after it
//! (a causal model's output there depends on that window and earlier ones
//! only); the padding output counts as end_action, as in the scorer. No
//! threshold: the literature's fixed-horizon figures classify every clip.

use serde::{Deserialize, Serialize};

use crate::episode::Maneuver;

/// The length of one feature window, seconds.
pub const WINDOW_S: f64 = 0.8;

/// The horizons the later works report, seconds before the maneuver.
pub const HORIZONS_S: [f64; 5] = [0.0, 1.0, 2.0, 3.0, 4.0];

/// How many windows from the end the decision for horizon `horizon_s`
/// is read at: the latest window ending at least `horizon_s` before the
/// maneuver start.
pub fn window_offset(horizon_s: f64) -> usize {
    // The small slack keeps exact multiples of 0.8 s on their own window.
    (horizon_s / WINDOW_S - 1e-9).ceil().max(0.0) as usize
}

/// The class decided from one output row (`[padding, classes...]`).
pub fn decision(row: &[f32], classes: &[Maneuver]) -> Maneuver {
    let mut best = 0;
    for (i, &p) in row.iter().enumerate() {
        if p > row[best] {
            best = i;
        }
    }
    match best {
        0 => Maneuver::EndAction,
        k => classes.get(k - 1).copied().unwrap_or(Maneuver::EndAction),
    }
}

/// The scores at one horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HorizonScore {
    pub horizon_s: f64,
    /// When the window read ends, seconds before the maneuver start.
    pub window_end_s: f64,
    /// Events long enough to have a decision at this horizon.
    pub events: u64,
    /// Correct decisions over `events` (NaN with no events).
    pub accuracy: f64,
    /// Mean over `classes` of each class's F1 (2 TP / (2 TP + FP + FN));
    /// a class neither present nor predicted is left out of the mean.
    pub f1_macro: f64,
}

/// Accuracy and macro F1 at each horizon, from every event's output rows
/// (one per window, time order) and its true class.
pub fn horizon_scores(events: &[(Vec<Vec<f32>>, Maneuver)], classes: &[Maneuver], horizons_s: &[f64]) -> Vec<HorizonScore> {
    horizons_s
        .iter()
        .map(|&h| {
            let k = window_offset(h);
            let pairs: Vec<(Maneuver, Maneuver)> = events
                .iter()
                .filter(|(rows, _)| rows.len() > k)
                .map(|(rows, actual)| (decision(&rows[rows.len() - 1 - k], classes), *actual))
                .collect();
            let (accuracy, f1_macro) = accuracy_and_macro_f1(&pairs, classes);
            HorizonScore { horizon_s: h, window_end_s: k as f64 * WINDOW_S, events: pairs.len() as u64, accuracy, f1_macro }
        })
        .collect()
}

/// Accuracy and macro F1 of `(predicted, actual)` pairs over `classes`.
pub fn accuracy_and_macro_f1(pairs: &[(Maneuver, Maneuver)], classes: &[Maneuver]) -> (f64, f64) {
    if pairs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let correct = pairs.iter().filter(|(p, a)| p == a).count();
    let mut f1s = Vec::new();
    for &c in classes {
        let tp = pairs.iter().filter(|&&(p, a)| p == c && a == c).count();
        let fp = pairs.iter().filter(|&&(p, a)| p == c && a != c).count();
        let fn_ = pairs.iter().filter(|&&(p, a)| p != c && a == c).count();
        if tp + fp + fn_ > 0 {
            f1s.push(2.0 * tp as f64 / (2 * tp + fp + fn_) as f64);
        }
    }
    let f1 = if f1s.is_empty() { f64::NAN } else { f1s.iter().sum::<f64>() / f1s.len() as f64 };
    (correct as f64 / pairs.len() as f64, f1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Maneuver::*;

    const CLASSES: [Maneuver; 3] = [EndAction, LChange, RChange];

    #[test]
    fn horizons_map_to_the_latest_window_ending_at_least_that_early() {
        let offsets: Vec<usize> = HORIZONS_S.iter().map(|&h| window_offset(h)).collect();
        assert_eq!(offsets, [0, 2, 3, 4, 5]);
        assert_eq!(window_offset(0.8), 1, "an exact multiple is its own window");
        assert_eq!(window_offset(1.6), 2);
        assert_eq!(window_offset(0.81), 2);
    }

    #[test]
    fn the_padding_output_decides_end_action() {
        assert_eq!(decision(&[0.6, 0.1, 0.2, 0.1], &CLASSES), EndAction);
        assert_eq!(decision(&[0.1, 0.1, 0.2, 0.6], &CLASSES), RChange);
        assert_eq!(decision(&[0.1, 0.5, 0.3, 0.1], &CLASSES), EndAction);
    }

    #[test]
    fn macro_f1_averages_the_classes_that_occur() {
        // lchange: tp 1, fn 1 -> 2/3; rchange: tp 1, fp 1 -> 2/3; end_action absent.
        let pairs = [(LChange, LChange), (RChange, LChange), (RChange, RChange)];
        let (acc, f1) = accuracy_and_macro_f1(&pairs, &CLASSES);
        assert!((acc - 2.0 / 3.0).abs() < 1e-12);
        assert!((f1 - 2.0 / 3.0).abs() < 1e-12, "{f1}");
        let (acc, f1) = accuracy_and_macro_f1(&[], &CLASSES);
        assert!(acc.is_nan() && f1.is_nan());
    }

    #[test]
    fn each_horizon_reads_its_window_and_skips_short_events() {
        let row = |k: usize| {
            let mut r = vec![0.0f32; 4];
            r[k] = 1.0;
            r
        };
        // Right at the end lchange, 1.6 s earlier rchange (3 windows long);
        // the second event has only 2 windows.
        let events = vec![
            (vec![row(3), row(2), row(2)], LChange),
            (vec![row(1), row(2)], LChange),
        ];
        let s = horizon_scores(&events, &CLASSES, &[0.0, 1.0, 2.0]);
        assert_eq!(s[0].events, 2);
        assert_eq!(s[0].accuracy, 1.0);
        assert_eq!((s[1].events, s[1].window_end_s), (1, 1.6));
        assert_eq!(s[1].accuracy, 0.0, "the window 1.6 s before said rchange");
        assert_eq!(s[2].events, 0);
        assert!(s[2].accuracy.is_nan());
    }
}
