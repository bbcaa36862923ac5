//! Scoring anticipations as the Brain4Cars paper (Algorithm 1, section
//! "Evaluation") and its reference scorer do; PROTOCOL.md section 4.
//!
//! Everything here is a pure function over values: probabilities in,
//! counts and scores out. No I/O.
//!
//! # Offline (one test event = one sequence of windows)
//! Each step `t = 1..T` (one window every [`STEP_S`]) carries `K + 1`
//! probabilities: output 0 is the padding label, outputs `1..=K` are the
//! setting's classes in order (`classes[0]` is `end_action`). A step's label
//! is the argmax (first maximum on ties, as numpy's); a maneuver whose
//! probability is below the threshold becomes `end_action`, and so does the
//! padding output. The first step labelled a maneuver fixes the event's
//! prediction, with time-to-maneuver `(T - t) * 0.8 s`; otherwise the event
//! is predicted `end_action`. A probability exactly at the threshold is kept:
//! the reference scorer demotes `p < p_th` (the paper's text says `> p_th`;
//! the two differ only on exact equality).
//!
//! # Conventions where the reference divides 0 by 0 (it yields NaN)
//! - Precision of a maneuver class never predicted, and recall of one never
//!   present, are 0 and stay in the macro mean over the `K - 1` maneuver
//!   classes. Keeping the denominator fixed matters for the sweep: dropping a
//!   class once a high threshold stops predicting it would reward the high
//!   threshold. [`ClassScore::predicted`] and [`ClassScore::actual`] tell a
//!   defined 0 from an undefined one.
//! - Time-to-maneuver is the mean over classes of each class's mean TTM over
//!   its true predictions; classes without true predictions are left out, and
//!   [`Report::ttm_classes`] says how many were averaged (0 gives `ttm_s` 0).
//! - Micro precision/recall (the paper's formulas), `fpp` and F1 are 0 when
//!   their denominator is 0.
//! - No events at all is an error ([`ScoreError::NoEvents`]), never a NaN.
//!
//! # Threshold sweep
//! [`sweep_threshold`] keeps the threshold with the highest **macro** F1 (the
//! paper's tables report macro Pr/Re and pick `p_th` by F1); ties go to the
//! lowest threshold, whatever the grid's order. The default grid,
//! [`reference_threshold_grid`], is the reference's F1-plot grid
//! `0.15, 0.20, ..., 0.95` (17 values).
//!
//! # Online (a continuous drive, the simulator)
//! See [`online_predictions`] (the 5 s hold rule) and [`match_online`] (which
//! prediction counts for which maneuver, and what a straight-driving event is).

use serde::{Deserialize, Serialize};

use crate::episode::Maneuver;

/// Time between two anticipations (one feature window), seconds.
pub const STEP_S: f64 = 0.8;
/// How long a maneuver prediction is held before anticipating again, unless a
/// maneuver starts first (paper, section "Evaluation").
pub const HOLD_S: f64 = 5.0;
/// Default anticipation horizon for online matching: a prediction counts for
/// a maneuver if it falls within this long before the maneuver's start.
pub const DEFAULT_HORIZON_S: f64 = 6.0;
/// Slack for comparing times that were computed by different sums.
const TIME_EPS_S: f64 = 1e-9;

// ---------------------------------------------------------------------------
// Errors

/// What is wrong with one sequence of per-step probability vectors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProbsError {
    #[error("the sequence has no steps")]
    NoSteps,
    #[error("step {step}: {got} outputs, expected {expected} (padding + classes)")]
    WrongLength {
        step: usize,
        expected: usize,
        got: usize,
    },
    #[error("step {step}: output {output} is not finite")]
    NonFinite { step: usize, output: usize },
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    #[error("no events to score")]
    NoEvents,
    #[error("bad class list {classes:?}: {reason}")]
    BadClasses {
        classes: Vec<Maneuver>,
        reason: &'static str,
    },
    #[error("threshold {threshold} is not finite")]
    BadThreshold { threshold: f32 },
    #[error("the threshold grid is empty")]
    EmptyGrid,
    #[error("anticipation horizon {horizon_s} s is not positive and finite")]
    BadHorizon { horizon_s: f64 },
    /// `event` is the index in the input (an event, or a drive online; 0 for
    /// functions that take a single one).
    #[error("event {event}: {source}")]
    Probs { event: usize, source: ProbsError },
    #[error("event {event}: {maneuver} is not a class of this setting")]
    NotInClasses { event: usize, maneuver: Maneuver },
    #[error("event {event}: time-to-maneuver is not finite")]
    NonFiniteTime { event: usize },
    #[error("drive {drive}: {reason}")]
    BadDrive { drive: usize, reason: String },
}

fn check_classes(classes: &[Maneuver]) -> Result<(), ScoreError> {
    let bad = |reason| {
        Err(ScoreError::BadClasses {
            classes: classes.to_vec(),
            reason,
        })
    };
    if classes.first() != Some(&Maneuver::EndAction) {
        return bad("the first class must be end_action");
    }
    if classes.len() < 2 {
        return bad("there must be at least one maneuver class");
    }
    for (i, m) in classes.iter().enumerate() {
        if classes[..i].contains(m) {
            return bad("a class appears twice");
        }
    }
    Ok(())
}

fn check_threshold(threshold: f32) -> Result<(), ScoreError> {
    if threshold.is_finite() {
        Ok(())
    } else {
        Err(ScoreError::BadThreshold { threshold })
    }
}

fn check_step(step: usize, probs: &[f32], expected: usize) -> Result<(), ProbsError> {
    if probs.len() != expected {
        return Err(ProbsError::WrongLength {
            step,
            expected,
            got: probs.len(),
        });
    }
    match probs.iter().position(|p| !p.is_finite()) {
        Some(output) => Err(ProbsError::NonFinite { step, output }),
        None => Ok(()),
    }
}

fn class_index(classes: &[Maneuver], m: Maneuver) -> Option<usize> {
    classes.iter().position(|&c| c == m)
}

// ---------------------------------------------------------------------------
// One step, one event

/// The label of one checked step: argmax (first maximum), padding and
/// low-confidence maneuvers become end_action.
fn step_label(probs: &[f32], classes: &[Maneuver], threshold: f32) -> Maneuver {
    let mut best = 0;
    for (i, &p) in probs.iter().enumerate() {
        if p > probs[best] {
            best = i;
        }
    }
    // Output 0 is padding; outputs 1..=K are the classes.
    let label = match best.checked_sub(1).and_then(|i| classes.get(i)) {
        Some(&m) => m,
        None => return Maneuver::EndAction,
    };
    if label.is_maneuver() && probs[best] < threshold {
        Maneuver::EndAction
    } else {
        label
    }
}

/// The prediction for one test event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EventScore {
    pub predicted: Maneuver,
    /// `(T - t) * 0.8 s` for the step `t` that predicted a maneuver; `None`
    /// when the event is predicted end_action.
    pub time_to_maneuver_s: Option<f64>,
    /// The 1-based step `t` that fixed the prediction.
    pub decided_at_step: Option<usize>,
}

