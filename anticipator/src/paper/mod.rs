//! The paper's tables from any [`SequenceModel`]: train per fold, pick a
//! candidate (checkpoint) and threshold under a [`Protocol`], score the test
//! fold with [`crate::scoring`], and summarise over folds as mean ±
//! standard error ([`report`]), beside the paper's own figures
//! ([`figures`]). The folds come from [`folds`]: the published ones, or
//! drive-grouped folds of our features.
//!
//! Any model family joins the report by implementing [`Fitter`]: given a
//! fold's training sequences it hands each candidate it wants considered
//! (checkpoints, hyper-parameter settings, or just its one model) to a sink.
//! [`evaluate`] does the rest, identically for every family:
//! - [`Protocol::Reference`]: candidate and threshold picked by F1 on the
//!   test fold itself, as the paper did (optimistic);
//! - [`Protocol::Validation`]: the fitter trains on the training fold minus
//!   a validation split ([`carve_validation`], whole events held out; on
//!   drive-grouped folds [`carve_validation_by_drive`], whole drives);
//!   candidate and threshold are picked on the validation events, and the
//!   test fold is scored once with them. The honest figure.
//!
//! [`evaluate_shared`] runs both from one training run per fold (on the
//! fold minus its validation events, see there), and may stop a fold's
//! training early when the validation events stop improving.

pub mod blend_fitter;
pub mod figures;
pub mod folds;
pub mod nested;
pub mod report;
pub mod pretrain;
pub mod rnn_fitter;

use serde::{Deserialize, Serialize};

use crate::horizon_metrics::{horizon_scores, HorizonScore, HORIZONS_S};
use crate::scoring::{reference_threshold_grid, score, sweep_threshold, Report, ScoreError, SweepPoint};
use crate::sequence_model::SequenceModel;
use crate::setting::Setting;
use crate::train::data::{carve_validation, carve_validation_by_drive, Event, LabelledSequence};
use report::{FoldScore, PaperRow};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    Reference,
    Validation,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Reference => "reference",
            Protocol::Validation => "validation",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error("scoring: {0}")]
    Score(#[from] ScoreError),
    #[error("{0}")]
    Fit(String),
    /// A model could not score an event: the error, never a guessed row.
    #[error("{set} event {event}: {source}")]
    Model { set: &'static str, event: usize, source: crate::sequence_model::StepError },
    #[error("fold {fold}: no candidate model was produced")]
    NoCandidate { fold: usize },
    #[error("no folds")]
    NoFolds,
    /// A candidate that could not run online (see [`crate::causality`]).
    #[error(transparent)]
    NotCausal(#[from] crate::causality::NotCausal),
}

/// One fold of data: training sequences (augmented or not, padded or not)
/// and test events.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldData {
    /// 1-based, for reports.
    pub fold: usize,
    pub train: Vec<LabelledSequence>,
    pub test: Vec<Event>,
    /// The drive of each training sequence, where the folds are grouped by
    /// drive: validation then holds out whole drives as the test fold does
    /// ([`carve_validation_by_drive`]); `None` (the published folds, the
    /// random event-level split) holds out whole events.
    pub train_drives: Option<Vec<String>>,
}


/// What a fitter should do after handing a candidate over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// No gain on the validation events for `patience` candidates: later
    /// candidates would not be picked, so training may stop.
    Stop,
}

/// The sink's answer to a candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    pub flow: Flow,
    /// The candidate's best macro F1 over the threshold grid on the
    /// validation events (`None` when the protocol has none): what a
    /// fitter that combines candidates (a blend) picks its members by, so
    /// it never sees the test fold.
    pub validation_f1: Option<f64>,
}

impl Verdict {
    pub const CONTINUE: Verdict = Verdict { flow: Flow::Continue, validation_f1: None };
}

/// Receives candidates: a label and the model.
pub type CandidateSink<'a> = dyn FnMut(&str, &dyn SequenceModel) -> Result<Verdict, PaperError> + 'a;

/// A model family that can be trained on a fold.
pub trait Fitter {
    /// The row's model name.
    fn name(&self) -> String;
    /// Trains on `train` and hands every candidate to `sink`, in order
    /// (ties in selection go to the earlier candidate), until it runs out
    /// or the sink answers [`Flow::Stop`].
    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError>;
    /// Whether `candidate` (a label this fitter handed over) may be the
    /// row's pick. A fitter whose other candidates only inform its own
    /// choices (a blend's member checkpoints) says no to those: they are
    /// still scored, reported in the curves and answered with a verdict.
    fn may_pick(&self, _candidate: &str) -> bool {
        true
    }
}

