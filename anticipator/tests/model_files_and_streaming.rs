//! Model files (safetensors + card), determinism, the online step against
//! the batched pass, and bad input: every failure is an error that says
//! what is wrong.

use std::path::{Path, PathBuf};

use anticipator::features::FeatureLayout;
use anticipator::train::data::LabelledSequence;
use anticipator::model::net::Trace;
use anticipator::rng::SplitMix64;
use anticipator::model::{load, save, Model, ModelError, ModelKind};
use anticipator::setting::Setting;
use anticipator::sequence_model::{SequenceModel, StepError};
use anticipator::train::{train, TrainConfig};

/// Synthetic lane-setting data of the `Face13` width: the class shows in
/// the sign of dimension 8 (mean horizontal motion), growing over time.
fn synthetic(n: usize, seed: u64) -> Vec<LabelledSequence> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let label = 1 + (i % 3) as u8;
            let len = 4 + i % 4;
            let sign = match label {
                2 => -1.0,
                3 => 1.0,
                _ => 0.0,
            };
            let features = (0..len)
                .map(|t| {
                    let mut f: Vec<f32> = (0..13).map(|_| rng.uniform() as f32 * 0.2).collect();
                    f[8] = sign * (t as f32 + 1.0) * 0.5 + (rng.uniform() as f32 - 0.5) * 0.3;
                    f
                })
                .collect();
            LabelledSequence { features, labels: vec![label; len] }
        })
        .collect()
}

