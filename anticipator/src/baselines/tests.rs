//! Recovery and monotonicity tests of the EM models on data sampled from
//! known parameters. Tolerances are stated per test; they are several
//! standard errors of the estimates at these sample sizes.

use super::em::{EmConfig, EmTrace};
use super::gaussian::Gaussian;
use super::hmm::GaussianHmm;
use super::iohmm::{IoHmm, IoSequence, IoState};
use crate::rng::SplitMix64;

fn assert_monotone(trace: &EmTrace) {
    assert!(trace.log_likelihoods.len() >= 2, "EM ran {} iterations", trace.log_likelihoods.len());
    for (k, w) in trace.log_likelihoods.windows(2).enumerate() {
        // Rounding only: sums over thousands of frames.
        let slack = 1e-9 * w[0].abs().max(1.0);
        assert!(w[1] >= w[0] - slack, "log-likelihood fell at iteration {}: {} -> {}", k + 1, w[0], w[1]);
    }
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

fn true_hmm() -> GaussianHmm {
    let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<_>>();
    GaussianHmm {
        log_init: ln(&[0.6, 0.4]),
        log_trans: vec![ln(&[0.8, 0.2]), ln(&[0.3, 0.7])],
        emissions: vec![
            Gaussian::new(vec![-2.0, 0.0], &vec![vec![0.3, 0.1], vec![0.1, 0.5]], 1e-9),
            Gaussian::new(vec![2.0, 1.0], &vec![vec![0.4, -0.1], vec![-0.1, 0.2]], 1e-9),
        ],
    }
}

#[test]
fn hmm_em_recovers_known_parameters() {
    let truth = true_hmm();
    let mut rng = SplitMix64::new(11);
    let data: Vec<Vec<Vec<f64>>> = (0..500).map(|_| truth.sample(7, &mut rng).1).collect();
    let refs: Vec<&[Vec<f64>]> = data.iter().map(Vec::as_slice).collect();
    let config = EmConfig { states: 2, max_iterations: 200, tolerance_per_sequence: 1e-9, variance_floor: 1e-6, seed: 3, ..EmConfig::default() };
    let (fit, trace) = GaussianHmm::fit(&refs, &config).expect("fit");
    assert_monotone(&trace);
    // Hidden states are found up to a permutation: order by the first mean.
    let order: Vec<usize> = if fit.emissions[0].mean[0] < fit.emissions[1].mean[0] { vec![0, 1] } else { vec![1, 0] };
    for (k, &j) in order.iter().enumerate() {
        // Means and covariances within 0.1 (3500 frames, ~1750 per state).
        for d in 0..2 {
            close(fit.emissions[j].mean[d], truth.emissions[k].mean[d], 0.1, "mean");
            for e in 0..2 {
                close(fit.emissions[j].covariance[d][e], truth.emissions[k].covariance[d][e], 0.1, "covariance");
            }
        }
        // Transitions within 0.05, the start distribution within 0.08 (500 starts).
        close(fit.log_init[j].exp(), truth.log_init[k].exp(), 0.08, "initial probability");
        for (l, &m) in order.iter().enumerate() {
            close(fit.log_trans[j][m].exp(), truth.log_trans[k][l].exp(), 0.05, "transition");
        }
    }
}

#[test]
fn hmm_em_never_decreases_with_a_binding_variance_floor() {
    let truth = true_hmm();
    let mut rng = SplitMix64::new(5);
    let data: Vec<Vec<Vec<f64>>> = (0..100).map(|_| truth.sample(6, &mut rng).1).collect();
    let refs: Vec<&[Vec<f64>]> = data.iter().map(Vec::as_slice).collect();
    // A floor above the true variances binds on every state; 3 states for a
    // 2-state source gives EM a flat, slow direction to wander along.
    let config = EmConfig { states: 3, max_iterations: 60, tolerance_per_sequence: 0.0, variance_floor: 0.6, seed: 1, ..EmConfig::default() };
    let (_, trace) = GaussianHmm::fit(&refs, &config).expect("fit");
    assert_monotone(&trace);
}

/// Two states; inputs x in R^1 (a binary flag as the lane features, plus
/// noise); outputs z in R^2.
fn true_iohmm(autoregressive: bool) -> IoHmm {
    let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<_>>();
    let state = |mean: Vec<f64>, cov: Vec<Vec<f64>>, a: f64, b: Vec<f64>| IoState {
        emission: Gaussian::new(mean, &cov, 1e-9),
        a: vec![if autoregressive { a } else { 0.0 }],
        b: if autoregressive { b } else { vec![0.0, 0.0] },
    };
    IoHmm {
        autoregressive,
        log_init: ln(&[0.5, 0.5]),
        // w_ij = [slope, bias]: x pushes towards state 1.
        weights: vec![
            vec![vec![0.0, 1.5], vec![2.0, -1.0]],
            vec![vec![-1.0, 0.0], vec![1.0, 1.0]],
        ],
        states: vec![
            state(vec![2.0, -1.0], vec![vec![0.2, 0.05], vec![0.05, 0.3]], 0.3, vec![0.1, -0.05]),
            state(vec![-1.5, 2.0], vec![vec![0.25, 0.0], vec![0.0, 0.15]], -0.2, vec![-0.05, 0.1]),
        ],
    }
}

fn sample_inputs(rng: &mut SplitMix64, len: usize) -> Vec<Vec<f64>> {
    (0..len).map(|_| vec![if rng.uniform() < 0.5 { 0.0 } else { 1.0 } + 0.3 * rng.normal()]).collect()
}

fn transition_probs(m: &IoHmm, i: usize, x: f64) -> Vec<f64> {
    let s: Vec<f64> = m.weights[i].iter().map(|w| w[0] * x + w[1]).collect();
    let max = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = s.iter().map(|v| (v - max).exp()).collect();
    let t: f64 = e.iter().sum();
    e.iter().map(|v| v / t).collect()
}

fn check_io_recovery(autoregressive: bool) {
    let truth = true_iohmm(autoregressive);
    let mut rng = SplitMix64::new(21);
    let data: Vec<IoSequence> = (0..600)
        .map(|_| {
            let x = sample_inputs(&mut rng, 7);
            truth.sample(&x, &mut rng).1
        })
        .collect();
    let config = EmConfig {
        states: 2,
        max_iterations: 150,
        tolerance_per_sequence: 1e-8,
        variance_floor: 1e-6,
        gradient_steps: 20,
        seed: 2,
    };
    let (fit, trace) = IoHmm::fit(&data, autoregressive, &config).expect("fit");
    assert_monotone(&trace);
    let order: Vec<usize> = if fit.states[0].emission.mean[0] > fit.states[1].emission.mean[0] { vec![0, 1] } else { vec![1, 0] };
    for (k, &j) in order.iter().enumerate() {
        let (f, t) = (&fit.states[j], &truth.states[k]);
        for d in 0..2 {
            // Means within 0.1, covariances within 0.06 (4200 frames).
            close(f.emission.mean[d], t.emission.mean[d], 0.1, "mean");
            for e in 0..2 {
                close(f.emission.covariance[d][e], t.emission.covariance[d][e], 0.06, "covariance");
            }
        }
        if autoregressive {
            // The mean-scale coefficients within 0.05.
            close(f.a[0], t.a[0], 0.05, "a");
            for d in 0..2 {
                close(f.b[d], t.b[d], 0.05, "b");
            }
        }
        // Weights are identified only up to a shift shared by a row, so
        // compare the transition probabilities they give, within 0.06, at
        // the inputs the data holds.
        for x in [0.0, 0.5, 1.0] {
            let pf = transition_probs(&fit, j, x);
            let pt = transition_probs(&truth, k, x);
            for (l, &m) in order.iter().enumerate() {
                close(pf[m], pt[l], 0.06, &format!("transition {k}->{l} at x={x}"));
            }
        }
    }
}

#[test]
fn iohmm_em_recovers_known_parameters() {
    check_io_recovery(false);
}

#[test]
fn aio_hmm_em_recovers_known_parameters() {
    check_io_recovery(true);
}

#[test]
fn aio_hmm_em_never_decreases_with_a_binding_variance_floor() {
    let truth = true_iohmm(true);
    let mut rng = SplitMix64::new(8);
    let data: Vec<IoSequence> = (0..80).map(|_| truth.sample(&sample_inputs(&mut rng, 6), &mut rng).1).collect();
    let config = EmConfig { states: 3, max_iterations: 40, tolerance_per_sequence: 0.0, variance_floor: 0.4, gradient_steps: 5, seed: 4 };
    let (_, trace) = IoHmm::fit(&data, true, &config).expect("fit");
    assert_monotone(&trace);
}

mod models {
    use super::super::deploy::fit_deployed;
    use super::super::fitter::{BaselineConfig, BaselineFitter, BaselineKind};
    use crate::sequence_model::StepError;
    use super::super::forest::ForestConfig;
    use crate::rng::SplitMix64;
    use super::super::svm::SvmKernel;
    use crate::train::data::LabelledSequence;
    use crate::setting::Setting;

    /// Lane setting, D = 13: each class shifts a few face dims and sets the
    /// lane flags differently; sequences of 4..=7 windows, left-padded to 7
    /// as the folds are.
    fn synthetic_lane(n_per_class: usize) -> Vec<LabelledSequence> {
        let mut rng = SplitMix64::new(9);
        let mut out = Vec::new();
        for class in 1..=3u8 {
            for _ in 0..n_per_class {
                let len = 4 + (rng.next_u64() % 4) as usize;
                let mut features = vec![vec![0.0f32; 13]; 7 - len];
                let mut labels = vec![0u8; 7 - len];
                for t in 0..len {
                    let mut w: Vec<f32> = (0..13).map(|_| (0.3 * rng.normal()) as f32).collect();
                    w[usize::from(class)] += 0.2 * t as f32;
                    w[9] = if class == 2 { 1.0 } else { 0.0 };
                    w[10] = if class == 3 { 1.0 } else { 0.0 };
                    w[12] = 0.2 + (0.05 * rng.normal()) as f32;
                    features.push(w);
                    labels.push(class);
                }
                out.push(LabelledSequence { features, labels });
            }
        }
        out
    }

    fn small_config() -> BaselineConfig {
        BaselineConfig {
            states: vec![2],
            svm_c: vec![1.0],
            svm_kernels: vec![SvmKernel::Rbf],
            forest: ForestConfig { trees: 10, max_depth: 4, seed: 0 },
            ..BaselineConfig::default()
        }
    }

    /// Every baseline, the paper's rows and the extra ones.
    fn every_kind() -> impl Iterator<Item = BaselineKind> {
        BaselineKind::ALL.into_iter().chain(BaselineKind::EXTRA)
    }

    #[test]
    fn every_baseline_steps_online_as_its_sequence_call_bit_for_bit() {
        // 40 per class: smartcore's SVC needs more vectors than dimensions.
        let train = synthetic_lane(40);
        let test = synthetic_lane(3);
        for kind in every_kind() {
            let fitter = BaselineFitter::new(kind, small_config());
            let candidate = fitter.candidates()[0];
            let model = fitter.train(Setting::Lane, &train, &candidate, 1).expect("train");
            for seq in &test {
                let u = seq.unpadded();
                let batch = model.sequence(&u.features).expect("scores");
                assert_eq!(batch.len(), u.features.len());
                let mut state = model.zero_state();
                for (t, window) in u.features.iter().enumerate() {
                    let online = model.step(&mut state, window).expect("scores");
                    assert_eq!(bits(online), bits(&batch[t]), "{}: step {t} online differs from the sequence call", kind.name());
                }
                for row in &batch {
                    assert_eq!(row.len(), 4);
                    assert_eq!(row[0], 0.0, "{}: the padding output", kind.name());
                    let sum: f32 = row.iter().sum();
                    assert!((sum - 1.0).abs() < 1e-4, "{}: row sums to {sum}", kind.name());
                }
                // Causal: a prefix's rows are the full sequence's first rows.
                for t in 1..u.features.len() {
                    let prefix = model.sequence(&u.features[..t]).expect("scores");
                    assert_eq!(prefix.iter().map(|r| bits(r)).collect::<Vec<_>>(), batch[..t].iter().map(|r| bits(r)).collect::<Vec<_>>(), "{}: depends on the future", kind.name());
                }
            }
        }
    }

    fn bits(row: &[f32]) -> Vec<u32> {
        row.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn a_window_a_baseline_cannot_score_is_an_error_naming_it() {
        let train = synthetic_lane(40);
        let good = synthetic_lane(1)[0].unpadded().features;
        // Chance reads no feature (its draw only hashes the first window),
        // so every window is one it can answer.
        for kind in every_kind().filter(|&k| k != BaselineKind::Chance) {
            let fitter = BaselineFitter::new(kind, small_config());
            let model = fitter.train(Setting::Lane, &train, &fitter.candidates()[0], 1).expect("train");
            let mut nan = good.clone();
            nan[1][2] = f32::NAN;
            let mut narrow = good.clone();
            narrow[0].pop();
            for (what, seq) in [("NaN", nan), ("12 of 13 features", narrow)] {
                match model.sequence(&seq) {
                    Err(StepError::Baseline { model, .. }) => assert_eq!(model, kind.name(), "{what}"),
                    other => panic!("{}: a window with {what} gave {other:?}, not an error", kind.name()),
                }
            }
        }
    }

    #[test]
    fn a_state_from_another_model_is_refused() {
        let train = synthetic_lane(40);
        let window = &synthetic_lane(1)[0].unpadded().features[0];
        let hmm = BaselineFitter::new(BaselineKind::HmmE, small_config());
        let hmm = hmm.train(Setting::Lane, &train, &hmm.candidates()[0], 1).expect("train");
        let forest = BaselineFitter::new(BaselineKind::RandomForest, small_config());
        let forest = forest.train(Setting::Lane, &train, &forest.candidates()[0], 1).expect("train");
        let mut state = forest.zero_state();
        assert!(matches!(hmm.step(&mut state, window), Err(StepError::ForeignState { .. })));
    }

    #[test]
    fn a_deployed_baseline_picks_a_grid_threshold_deterministically() {
        let train = synthetic_lane(40);
        let config = BaselineConfig { states: vec![2, 3], ..small_config() };
        let a = fit_deployed(BaselineKind::HmmEF, &config, Setting::Lane, &train).expect("fit");
        let b = fit_deployed(BaselineKind::HmmEF, &config, Setting::Lane, &train).expect("fit");
        assert!(crate::scoring::reference_threshold_grid().contains(&a.threshold), "{}", a.threshold);
        assert_eq!((a.threshold, &a.candidate, a.validation_f1), (b.threshold, &b.candidate, b.validation_f1));
        assert!(a.validation_f1 > 0.5, "easy classes: validation F1 {}", a.validation_f1);
        let seq = &synthetic_lane(1)[0].unpadded().features;
        assert_eq!(a.model.sequence(seq).expect("scores"), b.model.sequence(seq).expect("scores"));
    }

    #[test]
    fn likelihood_models_separate_easy_classes() {
        let train = synthetic_lane(40);
        let test = synthetic_lane(10);
        for kind in [BaselineKind::HmmEF, BaselineKind::Iohmm, BaselineKind::AioHmm, BaselineKind::Svm, BaselineKind::RandomForest] {
            let fitter = BaselineFitter::new(kind, small_config());
            let model = fitter.train(Setting::Lane, &train, &fitter.candidates()[0], 1).expect("train");
            let correct = test
                .iter()
                .filter(|s| {
                    let u = s.unpadded();
                    let last = model.sequence(&u.features).expect("scores").pop().unwrap_or_default();
                    let arg = (1..4).max_by(|&a, &b| last[a].total_cmp(&last[b])).unwrap_or(0);
                    arg == usize::from(u.labels[0])
                })
                .count();
            // 80%: the classes overlap (noise 0.3 against a drift of 0.2 per step).
            assert!(correct * 10 >= test.len() * 8, "{}: {correct}/{} right", kind.name(), test.len());
        }
    }
}
