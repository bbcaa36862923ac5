use super::train::{forward, loss_and_grad, pack, train_tcn, Batch, TcnConfig};
use super::*;
use crate::rng::SplitMix64;
use crate::train::data::LabelledSequence;

const D: usize = 16;

fn sequence(rng: &mut SplitMix64, len: usize, label: u8) -> LabelledSequence {
    let features = (0..len).map(|_| (0..D).map(|_| rng.normal() as f32).collect()).collect();
    LabelledSequence { features, labels: vec![label; len] }
}

fn tiny_model(seed: u64, members: usize) -> TcnModel {
    let shape = TcnShape { input_dims: D, hidden: 8, outputs: 6 };
    TcnModel {
        name: "tcn".into(),
        setting: Setting::AllNewFeatures,
        layout: FeatureLayout::HeadPose16,
        normalisation: Normalisation { mean: vec![0.1; D], std: vec![2.0; D] },
        members: (0..members).map(|k| TcnNet::init(shape, seed + k as u64)).collect(),
    }
}

#[test]
fn prefixes_fold_into_their_event_as_loss_weights() {
    let mut rng = SplitMix64::new(3);
    let full = sequence(&mut rng, 6, 2);
    let prefix = LabelledSequence { features: full.features[..4].to_vec(), labels: vec![2; 4] };
    let other = sequence(&mut rng, 5, 1);
    let b = pack(&[full.clone(), prefix, other], D, 6).expect("packs");
    assert_eq!((b.t, b.n), (6, 2), "the prefix joins its event");
    let w = |step: usize, i: usize| f64::from(b.weights[step * b.n + i]);
    let e = |k: i32| (-f64::from(k)).exp() / 3.0;
    // Step 3 is the prefix's last step and three steps before the event's end.
    assert!((w(3, 0) - (e(2) + e(0))).abs() < 1e-7);
    assert!((w(5, 0) - e(0)).abs() < 1e-7);
    assert_eq!(w(5, 1), 0.0, "past the second event's end");
}

#[test]
fn bad_training_sequences_are_errors_not_panics() {
    let empty = LabelledSequence { features: vec![], labels: vec![] };
    assert!(pack(&[empty], D, 6).unwrap_err().to_string().contains("no real"));
    let mut rng = SplitMix64::new(1);
    let mut s = sequence(&mut rng, 3, 1);
    s.features[1][4] = f32::NAN;
    assert!(pack(&[s], D, 6).unwrap_err().to_string().contains("step 1"));
    let short = LabelledSequence { features: vec![vec![0.0; 3]], labels: vec![1] };
    assert!(pack(&[short], D, 6).unwrap_err().to_string().contains("expected 16"));
}

fn batch(seed: u64) -> Batch {
    let mut rng = SplitMix64::new(seed);
    let seqs: Vec<_> = (0..5).map(|i| sequence(&mut rng, 3 + i, 1 + (i % 5) as u8)).collect();
    pack(&seqs, D, 6).expect("packs")
}

#[test]
fn gradient_matches_finite_differences() {
    let b = batch(7);
    let mut net = tiny_model(5, 1).members[0].clone();
    let mut grad = Vec::new();
    let tr = forward(&net, &b, &b.xs);
    loss_and_grad(&net, &b, &tr, &mut grad);
    let mut scratch = Vec::new();
    let (w, _) = net.shape.head();
    let layers = net.shape.layers();
    // Entries of every tensor: A and B of each layer, biases, the head.
    let probes = [layers[0].a + 3, layers[0].b + 17, layers[1].b + 5, layers[2].a + 40, layers[2].bias + 1, w + 9, net.params.len() - 2];
    for &i in &probes {
        let h = 1e-2f32;
        let orig = net.params[i];
        net.params[i] = orig + h;
        let up = loss_and_grad(&net, &b, &forward(&net, &b, &b.xs), &mut scratch);
        net.params[i] = orig - h;
        let down = loss_and_grad(&net, &b, &forward(&net, &b, &b.xs), &mut scratch);
        net.params[i] = orig;
        let numeric = (up - down) / (2.0 * f64::from(h));
        let analytic = f64::from(grad[i]);
        assert!((numeric - analytic).abs() < 2e-3 * (1.0 + numeric.abs()), "param {i}: numeric {numeric}, analytic {analytic}");
    }
}

#[test]
fn online_steps_give_the_training_forward_rows() {
    let model = tiny_model(9, 2);
    let mut rng = SplitMix64::new(4);
    let seq = sequence(&mut rng, 9, 1);
    let b = pack(std::slice::from_ref(&seq), D, 6).expect("packs");
    let mut xs = vec![0.0; b.xs.len()];
    for (s, d) in b.xs.chunks_exact(D).zip(xs.chunks_exact_mut(D)) {
        model.normalisation.apply(s, d);
    }
    for row in model.sequence(&seq.features).expect("scores") {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5, "an ensemble's rows are distributions");
    }
    let single = TcnModel { members: vec![model.members[0].clone()], ..model.clone() };
    let tr = forward(&single.members[0], &b, &xs);
    for (t, row) in single.sequence(&seq.features).expect("scores").iter().enumerate() {
        for (a, c) in row.iter().zip(&tr.probs[t * 6..(t + 1) * 6]) {
            assert!((a - c).abs() < 1e-5, "step {t}: online {a}, batch {c}");
        }
    }
}

