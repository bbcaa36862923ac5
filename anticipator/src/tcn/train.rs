//! Training the TCN: full-batch Adam on the exponential loss of F-RNN-EL,
//! deterministic for a seed (single-threaded sgemm, fixed order).
//!
//! The training folds hold each event and its prefixes. A causal network's
//! row `t` of an event is its row `t` of every prefix that holds step `t`,
//! so the prefixes are folded into their event as per-step loss weights:
//! the same loss, bit for bit the same targets, about five times less work.

use std::collections::BTreeMap;

use super::gemm::{gemm, Mat};
use super::{softmax, TcnModel, TcnNet, TcnShape};
use crate::model::Normalisation;
use crate::setting::Setting;
use crate::train::data::LabelledSequence;

/// Hyper-parameters of one TCN run.
#[derive(Debug, Clone, PartialEq)]
pub struct TcnConfig {
    pub setting: Setting,
    pub hidden: usize,
    pub epochs: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub clip_norm: f64,
    pub seed: u64,
    /// Ensemble members, seeds `seed`, `seed + 1`, ...
    pub members: usize,
    pub checkpoint_every: usize,
}

impl TcnConfig {
    pub fn new(setting: Setting) -> TcnConfig {
        TcnConfig {
            setting,
            hidden: 32,
            epochs: 300,
            learning_rate: 5e-3,
            weight_decay: 1e-4,
            clip_norm: 5.0,
            seed: 1,
            members: 1,
            checkpoint_every: 25,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TcnTrainError {
    #[error("no training sequences")]
    Empty,
    #[error("training sequence {index}: {problem}")]
    BadSequence { index: usize, problem: String },
    #[error("the loss became non-finite at epoch {epoch}: lower the learning rate")]
    Diverged { epoch: usize },
    #[error("{0}")]
    Callback(String),
}

/// Distinct events start-aligned as `[t, n, d]` rows (time-major), with
/// per-row loss weights (0 past an event's end) and one label per event.
#[derive(Debug)]
pub(crate) struct Batch {
    pub t: usize,
    pub n: usize,
    pub xs: Vec<f32>,
    pub weights: Vec<f32>,
    pub labels: Vec<u8>,
}

/// Weight of step `step` in a sequence of `len` steps under the
/// exponential loss, `exp(-(len - 1 - step))`.
fn exp_weight(len: usize, step: usize) -> f64 {
    (-((len - 1 - step) as f64)).exp()
}

/// Folds prefixes into their events and packs them; the weights hold the
/// `1 / sequences` of the mean loss per training sequence.
pub(crate) fn pack(seqs: &[LabelledSequence], d: usize, outputs: usize) -> Result<Batch, TcnTrainError> {
    if seqs.is_empty() {
        return Err(TcnTrainError::Empty);
    }
    let mut unpadded: Vec<(usize, LabelledSequence)> = Vec::with_capacity(seqs.len());
    for (index, s) in seqs.iter().enumerate() {
        let u = s.unpadded();
        let bad = |problem: String| TcnTrainError::BadSequence { index, problem };
        let Some(&label) = u.labels.last() else { return Err(bad("no real (non-padding) step".into())) };
        if u.labels.iter().any(|&l| l != label) || usize::from(label) >= outputs {
            return Err(bad(format!("labels {:?} are not one class of 1..{outputs}", u.labels)));
        }
        if let Some((k, f)) = u.features.iter().enumerate().find(|(_, f)| f.len() != d || f.iter().any(|v| !v.is_finite())) {
            return Err(bad(format!("step {k} has {} features (expected {d}) or a non-finite one", f.len())));
        }
        unpadded.push((index, u));
    }
    // Longest first, so each prefix meets its event before itself.
    unpadded.sort_by_key(|(i, s)| (std::cmp::Reverse(s.len()), *i));
    let bits = |f: &[f32]| f.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
    let mut by_start: BTreeMap<(u8, Vec<u32>), Vec<usize>> = BTreeMap::new();
    let mut events: Vec<(&LabelledSequence, Vec<f64>)> = Vec::new();
    for (_, s) in &unpadded {
        let label = s.labels[0];
        let key = (label, bits(&s.features[0]));
        let candidates = by_start.entry(key).or_default();
        let base = candidates.iter().copied().find(|&e| {
            let full = events[e].0;
            full.features[..s.len()].iter().zip(&s.features).all(|(a, b)| bits(a) == bits(b))
        });
        let e = match base {
            Some(e) => e,
            None => {
                events.push((s, vec![0.0; s.len()]));
                candidates.push(events.len() - 1);
                events.len() - 1
            }
        };
        for (step, w) in events[e].1.iter_mut().enumerate().take(s.len()) {
            *w += exp_weight(s.len(), step);
        }
    }
    let t = events.iter().map(|(s, _)| s.len()).max().unwrap_or(0);
    let n = events.len();
    let scale = 1.0 / seqs.len() as f64;
    let mut xs = vec![0.0f32; t * n * d];
    let mut weights = vec![0.0f32; t * n];
    let mut labels = Vec::with_capacity(n);
    for (i, (s, w)) in events.iter().enumerate() {
        for (step, f) in s.features.iter().enumerate() {
            xs[(step * n + i) * d..(step * n + i + 1) * d].copy_from_slice(f);
            weights[step * n + i] = (w[step] * scale) as f32;
        }
        labels.push(s.labels[0]);
    }
    Ok(Batch { t, n, xs, weights, labels })
}

/// The activations of one full-batch forward pass.
#[derive(Default)]
pub(crate) struct Trace {
    /// Each layer's input (`inputs[0]` the normalised features) and the
    /// last layer's output, `[t * n, width]`.
    pub inputs: Vec<Vec<f32>>,
    /// Pre-activations per layer.
    pub z: Vec<Vec<f32>>,
    /// Softmax rows `[t * n, outputs]`.
    pub probs: Vec<f32>,
}

/// Forward over a batch; the rows of step `s` read rows of step `s - d`
/// (zero before the first step), i.e. rows `d * n` earlier.
pub(crate) fn forward(net: &TcnNet, b: &Batch, xs: &[f32]) -> Trace {
    let sh = net.shape;
    let rows = b.t * b.n;
    let h = sh.hidden;
    let p = &net.params;
    let mut tr = Trace { inputs: vec![xs.to_vec()], ..Trace::default() };
    for (index, l) in sh.layers().iter().enumerate() {
        let x = &tr.inputs[index];
        let mut z = vec![0.0f32; rows * h];
        for row in z.chunks_exact_mut(h) {
            row.copy_from_slice(&p[l.bias..l.bias + h]);
        }
        gemm(Mat::new(x, rows, l.inputs), Mat::new(&p[l.a..l.b], h, l.inputs).t(), &mut z, 1.0);
        let shift = l.dilation * b.n;
        if rows > shift {
            gemm(
                Mat::new(&x[..(rows - shift) * l.inputs], rows - shift, l.inputs),
                Mat::new(&p[l.b..l.bias], h, l.inputs).t(),
                &mut z[shift * h..],
                1.0,
            );
        }
        let out: Vec<f32> = if index == 0 {
            z.iter().map(|v| v.max(0.0)).collect()
        } else {
            z.iter().zip(x).map(|(v, r)| v.max(0.0) + r).collect()
        };
        tr.z.push(z);
        tr.inputs.push(out);
    }
    let (w, c) = sh.head();
    let o = sh.outputs;
    let mut probs = vec![0.0f32; rows * o];
    for row in probs.chunks_exact_mut(o) {
        row.copy_from_slice(&p[c..c + o]);
    }
    gemm(Mat::new(&tr.inputs[3], rows, h), Mat::new(&p[w..c], o, h).t(), &mut probs, 1.0);
    for row in probs.chunks_exact_mut(o) {
        softmax(row);
    }
    tr.probs = probs;
    tr
}

/// Weighted cross-entropy of a forward pass, and its gradient into `grad`
/// (overwritten).
pub(crate) fn loss_and_grad(net: &TcnNet, b: &Batch, tr: &Trace, grad: &mut Vec<f32>) -> f64 {
    let sh = net.shape;
    let (rows, h, o) = (b.t * b.n, sh.hidden, sh.outputs);
    let p = &net.params;
    grad.clear();
    grad.resize(p.len(), 0.0);
    let mut loss = 0.0f64;
    let mut g = vec![0.0f32; rows * o];
    for r in 0..rows {
        let w = b.weights[r];
        if w == 0.0 {
            continue;
        }
        let y = usize::from(b.labels[r % b.n]);
        let pr = &tr.probs[r * o..(r + 1) * o];
        loss -= f64::from(w) * f64::from(pr[y].max(1e-30)).ln();
        for (k, gv) in g[r * o..(r + 1) * o].iter_mut().enumerate() {
            *gv = w * (pr[k] - if k == y { 1.0 } else { 0.0 });
        }
    }
    let (wo, co) = sh.head();
    gemm(Mat::new(&g, rows, o).t(), Mat::new(&tr.inputs[3], rows, h), &mut grad[wo..co], 1.0);
    column_sums(&g, &mut grad[co..co + o]);
    let mut dh = vec![0.0f32; rows * h];
    gemm(Mat::new(&g, rows, o), Mat::new(&p[wo..co], o, h), &mut dh, 0.0);
    for (index, l) in sh.layers().iter().enumerate().rev() {
        let x = &tr.inputs[index];
        let dz: Vec<f32> = dh.iter().zip(&tr.z[index]).map(|(&d, &z)| if z > 0.0 { d } else { 0.0 }).collect();
        gemm(Mat::new(&dz, rows, h).t(), Mat::new(x, rows, l.inputs), &mut grad[l.a..l.b], 1.0);
        let shift = l.dilation * b.n;
        if rows > shift {
            gemm(
                Mat::new(&dz[shift * h..], rows - shift, h).t(),
                Mat::new(&x[..(rows - shift) * l.inputs], rows - shift, l.inputs),
                &mut grad[l.b..l.bias],
                1.0,
            );
        }
        column_sums(&dz, &mut grad[l.bias..l.bias + h]);
        if index == 0 {
            break;
        }
        // Into the layer's input: the residual path, the current-step
        // weights and, `shift` rows back, the dilated ones.
        let mut dx = dh.clone();
        gemm(Mat::new(&dz, rows, h), Mat::new(&p[l.a..l.b], h, l.inputs), &mut dx, 1.0);
        if rows > shift {
            gemm(Mat::new(&dz[shift * h..], rows - shift, h), Mat::new(&p[l.b..l.bias], h, l.inputs), &mut dx[..(rows - shift) * l.inputs], 1.0);
        }
        dh = dx;
    }
    loss
}

fn column_sums(x: &[f32], out: &mut [f32]) {
    for row in x.chunks_exact(out.len()) {
        for (o, &v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// A checkpoint handed to the hook: the epoch and the model so far.
pub struct TcnCheckpoint<'a> {
    pub epoch: usize,
    pub model: &'a TcnModel,
    pub loss: f64,
}

/// Trains a TCN ensemble; `on_checkpoint` sees every `checkpoint_every`-th
/// epoch's model and the last one, which is returned.
pub fn train_tcn(
    cfg: &TcnConfig,
    name: &str,
    sequences: &[LabelledSequence],
    on_checkpoint: &mut dyn FnMut(TcnCheckpoint) -> Result<(), TcnTrainError>,
) -> Result<TcnModel, TcnTrainError> {
    let layout = cfg.setting.feature_layout();
    let d = layout.dims();
    let outputs = cfg.setting.output_count();
    let batch = pack(sequences, d, outputs)?;
    let rows = (0..batch.t * batch.n).filter(|&r| batch.weights[r] != 0.0).map(|r| &batch.xs[r * d..(r + 1) * d]);
    let normalisation = Normalisation::fit(rows, d);
    let mut xs = vec![0.0f32; batch.xs.len()];
    for (src, dst) in batch.xs.chunks_exact(d).zip(xs.chunks_exact_mut(d)) {
        normalisation.apply(src, dst);
    }
    let shape = TcnShape { input_dims: d, hidden: cfg.hidden, outputs };
    let decay = shape.matrix_mask();
    let mut nets: Vec<TcnNet> = (0..cfg.members.max(1)).map(|k| TcnNet::init(shape, cfg.seed.wrapping_add(k as u64))).collect();
    let mut moments: Vec<(Vec<f32>, Vec<f32>)> = nets.iter().map(|n| (vec![0.0; n.params.len()], vec![0.0; n.params.len()])).collect();
    let mut grad = Vec::new();
    let model_of = |nets: &[TcnNet]| TcnModel {
        name: name.to_string(),
        setting: cfg.setting,
        layout,
        normalisation: normalisation.clone(),
        members: nets.to_vec(),
    };
    let mut last = model_of(&nets);
    for epoch in 1..=cfg.epochs {
        let mut loss = 0.0;
        for (net, (m, v)) in nets.iter_mut().zip(&mut moments) {
            let tr = forward(net, &batch, &xs);
            loss += loss_and_grad(net, &batch, &tr, &mut grad);
            adam_step(&mut net.params, &grad, m, v, &decay, cfg, epoch);
        }
        loss /= nets.len() as f64;
        if !loss.is_finite() {
            return Err(TcnTrainError::Diverged { epoch });
        }
        if epoch % cfg.checkpoint_every.max(1) == 0 || epoch == cfg.epochs {
            last = model_of(&nets);
            on_checkpoint(TcnCheckpoint { epoch, model: &last, loss })?;
        }
    }
    Ok(last)
}

/// One Adam step with decoupled weight decay and a global norm clip, as the
/// RNNs' training does.
fn adam_step(params: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32], decay: &[bool], cfg: &TcnConfig, epoch: usize) {
    let norm = grad.iter().map(|g| f64::from(*g) * f64::from(*g)).sum::<f64>().sqrt();
    let scale = if norm > cfg.clip_norm { (cfg.clip_norm / norm) as f32 } else { 1.0 };
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f32);
    let bc1 = 1.0 - b1.powi(epoch as i32);
    let bc2 = 1.0 - b2.powi(epoch as i32);
    let step = (cfg.learning_rate * bc2.sqrt() / bc1) as f32;
    let wd = (cfg.learning_rate * cfg.weight_decay) as f32;
    for i in 0..params.len() {
        let g = grad[i] * scale;
        m[i] = b1 as f32 * m[i] + (1.0 - b1 as f32) * g;
        v[i] = b2 as f32 * v[i] + (1.0 - b2 as f32) * g * g;
        if decay[i] {
            params[i] -= wd * params[i];
        }
        params[i] -= step * m[i] / (v[i].sqrt() + eps);
    }
}
