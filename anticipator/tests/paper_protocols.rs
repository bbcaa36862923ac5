//! The selection protocols of `b4c paper`, on synthetic folds with a
//! stand-in model family.

use anticipator::train::data::LabelledSequence;
use anticipator::setting::Setting;
use anticipator::sequence_model::{SequenceModel, StepError, StepState};
use anticipator::paper::report::MeanSe;
use anticipator::paper::{evaluate, CandidateSink, Fitter, FoldData, PaperError, Protocol};
use anticipator::train::data::{carve_validation, Event};
use anticipator::Maneuver;

/// Augmented like the published train folds: each event plus prefixes that
/// keep its first window, left-padded to 7 with label 0.
fn augmented(events: usize) -> Vec<LabelledSequence> {
    let mut out = Vec::new();
    for e in 0..events {
        let label = 1 + (e % 3) as u8;
        let features: Vec<Vec<f32>> = (0..7).map(|t| vec![e as f32 + t as f32 * 0.01, label as f32]).collect();
        for len in [7, 6, 5, 4] {
            let pad = 7 - len;
            let mut f = vec![vec![0.0, 0.0]; pad];
            f.extend(features[..len].iter().cloned());
            let mut l = vec![0u8; pad];
            l.extend(vec![label; len]);
            out.push(LabelledSequence { features: f, labels: l });
        }
    }
    out
}

#[test]
fn validation_keeps_every_events_copies_together() {
    let train = augmented(30);
    let (rest, val) = carve_validation(&train, Setting::Lane, 0.2, 1);
    assert_eq!(val.len(), 6, "20% of 10 events per class, 3 classes");
    assert_eq!(rest.len(), 24 * 4);
    for v in &val {
        assert_eq!(v.features.len(), 7, "the validation event is the original, longest sequence");
        assert!(rest.iter().all(|s| s.unpadded().features[0] != v.features[0]), "a copy of a held-out event leaked");
    }
    // Deterministic for a seed, different across seeds.
    assert_eq!(carve_validation(&train, Setting::Lane, 0.2, 1).1, val);
    assert_ne!(carve_validation(&train, Setting::Lane, 0.2, 2).1, val);
}

/// Predicts the class in feature 1 with a confidence that grows with the
/// candidate index; candidate 0 is always wrong.
struct Toy {
    confidence: f32,
    wrong: bool,
}

impl SequenceModel for Toy {
    fn name(&self) -> &str {
        "toy"
    }
    fn setting(&self) -> Setting {
        Setting::Lane
    }
    fn zero_state(&self) -> StepState {
        StepState::new(Vec::<f32>::new())
    }
    fn step<'s>(&self, state: &'s mut StepState, x: &[f32]) -> Result<&'s [f32], StepError> {
        let row: &mut Vec<f32> = state.get_mut("toy")?;
        let mut k = x[1] as usize;
        if self.wrong {
            k = 1 + (k % 3);
        }
        *row = vec![(1.0 - self.confidence) / 3.0; 4];
        row[k] = self.confidence;
        Ok(row)
    }
}

struct ToyFitter;

impl Fitter for ToyFitter {
    fn name(&self) -> String {
        "toy".into()
    }
    fn fit(&self, _: Setting, train: &[LabelledSequence], _: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        assert!(!train.is_empty());
        sink("wrong", &Toy { confidence: 0.9, wrong: true })?;
        sink("right", &Toy { confidence: 0.9, wrong: false })?;
        Ok(())
    }
}

#[test]
fn both_protocols_pick_the_better_candidate_and_summarise_over_folds() {
    let classes = Setting::Lane.classes();
    let test: Vec<Event> = (0..9)
        .map(|e| {
            let k = e % 3;
            Event { features: vec![vec![0.0, (k + 1) as f32]; 5], actual: classes[k] }
        })
        .collect();
    let folds: Vec<FoldData> = (1..=3).map(|fold| FoldData { fold, train: augmented(30), test: test.clone(), train_drives: None }).collect();
    for protocol in [Protocol::Reference, Protocol::Validation] {
        let row = evaluate(&ToyFitter, Setting::Lane, "published", &folds, protocol, 0.2, 1).unwrap();
        assert_eq!(row.folds, 3);
        assert_eq!(row.protocol, protocol);
        assert!(row.per_fold.iter().all(|f| f.candidate == "right"), "{protocol:?}");
        assert_eq!(row.f1.mean, 1.0);
        assert_eq!(row.f1.se, 0.0);
        // Straight events predicted straight: end_action output is the argmax.
        assert_eq!(row.fpp.mean, 0.0);
    }
    assert!(test.iter().any(|e| e.actual == Maneuver::EndAction));
}