fn predict_checked(
    step_probs: &[Vec<f32>],
    classes: &[Maneuver],
    threshold: f32,
) -> Result<EventScore, ProbsError> {
    if step_probs.is_empty() {
        return Err(ProbsError::NoSteps);
    }
    let outputs = classes.len() + 1;
    // Check every step, also those after the decision: a malformed tail is a
    // bug upstream, whatever the prediction.
    for (i, probs) in step_probs.iter().enumerate() {
        check_step(i, probs, outputs)?;
    }
    let steps = step_probs.len();
    let decision = step_probs
        .iter()
        .enumerate()
        .map(|(i, probs)| (i + 1, step_label(probs, classes, threshold)))
        .find(|(_, label)| label.is_maneuver());
    Ok(match decision {
        Some((t, label)) => EventScore {
            predicted: label,
            time_to_maneuver_s: Some((steps - t) as f64 * STEP_S),
            decided_at_step: Some(t),
        },
        None => EventScore {
            predicted: Maneuver::EndAction,
            time_to_maneuver_s: None,
            decided_at_step: None,
        },
    })
}

/// Algorithm 1 on one event: `step_probs` is `T x (K + 1)`, `classes` the
/// setting's `K` classes (end_action first). Errors name event 0.
pub fn predict_event(
    step_probs: &[Vec<f32>],
    classes: &[Maneuver],
    threshold: f32,
) -> Result<EventScore, ScoreError> {
    check_classes(classes)?;
    check_threshold(threshold)?;
    predict_checked(step_probs, classes, threshold)
        .map_err(|source| ScoreError::Probs { event: 0, source })
}

// ---------------------------------------------------------------------------
// Confusion matrix and report

/// One scored event: what happened and what was predicted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub actual: Maneuver,
    pub predicted: Maneuver,
    /// Set for maneuver predictions; only true ones enter the TTM mean.
    pub time_to_maneuver_s: Option<f64>,
}

/// Counts `C[predicted][actual]`, indexed like `classes`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfusionMatrix {
    pub classes: Vec<Maneuver>,
    /// `counts[p][a]`: events of class `classes[a]` predicted `classes[p]`.
    pub counts: Vec<Vec<u64>>,
}

impl ConfusionMatrix {
    pub fn new(classes: &[Maneuver]) -> Self {
        let k = classes.len();
        ConfusionMatrix {
            classes: classes.to_vec(),
            counts: vec![vec![0; k]; k],
        }
    }

    /// The count for a pair; 0 for a class not in the matrix.
    pub fn count(&self, predicted: Maneuver, actual: Maneuver) -> u64 {
        match (
            class_index(&self.classes, predicted),
            class_index(&self.classes, actual),
        ) {
            (Some(p), Some(a)) => self.counts[p][a],
            _ => 0,
        }
    }

    /// Events predicted as `m` (the row sum).
    pub fn predicted_total(&self, m: Maneuver) -> u64 {
        class_index(&self.classes, m).map_or(0, |p| self.counts[p].iter().sum())
    }

    /// Events that are `m` (the column sum).
    pub fn actual_total(&self, m: Maneuver) -> u64 {
        class_index(&self.classes, m).map_or(0, |a| self.counts.iter().map(|row| row[a]).sum())
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }
}

/// The paper's four outcome kinds, plus correctly predicted straight driving.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct OutcomeCounts {
    /// Maneuver events predicted as the right maneuver.
    pub tp: u64,
    /// Maneuver events predicted as another maneuver.
    pub fp: u64,
    /// Straight-driving events predicted as a maneuver.
    pub fpp: u64,
    /// Maneuver events predicted as straight driving.
    pub mp: u64,
    /// Straight-driving events predicted as straight driving.
    pub tn: u64,
}

impl OutcomeCounts {
    fn add(&mut self, actual: Maneuver, predicted: Maneuver) {
        match (actual.is_maneuver(), predicted.is_maneuver()) {
            (true, true) if actual == predicted => self.tp += 1,
            (true, true) => self.fp += 1,
            (true, false) => self.mp += 1,
            (false, true) => self.fpp += 1,
            (false, false) => self.tn += 1,
        }
    }
}

/// Scores of one maneuver class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassScore {
    pub maneuver: Maneuver,
    /// `C[k,k] / sum_y C[k,y]`; 0 when the class was never predicted.
    pub precision: f64,
    /// `C[k,k] / sum_p C[p,k]`; 0 when the class never occurs.
    pub recall: f64,
    /// Events predicted as this class (precision's denominator).
    pub predicted: u64,
    /// Events of this class (recall's denominator).
    pub actual: u64,
    pub true_predictions: u64,
    /// Mean time-to-maneuver of the true predictions; `None` without any.
    pub ttm_s: Option<f64>,
}

/// A scored test set. Every `f64` is finite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub classes: Vec<Maneuver>,
    pub threshold: f32,
    pub events: u64,
    /// Mean over the maneuver classes of the per-class precision (the
    /// paper's tables).
    pub pr_macro: f64,
    /// Mean over the maneuver classes of the per-class recall.
    pub re_macro: f64,
    pub f1_macro: f64,
    /// `tp / (tp + fp + fpp)` (the paper's formula).
    pub pr_micro: f64,
    /// `tp / (tp + fp + mp)`.
    pub re_micro: f64,
    pub f1_micro: f64,
    /// Mean over classes with true predictions of their mean TTM.
    pub ttm_s: f64,
    /// How many maneuver classes `ttm_s` averages.
    pub ttm_classes: u64,
    /// Fraction of straight-driving events predicted as a maneuver.
    pub fpp: f64,
    pub counts: OutcomeCounts,
    /// The maneuver classes, in class order (end_action excluded).
    pub per_class: Vec<ClassScore>,
    pub confusion: ConfusionMatrix,
    /// Online only: maneuver predictions made after the first one of the
    /// same event, which do not count (0 offline).
    pub ignored_predictions: u64,
}

/// `num / den`, 0 when `den` is 0 (see the module's conventions).
fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// Harmonic mean; 0 when both are 0.
pub fn f1(precision: f64, recall: f64) -> f64 {
    let sum = precision + recall;
    if sum > 0.0 {
        2.0 * precision * recall / sum
    } else {
        0.0
    }
}

fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        0.0
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}

fn class_score(
    k: usize,
    classes: &[Maneuver],
    confusion: &ConfusionMatrix,
    ttm_sum_s: f64,
    ttm_n: u64,
) -> ClassScore {
    let maneuver = classes[k];
    let true_predictions = confusion.counts[k][k];
    let predicted = confusion.predicted_total(maneuver);
    let actual = confusion.actual_total(maneuver);
    ClassScore {
        maneuver,
        precision: ratio(true_predictions, predicted),
        recall: ratio(true_predictions, actual),
        predicted,
        actual,
        true_predictions,
        ttm_s: (ttm_n > 0).then(|| ttm_sum_s / ttm_n as f64),
    }
}

