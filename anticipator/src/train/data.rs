//! Training sets and test events: labelled sequences as the published
//! folds hold them, packed for training, carved for validation, or
//! augmented from whole events.

use std::collections::BTreeMap;

use super::TrainError;
use crate::episode::Maneuver;
use crate::rng::SplitMix64;
use crate::model::Normalisation;
use crate::setting::Setting;

/// One event: features per time step (T x D, time order) and a label per
/// step, 0 for padding.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledSequence {
    pub features: Vec<Vec<f32>>,
    pub labels: Vec<u8>,
}

impl LabelledSequence {
    /// The sequence without its leading padding (label-0) steps. The train
    /// folds pad short sequences at the front to the common length T.
    pub fn unpadded(&self) -> LabelledSequence {
        let start = self.labels.iter().position(|&l| l != 0).unwrap_or(self.labels.len());
        LabelledSequence {
            features: self.features.get(start..).unwrap_or_default().to_vec(),
            labels: self.labels.get(start..).unwrap_or_default().to_vec(),
        }
    }

    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// One test event: its windows in time order and what really happened.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub features: Vec<Vec<f32>>,
    pub actual: Maneuver,
}

/// Sequences left-padded to a common length `t`, as `[t, n, d]` rows with
/// a `[t, n]` mask (1 on real steps) and one target output per sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqSet {
    pub t: usize,
    pub n: usize,
    pub d: usize,
    pub xs: Vec<f32>,
    pub mask: Vec<f32>,
    /// Output index (1..=K) of each sequence.
    pub labels: Vec<u8>,
}

impl SeqSet {
    /// Packs sequences; padding steps (label 0) anywhere before the first
    /// real step are dropped, so padded and unpadded inputs pack alike. The
    /// target is the label of the real steps, which must agree.
    pub fn from_sequences(seqs: &[LabelledSequence], d: usize, outputs: usize) -> Result<SeqSet, TrainError> {
        if seqs.is_empty() {
            return Err(TrainError::Empty);
        }
        let unpadded: Vec<LabelledSequence> = seqs.iter().map(LabelledSequence::unpadded).collect();
        let t = unpadded.iter().map(LabelledSequence::len).max().unwrap_or(0);
        let n = seqs.len();
        let mut xs = vec![0.0f32; t * n * d];
        let mut mask = vec![0.0f32; t * n];
        let mut labels = Vec::with_capacity(n);
        for (i, s) in unpadded.iter().enumerate() {
            let bad = |problem: String| TrainError::BadSequence { index: i, problem };
            let Some(&label) = s.labels.last() else { return Err(bad("no real (non-padding) step".into())) };
            if s.labels.iter().any(|&l| l != label) {
                return Err(bad(format!("labels {:?} change within the sequence", s.labels)));
            }
            if usize::from(label) >= outputs {
                return Err(bad(format!("label {label} outside 1..{outputs}")));
            }
            let offset = t - s.len();
            for (k, f) in s.features.iter().enumerate() {
                if f.len() != d {
                    return Err(bad(format!("step {k} has {} features, expected {d}", f.len())));
                }
                if let Some(j) = f.iter().position(|v| !v.is_finite()) {
                    return Err(bad(format!("step {k} feature {j} is not finite")));
                }
                let step = offset + k;
                xs[(step * n + i) * d..(step * n + i + 1) * d].copy_from_slice(f);
                mask[step * n + i] = 1.0;
            }
            labels.push(label);
        }
        Ok(SeqSet { t, n, d, xs, mask, labels })
    }

    /// Mean and std over the real steps.
    pub fn fit_normalisation(&self) -> Normalisation {
        let rows = (0..self.t * self.n)
            .filter(|&r| self.mask[r] != 0.0)
            .map(|r| &self.xs[r * self.d..(r + 1) * self.d]);
        Normalisation::fit(rows, self.d)
    }
}

/// The event a labelled sequence holds: its real steps, and the class of
/// their label; `None` without a real step or with a label outside the
/// setting.
pub(crate) fn event_of(s: &LabelledSequence, setting: Setting) -> Option<Event> {
    let u = s.unpadded();
    let label = *u.labels.last()?;
    let actual = *setting.classes().get(usize::from(label).checked_sub(1)?)?;
    Some(Event { features: u.features, actual })
}

