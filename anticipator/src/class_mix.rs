//! Scores at another class mix. The paper's precision counts every
//! straight-driving event predicted as a maneuver against that maneuver,
//! so it falls with the share of straight events in the test set: a
//! simulated drive cuts one straight event for every 10 s of straight
//! driving, and 30 simulated minutes gave 157 straight events beside 15
//! maneuvers (the real data: 234 beside 360). Read at that mix, an
//! anticipator with the real fpp has a fifth of its real precision.
//!
//! [`at_mix`] weighs each actual class's column of the confusion matrix
//! so the classes come in the given shares (the expected scores of a test
//! set drawn at that mix): recall and fpp, which stay within one class,
//! do not move; each maneuver's precision does. Pure computation.

use serde::Serialize;

use crate::episode::Maneuver;
use crate::scoring::{f1, ConfusionMatrix};

/// The real Brain4Cars events by class (PROTOCOL.md: 594 events).
pub const BRAIN4CARS_EVENTS: [(Maneuver, u64); 5] = [
    (Maneuver::EndAction, 234),
    (Maneuver::LChange, 124),
    (Maneuver::RChange, 123),
    (Maneuver::LTurn, 58),
    (Maneuver::RTurn, 55),
];

/// Macro scores of a confusion matrix reweighted to a class mix.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MixScores {
    pub pr_macro: f64,
    pub re_macro: f64,
    pub f1_macro: f64,
    /// The maneuver classes the means are over: those both the set and
    /// the mix hold.
    pub classes_scored: usize,
    /// Each class's weight (its share in the mix over its share in the
    /// set), by class name; 0 for a class the set does not hold.
    pub weights: Vec<(Maneuver, f64)>,
}

/// `confusion`'s macro precision, recall and F1 had its classes come in
/// the shares of `mix` (events by class). A class of the matrix absent
/// from `mix`, or from the set, weighs 0 and is left out of the means: a
/// set without a class says nothing of it at any mix (a simulated drive
/// may hold no left turn), where the paper's scorer keeps its recall 0
/// so that a threshold sweep cannot drop a class. A maneuver held but
/// never predicted has precision 0, in the mean. `None` when the set or
/// the mix holds no maneuver of the other.
pub fn at_mix(confusion: &ConfusionMatrix, mix: &[(Maneuver, u64)]) -> Option<MixScores> {
    let classes = &confusion.classes;
    let set_total = confusion.total() as f64;
    let mix_total: u64 = mix.iter().filter(|(m, _)| classes.contains(m)).map(|(_, n)| n).sum();
    if set_total == 0.0 || mix_total == 0 {
        return None;
    }
    let weights: Vec<f64> = classes
        .iter()
        .map(|&c| {
            let in_set = confusion.actual_total(c) as f64 / set_total;
            let in_mix = mix.iter().find(|(m, _)| *m == c).map_or(0, |(_, n)| *n) as f64 / mix_total as f64;
            if in_set > 0.0 {
                in_mix / in_set
            } else {
                0.0
            }
        })
        .collect();
    let (mut precisions, mut recalls) = (Vec::new(), Vec::new());
    for (k, &c) in classes.iter().enumerate() {
        if !c.is_maneuver() || weights[k] == 0.0 {
            continue;
        }
        let predicted: f64 = confusion.counts[k].iter().zip(&weights).map(|(&n, w)| n as f64 * w).sum();
        let hit = confusion.counts[k][k] as f64 * weights[k];
        precisions.push(if predicted > 0.0 { hit / predicted } else { 0.0 });
        let actual = confusion.actual_total(c);
        recalls.push(if actual > 0 { confusion.counts[k][k] as f64 / actual as f64 } else { 0.0 });
    }
    if precisions.is_empty() {
        return None;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (pr_macro, re_macro) = (mean(&precisions), mean(&recalls));
    Some(MixScores {
        pr_macro,
        re_macro,
        f1_macro: f1(pr_macro, re_macro),
        classes_scored: precisions.len(),
        weights: classes.iter().copied().zip(weights).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scoring::{report, Outcome};

    fn outcomes(pairs: &[(Maneuver, Maneuver, usize)]) -> Vec<Outcome> {
        pairs
            .iter()
            .flat_map(|&(actual, predicted, n)| std::iter::repeat_n(Outcome { actual, predicted, time_to_maneuver_s: Some(2.0) }, n))
            .collect()
    }

    #[test]
    fn the_set_at_its_own_mix_scores_as_the_report() {
        use Maneuver::*;
        let o = outcomes(&[(EndAction, EndAction, 20), (EndAction, LChange, 6), (LChange, LChange, 9), (LChange, EndAction, 3), (RChange, RChange, 5), (RChange, LChange, 1), (LTurn, LTurn, 4), (RTurn, LTurn, 2), (RTurn, RTurn, 3)]);
        let r = report(&Maneuver::ALL, &o, 0.8).unwrap();
        let own: Vec<(Maneuver, u64)> = Maneuver::ALL.iter().map(|&m| (m, r.confusion.actual_total(m))).collect();
        let m = at_mix(&r.confusion, &own).unwrap();
        assert!((m.pr_macro - r.pr_macro).abs() < 1e-12 && (m.re_macro - r.re_macro).abs() < 1e-12, "{m:?} against {r:?}");
        assert_eq!(m.classes_scored, 4);
        assert!(m.weights.iter().all(|(_, w)| (w - 1.0).abs() < 1e-12));
    }

    #[test]
    fn ten_times_the_straight_events_cost_precision_the_mix_gives_back() {
        use Maneuver::*;
        // The same anticipator (fpp 0.2, every maneuver caught) on 20 and
        // on 200 straight events beside 10 lane changes.
        let few = report(&Maneuver::ALL, &outcomes(&[(EndAction, EndAction, 16), (EndAction, LChange, 4), (LChange, LChange, 10)]), 0.8).unwrap();
        let many = report(&Maneuver::ALL, &outcomes(&[(EndAction, EndAction, 160), (EndAction, LChange, 40), (LChange, LChange, 10)]), 0.8).unwrap();
        assert!(many.per_class[0].precision < 0.25 && few.per_class[0].precision > 0.7);
        let mix = [(EndAction, 2), (LChange, 1)];
        let (a, b) = (at_mix(&few.confusion, &mix).unwrap(), at_mix(&many.confusion, &mix).unwrap());
        assert!((a.pr_macro - b.pr_macro).abs() < 1e-12, "{a:?} {b:?}");
        assert!((a.pr_macro - 10.0 / 14.0).abs() < 1e-12 && a.re_macro == 1.0 && a.classes_scored == 1, "{a:?}");
    }

    #[test]
    fn an_empty_set_or_mix_has_no_scores() {
        let c = ConfusionMatrix::new(&Maneuver::ALL);
        assert!(at_mix(&c, &BRAIN4CARS_EVENTS).is_none());
        let r = report(&Maneuver::ALL, &outcomes(&[(Maneuver::LChange, Maneuver::LChange, 1)]), 0.8).unwrap();
        assert!(at_mix(&r.confusion, &[]).is_none());
        assert!(at_mix(&r.confusion, &[(Maneuver::EndAction, 3), (Maneuver::RTurn, 1)]).is_none());
        // The classes the set lacks weigh 0 and are left out of the means.
        let m = at_mix(&r.confusion, &BRAIN4CARS_EVENTS).unwrap();
        assert_eq!((m.pr_macro, m.re_macro, m.classes_scored), (1.0, 1.0, 1));
        assert!(m.weights.iter().all(|(c, w)| (*c == Maneuver::LChange) == (*w > 0.0)));
    }
}