/// Scores outcomes (from [`score`], [`match_online`], or anywhere else).
pub fn report(
    classes: &[Maneuver],
    outcomes: &[Outcome],
    threshold: f32,
) -> Result<Report, ScoreError> {
    check_classes(classes)?;
    check_threshold(threshold)?;
    if outcomes.is_empty() {
        return Err(ScoreError::NoEvents);
    }
    let mut confusion = ConfusionMatrix::new(classes);
    let mut counts = OutcomeCounts::default();
    let mut ttm_sum_s = vec![0.0; classes.len()];
    let mut ttm_n = vec![0u64; classes.len()];
    for (event, o) in outcomes.iter().enumerate() {
        let index = |maneuver| {
            class_index(classes, maneuver).ok_or(ScoreError::NotInClasses { event, maneuver })
        };
        let (a, p) = (index(o.actual)?, index(o.predicted)?);
        confusion.counts[p][a] += 1;
        counts.add(o.actual, o.predicted);
        if let Some(ttm) = o.time_to_maneuver_s {
            if !ttm.is_finite() {
                return Err(ScoreError::NonFiniteTime { event });
            }
            if a == p && o.actual.is_maneuver() {
                ttm_sum_s[a] += ttm;
                ttm_n[a] += 1;
            }
        }
    }
    let per_class: Vec<ClassScore> = (1..classes.len())
        .map(|k| class_score(k, classes, &confusion, ttm_sum_s[k], ttm_n[k]))
        .collect();
    let precisions: Vec<f64> = per_class.iter().map(|c| c.precision).collect();
    let recalls: Vec<f64> = per_class.iter().map(|c| c.recall).collect();
    let class_ttms: Vec<f64> = per_class.iter().filter_map(|c| c.ttm_s).collect();
    let (pr_macro, re_macro) = (mean(&precisions), mean(&recalls));
    let pr_micro = ratio(counts.tp, counts.tp + counts.fp + counts.fpp);
    let re_micro = ratio(counts.tp, counts.tp + counts.fp + counts.mp);
    Ok(Report {
        classes: classes.to_vec(),
        threshold,
        events: outcomes.len() as u64,
        pr_macro,
        re_macro,
        f1_macro: f1(pr_macro, re_macro),
        pr_micro,
        re_micro,
        f1_micro: f1(pr_micro, re_micro),
        ttm_s: mean(&class_ttms),
        ttm_classes: class_ttms.len() as u64,
        fpp: ratio(counts.fpp, counts.fpp + counts.tn),
        counts,
        per_class,
        confusion,
        ignored_predictions: 0,
    })
}

/// Scores test events: each is `(T x (K + 1) probabilities, actual class)`.
pub fn score(
    events: &[(Vec<Vec<f32>>, Maneuver)],
    classes: &[Maneuver],
    threshold: f32,
) -> Result<Report, ScoreError> {
    check_classes(classes)?;
    check_threshold(threshold)?;
    let outcomes = events
        .iter()
        .enumerate()
        .map(|(event, (step_probs, actual))| {
            if class_index(classes, *actual).is_none() {
                return Err(ScoreError::NotInClasses {
                    event,
                    maneuver: *actual,
                });
            }
            let s = predict_checked(step_probs, classes, threshold)
                .map_err(|source| ScoreError::Probs { event, source })?;
            Ok(Outcome {
                actual: *actual,
                predicted: s.predicted,
                time_to_maneuver_s: s.time_to_maneuver_s,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    report(classes, &outcomes, threshold)
}

// ---------------------------------------------------------------------------
// Threshold sweep

/// The reference's F1-plot grid: 0.15, 0.20, ..., 0.95 (17 values).
pub fn reference_threshold_grid() -> Vec<f32> {
    // Built from integers so each value is the f32 nearest its decimal.
    (15..=95)
        .step_by(5)
        .map(|percent| percent as f32 / 100.0)
        .collect()
}

/// One threshold's scores in a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    pub threshold: f32,
    pub pr_macro: f64,
    pub re_macro: f64,
    pub f1_macro: f64,
    pub pr_micro: f64,
    pub re_micro: f64,
    pub f1_micro: f64,
    pub ttm_s: f64,
    pub fpp: f64,
}

impl From<&Report> for SweepPoint {
    fn from(r: &Report) -> Self {
        SweepPoint {
            threshold: r.threshold,
            pr_macro: r.pr_macro,
            re_macro: r.re_macro,
            f1_macro: r.f1_macro,
            pr_micro: r.pr_micro,
            re_micro: r.re_micro,
            f1_micro: r.f1_micro,
            ttm_s: r.ttm_s,
            fpp: r.fpp,
        }
    }
}

/// The best threshold's report and the whole F1 curve (the paper's Fig. 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// Highest macro F1; ties go to the lowest threshold.
    pub best: Report,
    /// One point per grid value, in the grid's order.
    pub curve: Vec<SweepPoint>,
}

fn sweep_with(
    grid: &[f32],
    score_at: impl Fn(f32) -> Result<Report, ScoreError>,
) -> Result<Sweep, ScoreError> {
    let mut best: Option<Report> = None;
    let mut curve = Vec::with_capacity(grid.len());
    for &threshold in grid {
        let r = score_at(threshold)?;
        curve.push(SweepPoint::from(&r));
        let better = match &best {
            None => true,
            Some(b) => {
                r.f1_macro > b.f1_macro || (r.f1_macro == b.f1_macro && r.threshold < b.threshold)
            }
        };
        if better {
            best = Some(r);
        }
    }
    match best {
        Some(best) => Ok(Sweep { best, curve }),
        None => Err(ScoreError::EmptyGrid),
    }
}

/// Scores every threshold of `grid` and keeps the best macro F1.
pub fn sweep_threshold(
    events: &[(Vec<Vec<f32>>, Maneuver)],
    classes: &[Maneuver],
    grid: &[f32],
) -> Result<Sweep, ScoreError> {
    sweep_with(grid, |threshold| score(events, classes, threshold))
}

// ---------------------------------------------------------------------------
// Online: continuous drives

/// A maneuver of a drive's ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthManeuver {
    pub start_s: f64,
    pub maneuver: Maneuver,
}

/// One continuous drive: an anticipation every [`STEP_S`] from
/// `first_step_s` (step `i` is at `first_step_s + i * 0.8 s`), and the
/// maneuvers that really started. The drive spans `first_step_s..=end_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineDrive {
    pub first_step_s: f64,
    pub end_s: f64,
    /// `K + 1` probabilities per step, as offline.
    pub step_probs: Vec<Vec<f32>>,
    /// Sorted by strictly increasing start.
    pub maneuvers: Vec<GroundTruthManeuver>,
}

impl OnlineDrive {
    pub fn step_time_s(&self, step: usize) -> f64 {
        // A product, not a running sum, so late steps do not drift.
        self.first_step_s + step as f64 * STEP_S
    }
}

/// A maneuver prediction made online.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnlinePrediction {
    pub time_s: f64,
    pub maneuver: Maneuver,
}

/// A drive's predictions matched against its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineMatch {
    /// One per event (straight-driving segments and maneuvers), in time order.
    pub outcomes: Vec<Outcome>,
    /// Predictions after the first within the same event.
    pub ignored_predictions: u64,
}

fn check_horizon(horizon_s: f64) -> Result<(), ScoreError> {
    if horizon_s.is_finite() && horizon_s > 0.0 {
        Ok(())
    } else {
        Err(ScoreError::BadHorizon { horizon_s })
    }
}