/// The events of an augmented training fold: the indices of each event's
/// sequences (its original and its prefixes, repeated or not), grouped by
/// their first (unpadded) feature vector, which every copy keeps. In key
/// order, so deterministic.
fn event_groups(train: &[LabelledSequence]) -> Vec<Vec<usize>> {
    let mut groups: BTreeMap<Vec<u32>, Vec<usize>> = BTreeMap::new();
    for (i, s) in train.iter().enumerate() {
        let u = s.unpadded();
        let key = u.features.first().map(|f| f.iter().map(|v| v.to_bits()).collect()).unwrap_or_default();
        groups.entry(key).or_default().push(i);
    }
    groups.into_values().collect()
}

/// The held-out groups as validation events (each group's longest
/// sequence, the original) and the rest as training sequences.
fn split_off(train: &[LabelledSequence], held_groups: &[&Vec<usize>], setting: Setting) -> (Vec<LabelledSequence>, Vec<Event>) {
    let mut held = vec![false; train.len()];
    let mut validation = Vec::new();
    for members in held_groups {
        for &i in members.iter() {
            held[i] = true;
        }
        let longest = members.iter().copied().max_by_key(|&i| (train[i].unpadded().len(), usize::MAX - i));
        if let Some(e) = longest.and_then(|i| event_of(&train[i], setting)) {
            validation.push(e);
        }
    }
    let rest = train.iter().zip(&held).filter(|(_, h)| !**h).map(|(s, _)| s.clone()).collect();
    (rest, validation)
}

fn label_of(train: &[LabelledSequence], members: &[usize]) -> u8 {
    members.first().and_then(|&i| train[i].labels.last().copied()).unwrap_or(0)
}

/// Splits an augmented training fold into training sequences and held-out
/// validation events, keeping every event's augmented copies together.
///
/// The published train folds hold each event plus random sub-sequences that
/// keep its first window; sequences are grouped by their first (unpadded)
/// feature vector, and about `fraction` of the groups of each class (at
/// least one) are held out. A held-out group becomes one validation event:
/// its longest sequence, the original. Deterministic for a seed.
pub fn carve_validation(
    train: &[LabelledSequence],
    setting: Setting,
    fraction: f64,
    seed: u64,
) -> (Vec<LabelledSequence>, Vec<Event>) {
    let mut by_class: BTreeMap<u8, Vec<Vec<usize>>> = BTreeMap::new();
    for members in event_groups(train) {
        by_class.entry(label_of(train, &members)).or_default().push(members);
    }
    let mut rng = SplitMix64::new(seed ^ 0x005e_ed0f_7a11);
    let mut held_groups = Vec::new();
    for groups in by_class.values_mut() {
        rng.shuffle(groups);
        let take = ((groups.len() as f64 * fraction).round() as usize).clamp(1, groups.len().saturating_sub(1).max(1));
        held_groups.extend(groups.iter().take(take));
    }
    split_off(train, &held_groups, setting)
}