#[test]
fn a_step_never_sees_later_windows_and_history_is_bounded() {
    let model = tiny_model(2, 1);
    let mut rng = SplitMix64::new(8);
    let seq = sequence(&mut rng, 12, 1);
    let base = model.sequence(&seq.features).expect("scores");
    let mut changed = seq.features.clone();
    changed[6] = vec![5.0; D];
    let after = model.sequence(&changed).expect("scores");
    assert_eq!(base[..6], after[..6], "rows before the change are untouched");
    assert_ne!(base[6], after[6]);
    // Window 6 is outside the receptive field of step 6 + 8.
    let mut longer = changed.clone();
    longer.extend(seq.features[..4].iter().cloned());
    let far = model.sequence(&longer).expect("scores");
    let mut reference = seq.features.clone();
    reference.extend(seq.features[..4].iter().cloned());
    let near = model.sequence(&reference).expect("scores");
    assert_eq!(far[6 + HISTORY_WINDOWS + 1], near[6 + HISTORY_WINDOWS + 1]);
}

#[test]
fn bad_windows_are_clear_errors() {
    let model = tiny_model(2, 1);
    let mut state = model.zero_state();
    let err = model.step(&mut state, &[0.0; 3]).unwrap_err().to_string();
    assert!(err.contains("3 dimensions") && err.contains("takes 16"), "{err}");
    let mut w = vec![0.0; D];
    w[2] = f32::INFINITY;
    assert!(model.step(&mut state, &w).unwrap_err().to_string().contains("feature 2 is not finite"));
}

#[test]
fn training_learns_and_is_deterministic() {
    let mut rng = SplitMix64::new(11);
    // Class 2 when the first feature is high in the last window.
    let seqs: Vec<LabelledSequence> = (0..40)
        .map(|i| {
            let label = 1 + (i % 2) as u8;
            let mut s = sequence(&mut rng, 5, label);
            for f in &mut s.features {
                f[0] = if label == 2 { 3.0 } else { -3.0 };
            }
            s
        })
        .collect();
    let cfg = TcnConfig { setting: Setting::AllNewFeatures, hidden: 8, epochs: 60, checkpoint_every: 30, ..TcnConfig::new(Setting::AllNewFeatures) };
    let mut epochs = Vec::new();
    let a = train_tcn(&cfg, "tcn", &seqs, &mut |c| {
        epochs.push(c.epoch);
        Ok(())
    })
    .expect("trains");
    assert_eq!(epochs, [30, 60]);
    let b = train_tcn(&cfg, "tcn", &seqs, &mut |_| Ok(())).expect("trains");
    assert_eq!(a, b, "same seed, same weights");
    let last = |m: &TcnModel, s: &LabelledSequence| m.sequence(&s.features).expect("scores").last().cloned().expect("row");
    let correct = seqs.iter().filter(|s| {
        let p = last(&a, s);
        let best = (0..p.len()).max_by(|&i, &j| p[i].total_cmp(&p[j])).unwrap_or(0);
        best == usize::from(s.labels[0])
    });
    assert!(correct.count() >= 38);
}

#[test]
fn the_fitter_hands_every_grid_point_checkpoint_as_a_candidate() {
    use crate::paper::Fitter;
    let mut rng = SplitMix64::new(12);
    let seqs: Vec<LabelledSequence> = (0..10).map(|i| sequence(&mut rng, 4, 1 + (i % 5) as u8)).collect();
    let point = |hidden| TcnConfig { hidden, epochs: 2, checkpoint_every: 1, ..TcnConfig::new(Setting::All) };
    let fitter = super::fitter::TcnFitter { name: "tcn".into(), grid: vec![point(4), point(8)] };
    let mut labels = Vec::new();
    fitter
        .fit(Setting::AllNewFeatures, &seqs, 1, &mut |label, model| {
            assert_eq!(model.setting(), Setting::AllNewFeatures, "the fold's setting, not the grid's");
            labels.push(label.to_string());
            Ok(crate::paper::Verdict::CONTINUE)
        })
        .expect("fits");
    assert_eq!(labels, ["hidden 4 lr 0.005 epoch 1", "hidden 4 lr 0.005 epoch 2", "hidden 8 lr 0.005 epoch 1", "hidden 8 lr 0.005 epoch 2"]);
    let empty = super::fitter::TcnFitter { name: "tcn".into(), grid: vec![] };
    assert!(empty.fit(Setting::All, &seqs, 1, &mut |_, _| Ok(crate::paper::Verdict::CONTINUE)).unwrap_err().to_string().contains("empty hyper-parameter grid"));
}