fn check_drive(
    drive_idx: usize,
    drive: &OnlineDrive,
    classes: &[Maneuver],
) -> Result<(), ScoreError> {
    let bad = |reason: String| {
        Err(ScoreError::BadDrive {
            drive: drive_idx,
            reason,
        })
    };
    let (t0, t1) = (drive.first_step_s, drive.end_s);
    if !(t0.is_finite() && t1.is_finite() && t1 >= t0) {
        return bad(format!(
            "span {t0} s ..= {t1} s is not a finite, ordered interval"
        ));
    }
    if let Some(last) = drive.step_probs.len().checked_sub(1) {
        let last_s = drive.step_time_s(last);
        if last_s > t1 + TIME_EPS_S {
            return bad(format!(
                "the last step at {last_s} s is after the end {t1} s"
            ));
        }
    }
    let mut previous_s = f64::NEG_INFINITY;
    for m in &drive.maneuvers {
        if !m.maneuver.is_maneuver() || class_index(classes, m.maneuver).is_none() {
            return bad(format!(
                "ground truth {} is not a maneuver class of this setting",
                m.maneuver
            ));
        }
        if !(m.start_s.is_finite() && m.start_s >= t0 - TIME_EPS_S && m.start_s <= t1 + TIME_EPS_S)
        {
            return bad(format!(
                "maneuver start {} s is outside the drive",
                m.start_s
            ));
        }
        if m.start_s <= previous_s {
            return bad(format!(
                "maneuver starts are not increasing at {} s",
                m.start_s
            ));
        }
        previous_s = m.start_s;
    }
    Ok(())
}

fn next_start_after(maneuvers: &[GroundTruthManeuver], time_s: f64) -> f64 {
    maneuvers
        .iter()
        .map(|m| m.start_s)
        .find(|&s| s > time_s)
        .unwrap_or(f64::INFINITY)
}

fn online_predictions_at(
    drive_idx: usize,
    drive: &OnlineDrive,
    classes: &[Maneuver],
    threshold: f32,
) -> Result<Vec<OnlinePrediction>, ScoreError> {
    check_drive(drive_idx, drive, classes)?;
    let outputs = classes.len() + 1;
    let mut predictions = Vec::new();
    let mut hold_until_s = f64::NEG_INFINITY;
    for (step, probs) in drive.step_probs.iter().enumerate() {
        check_step(step, probs, outputs).map_err(|source| ScoreError::Probs {
            event: drive_idx,
            source,
        })?;
        let time_s = drive.step_time_s(step);
        if time_s < hold_until_s {
            continue;
        }
        let label = step_label(probs, classes, threshold);
        if label.is_maneuver() {
            predictions.push(OnlinePrediction {
                time_s,
                maneuver: label,
            });
            hold_until_s = (time_s + HOLD_S).min(next_start_after(&drive.maneuvers, time_s));
        }
    }
    Ok(predictions)
}

/// The paper's online rule: each step is labelled as offline; a maneuver
/// label is a prediction, after which no step is looked at until 5 s have
/// passed or a ground-truth maneuver has started (a start strictly after the
/// prediction), whichever comes first; steps at or after that time
/// anticipate again. Errors name drive 0.
pub fn online_predictions(
    drive: &OnlineDrive,
    classes: &[Maneuver],
    threshold: f32,
) -> Result<Vec<OnlinePrediction>, ScoreError> {
    check_classes(classes)?;
    check_threshold(threshold)?;
    online_predictions_at(0, drive, classes, threshold)
}

/// A stretch of straight driving before maneuver `j` (or after the last).
struct Gap {
    start_s: f64,
    segments: usize,
}

/// The straight-driving stretches: gap `j` runs from the previous start (or
/// the drive's start) to maneuver `j`'s window; gap `n` to the drive's end.
fn straight_gaps(t0: f64, t1: f64, starts: &[f64], horizon_s: f64) -> Vec<Gap> {
    (0..=starts.len())
        .map(|j| {
            let start_s = if j == 0 { t0 } else { starts[j - 1] };
            let end_s = if j == starts.len() {
                t1
            } else {
                (starts[j] - horizon_s).max(start_s)
            };
            let length_s = end_s - start_s;
            let segments = if length_s > TIME_EPS_S {
                // Whole horizons; a shorter rest joins the last segment.
                (((length_s + TIME_EPS_S) / horizon_s).floor() as usize).max(1)
            } else {
                0
            };
            Gap { start_s, segments }
        })
        .collect()
}

enum Slot {
    Maneuver(usize),
    Straight { gap: usize, segment: usize },
}

fn locate(time_s: f64, starts: &[f64], gaps: &[Gap], horizon_s: f64) -> Slot {
    // The first maneuver starting at or after the prediction.
    let j = starts.partition_point(|&s| s < time_s);
    if j < starts.len() && time_s >= starts[j] - horizon_s {
        return Slot::Maneuver(j);
    }
    let gap = &gaps[j];
    let last = gap.segments.max(1) - 1;
    let segment = (((time_s - gap.start_s) / horizon_s).floor().max(0.0) as usize).min(last);
    Slot::Straight { gap: j, segment }
}

fn check_predictions(
    drive_idx: usize,
    drive: &OnlineDrive,
    predictions: &[OnlinePrediction],
    classes: &[Maneuver],
) -> Result<(), ScoreError> {
    let bad = |reason: String| {
        Err(ScoreError::BadDrive {
            drive: drive_idx,
            reason,
        })
    };
    let mut previous_s = f64::NEG_INFINITY;
    for p in predictions {
        if !p.maneuver.is_maneuver() || class_index(classes, p.maneuver).is_none() {
            return bad(format!(
                "prediction {} is not a maneuver class of this setting",
                p.maneuver
            ));
        }
        let inside =
            p.time_s >= drive.first_step_s - TIME_EPS_S && p.time_s <= drive.end_s + TIME_EPS_S;
        if !(p.time_s.is_finite() && inside) {
            return bad(format!("prediction at {} s is outside the drive", p.time_s));
        }
        if p.time_s < previous_s {
            return bad(format!(
                "predictions are not in time order at {} s",
                p.time_s
            ));
        }
        previous_s = p.time_s;
    }
    Ok(())
}

/// Fills an event's prediction if it has none yet; says whether it did.
fn claim<T>(slot: &mut Option<T>, value: T) -> bool {
    if slot.is_some() {
        return false;
    }
    *slot = Some(value);
    true
}

