//! F-RNN-EL in candle, with candle's autodiff doing the backward pass.
//!
//! The same network as `anticipator/src/model/net.rs` (Arch::Fusion):
//! - an LSTM of `hidden` units (sigmoid gates, tanh cell, no peepholes; gate
//!   columns `[input, forget, cell, output]`) on the face dimensions, i.e.
//!   all but the last `outside` of the D input dimensions;
//! - a tanh fusion layer of `fusion` units on `[h; outside]`;
//! - a softmax over K + 1 outputs (padding output first).
//!
//! Matrices are `[inputs, outputs]` (row-major, `x W`), the tensor names and
//! shapes are those of the b4c safetensors files (`lstm.w_x`, `lstm.w_h`,
//! `lstm.b`, `fusion.w`, `fusion.b`, `out.w`, `out.b`), so a shipped model
//! loads as is.
//!
//! Training loss (train/mod.rs `make_chunks` + `Net::loss`): for sequences
//! left-padded to T steps with a mask (1 on real steps),
//! `sum_t sum_i w[t,i] * -log p_t[i][label_i]` with
//! `w[t,i] = mask[t,i] * exp(-(T-1-t)) / N` (the exponential loss of
//! F-RNN-EL). A padding step keeps a zero state (`c = 0`, hence `h = 0`).

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Result, Tensor, Var, D};
use candle_nn::ops::{log_softmax, sigmoid, softmax_last_dim};

/// The sizes of the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// Face dimensions, the LSTM's input.
    pub lstm_in: usize,
    /// Outside dimensions (the last ones of a feature vector).
    pub outside: usize,
    pub hidden: usize,
    pub fusion: usize,
    /// K + 1.
    pub outputs: usize,
}

impl Shape {
    /// The `all` setting: Face13 features (9 face + 4 outside), 5 maneuvers
    /// + the padding output; LSTM 64, fusion 64 (anticipator/src/model/mod.rs).
    pub const ALL: Shape = Shape { lstm_in: 9, outside: 4, hidden: 64, fusion: 64, outputs: 6 };

    pub fn input_dims(&self) -> usize {
        self.lstm_in + self.outside
    }

    /// `(name, rows, cols)` in the order of b4c's flat parameter vector;
    /// biases have one row (stored 1-D).
    pub fn tensors(&self) -> Vec<(&'static str, usize, usize)> {
        let g = 4 * self.hidden;
        vec![
            ("lstm.w_x", self.lstm_in, g),
            ("lstm.w_h", self.hidden, g),
            ("lstm.b", 1, g),
            ("fusion.w", self.hidden + self.outside, self.fusion),
            ("fusion.b", 1, self.fusion),
            ("out.w", self.fusion, self.outputs),
            ("out.b", 1, self.outputs),
        ]
    }

    pub fn param_count(&self) -> usize {
        self.tensors().iter().map(|(_, r, c)| r * c).sum()
    }
}

/// SplitMix64, as b4c's `rng.rs` (same constants), for weights and data.
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Swaps the last two gate blocks of the columns of a `[.., 4H]` tensor:
/// b4c's `[i, f, g, o]` <-> the `[i, f, o, g]` kept here, so that the three
/// sigmoid gates are one contiguous block (one op instead of three). An
/// involution: the same call maps back.
pub fn swap_go(t: &Tensor, hidden: usize) -> Result<Tensor> {
    let last = t.rank() - 1;
    Tensor::cat(&[&t.narrow(last, 0, 2 * hidden)?, &t.narrow(last, 3 * hidden, hidden)?, &t.narrow(last, 2 * hidden, hidden)?], last)
}

/// The trainable parameters, as candle variables. `w_x`, `w_h` and `b`
/// hold their gate columns as `[i, f, o, g]` (see [`swap_go`]); loading and
/// [`Params::to_b4c`] convert.
pub struct Params {
    pub shape: Shape,
    pub w_x: Var,
    pub w_h: Var,
    pub b: Var,
    pub fusion_w: Var,
    pub fusion_b: Var,
    pub out_w: Var,
    pub out_b: Var,
}