/// Scored events: each event's per-window probabilities and its class.
pub(crate) type Scored = Vec<(Vec<Vec<f32>>, crate::episode::Maneuver)>;

fn probs_of(model: &dyn SequenceModel, events: &[Event], set: &'static str) -> Result<Scored, PaperError> {
    events
        .iter()
        .enumerate()
        .map(|(i, e)| model.sequence(&e.features).map(|p| (p, e.actual)).map_err(|source| PaperError::Model { set, event: i, source }))
        .collect()
}

/// The candidate a protocol has picked so far on one fold.
struct Best {
    candidate: String,
    selection_f1: f64,
    threshold: f32,
    test: Report,
    test_curve: Vec<SweepPoint>,
    horizons: Vec<HorizonScore>,
}

/// How [`evaluate_shared`] trains and selects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalOptions {
    /// Fraction of the training fold's events held out for validation.
    pub validation_fraction: f64,
    /// Seeds the validation split (plus the fold number).
    pub seed: u64,
    /// Stop a fold's training after this many candidates in a row without
    /// a gain in validation F1 (`None`: every candidate). Decided on the
    /// validation events only, never the test fold.
    pub patience: Option<usize>,
    /// Under [`Protocol::Validation`], pick each candidate's threshold as
    /// the best macro F1 among the thresholds whose false-positive rate on
    /// the validation events is at most this ([`constrained_pick`]);
    /// `None`: the best F1 at any fpp. The row's name says so
    /// ([`row_model_name`]).
    pub max_fpp: Option<f64>,
    /// Under [`Protocol::Validation`], also keep only the thresholds whose
    /// time-to-maneuver on the validation events is at least this many
    /// seconds ([`bounded_pick`]); the row's name says so.
    pub min_ttm_s: Option<f64>,
}

/// The row name of `fitter_name` under `protocol` and `opts`: a bound on
/// the validation fpp makes another validation row (the reference
/// protocol ignores it).
pub fn row_model_name(fitter_name: &str, protocol: Protocol, opts: &EvalOptions) -> String {
    let mut bounds = Vec::new();
    if let Some(bound) = opts.max_fpp {
        bounds.push(format!("fpp <= {bound:.2}"));
    }
    if let Some(bound) = opts.min_ttm_s {
        bounds.push(format!("ttm >= {bound:.1} s"));
    }
    match protocol {
        Protocol::Validation if !bounds.is_empty() => format!("{fitter_name} (val {})", bounds.join(", ")),
        _ => fitter_name.to_string(),
    }
}

/// The point of a threshold sweep the validation protocol picks under
/// bounds on fpp and TTM: the highest macro F1 among the points within
/// both (ties to the earlier point); when none is, the TTM bound is let go
/// and [`constrained_pick`] decides by fpp alone (a false alarm costs more
/// than a late warning), or, without an fpp bound, the best F1. `None` for
/// an empty curve.
pub fn bounded_pick(curve: &[SweepPoint], max_fpp: Option<f64>, min_ttm_s: Option<f64>) -> Option<&SweepPoint> {
    let within = |p: &SweepPoint| max_fpp.is_none_or(|b| p.fpp <= b) && min_ttm_s.is_none_or(|b| p.ttm_s >= b);
    let best_within = curve.iter().filter(|p| within(p)).fold(None::<&SweepPoint>, |b, p| match b {
        Some(b) if b.f1_macro >= p.f1_macro => Some(b),
        _ => Some(p),
    });
    best_within.or_else(|| match max_fpp {
        Some(bound) => constrained_pick(curve, bound),
        None => curve.iter().fold(None::<&SweepPoint>, |b, p| match b {
            Some(b) if b.f1_macro >= p.f1_macro => Some(b),
            _ => Some(p),
        }),
    })
}

/// The point of a threshold sweep a bound on fpp picks: the highest macro F1
/// among points with `fpp <= max_fpp` (ties to the earlier point, the lower
/// threshold); when none meets the bound, the lowest fpp (ties to the
/// higher F1). `None` for an empty curve.
pub fn constrained_pick(curve: &[SweepPoint], max_fpp: f64) -> Option<&SweepPoint> {
    let best_within = curve.iter().filter(|p| p.fpp <= max_fpp).fold(None::<&SweepPoint>, |b, p| match b {
        Some(b) if b.f1_macro >= p.f1_macro => Some(b),
        _ => Some(p),
    });
    best_within.or_else(|| {
        curve.iter().fold(None::<&SweepPoint>, |b, p| match b {
            Some(b) if (b.fpp, -b.f1_macro) <= (p.fpp, -p.f1_macro) => Some(b),
            _ => Some(p),
        })
    })
}