/// [`carve_validation`] for folds that know the drive of each training
/// sequence (`drives[i]` of `train[i]`): whole drives are held out, as the
/// drive-grouped test folds hold them out, so no validation event has a
/// sibling of its drive in training and the checkpoint and threshold picked
/// on it are not picked on a leak the test fold does not have.
///
/// Drives are visited in a seeded order and a drive is held out when it
/// brings the held-out events of each class closer to `fraction` of that
/// class's events (squared distance over classes), so the validation set is
/// stratified as far as drives allow; at least one drive is held out and
/// at least one kept. Deterministic for a seed.
pub fn carve_validation_by_drive(
    train: &[LabelledSequence],
    drives: &[String],
    setting: Setting,
    fraction: f64,
    seed: u64,
) -> Result<(Vec<LabelledSequence>, Vec<Event>), TrainError> {
    let outputs = setting.classes().len() + 1;
    let counts_of = |groups: &[Vec<usize>]| class_counts(train, groups, outputs);
    let mut order = drive_groups(train, drives)?;
    let mut rng = SplitMix64::new(seed ^ 0x0d71_7e5e_ed0f);
    rng.shuffle(&mut order);
    let totals = order.iter().fold(vec![0.0; outputs], |acc, (_, g)| acc.iter().zip(counts_of(g)).map(|(a, b)| a + b).collect());
    let targets: Vec<f64> = totals.iter().map(|t| t * fraction).collect();
    let mut held_counts = vec![0.0; outputs];
    let mut held_drives = vec![false; order.len()];
    for (d, (_, groups)) in order.iter().enumerate() {
        let add = counts_of(groups);
        let gain: f64 = (0..outputs)
            .map(|c| {
                let before = held_counts[c] - targets[c];
                let after = before + add[c];
                before * before - after * after
            })
            .sum();
        if gain > 0.0 {
            held_drives[d] = true;
            for c in 0..outputs {
                held_counts[c] += add[c];
            }
        }
    }
    if order.len() > 1 {
        if !held_drives.contains(&true) {
            held_drives[0] = true;
        }
        if let (true, Some(last)) = (held_drives.iter().all(|h| *h), held_drives.last_mut()) {
            *last = false;
        }
    }
    let held_groups: Vec<&Vec<usize>> =
        order.iter().zip(&held_drives).filter(|(_, h)| **h).flat_map(|((_, groups), _)| groups.iter()).collect();
    Ok(split_off(train, &held_groups, setting))
}

/// A drive and its events (each the indices of its copies).
type DriveGroups<'d> = (&'d str, Vec<Vec<usize>>);

/// One part of an inner cross-validation: training sequences, validation
/// events.
pub type InnerPart = (Vec<LabelledSequence>, Vec<Event>);

/// The event groups of a training fold by drive (`drives[i]` of
/// `train[i]`), in drive order; every copy of an event must carry the
/// drive of its group.
fn drive_groups<'d>(train: &[LabelledSequence], drives: &'d [String]) -> Result<Vec<DriveGroups<'d>>, TrainError> {
    if drives.len() != train.len() {
        return Err(TrainError::BadSequence {
            index: drives.len().min(train.len()),
            problem: format!("{} drives given for {} training sequences", drives.len(), train.len()),
        });
    }
    let mut by_drive: BTreeMap<&str, Vec<Vec<usize>>> = BTreeMap::new();
    for members in event_groups(train) {
        let drive = drives[members[0]].as_str();
        if let Some(&i) = members.iter().find(|&&i| drives[i] != drive) {
            return Err(TrainError::BadSequence {
                index: i,
                problem: format!("a copy of an event of drive {drive:?} is given drive {:?}", drives[i]),
            });
        }
        by_drive.entry(drive).or_default().push(members);
    }
    Ok(by_drive.into_iter().collect())
}

/// Events per output index among `groups`.
fn class_counts(train: &[LabelledSequence], groups: &[Vec<usize>], outputs: usize) -> Vec<f64> {
    let mut c = vec![0.0f64; outputs];
    for members in groups {
        if let Some(slot) = c.get_mut(usize::from(label_of(train, members))) {
            *slot += 1.0;
        }
    }
    c
}

/// A training fold cut into `k` parts by drive, for selection by an inner
/// cross-validation: part j is (the sequences of every other part, the
/// events of part j). Drives are visited in a seeded order and placed as
/// the drive-grouped folds are ([`crate::splits::place_stratified`]), so
/// the parts are stratified as far as drives allow and none is empty.
/// Every event is a validation event of exactly one part. Deterministic
/// for a seed.
pub fn partition_by_drive(
    train: &[LabelledSequence],
    drives: &[String],
    setting: Setting,
    k: usize,
    seed: u64,
) -> Result<Vec<InnerPart>, TrainError> {
    let outputs = setting.classes().len() + 1;
    let mut order = drive_groups(train, drives)?;
    if k < 2 || order.len() < k {
        return Err(TrainError::BadSequence {
            index: 0,
            problem: format!("{k} inner folds asked of {} drives (at least 2, and no more than the drives)", order.len()),
        });
    }
    let mut rng = SplitMix64::new(seed ^ 0x1a7e_f01d_5eed);
    rng.shuffle(&mut order);
    let adds: Vec<Vec<f64>> = order.iter().map(|(_, groups)| class_counts(train, groups, outputs)).collect();
    let part_of = crate::splits::place_stratified(&adds, k);
    Ok((0..k)
        .map(|j| {
            let held: Vec<&Vec<usize>> =
                order.iter().zip(&part_of).filter(|(_, &p)| p == j).flat_map(|((_, groups), _)| groups.iter()).collect();
            split_off(train, &held, setting)
        })
        .collect())
}

