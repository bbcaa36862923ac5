//! Honest cross-validation splits: folds over events, grouped by drive so
//! that no drive is in both train and test, stratified by class as far as
//! the grouping allows.
//!
//! The published Brain4Cars folds are one split augmented five times, with
//! events of one drive on both sides; these folds are what the honest
//! figures use.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::episode::{drive_id_of, Maneuver};

pub const SPLIT_FORMAT_VERSION: u32 = 1;

/// One event to place in a fold.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitEvent {
    pub event: String,
    pub drive: String,
    pub maneuver: Maneuver,
}

impl SplitEvent {
    pub fn new(event: &str, maneuver: Maneuver) -> Self {
        SplitEvent { event: event.to_string(), drive: drive_id_of(event).to_string(), maneuver }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Assignment {
    #[serde(flatten)]
    pub event: SplitEvent,
    /// 0-based fold index.
    pub fold: usize,
}

/// A split as written to disk and reused by later runs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Split {
    pub format_version: u32,
    pub folds: usize,
    pub grouping: String,
    pub assignments: Vec<Assignment>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SplitError {
    #[error("cannot make {folds} folds from {drives} drives: each fold needs at least one drive")]
    TooFewDrives { folds: usize, drives: usize },
    #[error("a split needs at least 2 folds, {0} asked")]
    TooFewFolds(usize),
    #[error("event `{0}` is listed twice")]
    DuplicateEvent(String),
    #[error("split file: {0}")]
    Invalid(String),
}

/// Places drives in folds greedily, largest drive first, each into the fold
/// where it least increases the squared distance of the per-class counts
/// from their targets (total / folds). Deterministic: ties go to the fold
/// with fewer events, then to the lower index.
pub fn grouped_stratified_split(events: &[SplitEvent], folds: usize) -> Result<Split, SplitError> {
    if folds < 2 {
        return Err(SplitError::TooFewFolds(folds));
    }
    let mut seen = std::collections::BTreeSet::new();
    for e in events {
        if !seen.insert(e.event.as_str()) {
            return Err(SplitError::DuplicateEvent(e.event.clone()));
        }
    }
    let drives = group_by_drive(events);
    if drives.len() < folds {
        return Err(SplitError::TooFewDrives { folds, drives: drives.len() });
    }
    let classes = Maneuver::ALL.len();
    let mut order: Vec<(&String, &Vec<&SplitEvent>)> = drives.iter().collect();
    order.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(b.0)));
    let adds: Vec<Vec<f64>> = order
        .iter()
        .map(|(_, members)| {
            let mut add = vec![0.0; classes];
            for e in members.iter() {
                add[class_index(e.maneuver)] += 1.0;
            }
            add
        })
        .collect();
    let fold_of_drive: BTreeMap<&String, usize> = order.iter().map(|(d, _)| *d).zip(place_stratified(&adds, folds)).collect();
    let assignments = events
        .iter()
        .map(|e| Assignment { event: e.clone(), fold: fold_of_drive.get(&e.drive).copied().unwrap_or(0) })
        .collect();
    Ok(Split { format_version: SPLIT_FORMAT_VERSION, folds, grouping: "drive".into(), assignments })
}

/// Places groups (each its events per class, in the order given) into
/// `folds` folds greedily: each into the fold where it least increases
/// the squared distance of the per-class counts from their targets
/// (total / folds). Ties go to the fold with fewer events, then to the
/// lower index; while folds are still empty and only as many groups are
/// left, they go to those, so every fold gets one when there are enough.
/// The drive-grouped folds and the inner cross-validation's parts
/// (`train::data::partition_by_drive`) are both placed so.
pub fn place_stratified(adds: &[Vec<f64>], folds: usize) -> Vec<usize> {
    let classes = adds.first().map_or(0, Vec::len);
    let mut totals = vec![0.0; classes];
    for add in adds {
        for (t, a) in totals.iter_mut().zip(add) {
            *t += a;
        }
    }
    let targets: Vec<f64> = totals.iter().map(|t| t / folds as f64).collect();
    let mut counts = vec![vec![0.0; classes]; folds];
    let mut sizes = vec![0.0f64; folds];
    let mut placed = Vec::with_capacity(adds.len());
    for (g, add) in adds.iter().enumerate() {
        let cost = |f: usize| -> f64 {
            (0..classes)
                .map(|c| {
                    let before = counts[f][c] - targets[c];
                    let after = before + add[c];
                    after * after - before * before
                })
                .sum()
        };
        // Folds still empty come first so that every fold gets a group.
        let empty_left = sizes.iter().filter(|&&s| s == 0.0).count();
        let remaining = adds.len() - g;
        let best = (0..folds)
            .filter(|&f| remaining > empty_left || sizes[f] == 0.0)
            .min_by(|&a, &b| cost(a).total_cmp(&cost(b)).then(sizes[a].total_cmp(&sizes[b])).then(a.cmp(&b)))
            .unwrap_or(0);
        for c in 0..classes {
            counts[best][c] += add[c];
        }
        sizes[best] += add.iter().sum::<f64>();
        placed.push(best);
    }
    placed
}

fn group_by_drive(events: &[SplitEvent]) -> BTreeMap<String, Vec<&SplitEvent>> {
    let mut drives: BTreeMap<String, Vec<&SplitEvent>> = BTreeMap::new();
    for e in events {
        drives.entry(e.drive.clone()).or_default().push(e);
    }
    drives
}