/// A validation sweep's pick under the options' bounds: (macro F1,
/// threshold); without bounds, the sweep's best.
pub(crate) fn validation_pick(sweep: &crate::scoring::Sweep, opts: &EvalOptions) -> (f64, f32) {
    let bounded = opts.max_fpp.is_some() || opts.min_ttm_s.is_some();
    match bounded.then(|| bounded_pick(&sweep.curve, opts.max_fpp, opts.min_ttm_s)).flatten() {
        Some(p) => (p.f1_macro, p.threshold),
        None => (sweep.best.f1_macro, sweep.best.threshold),
    }
}

/// Early stopping on the validation F1: [`Flow::Stop`] after `limit`
/// candidates in a row without a gain (never without a limit).
pub(crate) struct Patience {
    limit: Option<usize>,
    best_f1: f64,
    since_gain: usize,
}

impl Patience {
    pub(crate) fn new(limit: Option<usize>) -> Patience {
        Patience { limit, best_f1: f64::NEG_INFINITY, since_gain: 0 }
    }

    /// The next candidate's validation F1; whether to go on.
    pub(crate) fn observe(&mut self, f1: f64) -> Flow {
        if f1 > self.best_f1 {
            self.best_f1 = f1;
            self.since_gain = 0;
        } else {
            self.since_gain += 1;
        }
        match self.limit {
            Some(p) if self.since_gain >= p => Flow::Stop,
            _ => Flow::Continue,
        }
    }
}

/// One candidate's scores, for the selection curves in `paper.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateScore {
    pub candidate: String,
    /// Best macro F1 over the threshold grid on the validation events
    /// (among the thresholds within `max_fpp`, when bounded).
    pub validation_f1: Option<f64>,
    /// Best macro F1 over the threshold grid on the test fold.
    pub test_f1: f64,
}

/// What [`evaluate_shared`] returns: one row per protocol asked, the
/// candidates seen per fold, and the wall time.
pub struct Evaluated {
    pub rows: Vec<PaperRow>,
    /// Per fold (in order), every candidate's selection and test F1.
    pub curves: Vec<Vec<CandidateScore>>,
    pub elapsed_s: f64,
    /// Whether one training run per fold served every protocol.
    pub shared: bool,
}

/// Trains and scores `fitter` on each fold under `protocol`; one row.
/// `validation_fraction` and `seed` define the validation split.
pub fn evaluate(
    fitter: &dyn Fitter,
    setting: Setting,
    table: &str,
    folds: &[FoldData],
    protocol: Protocol,
    validation_fraction: f64,
    seed: u64,
) -> Result<PaperRow, PaperError> {
    let opts = EvalOptions { validation_fraction, seed, patience: None, max_fpp: None, min_ttm_s: None };
    let mut e = evaluate_shared(fitter, setting, table, folds, &[protocol], &opts, &mut |_| {})?;
    e.rows.pop().ok_or(PaperError::NoFolds)
}