/// Training sequences from whole events `(output index, windows)`: each
/// event plus its prefixes of at least `MIN_PREFIX_WINDOWS` windows (the
/// reference's augmentation keeps the first window too), the maneuver
/// classes repeated to about the end_action count (output 1), as the
/// reference balances them. Shared by the grouped folds and by training on
/// synthetic episodes, so both domains are trained alike.
pub fn augmented_training_set(events: &[(u8, &[Vec<f32>])]) -> Vec<LabelledSequence> {
    augmented_with_origin(events).into_iter().map(|(_, s)| s).collect()
}

/// [`augmented_training_set`] with the index in `events` of the event each
/// sequence was made from, so callers can carry an event's drive along.
pub fn augmented_with_origin(events: &[(u8, &[Vec<f32>])]) -> Vec<(usize, LabelledSequence)> {
    let count = |label: u8| events.iter().filter(|e| e.0 == label).count();
    let straight = count(1).max(1);
    let mut train = Vec::new();
    for (origin, &(label, feats)) in events.iter().enumerate() {
        let repeat = ((straight as f64 / count(label).max(1) as f64).round() as usize).max(1);
        for _ in 0..repeat {
            let min = MIN_PREFIX_WINDOWS.min(feats.len());
            for len in (min..=feats.len()).rev() {
                train.push((origin, LabelledSequence { features: feats[..len].to_vec(), labels: vec![label; len] }));
            }
        }
    }
    train
}