/// The toy's two candidates, the better one only informing the fitter
/// (as a blend's member checkpoints do).
struct OnlyWrongMayBePicked;

impl Fitter for OnlyWrongMayBePicked {
    fn name(&self) -> String {
        "toy".into()
    }
    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        ToyFitter.fit(setting, train, fold, sink)
    }
    fn may_pick(&self, candidate: &str) -> bool {
        candidate == "wrong"
    }
}

#[test]
fn a_candidate_the_fitter_does_not_offer_as_a_pick_is_scored_but_never_picked() {
    let classes = Setting::Lane.classes();
    let test: Vec<Event> = (0..9).map(|e| Event { features: vec![vec![0.0, (e % 3 + 1) as f32]; 5], actual: classes[e % 3] }).collect();
    let folds = vec![FoldData { fold: 1, train: augmented(30), test, train_drives: None }];
    for protocol in [Protocol::Reference, Protocol::Validation] {
        let row = evaluate(&OnlyWrongMayBePicked, Setting::Lane, "grouped", &folds, protocol, 0.2, 1).unwrap();
        assert_eq!(row.per_fold[0].candidate, "wrong", "{protocol:?}");
        assert!(row.f1.mean < 1.0);
    }
}

#[test]
fn standard_error_is_the_sample_std_over_root_n() {
    let m = MeanSe::of(&[1.0, 2.0, 3.0, 4.0]);
    assert_eq!(m.mean, 2.5);
    assert!((m.se - (1.666_666_666_666_666_7f64 / 4.0).sqrt()).abs() < 1e-12);
    assert_eq!(MeanSe::of(&[0.7]).se, 0.0);
}

fn point(threshold: f32, f1_macro: f64, fpp: f64) -> anticipator::scoring::SweepPoint {
    anticipator::scoring::SweepPoint { threshold, pr_macro: 0.0, re_macro: 0.0, f1_macro, pr_micro: 0.0, re_micro: 0.0, f1_micro: 0.0, ttm_s: 0.0, fpp }
}

#[test]
fn a_bound_on_fpp_picks_the_best_f1_within_it_else_the_lowest_fpp() {
    use anticipator::paper::constrained_pick;
    let curve = [point(0.2, 0.80, 0.40), point(0.4, 0.74, 0.20), point(0.6, 0.74, 0.10), point(0.8, 0.60, 0.05)];
    assert_eq!(constrained_pick(&curve, 0.20).unwrap().threshold, 0.4, "best F1 within the bound, ties to the lower threshold");
    assert_eq!(constrained_pick(&curve, 1.0).unwrap().threshold, 0.2, "no bound in effect: the best F1");
    assert_eq!(constrained_pick(&curve, 0.01).unwrap().threshold, 0.8, "none within: the lowest fpp");
    assert!(constrained_pick(&[], 0.2).is_none());
}

#[test]
fn a_bounded_validation_row_is_named_for_its_bound() {
    use anticipator::paper::{evaluate_shared, EvalOptions};
    let classes = Setting::Lane.classes();
    let test: Vec<Event> = (0..9).map(|e| Event { features: vec![vec![0.0, (e % 3 + 1) as f32]; 5], actual: classes[e % 3] }).collect();
    let folds: Vec<FoldData> = (1..=2).map(|fold| FoldData { fold, train: augmented(30), test: test.clone(), train_drives: None }).collect();
    let opts = EvalOptions { validation_fraction: 0.2, seed: 1, patience: None, max_fpp: Some(0.2), min_ttm_s: None };
    let e = evaluate_shared(&ToyFitter, Setting::Lane, "published", &folds, &[Protocol::Reference, Protocol::Validation], &opts, &mut |_| {}).unwrap();
    assert_eq!(e.rows[0].model, "toy");
    assert_eq!(e.rows[1].model, "toy (val fpp <= 0.20)");
    assert!(e.rows[1].per_fold.iter().all(|f| f.candidate == "right"));
    let both = EvalOptions { min_ttm_s: Some(3.0), ..opts };
    assert_eq!(anticipator::paper::row_model_name("toy", Protocol::Validation, &both), "toy (val fpp <= 0.20, ttm >= 3.0 s)");
    let ttm_only = EvalOptions { max_fpp: None, ..both };
    assert_eq!(anticipator::paper::row_model_name("toy", Protocol::Validation, &ttm_only), "toy (val ttm >= 3.0 s)");
    assert_eq!(anticipator::paper::row_model_name("toy", Protocol::Reference, &ttm_only), "toy");
}