fn quick(kind: ModelKind, threads: usize, seed: u64) -> Model {
    let mut cfg = TrainConfig::new(kind, Setting::Lane);
    cfg.epochs = 15;
    cfg.threads = threads;
    cfg.seed = seed;
    train(&cfg, &synthetic(60, 4), &mut |_, _| {}, &mut |_| Ok(())).unwrap()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

#[test]
fn same_seed_same_weights_whatever_the_threads() {
    let dir = tmp();
    let (a, b, c) = (dir.path().join("a.safetensors"), dir.path().join("b.safetensors"), dir.path().join("c.safetensors"));
    save(&mut quick(ModelKind::FRnnEl, 1, 7), &a).unwrap();
    save(&mut quick(ModelKind::FRnnEl, 2, 7), &b).unwrap();
    save(&mut quick(ModelKind::FRnnEl, 2, 8), &c).unwrap();
    assert_eq!(bytes(&a), bytes(&b), "threads changed the weights");
    assert_ne!(bytes(&a), bytes(&c), "the seed did not matter");
}

#[test]
fn save_load_round_trip_gives_the_same_probabilities() {
    for kind in [ModelKind::SRnn, ModelKind::FRnnUl, ModelKind::FRnnElPlus] {
        let dir = tmp();
        let path = dir.path().join("m.safetensors");
        let mut model = quick(kind, 2, 3);
        save(&mut model, &path).unwrap();
        assert!(path.with_extension("json").is_file());
        let loaded = load(&path).unwrap();
        assert_eq!(loaded.card(), model.card());
        let seq = &synthetic(5, 9)[4].features;
        assert_eq!(loaded.sequence(seq).unwrap(), model.sequence(seq).unwrap(), "{kind}");
        assert_eq!(loaded.layout(), FeatureLayout::Face13);
    }
}

#[test]
fn the_online_step_matches_the_batched_pass() {
    // The batched pass (sgemm) and the online step (plain loops) share the
    // step function; they differ only by summation order.
    let model = quick(ModelKind::FRnnEl, 1, 5);
    let seqs = synthetic(12, 21);
    let net = &model.members()[0];
    let t = 7;
    let b = seqs.len();
    let mut xs = vec![0.0f32; t * b * 13];
    let mut mask = vec![0.0f32; t * b];
    for (i, s) in seqs.iter().enumerate() {
        let offset = t - s.features.len();
        for (k, f) in s.features.iter().enumerate() {
            xs[((offset + k) * b + i) * 13..((offset + k) * b + i + 1) * 13].copy_from_slice(f);
            mask[(offset + k) * b + i] = 1.0;
        }
    }
    let mut trace = Trace::default();
    net.forward(&xs, &mask, t, b, &mut trace);
    for (i, s) in seqs.iter().enumerate() {
        let online = model.sequence(&s.features).unwrap();
        let offset = t - s.features.len();
        for (k, row) in online.iter().enumerate() {
            let o = 4;
            let batched = &trace.steps[offset + k].p[i * o..(i + 1) * o];
            for (x, y) in row.iter().zip(batched) {
                assert!((x - y).abs() < 1e-5, "sequence {i} step {k}: {x} vs {y}");
            }
        }
    }
}

#[test]
fn the_sequence_call_is_the_fold_of_the_online_step_bit_for_bit() {
    for kind in [ModelKind::SRnn, ModelKind::FRnnEl, ModelKind::FRnnElPlus] {
        let model = quick(kind, 1, 5);
        let seq = &synthetic(3, 2)[2].features;
        let whole = model.sequence(seq).unwrap();
        let mut state = model.zero_state();
        for (k, x) in seq.iter().enumerate() {
            let p = model.step(&mut state, x).unwrap().to_vec();
            assert_eq!(p.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), whole[k].iter().map(|v| v.to_bits()).collect::<Vec<_>>(), "{kind} step {k}");
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        // A fresh state starts the stream again.
        let mut state = model.zero_state();
        assert_eq!(model.step(&mut state, &seq[0]).unwrap(), whole[0].as_slice());
    }
}

/// The RNN's own error inside the interface's.
fn rnn_error<T>(r: Result<T, StepError>) -> Option<ModelError> {
    match r {
        Err(StepError::Rnn(e)) => e.downcast::<ModelError>().ok().map(|e| *e),
        _ => None,
    }
}

#[test]
fn bad_inputs_are_errors_not_answers() {
    let model = quick(ModelKind::FRnnEl, 1, 5);
    let mut state = model.zero_state();
    assert!(matches!(rnn_error(model.step(&mut state, &[0.0; 16])), Some(ModelError::WrongDims { expected: 13, got: 16, .. })));
    let mut nan = vec![0.1f32; 13];
    nan[3] = f32::NAN;
    let err = rnn_error(model.step(&mut state, &nan));
    assert!(matches!(err, Some(ModelError::NonFinite { dim: 3, .. })), "{err:?}");
    // The sequence call reports it too: no row reaches the scorer.
    assert!(matches!(rnn_error(model.sequence(&[vec![0.1; 13], nan])), Some(ModelError::NonFinite { dim: 3, .. })));
    // A state made by another model is refused, not misread: another
    // kind of state, or an RNN's of another shape (an ensemble's).
    let mut not_a_stream = anticipator::sequence_model::StepState::new(0u8);
    assert!(matches!(model.step(&mut not_a_stream, &[0.1; 13]), Err(StepError::ForeignState { .. })));
    let mut ensembles = quick(ModelKind::FRnnElPlus, 1, 5).zero_state();
    assert!(matches!(model.step(&mut ensembles, &[0.1; 13]), Err(StepError::ForeignState { .. })));
}

fn saved(dir: &Path) -> PathBuf {
    let path = dir.join("m.safetensors");
    save(&mut quick(ModelKind::FRnnEl, 1, 5), &path).unwrap();
    path
}

#[test]
fn a_missing_card_is_an_error() {
    let dir = tmp();
    let path = saved(dir.path());
    std::fs::remove_file(path.with_extension("json")).unwrap();
    let err = load(&path).unwrap_err();
    assert!(matches!(err, ModelError::MissingCard { .. }), "{err}");
    assert!(err.to_string().contains("m.json"), "{err}");
}

#[test]
fn a_card_of_another_version_is_an_error() {
    let dir = tmp();
    let path = saved(dir.path());
    let card = path.with_extension("json");
    let text = std::fs::read_to_string(&card).unwrap().replace("\"format_version\": 1", "\"format_version\": 99");
    std::fs::write(&card, text).unwrap();
    let err = load(&path).unwrap_err();
    assert!(err.to_string().contains("format version"), "{err}");
}

#[test]
fn weights_of_another_run_are_an_error() {
    let dir = tmp();
    let path = saved(dir.path());
    let other = dir.path().join("o.safetensors");
    save(&mut quick(ModelKind::FRnnEl, 1, 6), &other).unwrap();
    std::fs::copy(&other, &path).unwrap();
    let err = load(&path).unwrap_err();
    assert!(matches!(err, ModelError::Mismatch { .. }), "{err}");
}

#[test]
fn a_card_that_does_not_fit_the_tensors_is_an_error() {
    // A card claiming the 16-dim layout over 13-dim weights: the hash is
    // right (same weights file) but the shapes are not.
    let dir = tmp();
    let path = saved(dir.path());
    let card = path.with_extension("json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&card).unwrap()).unwrap();
    v["feature_layout"] = "head_pose16".into();
    v["shape"]["input_dims"] = 16.into();
    v["setting"] = "all_new_features".into();
    std::fs::write(&card, v.to_string()).unwrap();
    let err = load(&path).unwrap_err();
    assert!(err.to_string().contains("lstm.w_x") || err.to_string().contains("classes"), "{err}");
}

#[test]
fn the_shipped_anticipator_loads_and_fits_the_simulator_features() {
    let model = anticipator::model::load(&anticipator::model::shipped_model_path()).expect("anticipator/models/f-rnn-el.safetensors and its card");
    let card = model.card();
    assert_eq!(card.kind, ModelKind::FRnnEl);
    assert_eq!(card.setting, Setting::AllNewFeatures);
    assert_eq!(model.layout(), FeatureLayout::HeadPose16);
    assert_eq!(card.shape.outputs, 6);
    assert!((20_000..30_000).contains(&card.param_count), "{}", card.param_count);
    assert!(card.provenance.command.contains("train"), "{}", card.provenance.command);
    assert!(card.provenance.license.contains("non-commercial"));
    let mut state = model.zero_state();
    let p = model.step(&mut state, &[0.1; 16]).unwrap();
    assert_eq!(p.len(), 6);
}

/// Fine-tuning (`TrainConfig::init`) starts from the given weights: its
/// first epoch's loss is the given model's loss on the data (the loss is
/// taken before the first step), not a fresh seeded net's; a model of
/// another setting is refused.
#[test]
fn fine_tuning_starts_from_the_given_weights() {
    let data = synthetic(60, 9);
    let first_loss = |cfg: &TrainConfig| {
        let mut first = None;
        train(cfg, &data, &mut |e, l| if e == 1 { first = Some(l) }, &mut |_| Ok(())).unwrap();
        first.unwrap()
    };
    let pretrained = quick(ModelKind::FRnnEl, 1, 7);
    let mut cfg = TrainConfig::new(ModelKind::FRnnEl, Setting::Lane);
    cfg.epochs = 2;
    cfg.threads = 1;
    let scratch = first_loss(&cfg);
    cfg.init = Some(pretrained.clone());
    let tuned = first_loss(&cfg);
    let (expected, _) = anticipator::train::loss_and_gradient(&pretrained.members()[0], &data, Setting::Lane, true).unwrap();
    assert!((tuned - expected).abs() <= 1e-9 * expected.abs(), "first fine-tuning loss {tuned} is not the given model's {expected}");
    assert!((tuned - scratch).abs() > 1e-6, "fine-tuning began where a scratch run does ({scratch})");
    let mut other = TrainConfig::new(ModelKind::FRnnEl, Setting::Turns);
    other.init = Some(pretrained);
    let err = train(&other, &data, &mut |_, _| {}, &mut |_| Ok(())).unwrap_err().to_string();
    assert!(err.contains("lane setting") && err.contains("turns setting"), "{err}");
}