fn class_index(m: Maneuver) -> usize {
    Maneuver::ALL.iter().position(|&x| x == m).unwrap_or(0)
}

impl Split {
    /// Class counts per fold: `[fold][class in Maneuver::ALL order]`.
    pub fn class_counts(&self) -> Vec<[usize; 5]> {
        let mut out = vec![[0usize; 5]; self.folds];
        for a in &self.assignments {
            if let Some(row) = out.get_mut(a.fold) {
                row[class_index(a.event.maneuver)] += 1;
            }
        }
        out
    }

    /// Events of the test side of fold `k`, and of its training side.
    pub fn partition(&self, k: usize) -> (Vec<&SplitEvent>, Vec<&SplitEvent>) {
        let (test, train): (Vec<&Assignment>, Vec<&Assignment>) =
            self.assignments.iter().partition(|a| a.fold == k);
        (test.into_iter().map(|a| &a.event).collect(), train.into_iter().map(|a| &a.event).collect())
    }

    /// Parses a split file and checks what later runs rely on.
    pub fn from_json(text: &str) -> Result<Split, SplitError> {
        let split: Split = serde_json::from_str(text).map_err(|e| SplitError::Invalid(e.to_string()))?;
        if split.format_version != SPLIT_FORMAT_VERSION {
            return Err(SplitError::Invalid(format!(
                "format version {} is not {SPLIT_FORMAT_VERSION}",
                split.format_version
            )));
        }
        let mut fold_of_drive = BTreeMap::new();
        for a in &split.assignments {
            if a.fold >= split.folds {
                return Err(SplitError::Invalid(format!("event `{}` is in fold {} of {}", a.event.event, a.fold, split.folds)));
            }
            if *fold_of_drive.entry(a.event.drive.as_str()).or_insert(a.fold) != a.fold {
                return Err(SplitError::Invalid(format!("drive `{}` is in more than one fold", a.event.drive)));
            }
        }
        Ok(split)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(name: &str, m: Maneuver) -> SplitEvent {
        SplitEvent::new(name, m)
    }

    fn sample() -> Vec<SplitEvent> {
        let mut v = Vec::new();
        for d in 0..10 {
            for (i, m) in Maneuver::ALL.iter().enumerate() {
                for j in 0..(1 + (d + i) % 3) {
                    v.push(ev(&format!("2014{d:04}_1200{d:02}_{i}_{j}"), *m));
                }
            }
        }
        v
    }

    #[test]
    fn no_drive_is_in_two_folds() {
        let s = grouped_stratified_split(&sample(), 5).unwrap();
        let mut fold_of = BTreeMap::new();
        for a in &s.assignments {
            assert_eq!(*fold_of.entry(a.event.drive.clone()).or_insert(a.fold), a.fold);
        }
        assert_eq!(s.assignments.len(), sample().len());
    }

    #[test]
    fn classes_are_spread_over_the_folds() {
        let events = sample();
        let s = grouped_stratified_split(&events, 5).unwrap();
        let counts = s.class_counts();
        for c in 0..5 {
            let per_fold: Vec<usize> = counts.iter().map(|r| r[c]).collect();
            let (min, max) = (per_fold.iter().min().unwrap(), per_fold.iter().max().unwrap());
            // Ten drives of 1-3 events per class: at most one drive's share apart.
            assert!(max - min <= 3, "class {c}: {per_fold:?}");
            assert!(*min > 0, "class {c} missing from a fold: {per_fold:?}");
        }
    }

    #[test]
    fn same_input_same_split_and_file_round_trip() {
        let a = grouped_stratified_split(&sample(), 5).unwrap();
        let b = grouped_stratified_split(&sample(), 5).unwrap();
        assert_eq!(a, b);
        assert_eq!(Split::from_json(&a.to_json()).unwrap(), a);
    }

    #[test]
    fn every_fold_gets_a_drive_even_when_one_drive_dominates() {
        let mut events: Vec<SplitEvent> = (0..50).map(|i| ev(&format!("big_drive_{i}_0"), Maneuver::EndAction)).collect();
        for d in 0..4 {
            events.push(ev(&format!("small_{d}_1_2"), Maneuver::LTurn));
        }
        let s = grouped_stratified_split(&events, 5).unwrap();
        assert!(s.class_counts().iter().all(|r| r.iter().sum::<usize>() > 0));
    }

    #[test]
    fn impossible_splits_and_bad_files_are_errors() {
        let two = vec![ev("a_b_1_2", Maneuver::LTurn), ev("c_d_1_2", Maneuver::RTurn)];
        assert_eq!(grouped_stratified_split(&two, 5), Err(SplitError::TooFewDrives { folds: 5, drives: 2 }));
        assert_eq!(grouped_stratified_split(&two, 1), Err(SplitError::TooFewFolds(1)));
        let dup = vec![ev("a_b_1_2", Maneuver::LTurn), ev("a_b_1_2", Maneuver::LTurn)];
        assert!(matches!(grouped_stratified_split(&dup, 2), Err(SplitError::DuplicateEvent(_))));
        assert!(Split::from_json("{").is_err());
        let mut s = grouped_stratified_split(&sample(), 5).unwrap();
        s.assignments[0].fold = 9;
        assert!(Split::from_json(&s.to_json()).is_err());
        let mut s = grouped_stratified_split(&sample(), 5).unwrap();
        let moved = (s.assignments[0].fold + 1) % 5;
        s.assignments[0].fold = moved;
        assert!(Split::from_json(&s.to_json()).is_err());
    }
}
