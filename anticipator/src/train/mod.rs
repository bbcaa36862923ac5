//! Training the recurrent models: full-batch BPTT with Adam, deterministic
//! for a seed.
//!
//! Determinism: weights come from a seeded SplitMix64; the batch is cut
//! into a fixed number of gradient chunks ([`CHUNKS`]) whatever the thread
//! count, each chunk's gradient is computed by one thread with a fixed
//! reduction order (single-threaded sgemm), and the chunk gradients are
//! summed in chunk order. Same seed and data, same weights, bit for bit, on
//! one machine (sgemm picks its SIMD kernel by CPU).

pub mod data;

use crate::features::FeatureLayout;
use crate::model::io::new_card;
use crate::model::net::{BackScratch, Net, Targets, Trace};
use crate::model::{Model, ModelError, ModelKind, Normalisation};
use crate::setting::Setting;
use data::{LabelledSequence, SeqSet};

/// Gradient chunks per batch; fixed so results do not depend on threads.
pub const CHUNKS: usize = 2;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("no training sequences")]
    Empty,
    #[error("sequence {index}: {problem}")]
    BadSequence { index: usize, problem: String },
    #[error("the loss became non-finite at epoch {epoch}: lower the learning rate")]
    Diverged { epoch: usize },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}")]
    Callback(String),
    /// Fine-tuning from a model of another network or setting.
    #[error("cannot start from the given model: {0}")]
    Init(String),
}

/// Hyper-parameters of one training run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    pub kind: ModelKind,
    pub setting: Setting,
    pub epochs: usize,
    pub learning_rate: f64,
    /// Decoupled (AdamW) decay on weight matrices, per epoch step.
    pub weight_decay: f64,
    /// Global gradient-norm clip.
    pub clip_norm: f64,
    pub seed: u64,
    /// Ensemble members (seeds `seed`, `seed + 1`, ...).
    pub members: usize,
    /// Standardise inputs with the training data's mean and std.
    pub normalise: bool,
    /// Call the checkpoint hook every this many epochs (and at the end).
    pub checkpoint_every: usize,
    /// Worker threads (1 or 2 useful; results do not depend on it).
    pub threads: usize,
    /// Fine-tuning: start from this model's weights and its input
    /// normalisation (the weights were fitted to that scaling) instead of
    /// seeded ones; `members` and `normalise` then follow the model. The
    /// Adam moments start fresh, as in any run of this schedule.
    pub init: Option<Model>,
}

impl TrainConfig {
    /// The defaults of each model kind (see the README for how they were
    /// chosen).
    pub fn new(kind: ModelKind, setting: Setting) -> TrainConfig {
        let plus = kind == ModelKind::FRnnElPlus;
        TrainConfig {
            kind,
            setting,
            epochs: 300,
            learning_rate: 5e-3,
            weight_decay: if plus { 1e-4 } else { 0.0 },
            clip_norm: 5.0,
            seed: 1,
            members: if plus { 3 } else { 1 },
            normalise: plus,
            checkpoint_every: 25,
            threads: 2,
            init: None,
        }
    }
}

/// A member being trained: its net, Adam moments and buffers per chunk.
struct Member {
    net: Net,
    m: Vec<f32>,
    v: Vec<f32>,
    chunks: Vec<ChunkBufs>,
}

#[derive(Default)]
struct ChunkBufs {
    trace: Trace,
    scratch: BackScratch,
    grad: Vec<f32>,
}

/// One gradient chunk of the training set.
struct Chunk {
    xs: Vec<f32>,
    mask: Vec<f32>,
    weights: Vec<f32>,
    labels: Vec<u8>,
    b: usize,
}

/// What [`train`] passes to its checkpoint hook.
pub struct Checkpoint<'a> {
    pub epoch: usize,
    pub model: &'a Model,
    /// Mean training loss per sequence at this epoch.
    pub loss: f64,
}