impl Params {
    /// From b4c's flat parameter vector (the order of [`Shape::tensors`]).
    pub fn from_flat(shape: Shape, flat: &[f32], dev: &Device) -> Result<Params> {
        assert_eq!(flat.len(), shape.param_count(), "flat parameter count");
        let mut off = 0;
        let mut vars = Vec::new();
        for (_, rows, cols) in shape.tensors() {
            let n = rows * cols;
            let mut t = if rows == 1 {
                Tensor::from_slice(&flat[off..off + n], cols, dev)?
            } else {
                Tensor::from_slice(&flat[off..off + n], (rows, cols), dev)?
            };
            if cols == 4 * shape.hidden {
                t = swap_go(&t, shape.hidden)?;
            }
            vars.push(Var::from_tensor(&t)?);
            off += n;
        }
        let mut it = vars.into_iter();
        let mut next = || it.next().expect("seven tensors");
        Ok(Params {
            shape,
            w_x: next(),
            w_h: next(),
            b: next(),
            fusion_w: next(),
            fusion_b: next(),
            out_w: next(),
            out_b: next(),
        })
    }

    /// Glorot-uniform matrices, zero biases but the forget gate's (1), as
    /// `Net::init` does (the values do not matter for timing).
    pub fn init(shape: Shape, seed: u64, dev: &Device) -> Result<Params> {
        let mut rng = SplitMix64::new(seed);
        let mut flat = Vec::with_capacity(shape.param_count());
        for (name, rows, cols) in shape.tensors() {
            let limit = (6.0 / (rows + cols) as f64).sqrt();
            for k in 0..rows * cols {
                flat.push(if rows == 1 {
                    if name == "lstm.b" && (shape.hidden..2 * shape.hidden).contains(&k) { 1.0 } else { 0.0 }
                } else {
                    ((rng.uniform() * 2.0 - 1.0) * limit) as f32
                });
            }
        }
        Params::from_flat(shape, &flat, dev)
    }

    /// Member `m0` of a b4c safetensors model file.
    pub fn load_b4c(path: &Path, dev: &Device) -> Result<Params> {
        let tensors: HashMap<String, Tensor> = candle_core::safetensors::load(path, dev)?;
        let get = |name: &str| -> Result<Tensor> {
            tensors
                .get(&format!("m0.{name}"))
                .cloned()
                .ok_or_else(|| candle_core::Error::Msg(format!("{}: no tensor m0.{name}", path.display())))
        };
        let w_x = get("lstm.w_x")?;
        let fusion_w = get("fusion.w")?;
        let out_w = get("out.w")?;
        let (lstm_in, g) = w_x.dims2()?;
        let (head_in, fusion) = fusion_w.dims2()?;
        let (_, outputs) = out_w.dims2()?;
        let hidden = g / 4;
        let shape = Shape { lstm_in, outside: head_in - hidden, hidden, fusion, outputs };
        let v = |t: Tensor| Var::from_tensor(&t);
        let gates = |t: Tensor| -> Result<Var> { Var::from_tensor(&swap_go(&t, hidden)?) };
        Ok(Params {
            shape,
            w_x: gates(w_x)?,
            w_h: gates(get("lstm.w_h")?)?,
            b: gates(get("lstm.b")?)?,
            fusion_w: v(fusion_w)?,
            fusion_b: v(get("fusion.b")?)?,
            out_w: v(out_w)?,
            out_b: v(get("out.b")?)?,
        })
    }

    pub fn vars(&self) -> Vec<Var> {
        vec![
            self.w_x.clone(),
            self.w_h.clone(),
            self.b.clone(),
            self.fusion_w.clone(),
            self.fusion_b.clone(),
            self.out_w.clone(),
            self.out_b.clone(),
        ]
    }

    /// A tensor of this network (or its gradient) in b4c's layout, by
    /// position in [`Params::vars`].
    #[cfg_attr(not(feature = "parity"), allow(dead_code))]
    pub fn to_b4c(&self, index: usize, t: &Tensor) -> Result<Tensor> {
        if index < 3 { swap_go(t, self.shape.hidden) } else { Ok(t.clone()) }
    }

    pub fn count(&self) -> usize {
        self.vars().iter().map(|v| v.elem_count()).sum()
    }

    /// The parameters as plain (untracked) tensors, for inference.
    pub fn frozen(&self) -> Frozen {
        let d = |v: &Var| v.as_tensor().detach();
        Frozen {
            shape: self.shape,
            w_x: d(&self.w_x),
            w_h: d(&self.w_h),
            b: d(&self.b),
            fusion_w: d(&self.fusion_w),
            fusion_b: d(&self.fusion_b),
            out_w: d(&self.out_w),
            out_b: d(&self.out_b),
        }
    }
}