fn match_online_at(
    drive_idx: usize,
    drive: &OnlineDrive,
    predictions: &[OnlinePrediction],
    classes: &[Maneuver],
    horizon_s: f64,
) -> Result<OnlineMatch, ScoreError> {
    check_horizon(horizon_s)?;
    check_drive(drive_idx, drive, classes)?;
    check_predictions(drive_idx, drive, predictions, classes)?;
    let starts: Vec<f64> = drive.maneuvers.iter().map(|m| m.start_s).collect();
    let gaps = straight_gaps(drive.first_step_s, drive.end_s, &starts, horizon_s);
    let mut maneuver_first: Vec<Option<OnlinePrediction>> = vec![None; starts.len()];
    let mut straight_first: Vec<Vec<Option<Maneuver>>> =
        gaps.iter().map(|g| vec![None; g.segments]).collect();
    let mut ignored_predictions = 0;
    for p in predictions {
        let first = match locate(p.time_s, &starts, &gaps, horizon_s) {
            Slot::Maneuver(j) => claim(&mut maneuver_first[j], *p),
            Slot::Straight { gap, segment } => {
                let segments = &mut straight_first[gap];
                // Only a gap shorter than the time slack can have none.
                if segments.is_empty() {
                    segments.push(None);
                }
                let last = segments.len() - 1;
                claim(&mut segments[segment.min(last)], p.maneuver)
            }
        };
        if !first {
            ignored_predictions += 1;
        }
    }
    let mut outcomes = Vec::new();
    for (j, segments) in straight_first.iter().enumerate() {
        for predicted in segments {
            outcomes.push(Outcome {
                actual: Maneuver::EndAction,
                predicted: predicted.unwrap_or(Maneuver::EndAction),
                time_to_maneuver_s: None,
            });
        }
        if let (Some(truth), Some(first)) = (drive.maneuvers.get(j), maneuver_first.get(j)) {
            outcomes.push(match first {
                Some(p) => Outcome {
                    actual: truth.maneuver,
                    predicted: p.maneuver,
                    time_to_maneuver_s: Some(truth.start_s - p.time_s),
                },
                None => Outcome {
                    actual: truth.maneuver,
                    predicted: Maneuver::EndAction,
                    time_to_maneuver_s: None,
                },
            });
        }
    }
    Ok(OnlineMatch {
        outcomes,
        ignored_predictions,
    })
}

/// Turns a drive's predictions into events.
///
/// - Maneuver `j` starting at `s_j` is one event; its window is
///   `[s_j - horizon_s, s_j]`, cut to after the previous maneuver's start
///   (`s_{j-1}`, exclusive) and to the drive. The first prediction in the
///   window is the event's prediction, with time-to-maneuver
///   `s_j - t_prediction` (0 at the start itself, like the last offline
///   window). None: a missed maneuver, predicted end_action.
/// - The straight driving outside all windows is cut into events of
///   `horizon_s` each (a shorter rest joins the last one; a stretch shorter
///   than `horizon_s` is one event), so a straight event spans about what a
///   maneuver's window does. The first prediction in it is its prediction
///   (an `fpp` if any); none: end_action.
/// - Later predictions in an event count nowhere ([`OnlineMatch::ignored_predictions`]).
///
/// Predictions must be in time order within the drive. Errors name drive 0.
pub fn match_online(
    drive: &OnlineDrive,
    predictions: &[OnlinePrediction],
    classes: &[Maneuver],
    horizon_s: f64,
) -> Result<OnlineMatch, ScoreError> {
    check_classes(classes)?;
    match_online_at(0, drive, predictions, classes, horizon_s)
}

/// Predicts and matches every drive, and scores all their events together.
pub fn score_online(
    drives: &[OnlineDrive],
    classes: &[Maneuver],
    threshold: f32,
    horizon_s: f64,
) -> Result<Report, ScoreError> {
    check_classes(classes)?;
    check_threshold(threshold)?;
    let mut outcomes = Vec::new();
    let mut ignored_predictions = 0;
    for (i, drive) in drives.iter().enumerate() {
        let predictions = online_predictions_at(i, drive, classes, threshold)?;
        let matched = match_online_at(i, drive, &predictions, classes, horizon_s)?;
        outcomes.extend(matched.outcomes);
        ignored_predictions += matched.ignored_predictions;
    }
    let mut r = report(classes, &outcomes, threshold)?;
    r.ignored_predictions = ignored_predictions;
    Ok(r)
}