/// Trains a model on (padded or unpadded) labelled sequences. `on_epoch`
/// sees every epoch's loss; `on_checkpoint` every `checkpoint_every`-th
/// epoch's model and the last one. Returns the last epoch's model.
pub fn train(
    cfg: &TrainConfig,
    sequences: &[LabelledSequence],
    on_epoch: &mut dyn FnMut(usize, f64),
    on_checkpoint: &mut dyn FnMut(Checkpoint) -> Result<(), TrainError>,
) -> Result<Model, TrainError> {
    let layout: FeatureLayout = cfg.setting.feature_layout();
    let set = SeqSet::from_sequences(sequences, layout.dims(), cfg.setting.output_count())?;
    let shape = cfg.kind.shape(cfg.setting);
    let (nets, normalisation) = initial_weights(cfg, shape, &set)?;
    let chunks = make_chunks(&set, normalisation.as_ref(), cfg.kind.exponential_loss());
    let mut members: Vec<Member> = nets
        .into_iter()
        .map(|net| {
            let n = net.params().len();
            Member { net, m: vec![0.0; n], v: vec![0.0; n], chunks: (0..CHUNKS).map(|_| ChunkBufs::default()).collect() }
        })
        .collect();
    let decay_mask = decay_mask(&shape);
    let mut card = new_card(cfg.kind, cfg.setting, shape, cfg.seed);
    card.normalisation = normalisation;
    card.training.optimizer = "adam(0.9, 0.999, 1e-8) full batch, decoupled weight decay, grad-norm clip".into();
    if cfg.init.is_some() {
        card.training.optimizer.push_str("; fine-tuned from given weights");
    }
    card.training.learning_rate = cfg.learning_rate;
    card.training.weight_decay = cfg.weight_decay;
    card.training.epochs = cfg.epochs;
    card.training.loss = if cfg.kind.exponential_loss() { "exponential: sum_t exp(-(T-1-t)) * CE_t" } else { "uniform: sum_t CE_t" }.into();
    card.training.train_sequences = set.n;
    card.training.chunks = CHUNKS;
    let mut last = None;
    for epoch in 1..=cfg.epochs {
        let mut loss = 0.0;
        for member in &mut members {
            loss += epoch_step(member, &chunks, cfg, &decay_mask, epoch);
        }
        loss /= members.len() as f64;
        if !loss.is_finite() {
            return Err(TrainError::Diverged { epoch });
        }
        on_epoch(epoch, loss);
        if epoch % cfg.checkpoint_every.max(1) == 0 || epoch == cfg.epochs {
            let mut c = card.clone();
            c.training.selected_epoch = epoch;
            let model = Model::new(c, members.iter().map(|m| m.net.clone()).collect())?;
            on_checkpoint(Checkpoint { epoch, model: &model, loss })?;
            last = Some(model);
        }
    }
    match last {
        Some(m) => Ok(m),
        None => {
            // Zero epochs: the initial weights.
            Ok(Model::new(card, members.into_iter().map(|m| m.net).collect())?)
        }
    }
}

/// The members' starting weights and the input normalisation: seeded
/// ones, or a copy of `cfg.init`'s, which must be of the network this run
/// trains.
fn initial_weights(cfg: &TrainConfig, shape: crate::model::Shape, set: &SeqSet) -> Result<(Vec<Net>, Option<Normalisation>), TrainError> {
    let Some(init) = &cfg.init else {
        let nets = (0..cfg.members.max(1)).map(|k| Net::init(shape, cfg.seed.wrapping_add(k as u64))).collect();
        return Ok((nets, cfg.normalise.then(|| set.fit_normalisation())));
    };
    let card = init.card();
    if card.kind != cfg.kind || card.setting != cfg.setting || card.shape != shape {
        return Err(TrainError::Init(format!(
            "it is a {} of the {} setting ({} parameters); this run trains a {} of the {} setting ({} parameters)",
            card.kind,
            card.setting,
            card.shape.param_count(),
            cfg.kind,
            cfg.setting,
            shape.param_count()
        )));
    }
    Ok((init.members().to_vec(), card.normalisation.clone()))
}

/// Which parameters weight decay applies to: the matrices, not biases.
fn decay_mask(shape: &crate::model::Shape) -> Vec<bool> {
    let mut mask = vec![false; shape.param_count()];
    for t in shape.tensors() {
        if t.rows > 1 {
            mask[t.range()].iter_mut().for_each(|m| *m = true);
        }
    }
    mask
}

/// Splits the set into [`CHUNKS`] contiguous row ranges, normalised, with
/// per-step loss weights that already hold the `1 / N` of the mean.
///
/// Within a chunk the sequences go longest first (stable): the set is
/// left-padded, so at every step the padding rows are then the tail, which
/// the network skips (`Net::step`), about an eighth of the work on the
/// published folds.
fn make_chunks(set: &SeqSet, norm: Option<&Normalisation>, exponential: bool) -> Vec<Chunk> {
    let (t, n, d) = (set.t, set.n, set.d);
    let mut out = Vec::with_capacity(CHUNKS);
    for c in 0..CHUNKS {
        let (lo, hi) = (c * n / CHUNKS, (c + 1) * n / CHUNKS);
        let b = hi - lo;
        let real_steps = |row: usize| (0..t).filter(|&step| set.mask[step * n + row] != 0.0).count();
        let mut rows: Vec<usize> = (lo..hi).collect();
        rows.sort_by_key(|&row| std::cmp::Reverse(real_steps(row)));
        let mut xs = vec![0.0f32; t * b * d];
        let mut mask = vec![0.0f32; t * b];
        let mut weights = vec![0.0f32; t * b];
        for step in 0..t {
            let w_t = if exponential { (-((t - 1 - step) as f64)).exp() } else { 1.0 };
            for (i, &row) in rows.iter().enumerate() {
                let src = &set.xs[(step * n + row) * d..(step * n + row + 1) * d];
                let dst = &mut xs[(step * b + i) * d..(step * b + i + 1) * d];
                match norm {
                    Some(nm) => nm.apply(src, dst),
                    None => dst.copy_from_slice(src),
                }
                let m = set.mask[step * n + row];
                mask[step * b + i] = m;
                weights[step * b + i] = (f64::from(m) * w_t / n as f64) as f32;
            }
        }
        let labels = rows.iter().map(|&row| set.labels[row]).collect();
        out.push(Chunk { xs, mask, weights, labels, b });
    }
    out
}