/// A training batch (or one gradient chunk of it), packed once like b4c's
/// `make_chunks`: time-major rows `[t * b + i]`.
pub struct Batch {
    pub t: usize,
    pub b: usize,
    /// Face inputs, one `[b, lstm_in]` tensor per step.
    pub face_steps: Vec<Tensor>,
    /// Outside inputs `[t * b, outside]`.
    pub outside: Tensor,
    /// Per step `[b, hidden]` (the `[b]` mask broadcast once, so the
    /// per-step multiply is a plain contiguous one): 1 on a real step, 0 on
    /// a padding step. `None` for a step without padding (the multiply
    /// would be by ones). Random benchmark data is unpadded unless
    /// `--pad` asks for padding.
    pub mask: Vec<Option<Tensor>>,
    /// `[t * b, outputs]`: `w[t, i] * onehot(label_i)`, so the loss is
    /// `-sum(targets * log_softmax(logits))`.
    pub targets: Tensor,
}

impl Batch {
    /// From time-major features `xs[(step * b + i) * d ..]`, a `[t, b]` mask,
    /// labels, and the total number of sequences `n_total` of the full batch
    /// (the 1/N of the mean loss).
    pub fn pack(
        shape: &Shape,
        xs: &[f32],
        mask: &[f32],
        labels: &[u8],
        t: usize,
        n_total: usize,
        exponential: bool,
        dev: &Device,
    ) -> Result<Batch> {
        let (d, lin, od, o) = (shape.input_dims(), shape.lstm_in, shape.outside, shape.outputs);
        let b = labels.len();
        assert_eq!(xs.len(), t * b * d);
        assert_eq!(mask.len(), t * b);
        let mut face = Vec::with_capacity(t * b * lin);
        let mut outside = Vec::with_capacity(t * b * od);
        for row in xs.chunks_exact(d) {
            face.extend_from_slice(&row[..lin]);
            outside.extend_from_slice(&row[lin..]);
        }
        let mut targets = vec![0.0f32; t * b * o];
        for step in 0..t {
            let w_t = if exponential { (-((t - 1 - step) as f64)).exp() } else { 1.0 };
            for i in 0..b {
                let w = (f64::from(mask[step * b + i]) * w_t / n_total as f64) as f32;
                targets[(step * b + i) * o + usize::from(labels[i])] = w;
            }
        }
        let hd = shape.hidden;
        let mask = (0..t)
            .map(|step| {
                let m = &mask[step * b..(step + 1) * b];
                if m.iter().all(|&v| v == 1.0) {
                    return Ok(None);
                }
                let wide: Vec<f32> = m.iter().flat_map(|&v| std::iter::repeat_n(v, hd)).collect();
                Tensor::from_vec(wide, (b, hd), dev).map(Some)
            })
            .collect::<Result<Vec<_>>>()?;
        let face = Tensor::from_vec(face, (t * b, lin), dev)?;
        let face_steps = (0..t).map(|step| face.narrow(0, step * b, b)?.contiguous()).collect::<Result<Vec<_>>>()?;
        Ok(Batch {
            t,
            b,
            face_steps,
            outside: Tensor::from_vec(outside, (t * b, od), dev)?,
            mask,
            targets: Tensor::from_vec(targets, (t * b, o), dev)?,
        })
    }
}

/// The weighted cross-entropy of a batch (a scalar on the autodiff graph).
/// The fusion and output layers run once over all `t * b` rows after the
/// recurrence.
pub fn loss(p: &Params, batch: &Batch) -> Result<Tensor> {
    let hd = p.shape.hidden;
    let t = batch.t;
    let mut state: Option<(Tensor, Tensor)> = None;
    let mut hs = Vec::with_capacity(t);
    for step in 0..t {
        // The face projection step by step, as b4c does. (One matmul over
        // all t * b rows, sliced per step, is slower in candle: the backward
        // of each row slice pads its gradient back to the full t * b rows:
        // 308 -> 401 CPU ms per epoch when tried.)
        let mut a = batch.face_steps[step].matmul(&p.w_x)?.broadcast_add(&p.b)?;
        if let Some((h, _)) = &state {
            a = (a + h.matmul(&p.w_h)?)?;
        }
        // Gate columns [i, f, o, g]: one sigmoid over the first three.
        let s = sigmoid(&a.narrow(1, 0, 3 * hd)?)?;
        let (i, f, o) = (s.narrow(1, 0, hd)?, s.narrow(1, hd, hd)?, s.narrow(1, 2 * hd, hd)?);
        let g = a.narrow(1, 3 * hd, hd)?.tanh()?;
        let mut c = (i * g)?;
        if let Some((_, c_prev)) = &state {
            c = ((f * c_prev)? + c)?;
        }
        // A padding step keeps a zero state (c = 0, so h = o * tanh(0) = 0).
        let c = match &batch.mask[step] {
            Some(m) => (c * m)?,
            None => c,
        };
        let h = (o * c.tanh()?)?;
        hs.push(h.clone());
        state = Some((h, c));
    }
    let h_all = Tensor::cat(&hs, 0)?;
    let z = Tensor::cat(&[&h_all, &batch.outside], 1)?;
    let e = z.matmul(&p.fusion_w)?.broadcast_add(&p.fusion_b)?.tanh()?;
    let logits = e.matmul(&p.out_w)?.broadcast_add(&p.out_b)?;
    let lsm = log_softmax(&logits, D::Minus1)?;
    (lsm * &batch.targets)?.sum_all()?.neg()
}