#[test]
fn bounds_on_fpp_and_ttm_pick_the_best_f1_within_both_else_by_fpp_alone() {
    use anticipator::paper::bounded_pick;
    let with_ttm = |threshold, f1, fpp, ttm_s| anticipator::scoring::SweepPoint { ttm_s, ..point(threshold, f1, fpp) };
    let curve = [with_ttm(0.2, 0.80, 0.40, 3.6), with_ttm(0.4, 0.78, 0.18, 2.9), with_ttm(0.6, 0.74, 0.15, 3.1), with_ttm(0.8, 0.60, 0.05, 2.0)];
    assert_eq!(bounded_pick(&curve, Some(0.2), Some(3.0)).unwrap().threshold, 0.6, "the TTM bound rules out 0.4");
    assert_eq!(bounded_pick(&curve, Some(0.2), None).unwrap().threshold, 0.4);
    assert_eq!(bounded_pick(&curve, None, Some(3.0)).unwrap().threshold, 0.2);
    assert_eq!(bounded_pick(&curve, None, None).unwrap().threshold, 0.2);
    assert_eq!(bounded_pick(&curve, Some(0.2), Some(4.0)).unwrap().threshold, 0.4, "none within both: fpp alone decides");
    assert_eq!(bounded_pick(&curve, None, Some(4.0)).unwrap().threshold, 0.2, "none within: the best F1");
    assert!(bounded_pick(&[], Some(0.2), Some(3.0)).is_none());
}

/// The toy's candidates, counting the training sets it is given.
struct CountingFitter {
    sizes: std::cell::RefCell<Vec<usize>>,
}

impl Fitter for CountingFitter {
    fn name(&self) -> String {
        "toy".into()
    }
    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        self.sizes.borrow_mut().push(train.len());
        ToyFitter.fit(setting, train, fold, sink)
    }
}

#[test]
fn an_inner_cross_validation_trains_on_each_part_then_on_the_whole_fold_and_picks_on_all_of_them() {
    use anticipator::paper::nested::evaluate_nested;
    use anticipator::paper::EvalOptions;
    let classes = Setting::Lane.classes();
    let test: Vec<Event> = (0..9).map(|e| Event { features: vec![vec![0.0, (e % 3 + 1) as f32]; 5], actual: classes[e % 3] }).collect();
    let train = augmented(30);
    // Ten drives of three events (each event's four sequences share its drive).
    let drives: Vec<String> = (0..train.len()).map(|i| format!("2014_d{}", i / 12)).collect();
    let folds = vec![FoldData { fold: 1, train: train.clone(), test: test.clone(), train_drives: Some(drives) }];
    let opts = EvalOptions { validation_fraction: 0.2, seed: 1, patience: None, max_fpp: Some(0.2), min_ttm_s: None };
    let fitter = CountingFitter { sizes: Default::default() };
    let e = evaluate_nested(&fitter, Setting::Lane, "grouped", &folds, 3, false, &opts, &mut |_| {}).unwrap();
    let sizes = fitter.sizes.borrow().clone();
    assert_eq!(sizes.len(), 4, "three parts, then the whole fold");
    assert!(sizes[..3].iter().all(|&n| n < train.len() && n > 0), "{sizes:?}");
    assert_eq!(sizes[3], train.len());
    // Each event is held out by exactly one part: the parts' training sets
    // together hold every sequence twice.
    assert_eq!(sizes[..3].iter().sum::<usize>(), 2 * train.len());
    let row = &e.rows[0];
    assert_eq!(row.model, "toy (inner 3-fold, val fpp <= 0.20)");
    assert_eq!(row.per_fold[0].candidate, "right");
    assert_eq!(row.f1.mean, 1.0);
    // The toy cannot be copied, so it cannot be averaged: an error, not a row.
    let err = evaluate_nested(&ToyFitter, Setting::Lane, "grouped", &folds, 3, true, &opts, &mut |_| {}).err().map(|e| e.to_string());
    assert!(err.as_deref().is_some_and(|m| m.contains("cannot be copied")), "{err:?}");
    // Folds that do not know their drives cannot be cut by drive.
    let blind = vec![FoldData { fold: 1, train, test, train_drives: None }];
    let err = evaluate_nested(&ToyFitter, Setting::Lane, "grouped", &blind, 3, false, &opts, &mut |_| {}).err().map(|e| e.to_string());
    assert!(err.as_deref().is_some_and(|m| m.contains("drive")), "{err:?}");
}
