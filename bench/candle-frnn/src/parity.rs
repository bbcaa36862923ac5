//! `candle-frnn parity` (feature `parity`): the candle network against b4c's
//! own (`anticipator::model`), in one process.
//!
//! 1. Forward: the shipped `anticipator/models/f-rnn-el.safetensors` loaded
//!    by both; one stream of windows through `SequenceModel::sequence` and through the
//!    candle step; the largest difference of the output probabilities.
//! 2. Training: a fresh F-RNN-EL of the `all` setting (`Net::init`, seed 1);
//!    a batch of sequences of mixed lengths (so left padding and the mask
//!    are exercised); the exponential loss and its gradient from b4c's
//!    hand-written BPTT (`train::loss_and_gradient`) and from candle's
//!    autodiff.
//! 3. The real `all` fold 1 (when the data is there): how many of its
//!    training sequences are padded, i.e. whether the benchmark's unpadded
//!    random data has the right shape.

use std::path::PathBuf;

use anticipator::model::{load, ModelKind, Net};
use anticipator::setting::Setting;
use anticipator::train::data::LabelledSequence;
use anticipator::sequence_model::SequenceModel;
use anticipator::train::loss_and_gradient;
use anyhow::Result;
use candle_core::{Device, Tensor};
use serde_json::{json, Value};

use crate::model::{Batch, Params, Shape, SplitMix64, Stream};

fn our_shape(s: &anticipator::model::Shape) -> Shape {
    Shape { lstm_in: s.lstm_in(), outside: s.outside_dims, hidden: s.hidden, fusion: s.fusion, outputs: s.outputs }
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).fold(0.0, f64::max)
}

fn default_model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../anticipator/models/f-rnn-el.safetensors")
}

