//! The hand-written BPTT against central finite differences of the loss,
//! for both architectures and both losses, on a small network and batch
//! with padded sequences (so the masking is checked too).

use anticipator::train::data::LabelledSequence;
use anticipator::model::net::{Arch, Net, Shape};
use anticipator::rng::SplitMix64;
use anticipator::setting::Setting;
use anticipator::train::loss_and_gradient;

fn sequences(d: usize, n: usize, t: usize, seed: u64) -> Vec<LabelledSequence> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            // Left-padded like the published train folds: 0..=2 padding steps.
            let pad = i % 3;
            let label = 1 + (i % 3) as u8;
            let features = (0..t)
                .map(|k| {
                    if k < pad {
                        vec![0.0; d]
                    } else {
                        (0..d).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect()
                    }
                })
                .collect();
            let labels = (0..t).map(|k| if k < pad { 0 } else { label }).collect();
            LabelledSequence { features, labels }
        })
        .collect()
}

fn check(arch: Arch, exponential: bool) {
    let shape = Shape { arch, input_dims: 7, outside_dims: 4, hidden: 5, fusion: 4, outputs: 4 };
    let mut net = Net::init(shape, 11);
    // Larger weights than Glorot so that every gate is in its curved range.
    for (i, p) in net.params_mut().iter_mut().enumerate() {
        *p = *p * 2.0 + 0.05 * ((i % 7) as f32 - 3.0);
    }
    let seqs = sequences(7, 9, 5, 3);
    let (_, grad) = loss_and_gradient(&net, &seqs, Setting::Lane, exponential).unwrap();
    let loss_at = |net: &Net| loss_and_gradient(net, &seqs, Setting::Lane, exponential).unwrap().0;
    let eps = 2e-3f32;
    let mut worst = 0.0f64;
    let mut checked = 0;
    for i in 0..grad.len() {
        let mut plus = net.clone();
        plus.params_mut()[i] += eps;
        let mut minus = net.clone();
        minus.params_mut()[i] -= eps;
        let numeric = (loss_at(&plus) - loss_at(&minus)) / (2.0 * f64::from(eps));
        let analytic = f64::from(grad[i]);
        // f32 losses: the difference quotient carries ~1e-4 of rounding.
        let err = (numeric - analytic).abs() / (analytic.abs() + numeric.abs()).max(2e-2);
        worst = worst.max(err);
        checked += 1;
        assert!(err < 2e-2, "{arch:?} exp={exponential} param {i}: analytic {analytic}, numeric {numeric}");
    }
    assert_eq!(checked, shape.param_count());
    eprintln!("{arch:?} exponential={exponential}: {checked} parameters, worst relative error {worst:.2e}");
}

#[test]
fn fusion_exponential_loss_gradient_matches_finite_differences() {
    check(Arch::Fusion, true);
}

#[test]
fn fusion_uniform_loss_gradient_matches_finite_differences() {
    check(Arch::Fusion, false);
}

#[test]
fn simple_rnn_gradient_matches_finite_differences() {
    check(Arch::Simple, false);
}

#[test]
fn padding_steps_contribute_nothing() {
    // A sequence with padding gives the same loss and gradient as the same
    // sequence without it.
    let shape = Shape { arch: Arch::Fusion, input_dims: 7, outside_dims: 4, hidden: 5, fusion: 4, outputs: 4 };
    let net = Net::init(shape, 5);
    let padded = sequences(7, 3, 6, 9);
    let unpadded: Vec<LabelledSequence> = padded.iter().map(LabelledSequence::unpadded).collect();
    let (la, ga) = loss_and_gradient(&net, &padded, Setting::Lane, true).unwrap();
    let (lb, gb) = loss_and_gradient(&net, &unpadded, Setting::Lane, true).unwrap();
    assert!((la - lb).abs() < 1e-6 * la.abs().max(1.0), "{la} vs {lb}");
    for (a, b) in ga.iter().zip(&gb) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}