/// The shortest prefix of an event kept as a training sequence, windows.
pub const MIN_PREFIX_WINDOWS: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;

    /// `drives` drives of `per_drive` events each, every event augmented
    /// (original plus prefixes); the class cycles over the lane outputs.
    fn fold(drives: usize, per_drive: usize) -> (Vec<LabelledSequence>, Vec<String>) {
        let mut feats = Vec::new();
        let mut names = Vec::new();
        for d in 0..drives {
            for e in 0..per_drive {
                let id = (d * per_drive + e) as f32;
                let label = 1 + ((d * per_drive + e) % 3) as u8;
                feats.push((label, (0..6).map(|t| vec![id, t as f32]).collect::<Vec<_>>()));
                names.push(format!("2014_d{d}"));
            }
        }
        let borrowed: Vec<(u8, &[Vec<f32>])> = feats.iter().map(|(l, f)| (*l, f.as_slice())).collect();
        let (origins, train): (Vec<usize>, Vec<_>) = augmented_with_origin(&borrowed).into_iter().unzip();
        (train, origins.iter().map(|&o| names[o].clone()).collect())
    }

    #[test]
    fn drive_carve_holds_out_whole_drives_stratified_and_seeded() {
        let (train, drives) = fold(20, 3);
        let (rest, val) = carve_validation_by_drive(&train, &drives, Setting::Lane, 0.2, 1).unwrap();
        // 60 events, 20 a class: about 4 of each class held out.
        assert!((10..=14).contains(&val.len()), "{} validation events", val.len());
        for class in Setting::Lane.classes() {
            let n = val.iter().filter(|e| e.actual == *class).count();
            assert!((3..=5).contains(&n), "{n} {class:?} validation events");
        }
        let held_ids: std::collections::BTreeSet<u32> = val.iter().map(|e| e.features[0][0] as u32).collect();
        let drive_of = |id: u32| id as usize / 3;
        let held_drives: std::collections::BTreeSet<usize> = held_ids.iter().map(|&i| drive_of(i)).collect();
        for r in &rest {
            let id = r.features[0][0] as u32;
            assert!(!held_ids.contains(&id), "a copy of held-out event {id} stayed in training");
            assert!(!held_drives.contains(&drive_of(id)), "drive {} is on both sides", drive_of(id));
        }
        assert!(val.iter().all(|e| e.features.len() == 6), "each validation event is its original");
        let again = carve_validation_by_drive(&train, &drives, Setting::Lane, 0.2, 1).unwrap();
        assert_eq!(again.1, val, "same seed, same carve");
        assert_ne!(carve_validation_by_drive(&train, &drives, Setting::Lane, 0.2, 2).unwrap().1, val);
    }

    #[test]
    fn drive_carve_keeps_a_drive_on_each_side() {
        let (train, drives) = fold(2, 3);
        for fraction in [0.0, 0.99] {
            let (rest, val) = carve_validation_by_drive(&train, &drives, Setting::Lane, fraction, 3).unwrap();
            assert_eq!(val.len(), 3, "fraction {fraction}: one drive of three events held out");
            assert!(!rest.is_empty());
        }
    }

    #[test]
    fn drive_carve_refuses_drives_that_do_not_match_the_sequences() {
        let (train, mut drives) = fold(4, 2);
        drives.pop();
        let err = carve_validation_by_drive(&train, &drives, Setting::Lane, 0.2, 1).unwrap_err();
        assert!(err.to_string().contains("drives given for"), "{err}");
        drives.push("2014_elsewhere".into());
        let err = carve_validation_by_drive(&train, &drives, Setting::Lane, 0.2, 1).unwrap_err();
        assert!(err.to_string().contains("is given drive"), "{err}");
    }

    #[test]
    fn drive_partition_holds_every_event_out_once_by_whole_drives_stratified() {
        let (train, drives) = fold(20, 3);
        let parts = partition_by_drive(&train, &drives, Setting::Lane, 4, 1).unwrap();
        assert_eq!(parts.len(), 4);
        let drive_of = |id: u32| id as usize / 3;
        let mut seen = std::collections::BTreeSet::new();
        for (rest, val) in &parts {
            // 60 events, 20 a class: about 5 of each class in each part.
            for class in Setting::Lane.classes() {
                let n = val.iter().filter(|e| e.actual == *class).count();
                assert!((4..=6).contains(&n), "{n} {class:?} events in a part");
            }
            let ids: std::collections::BTreeSet<u32> = val.iter().map(|e| e.features[0][0] as u32).collect();
            let held: std::collections::BTreeSet<usize> = ids.iter().map(|&i| drive_of(i)).collect();
            assert!(rest.iter().all(|r| !held.contains(&drive_of(r.features[0][0] as u32))), "a drive on both sides");
            assert!(ids.iter().all(|&i| seen.insert(i)), "an event held out twice");
        }
        assert_eq!(seen.len(), 60, "every event held out once");
        let again = partition_by_drive(&train, &drives, Setting::Lane, 4, 1).unwrap();
        assert_eq!(again.iter().map(|p| &p.1).collect::<Vec<_>>(), parts.iter().map(|p| &p.1).collect::<Vec<_>>());
        assert!(partition_by_drive(&train, &drives, Setting::Lane, 21, 1).is_err(), "more parts than drives");
        assert!(partition_by_drive(&train, &drives, Setting::Lane, 1, 1).is_err(), "one part");
    }

    #[test]
    fn origins_match_the_augmented_set() {
        let a = vec![vec![1.0f32]; 5];
        let b = vec![vec![2.0f32]; 4];
        let events: Vec<(u8, &[Vec<f32>])> = vec![(1, &a), (1, &a), (2, &b)];
        let with = augmented_with_origin(&events);
        assert_eq!(with.iter().map(|(_, s)| s.clone()).collect::<Vec<_>>(), augmented_training_set(&events));
        // Event 2 (class 2, half the straight count) is repeated twice, one prefix length each time.
        assert_eq!(with.iter().filter(|(o, _)| *o == 2).count(), 2);
        assert_eq!(with.iter().filter(|(o, _)| *o == 0).count(), 2);
    }
}