/// [`sweep_threshold`] for drives.
pub fn sweep_threshold_online(
    drives: &[OnlineDrive],
    classes: &[Maneuver],
    grid: &[f32],
    horizon_s: f64,
) -> Result<Sweep, ScoreError> {
    sweep_with(grid, |threshold| {
        score_online(drives, classes, threshold, horizon_s)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use Maneuver::{EndAction, LChange, LTurn, RChange};

    const LANE: &[Maneuver] = crate::setting::Setting::Lane.classes();

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    fn assert_close(got: f64, want: f64, what: &str) {
        assert!(close(got, want), "{what}: got {got}, want {want}");
    }

    // Lane outputs: [padding, end_action, lchange, rchange].
    fn end() -> Vec<f32> {
        vec![0.0, 0.9, 0.05, 0.05]
    }
    /// lchange is the argmax with probability `p` (p > 1 - p for p > 0.5).
    fn lc(p: f32) -> Vec<f32> {
        vec![0.0, 1.0 - p, p, 0.0]
    }
    /// rchange the argmax with probability `p`.
    fn rc(p: f32) -> Vec<f32> {
        vec![0.0, 1.0 - p, 0.0, p]
    }
    fn padding() -> Vec<f32> {
        vec![0.6, 0.2, 0.1, 0.1]
    }

    fn all_finite(r: &Report) -> bool {
        let mut v = vec![
            r.pr_macro, r.re_macro, r.f1_macro, r.pr_micro, r.re_micro, r.f1_micro, r.ttm_s, r.fpp,
        ];
        for c in &r.per_class {
            v.extend([c.precision, c.recall]);
            v.extend(c.ttm_s);
        }
        v.iter().all(|x| x.is_finite())
    }

    #[test]
    fn step_rule_threshold_padding_and_ties() {
        // Maneuver argmax above the threshold is kept.
        assert_eq!(step_label(&[0.0, 0.2, 0.7, 0.1], LANE, 0.5), LChange);
        // Maneuver argmax 0.4 below 0.5 becomes end_action.
        assert_eq!(step_label(&[0.0, 0.3, 0.4, 0.3], LANE, 0.5), EndAction);
        // Exactly at the threshold is kept (the reference demotes p < p_th).
        assert_eq!(step_label(&[0.0, 0.25, 0.5, 0.25], LANE, 0.5), LChange);
        // Padding argmax is end_action, whatever the threshold.
        assert_eq!(step_label(&padding(), LANE, 0.0), EndAction);
        assert_eq!(step_label(&padding(), LANE, 0.9), EndAction);
        // Ties go to the first output: end_action (output 1) before lchange.
        assert_eq!(step_label(&[0.0, 0.4, 0.4, 0.2], LANE, 0.0), EndAction);
        // end_action never needs the threshold.
        assert_eq!(step_label(&[0.0, 0.4, 0.3, 0.3], LANE, 0.99), EndAction);
    }

    #[test]
    fn first_maneuver_step_fixes_prediction_and_ttm() {
        // T = 4. t=1 end; t=2 rchange 0.6 < 0.7 -> end; t=3 rchange 0.8 ->
        // predicted rchange, TTM (4 - 3) * 0.8 = 0.8 s; t=4 lchange ignored.
        let probs = vec![end(), rc(0.6), rc(0.8), lc(0.9)];
        let s = predict_event(&probs, LANE, 0.7).unwrap();
        assert_eq!(s.predicted, RChange);
        assert_eq!(s.decided_at_step, Some(3));
        assert_close(s.time_to_maneuver_s.unwrap(), 0.8, "ttm");
        // Decided at the first step: (4 - 1) * 0.8 = 2.4 s.
        let s = predict_event(&[lc(0.9), end(), end(), end()], LANE, 0.7).unwrap();
        assert_close(s.time_to_maneuver_s.unwrap(), 2.4, "ttm at t=1");
        // Decided at the last step: TTM 0.
        let s = predict_event(&[end(), end(), lc(0.9)], LANE, 0.7).unwrap();
        assert_eq!((s.predicted, s.decided_at_step), (LChange, Some(3)));
        assert_close(s.time_to_maneuver_s.unwrap(), 0.0, "ttm at t=T");
        // No maneuver step: end_action without a time.
        let s = predict_event(&[end(), rc(0.6), padding()], LANE, 0.7).unwrap();
        assert_eq!(
            s,
            EventScore {
                predicted: EndAction,
                time_to_maneuver_s: None,
                decided_at_step: None
            }
        );
    }

    /// Seven lane events of T = 3 steps (TTM at t = 1, 2, 3 is 1.6, 0.8, 0 s).
    fn seven_events() -> Vec<(Vec<Vec<f32>>, Maneuver)> {
        vec![
            (vec![end(), lc(0.8), lc(0.9)], LChange), // E1
            (vec![end(), end(), lc(0.6)], LChange),   // E2
            (vec![end(), vec![0.0, 0.3, 0.4, 0.3], end()], LChange), // E3
            (vec![lc(0.7), end(), end()], RChange),   // E4
            (vec![padding(), end(), end()], RChange), // E5
            (vec![end(), lc(0.55), end()], EndAction), // E6
            (vec![end(), end(), end()], EndAction),   // E7
        ]
    }

    #[test]
    fn hand_worked_lane_report() {
        // Threshold 0.5, by hand:
        //   E1 lchange at t=2 (TTM 0.8)     tp
        //   E2 lchange at t=3 (TTM 0.0)     tp
        //   E3 lchange 0.4 < 0.5 -> end     mp   (threshold rule)
        //   E4 lchange at t=1 (TTM 1.6)     fp   (actual rchange)
        //   E5 padding argmax -> end        mp   (padding counts as end)
        //   E6 lchange 0.55 at t=2          fpp  (actual end)
        //   E7 end                          tn
        // C[pred][actual], order end, lchange, rchange:
        //   end     [1, 1, 1]
        //   lchange [1, 2, 1]
        //   rchange [0, 0, 0]   <- rchange never predicted: precision 0/0 -> 0
        // lchange: P = 2/4 = 0.5, R = 2/3.  rchange: P = 0, R = 0/2 = 0.
        // Macro: Pr = 0.25, Re = 1/3, F1 = 2 (1/4)(1/3) / (7/12) = 2/7.
        // Micro: tp 2, fp 1, fpp 1, mp 2: Pr = 2/4 = 0.5, Re = 2/5 = 0.4,
        //        F1 = 0.4 / 0.9 = 4/9.
        // TTM: lchange true predictions 0.8, 0.0 -> 0.4; rchange has none and
        //      is left out: ttm_s = 0.4 over 1 class.
        // fpp: 1 of 2 straight events = 0.5.
        let r = score(&seven_events(), LANE, 0.5).unwrap();
        assert_eq!(
            r.confusion.counts,
            vec![vec![1, 1, 1], vec![1, 2, 1], vec![0, 0, 0]]
        );
        assert_eq!(
            r.counts,
            OutcomeCounts {
                tp: 2,
                fp: 1,
                fpp: 1,
                mp: 2,
                tn: 1
            }
        );
        assert_eq!(r.events, 7);
        let (l, rr) = (&r.per_class[0], &r.per_class[1]);
        assert_eq!(
            (l.maneuver, l.predicted, l.actual, l.true_predictions),
            (LChange, 4, 3, 2)
        );
        assert_close(l.precision, 0.5, "P lchange");
        assert_close(l.recall, 2.0 / 3.0, "R lchange");
        assert_close(l.ttm_s.unwrap(), 0.4, "TTM lchange");
        assert_eq!(
            (rr.maneuver, rr.predicted, rr.actual, rr.true_predictions),
            (RChange, 0, 2, 0)
        );
        assert_eq!((rr.precision, rr.recall, rr.ttm_s), (0.0, 0.0, None));
        assert_close(r.pr_macro, 0.25, "Pr macro");
        assert_close(r.re_macro, 1.0 / 3.0, "Re macro");
        assert_close(r.f1_macro, 2.0 / 7.0, "F1 macro");
        assert_close(r.pr_micro, 0.5, "Pr micro");
        assert_close(r.re_micro, 0.4, "Re micro");
        assert_close(r.f1_micro, 4.0 / 9.0, "F1 micro");
        assert_close(r.ttm_s, 0.4, "TTM");
        assert_eq!(r.ttm_classes, 1);
        assert_close(r.fpp, 0.5, "fpp");
        assert_eq!(r.confusion.predicted_total(LChange), 4);
        assert_eq!(r.confusion.actual_total(RChange), 2);
        assert_eq!(r.confusion.count(LChange, EndAction), 1);
        assert_eq!(r.confusion.count(LTurn, EndAction), 0);
        assert_eq!(r.confusion.total(), 7);
        assert!(all_finite(&r));
        // The serialised report holds no NaN (serde_json would write null).
        let json = serde_json::to_string(&r).unwrap();
        assert!(!json.contains("NaN"));
    }

    #[test]
    fn lower_threshold_turns_the_low_maneuver_into_a_true_prediction() {
        // Threshold 0.3 on the same events: E3's lchange 0.4 is kept at t=2
        // (TTM 0.8), a third tp. C: end [1, 0, 1]; lchange [1, 3, 1].
        // lchange P = 3/5, R = 3/3; rchange 0, 0 -> Pr 0.3, Re 0.5,
        // F1 = 0.3 / 0.8 = 0.375. TTM lchange (0.8 + 0 + 0.8) / 3.
        let r = score(&seven_events(), LANE, 0.3).unwrap();
        assert_eq!(
            r.confusion.counts,
            vec![vec![1, 0, 1], vec![1, 3, 1], vec![0, 0, 0]]
        );
        assert_close(r.pr_macro, 0.3, "Pr");
        assert_close(r.re_macro, 0.5, "Re");
        assert_close(r.f1_macro, 0.375, "F1");
        assert_close(r.ttm_s, 1.6 / 3.0, "TTM");
    }

    /// Four lane events of one step each, for the sweep.
    fn sweep_events() -> Vec<(Vec<Vec<f32>>, Maneuver)> {
        vec![
            (vec![lc(0.7)], LChange),
            (vec![rc(0.9)], RChange),
            (vec![vec![0.0, 0.3, 0.5, 0.2]], EndAction),
            (vec![lc(0.65)], LChange),
        ]
    }

    #[test]
    fn sweep_picks_the_best_macro_f1() {
        // th 0.4: all kept. lchange row [1, 2, 0] -> P 2/3, R 1; rchange P 1,
        //         R 1. Pr 5/6, Re 1, F1 = (10/6) / (11/6) = 10/11.
        // th 0.6: the straight 0.5 -> end. Both classes P 1, R 1: F1 1.
        // th 0.8: 0.7 and 0.65 -> end; lchange never predicted (P 0, R 0),
        //         rchange 1, 1: Pr 0.5, Re 0.5, F1 0.5.
        let s = sweep_threshold(&sweep_events(), LANE, &[0.4, 0.6, 0.8]).unwrap();
        assert_eq!(s.best.threshold, 0.6);
        assert_close(s.best.f1_macro, 1.0, "best F1");
        let f1s: Vec<f64> = s.curve.iter().map(|p| p.f1_macro).collect();
        assert_close(f1s[0], 10.0 / 11.0, "F1 at 0.4");
        assert_close(f1s[1], 1.0, "F1 at 0.6");
        assert_close(f1s[2], 0.5, "F1 at 0.8");
        assert_eq!(
            s.curve.iter().map(|p| p.threshold).collect::<Vec<_>>(),
            vec![0.4, 0.6, 0.8]
        );
    }

    #[test]
    fn sweep_ties_go_to_the_lowest_threshold_in_any_order() {
        // 0.55, 0.6 and 0.62 all demote the straight 0.5 and keep 0.65: F1 1.
        for grid in [[0.6, 0.55, 0.62], [0.62, 0.6, 0.55], [0.55, 0.62, 0.6]] {
            let s = sweep_threshold(&sweep_events(), LANE, &grid).unwrap();
            assert_eq!(s.best.threshold, 0.55, "grid {grid:?}");
        }
    }

    #[test]
    fn reference_grid_is_015_to_095_by_005() {
        let g = reference_threshold_grid();
        assert_eq!(g.len(), 17);
        assert_eq!((g[0], g[7], g[16]), (0.15, 0.5, 0.95));
        assert!(g.windows(2).all(|w| w[0] < w[1]));
        let s = sweep_threshold(&seven_events(), LANE, &g).unwrap();
        assert_eq!(s.curve.len(), 17);
        assert!(s.curve.iter().all(|p| p.f1_macro.is_finite()));
    }

    #[test]
    fn nothing_predicted_and_no_straight_events_give_zeros_not_nan() {
        // Only maneuver events, all missed: every ratio is 0/x or 0/0.
        let events = vec![(vec![end()], LChange), (vec![padding()], RChange)];
        let r = score(&events, LANE, 0.5).unwrap();
        assert_eq!((r.pr_macro, r.re_macro, r.f1_macro), (0.0, 0.0, 0.0));
        assert_eq!((r.pr_micro, r.re_micro, r.f1_micro), (0.0, 0.0, 0.0));
        assert_eq!((r.ttm_s, r.ttm_classes, r.fpp), (0.0, 0, 0.0));
        assert!(all_finite(&r));
        // Only straight events, none flagged: recall 0/0 for both classes.
        let r = score(&[(vec![end()], EndAction)], LANE, 0.5).unwrap();
        assert_eq!((r.re_macro, r.fpp, r.per_class[0].actual), (0.0, 0.0, 0));
        assert!(all_finite(&r));
        assert_eq!(f1(0.0, 0.0), 0.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert_eq!(score(&[], LANE, 0.5), Err(ScoreError::NoEvents));
        assert_eq!(
            sweep_threshold(&[], LANE, &[0.5]).map(|_| ()),
            Err(ScoreError::NoEvents)
        );
        assert_eq!(
            sweep_threshold(&sweep_events(), LANE, &[]).map(|_| ()),
            Err(ScoreError::EmptyGrid)
        );
        let wrong_len = vec![
            (vec![end()], LChange),
            (vec![end(), vec![0.5, 0.5]], LChange),
        ];
        assert_eq!(
            score(&wrong_len, LANE, 0.5),
            Err(ScoreError::Probs {
                event: 1,
                source: ProbsError::WrongLength {
                    step: 1,
                    expected: 4,
                    got: 2
                }
            })
        );
        let nan = vec![(vec![vec![0.0, f32::NAN, 0.5, 0.5]], LChange)];
        assert_eq!(
            score(&nan, LANE, 0.5),
            Err(ScoreError::Probs {
                event: 0,
                source: ProbsError::NonFinite { step: 0, output: 1 }
            })
        );
        assert_eq!(
            score(&[(vec![], LChange)], LANE, 0.5),
            Err(ScoreError::Probs {
                event: 0,
                source: ProbsError::NoSteps
            })
        );
        assert_eq!(
            score(&[(vec![end()], LTurn)], LANE, 0.5),
            Err(ScoreError::NotInClasses {
                event: 0,
                maneuver: LTurn
            })
        );
        assert!(matches!(
            score(&sweep_events(), LANE, f32::NAN),
            Err(ScoreError::BadThreshold { .. })
        ));
        assert!(matches!(
            score(&sweep_events(), &[LChange, RChange], 0.5),
            Err(ScoreError::BadClasses { .. })
        ));
        assert!(matches!(
            score(&sweep_events(), &[EndAction], 0.5),
            Err(ScoreError::BadClasses { .. })
        ));
        assert!(matches!(
            score(&sweep_events(), &[EndAction, LChange, LChange], 0.5),
            Err(ScoreError::BadClasses { .. })
        ));
    }

    /// One drive, steps every 0.8 s from 0 s (step i at 0.8 i s) to 15.2 s;
    /// lchange 0.9 at steps 2, 3, 8, 9, 12, 13, 14; a lane change at 10 s.
    fn hold_drive() -> OnlineDrive {
        let confident = [2, 3, 8, 9, 12, 13, 14];
        let step_probs = (0..20)
            .map(|i| {
                if confident.contains(&i) {
                    lc(0.9)
                } else {
                    end()
                }
            })
            .collect();
        OnlineDrive {
            first_step_s: 0.0,
            end_s: 15.2,
            step_probs,
            maneuvers: vec![GroundTruthManeuver {
                start_s: 10.0,
                maneuver: LChange,
            }],
        }
    }

    #[test]
    fn online_hold_rule() {
        // 1.6 s: predict; hold until min(1.6 + 5, 10) = 6.6 s.
        // 2.4 s and 6.4 s: suppressed (within 5 s).
        // 7.2 s: predict; hold until min(12.2, 10) = 10 s (the lane change).
        // 9.6 s: suppressed. 10.4 s: the maneuver started, predict again;
        // hold until 15.4 s. 11.2 s: suppressed.
        let p = online_predictions(&hold_drive(), LANE, 0.5).unwrap();
        let times: Vec<f64> = p.iter().map(|p| p.time_s).collect();
        assert_eq!(times.len(), 3, "{times:?}");
        for (got, want) in times.iter().zip([1.6, 7.2, 10.4]) {
            assert_close(*got, want, "prediction time");
        }
        assert!(p.iter().all(|p| p.maneuver == LChange));
        // Above every probability nothing is predicted.
        assert!(online_predictions(&hold_drive(), LANE, 0.95)
            .unwrap()
            .is_empty());
    }

    #[test]
    fn online_score_of_the_hold_drive() {
        // Horizon 6 s: the lane change's window is [4, 10]. Straight: [0, 4)
        // (4 s, one event) and (10, 15.2] (5.2 s, one event).
        //   1.6 s -> straight event 1: fpp.  7.2 s -> the lane change, TTM
        //   10 - 7.2 = 2.8 s: tp.  10.4 s -> straight event 2: fpp.
        // C: end [0, 0, 0]; lchange [2, 1, 0]; rchange never predicted.
        // lchange P 1/3, R 1; rchange 0, 0: Pr 1/6, Re 1/2.
        // Micro: tp 1, fpp 2: Pr 1/3, Re 1. fpp 2/2 = 1. TTM 2.8.
        let r = score_online(&[hold_drive()], LANE, 0.5, DEFAULT_HORIZON_S).unwrap();
        assert_eq!(
            r.confusion.counts,
            vec![vec![0, 0, 0], vec![2, 1, 0], vec![0, 0, 0]]
        );
        assert_eq!(
            r.counts,
            OutcomeCounts {
                tp: 1,
                fp: 0,
                fpp: 2,
                mp: 0,
                tn: 0
            }
        );
        assert_close(r.pr_macro, 1.0 / 6.0, "Pr macro");
        assert_close(r.re_macro, 0.5, "Re macro");
        assert_close(r.pr_micro, 1.0 / 3.0, "Pr micro");
        assert_close(r.re_micro, 1.0, "Re micro");
        assert_close(r.fpp, 1.0, "fpp");
        assert_close(r.ttm_s, 2.8, "TTM");
        assert_eq!(r.ignored_predictions, 0);
        assert!(all_finite(&r));
        // Two copies of the drive pool their events: same rates, twice the counts.
        let r2 = score_online(&[hold_drive(), hold_drive()], LANE, 0.5, DEFAULT_HORIZON_S).unwrap();
        assert_eq!(r2.events, 2 * r.events);
        assert_close(r2.f1_macro, r.f1_macro, "pooled F1");
        let s =
            sweep_threshold_online(&[hold_drive()], LANE, &[0.5, 0.95], DEFAULT_HORIZON_S).unwrap();
        assert_eq!(s.best.threshold, 0.5);
    }

    #[test]
    fn online_matching_windows_and_straight_segments() {
        // Drive 0..=40 s, horizon 6 s; rchange at 20 s, lchange at 23 s.
        // Windows: rchange [14, 20]; lchange (20, 23] (cut at the previous
        // start). Straight: [0, 14) = 14 s -> floor(14/6) = 2 events,
        // [0, 6) and [6, 14); none between 20 and 17; (23, 40] = 17 s -> 2
        // events, (23, 29) and [29, 40].
        //   3 s lchange  -> straight 1: fpp
        //   5 s rchange  -> straight 1 again: ignored
        //   15 s rchange -> rchange window: tp, TTM 5
        //   19 s lchange -> rchange window again: ignored
        //   21 s rchange -> lchange window: fp, TTM 2 (not in the TTM mean)
        //   35 s lchange -> straight 4: fpp
        // Events: 4 straight (2 fpp, 2 tn) + 2 maneuvers (tp, fp).
        // C: end [2, 0, 0]; lchange [2, 0, 0]; rchange [0, 1, 1].
        // lchange P 0/2, R 0/1; rchange P 1/2, R 1/1: Pr 0.25, Re 0.5,
        // F1 1/3. Micro: Pr 1/(1+1+2), Re 1/(1+1+0). fpp 2/4. TTM 5.
        let drive = OnlineDrive {
            first_step_s: 0.0,
            end_s: 40.0,
            step_probs: vec![],
            maneuvers: vec![
                GroundTruthManeuver {
                    start_s: 20.0,
                    maneuver: RChange,
                },
                GroundTruthManeuver {
                    start_s: 23.0,
                    maneuver: LChange,
                },
            ],
        };
        let pred = |time_s, maneuver| OnlinePrediction { time_s, maneuver };
        let predictions = [
            pred(3.0, LChange),
            pred(5.0, RChange),
            pred(15.0, RChange),
            pred(19.0, LChange),
            pred(21.0, RChange),
            pred(35.0, LChange),
        ];
        let m = match_online(&drive, &predictions, LANE, 6.0).unwrap();
        assert_eq!(m.ignored_predictions, 2);
        let kinds: Vec<(Maneuver, Maneuver)> =
            m.outcomes.iter().map(|o| (o.actual, o.predicted)).collect();
        assert_eq!(
            kinds,
            vec![
                (EndAction, LChange),
                (EndAction, EndAction),
                (RChange, RChange),
                (LChange, RChange),
                (EndAction, EndAction),
                (EndAction, LChange),
            ]
        );
        assert_close(
            m.outcomes[2].time_to_maneuver_s.unwrap(),
            5.0,
            "TTM rchange",
        );
        assert_close(
            m.outcomes[3].time_to_maneuver_s.unwrap(),
            2.0,
            "TTM of the fp",
        );
        let r = report(LANE, &m.outcomes, 0.5).unwrap();
        assert_eq!(
            r.confusion.counts,
            vec![vec![2, 0, 0], vec![2, 0, 0], vec![0, 1, 1]]
        );
        assert_close(r.pr_macro, 0.25, "Pr macro");
        assert_close(r.re_macro, 0.5, "Re macro");
        assert_close(r.f1_macro, 1.0 / 3.0, "F1 macro");
        assert_close(r.pr_micro, 0.25, "Pr micro");
        assert_close(r.re_micro, 0.5, "Re micro");
        assert_close(r.fpp, 0.5, "fpp");
        assert_close(r.ttm_s, 5.0, "TTM");
        assert_eq!(r.ttm_classes, 1);
    }

    #[test]
    fn online_missed_maneuver_and_window_cut_at_drive_start() {
        // Lane change at 2 s: window [0, 2] (cut at the start); no
        // predictions: a missed maneuver. Straight (2, 8] = 6 s: one event.
        let drive = OnlineDrive {
            first_step_s: 0.0,
            end_s: 8.0,
            step_probs: vec![end(); 11],
            maneuvers: vec![GroundTruthManeuver {
                start_s: 2.0,
                maneuver: LChange,
            }],
        };
        let r = score_online(&[drive], LANE, 0.5, 6.0).unwrap();
        assert_eq!(
            r.counts,
            OutcomeCounts {
                tp: 0,
                fp: 0,
                fpp: 0,
                mp: 1,
                tn: 1
            }
        );
        assert!(all_finite(&r));
    }

    #[test]
    fn bad_drives_are_errors() {
        let mut unsorted = hold_drive();
        unsorted.maneuvers = vec![
            GroundTruthManeuver {
                start_s: 9.0,
                maneuver: LChange,
            },
            GroundTruthManeuver {
                start_s: 3.0,
                maneuver: RChange,
            },
        ];
        assert!(matches!(
            online_predictions(&unsorted, LANE, 0.5),
            Err(ScoreError::BadDrive { drive: 0, .. })
        ));
        let mut straight_truth = hold_drive();
        straight_truth.maneuvers[0].maneuver = EndAction;
        assert!(matches!(
            score_online(&[hold_drive(), straight_truth], LANE, 0.5, 6.0),
            Err(ScoreError::BadDrive { drive: 1, .. })
        ));
        let mut too_short = hold_drive();
        too_short.end_s = 10.0;
        assert!(matches!(
            online_predictions(&too_short, LANE, 0.5),
            Err(ScoreError::BadDrive { .. })
        ));
        assert!(matches!(
            score_online(&[hold_drive()], LANE, 0.5, 0.0),
            Err(ScoreError::BadHorizon { .. })
        ));
        let late = [OnlinePrediction {
            time_s: 99.0,
            maneuver: LChange,
        }];
        assert!(matches!(
            match_online(&hold_drive(), &late, LANE, 6.0),
            Err(ScoreError::BadDrive { .. })
        ));
        assert_eq!(score_online(&[], LANE, 0.5, 6.0), Err(ScoreError::NoEvents));
    }
}