/// Untracked parameters for the online step.
pub struct Frozen {
    pub shape: Shape,
    pub w_x: Tensor,
    pub w_h: Tensor,
    pub b: Tensor,
    pub fusion_w: Tensor,
    pub fusion_b: Tensor,
    pub out_w: Tensor,
    pub out_b: Tensor,
}

/// One stream's recurrent state.
#[derive(Default)]
pub struct Stream {
    state: Option<(Tensor, Tensor)>,
}

impl Stream {
    pub fn reset(&mut self) {
        self.state = None;
    }
}

impl Frozen {
    /// One 0.8 s window of one stream (batch 1): features in, output
    /// probabilities out, the state advances. Counts everything an online
    /// caller pays: making the input tensors and reading the probabilities.
    pub fn step(&self, stream: &mut Stream, x: &[f32], dev: &Device) -> Result<Vec<f32>> {
        let (lin, hd) = (self.shape.lstm_in, self.shape.hidden);
        let face = Tensor::from_slice(&x[..lin], (1, lin), dev)?;
        let outside = Tensor::from_slice(&x[lin..], (1, self.shape.outside), dev)?;
        let mut a = face.matmul(&self.w_x)?;
        if let Some((h, _)) = &stream.state {
            a = (a + h.matmul(&self.w_h)?)?;
        }
        let a = a.broadcast_add(&self.b)?;
        let s = sigmoid(&a.narrow(1, 0, 3 * hd)?)?;
        let (i, f, o) = (s.narrow(1, 0, hd)?, s.narrow(1, hd, hd)?, s.narrow(1, 2 * hd, hd)?);
        let g = a.narrow(1, 3 * hd, hd)?.tanh()?;
        let mut c = (i * g)?;
        if let Some((_, c_prev)) = &stream.state {
            c = ((f * c_prev)? + c)?;
        }
        let h = (o * c.tanh()?)?;
        let z = Tensor::cat(&[&h, &outside], 1)?;
        let e = z.matmul(&self.fusion_w)?.broadcast_add(&self.fusion_b)?.tanh()?;
        let logits = e.matmul(&self.out_w)?.broadcast_add(&self.out_b)?;
        let p = softmax_last_dim(&logits)?.squeeze(0)?.to_vec1::<f32>()?;
        stream.state = Some((h, c));
        Ok(p)
    }
}

/// Random time-major inputs in the features' range, labels 1..=K, and a
/// mask with the padding of the real `all` fold 1 (1031 of its 1888
/// training sequences are shorter than 7 steps; 11501 of 13216 steps are
/// real): the first 45% of the sequences are full length, the others 6 or
/// 5 steps, left-padded (11670 real steps of 13216). `pad = false`: no
/// padding at all.
pub fn random_data(shape: &Shape, t: usize, n: usize, seed: u64, pad: bool) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
    let mut rng = SplitMix64::new(seed);
    let xs = (0..t * n * shape.input_dims()).map(|_| rng.uniform() as f32 * 2.0 - 1.0).collect();
    let mut mask = vec![1.0f32; t * n];
    if pad {
        let full = n * 857 / 1888;
        for i in full..n {
            let len = if i % 2 == 0 { t - 1 } else { t - 2 };
            for step in 0..t - len {
                mask[step * n + i] = 0.0;
            }
        }
    }
    let k = (shape.outputs - 1) as u64;
    let labels = (0..n).map(|_| 1 + (rng.next_u64() % k) as u8).collect();
    (xs, mask, labels)
}