/// Trains `fitter` once per fold and picks a candidate and threshold under
/// every protocol in `protocols` from that one run; one row per protocol,
/// in the order given.
///
/// With [`Protocol::Validation`] among them, the run trains on the fold
/// minus its validation events, and `Reference` picks among the same
/// checkpoints by the test fold (so the two rows differ only in how they
/// pick, and training may stop early on the validation events). Reference
/// alone trains on the whole training fold, as the paper did.
/// `on_fold` is called with each finished fold's number.
pub fn evaluate_shared(
    fitter: &dyn Fitter,
    setting: Setting,
    table: &str,
    folds: &[FoldData],
    protocols: &[Protocol],
    opts: &EvalOptions,
    on_fold: &mut dyn FnMut(usize),
) -> Result<Evaluated, PaperError> {
    if folds.is_empty() || protocols.is_empty() {
        return Err(PaperError::NoFolds);
    }
    let started = std::time::Instant::now();
    let grid = reference_threshold_grid();
    let classes = setting.classes();
    let validating = protocols.contains(&Protocol::Validation);
    let mut per_fold: Vec<Vec<FoldScore>> = vec![Vec::with_capacity(folds.len()); protocols.len()];
    let mut curves = Vec::with_capacity(folds.len());
    for fold in folds {
        let (train, validation): (Vec<LabelledSequence>, Option<Vec<Event>>) = if validating {
            let seed = opts.seed.wrapping_add(fold.fold as u64);
            let (rest, val) = match &fold.train_drives {
                Some(drives) => carve_validation_by_drive(&fold.train, drives, setting, opts.validation_fraction, seed)
                    .map_err(|e| PaperError::Fit(format!("fold {}: validation split: {e}", fold.fold)))?,
                None => carve_validation(&fold.train, setting, opts.validation_fraction, seed),
            };
            (rest, Some(val))
        } else {
            (fold.train.clone(), None)
        };
        let mut best: Vec<Option<Best>> = protocols.iter().map(|_| None).collect();
        let mut curve: Vec<CandidateScore> = Vec::new();
        let mut patience = Patience::new(opts.patience);
        let mut sink = |label: &str, model: &dyn SequenceModel| -> Result<Verdict, PaperError> {
            // The anticipator runs online: a candidate that reads ahead is
            // refused, not scored on windows it would not have.
            match fold.test.first() {
                Some(probe) => crate::causality::verify_causal(model, &probe.features)?,
                None => crate::causality::require_causal(model)?,
            }
            let test_probs = probs_of(model, &fold.test, "test")?;
            let test_sweep = sweep_threshold(&test_probs, classes, &grid)?;
            let val_sweep = match &validation {
                Some(val) => Some(sweep_threshold(&probs_of(model, val, "validation")?, classes, &grid)?),
                None => None,
            };
            // The validation protocol's pick for this candidate: (F1, threshold).
            let val_pick = val_sweep.as_ref().map(|s| validation_pick(s, opts));
            curve.push(CandidateScore {
                candidate: label.to_string(),
                validation_f1: val_pick.map(|p| p.0),
                test_f1: test_sweep.best.f1_macro,
            });
            let eligible = fitter.may_pick(label);
            for (slot, &protocol) in best.iter_mut().zip(protocols).filter(|_| eligible) {
                let (sel_f1, threshold) = match (protocol, val_pick) {
                    (Protocol::Validation, Some(pick)) => pick,
                    _ => (test_sweep.best.f1_macro, test_sweep.best.threshold),
                };
                if slot.as_ref().is_none_or(|b| sel_f1 > b.selection_f1) {
                    let test = if threshold == test_sweep.best.threshold { test_sweep.best.clone() } else { score(&test_probs, classes, threshold)? };
                    let horizons = horizon_scores(&test_probs, classes, &HORIZONS_S);
                    let test_curve = test_sweep.curve.clone();
                    *slot = Some(Best { candidate: label.to_string(), selection_f1: sel_f1, threshold, test, test_curve, horizons });
                }
            }
            let Some((val_f1, _)) = val_pick else { return Ok(Verdict::CONTINUE) };
            Ok(Verdict { flow: patience.observe(val_f1), validation_f1: Some(val_f1) })
        };
        fitter.fit(setting, &train, fold.fold, &mut sink)?;
        for (rows, b) in per_fold.iter_mut().zip(best) {
            let b = b.ok_or(PaperError::NoCandidate { fold: fold.fold })?;
            rows.push(FoldScore {
                fold: fold.fold,
                pr: b.test.pr_macro,
                re: b.test.re_macro,
                f1: b.test.f1_macro,
                ttm_s: b.test.ttm_s,
                fpp: b.test.fpp,
                pr_micro: b.test.pr_micro,
                re_micro: b.test.re_micro,
                threshold: b.threshold,
                candidate: b.candidate,
                selection_f1: b.selection_f1,
                test_events: b.test.events,
                test_curve: b.test_curve,
                confusion: Some(b.test.confusion),
                horizons: b.horizons,
            });
        }
        curves.push(curve);
        on_fold(fold.fold);
    }
    let rows = protocols
        .iter()
        .zip(per_fold)
        .map(|(&protocol, scores)| PaperRow::from_folds(table, setting.name(), &row_model_name(&fitter.name(), protocol, opts), protocol, scores))
        .collect();
    Ok(Evaluated { rows, curves, elapsed_s: started.elapsed().as_secs_f64(), shared: validating && protocols.len() > 1 })
}