pub fn run(args: &[String]) -> Result<Value> {
    let dev = Device::Cpu;
    let path = args
        .iter()
        .position(|a| a == "--model")
        .and_then(|k| args.get(k + 1))
        .map(PathBuf::from)
        .unwrap_or_else(default_model);

    // 1. Forward, the shipped model.
    let ours = load(&path)?;
    let theirs = Params::load_b4c(&path, &dev)?.frozen();
    let d = ours.card().shape.input_dims;
    let mut rng = SplitMix64::new(3);
    let steps = 40;
    let seq: Vec<Vec<f32>> = (0..steps).map(|_| (0..d).map(|_| (rng.uniform() * 2.0 - 0.5) as f32).collect()).collect();
    let ours_p = ours.sequence(&seq)?;
    let mut stream = Stream::default();
    let mut x_norm = vec![0.0f32; d];
    let mut fwd_diff = 0.0f64;
    let mut sample = Vec::new();
    for (k, x) in seq.iter().enumerate() {
        match &ours.card().normalisation {
            Some(n) => n.apply(x, &mut x_norm),
            None => x_norm.copy_from_slice(x),
        }
        let p = theirs.step(&mut stream, &x_norm, &dev)?;
        fwd_diff = fwd_diff.max(max_abs_diff(&p, &ours_p[k]));
        if k == steps - 1 {
            sample = vec![json!(ours_p[k]), json!(p)];
        }
    }

    // 2. Loss and gradient of a fresh F-RNN-EL on mixed-length sequences.
    let shape_b4c = ModelKind::FRnnEl.shape(Setting::All);
    let net = Net::init(shape_b4c, 1);
    let shape = our_shape(&shape_b4c);
    let (n, t_max, dims) = (96usize, 7usize, shape.input_dims());
    let k = (shape.outputs - 1) as u64;
    let seqs: Vec<LabelledSequence> = (0..n)
        .map(|i| {
            let len = 3 + i % (t_max - 2);
            let label = 1 + (rng.next_u64() % k) as u8;
            LabelledSequence {
                features: (0..len).map(|_| (0..dims).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect()).collect(),
                labels: vec![label; len],
            }
        })
        .collect();
    let (our_loss, our_grad) = loss_and_gradient(&net, &seqs, Setting::All, true)?;
    // Left-pad to t_max, time-major, as b4c's SeqSet.
    let mut xs = vec![0.0f32; t_max * n * dims];
    let mut mask = vec![0.0f32; t_max * n];
    for (i, s) in seqs.iter().enumerate() {
        let offset = t_max - s.features.len();
        for (j, f) in s.features.iter().enumerate() {
            let step = offset + j;
            xs[(step * n + i) * dims..(step * n + i + 1) * dims].copy_from_slice(f);
            mask[step * n + i] = 1.0;
        }
    }
    let labels: Vec<u8> = seqs.iter().map(|s| s.labels[0]).collect();
    let params = Params::from_flat(shape, net.params(), &dev)?;
    let batch = Batch::pack(&shape, &xs, &mask, &labels, t_max, n, true, &dev)?;
    let l = crate::model::loss(&params, &batch)?;
    let grads = l.backward()?;
    let mut candle_grad = Vec::with_capacity(our_grad.len());
    for (idx, v) in params.vars().iter().enumerate() {
        let g = grads.get(v).ok_or_else(|| anyhow::anyhow!("no gradient for tensor {idx}"))?;
        let g: Tensor = params.to_b4c(idx, g)?;
        candle_grad.extend(g.flatten_all()?.to_vec1::<f32>()?);
    }
    let candle_loss = f64::from(l.to_scalar::<f32>()?);
    let grad_max = our_grad.iter().map(|g| f64::from(g.abs())).fold(0.0, f64::max);
    let grad_diff = max_abs_diff(&our_grad, &candle_grad);
    let per_tensor: Vec<Value> = shape
        .tensors()
        .iter()
        .scan(0usize, |off, (name, r, c)| {
            let range = *off..*off + r * c;
            *off += r * c;
            let m = our_grad[range.clone()].iter().map(|g| f64::from(g.abs())).fold(0.0, f64::max);
            Some(json!({"tensor": name, "max_abs_grad": m, "max_abs_diff": max_abs_diff(&our_grad[range.clone()], &candle_grad[range])}))
        })
        .collect();

    // 3. Padding in the real fold, when the data is there.
    let real = real_fold_padding();

    let forward_ok = fwd_diff < 1e-5;
    let grad_ok = grad_diff <= 1e-4 * grad_max.max(1e-12) && (our_loss - candle_loss).abs() < 1e-5 * our_loss.abs().max(1.0);
    Ok(json!({
        "parity": forward_ok && grad_ok,
        "forward": {
            "model": path.display().to_string(),
            "windows": steps,
            "max_abs_prob_diff": fwd_diff,
            "last_window_probs_b4c_candle": sample,
            "ok": forward_ok,
        },
        "loss_and_gradient": {
            "model": "f-rnn-el, all setting, Net::init seed 1",
            "sequences": n,
            "lengths": "3..=7, left-padded to 7",
            "loss_b4c": our_loss,
            "loss_candle": candle_loss,
            "max_abs_grad": grad_max,
            "max_abs_grad_diff": grad_diff,
            "per_tensor": per_tensor,
            "ok": grad_ok,
        },
        "real_all_fold_1": real,
    }))
}

fn real_fold_padding() -> Value {
    let root = std::env::var_os("B4C_DATA").map(PathBuf::from).or_else(|| {
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        here.ancestors().map(|a| a.join("shared/data/brain4cars")).find(|p| p.is_dir())
    });
    let Some(root) = root else { return json!("data not found") };
    let dir = root.join("folds/all/fold_1");
    match anticipator::import::fold_pickle::read_fold(&dir) {
        Ok(fold) => {
            let seqs = &fold.train.sequences;
            let t = seqs.iter().map(|s| s.unpadded().features.len()).max().unwrap_or(0);
            let padded = seqs.iter().filter(|s| s.unpadded().features.len() < t).count();
            let real_steps: usize = seqs.iter().map(|s| s.unpadded().features.len()).sum();
            json!({"sequences": seqs.len(), "steps": t, "padded_sequences": padded, "real_steps": real_steps, "all_steps": t * seqs.len()})
        }
        Err(e) => json!(format!("{}: {e}", dir.display())),
    }
}
