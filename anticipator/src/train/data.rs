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
    // Group key: the bits of the first real feature vector.
    let mut groups: BTreeMap<Vec<u32>, Vec<usize>> = BTreeMap::new();
    for (i, s) in train.iter().enumerate() {
        let u = s.unpadded();
        let key = u.features.first().map(|f| f.iter().map(|v| v.to_bits()).collect()).unwrap_or_default();
        groups.entry(key).or_default().push(i);
    }
    let mut by_class: BTreeMap<u8, Vec<Vec<usize>>> = BTreeMap::new();
    for members in groups.into_values() {
        let label = train[members[0]].labels.last().copied().unwrap_or(0);
        by_class.entry(label).or_default().push(members);
    }
    let mut rng = SplitMix64::new(seed ^ 0x005e_ed0f_7a11);
    let mut held = vec![false; train.len()];
    let mut validation = Vec::new();
    for groups in by_class.values_mut() {
        rng.shuffle(groups);
        let take = ((groups.len() as f64 * fraction).round() as usize).clamp(1, groups.len().saturating_sub(1).max(1));
        for members in groups.iter().take(take) {
            for &i in members {
                held[i] = true;
            }
            let longest = members.iter().copied().max_by_key(|&i| (train[i].unpadded().len(), usize::MAX - i));
            if let Some(e) = longest.and_then(|i| event_of(&train[i], setting)) {
                validation.push(e);
            }
        }
    }
    let rest = train.iter().zip(&held).filter(|(_, h)| !**h).map(|(s, _)| s.clone()).collect();
    (rest, validation)
}

/// Training sequences from whole events `(output index, windows)`: each
/// event plus its prefixes of at least `MIN_PREFIX_WINDOWS` windows (the
/// reference's augmentation keeps the first window too), the maneuver
/// classes repeated to about the end_action count (output 1), as the
/// reference balances them. Shared by the grouped folds and by training on
/// synthetic episodes, so both domains are trained alike.
pub fn augmented_training_set(events: &[(u8, &[Vec<f32>])]) -> Vec<LabelledSequence> {
    let count = |label: u8| events.iter().filter(|e| e.0 == label).count();
    let straight = count(1).max(1);
    let mut train = Vec::new();
    for &(label, feats) in events {
        let repeat = ((straight as f64 / count(label).max(1) as f64).round() as usize).max(1);
        for _ in 0..repeat {
            let min = MIN_PREFIX_WINDOWS.min(feats.len());
            for len in (min..=feats.len()).rev() {
                train.push(LabelledSequence { features: feats[..len].to_vec(), labels: vec![label; len] });
            }
        }
    }
    train
}

/// The shortest prefix of an event kept as a training sequence, windows.
pub const MIN_PREFIX_WINDOWS: usize = 4;