/// Loss and gradient of one chunk into its buffers.
fn chunk_grad(net: &Net, chunk: &Chunk, bufs: &mut ChunkBufs, t: usize) -> f64 {
    bufs.grad.clear();
    bufs.grad.resize(net.params().len(), 0.0);
    if chunk.b == 0 {
        return 0.0;
    }
    net.forward(&chunk.xs, &chunk.mask, t, chunk.b, &mut bufs.trace);
    let targets = Targets { mask: &chunk.mask, weights: &chunk.weights, labels: &chunk.labels };
    let loss = net.loss(&bufs.trace, &targets);
    net.backward(&bufs.trace, &targets, &mut bufs.grad, &mut bufs.scratch);
    loss
}

/// One full-batch Adam step of one member; returns its loss.
fn epoch_step(member: &mut Member, chunks: &[Chunk], cfg: &TrainConfig, decay: &[bool], epoch: usize) -> f64 {
    let t = if chunks.is_empty() { 0 } else { chunks[0].mask.len() / chunks[0].b.max(1) };
    let net = &member.net;
    let losses: Vec<f64> = if cfg.threads >= 2 {
        std::thread::scope(|s| {
            let mut bufs = member.chunks.iter_mut();
            let first = bufs.next();
            let handles: Vec<_> = bufs
                .zip(chunks.iter().skip(1))
                .map(|(b, c)| s.spawn(move || chunk_grad(net, c, b, t)))
                .collect();
            let mut out = vec![first.map_or(0.0, |b| chunk_grad(net, &chunks[0], b, t))];
            for h in handles {
                // A panicking worker is a bug; surface it as a NaN loss,
                // which the caller reports as divergence.
                out.push(h.join().unwrap_or(f64::NAN));
            }
            out
        })
    } else {
        member.chunks.iter_mut().zip(chunks).map(|(b, c)| chunk_grad(net, c, b, t)).collect()
    };
    // Sum the chunk gradients in chunk order.
    let (first, rest) = member.chunks.split_at_mut(1);
    let grad = &mut first[0].grad;
    for other in rest.iter() {
        for (g, &o) in grad.iter_mut().zip(&other.grad) {
            *g += o;
        }
    }
    let norm = grad.iter().map(|g| f64::from(*g) * f64::from(*g)).sum::<f64>().sqrt();
    let scale = if norm > cfg.clip_norm { (cfg.clip_norm / norm) as f32 } else { 1.0 };
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let lr = cfg.learning_rate;
    let bc1 = 1.0 - b1.powi(epoch as i32);
    let bc2 = 1.0 - b2.powi(epoch as i32);
    let step = (lr * bc2.sqrt() / bc1) as f32;
    let wd = (lr * cfg.weight_decay) as f32;
    let params = member.net.params_mut();
    for i in 0..params.len() {
        let g = grad[i] * scale;
        member.m[i] = b1 as f32 * member.m[i] + (1.0 - b1 as f32) * g;
        member.v[i] = b2 as f32 * member.v[i] + (1.0 - b2 as f32) * g * g;
        if decay[i] {
            params[i] -= wd * params[i];
        }
        params[i] -= step * member.m[i] / (member.v[i].sqrt() + eps as f32);
    }
    losses.iter().sum()
}

/// The loss and gradient of a model's first member over a set of
/// sequences, for gradient checks and diagnostics: `(loss, flat grad)`.
pub fn loss_and_gradient(
    net: &Net,
    sequences: &[LabelledSequence],
    setting: Setting,
    exponential: bool,
) -> Result<(f64, Vec<f32>), TrainError> {
    let set = SeqSet::from_sequences(sequences, net.shape().input_dims, setting.output_count())?;
    let chunks = make_chunks(&set, None, exponential);
    let mut total = 0.0;
    let mut grad = vec![0.0f32; net.params().len()];
    for c in &chunks {
        let mut bufs = ChunkBufs::default();
        total += chunk_grad(net, c, &mut bufs, set.t);
        for (g, o) in grad.iter_mut().zip(&bufs.grad) {
            *g += o;
        }
    }
    Ok((total, grad))
}
