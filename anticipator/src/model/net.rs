//! One recurrent network: an LSTM (sigmoid gates, tanh cell, no peepholes),
//! an optional fusion layer, and a softmax over the setting's outputs.
//!
//! - `Fusion` (F-RNN): the face dimensions (all but the last
//!   `outside_dims`) go through the LSTM; `[h; outside]` goes through a
//!   tanh layer of `fusion` units, then the softmax. This is the network the
//!   reference trained for its F-RNN figures (PROTOCOL.md section 3).
//! - `Simple` (S-RNN): every dimension goes through the LSTM, whose state
//!   feeds the softmax.
//!
//! [`Net::step`] advances a batch of streams by one window; the batched
//! forward pass of training and the online anticipator both call it, so the
//! two cannot drift apart. [`Net::backward`] is back-propagation through
//! time over a forward pass that kept its activations ([`Trace`]).
//!
//! All parameters live in one flat `Vec<f32>` (see [`Shape::tensors`] for
//! the layout), so the optimiser and the gradient are plain slices.
//! Matrices are stored `[inputs, outputs]` row-major: a batch of rows times
//! the matrix is the layer.

use serde::{Deserialize, Serialize};

use super::kernels::{
    add_bias, add_column_sums, matmul, matmul_a_bt, matmul_at_b_acc, sigmoid, softmax_in_place, tanh,
};
use crate::rng::SplitMix64;

/// Which network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    /// One LSTM on the face stream, a fusion layer with the outside stream.
    Fusion,
    /// One LSTM on the concatenated streams.
    Simple,
}

/// The sizes of a network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shape {
    pub arch: Arch,
    /// D, the feature dimensions.
    pub input_dims: usize,
    /// The last `outside_dims` of the D are the outside stream.
    pub outside_dims: usize,
    /// LSTM units.
    pub hidden: usize,
    /// Fusion units (ignored by `Simple`).
    pub fusion: usize,
    /// K + 1 (padding output first).
    pub outputs: usize,
}

/// One named tensor of the flat parameter vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    pub name: &'static str,
    pub rows: usize,
    pub cols: usize,
    pub offset: usize,
}

impl TensorSpec {
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

impl Shape {
    /// Inputs of the LSTM.
    pub fn lstm_in(&self) -> usize {
        match self.arch {
            Arch::Fusion => self.input_dims - self.outside_dims,
            Arch::Simple => self.input_dims,
        }
    }

    /// Inputs of the layer after the LSTM: `[h; outside]` or `h`.
    pub fn head_in(&self) -> usize {
        match self.arch {
            Arch::Fusion => self.hidden + self.outside_dims,
            Arch::Simple => self.hidden,
        }
    }

    /// Inputs of the softmax layer.
    pub fn out_in(&self) -> usize {
        match self.arch {
            Arch::Fusion => self.fusion,
            Arch::Simple => self.hidden,
        }
    }

    /// The tensors in the order they sit in the flat vector. LSTM gate
    /// columns are `[input, forget, cell, output]`, `hidden` each.
    pub fn tensors(&self) -> Vec<TensorSpec> {
        // Every shape from outside passes `check` first, which refuses the
        // ones whose sizes overflow; the rest are built by the trainer.
        self.checked_tensors().expect("a shape whose tensor sizes overflow usize (Shape::check refuses it)")
    }

    /// [`Shape::tensors`], or `None` when a size or offset overflows
    /// `usize`: a model card can name any dimensions.
    fn checked_tensors(&self) -> Option<Vec<TensorSpec>> {
        let g = self.hidden.checked_mul(4)?;
        let fusion = self.arch == Arch::Fusion;
        let lstm_in = if fusion { self.input_dims.checked_sub(self.outside_dims)? } else { self.input_dims };
        let mut list: Vec<(&'static str, usize, usize)> =
            vec![("lstm.w_x", lstm_in, g), ("lstm.w_h", self.hidden, g), ("lstm.b", 1, g)];
        if fusion {
            list.push(("fusion.w", self.hidden.checked_add(self.outside_dims)?, self.fusion));
            list.push(("fusion.b", 1, self.fusion));
        }
        list.push(("out.w", self.out_in(), self.outputs));
        list.push(("out.b", 1, self.outputs));
        let mut offset = 0usize;
        list.into_iter()
            .map(|(name, rows, cols)| {
                let t = TensorSpec { name, rows, cols, offset };
                offset = offset.checked_add(rows.checked_mul(cols)?)?;
                Some(t)
            })
            .collect()
    }

    pub fn param_count(&self) -> usize {
        self.tensors().iter().map(TensorSpec::len).sum()
    }

    /// What makes a shape unusable, if anything.
    pub fn check(&self) -> Result<(), String> {
        if self.hidden == 0 || self.outputs < 2 || self.input_dims == 0 {
            return Err(format!("degenerate shape {self:?}"));
        }
        if self.arch == Arch::Fusion && (self.fusion == 0 || self.outside_dims >= self.input_dims) {
            return Err(format!("a fusion network needs face and outside dimensions and fusion units: {self:?}"));
        }
        if self.checked_tensors().is_none() {
            return Err(format!("shape {self:?} has more parameters than a usize counts"));
        }
        Ok(())
    }
}

/// Offsets of the tensors, resolved once.
#[derive(Debug, Clone, PartialEq)]
struct Layout {
    w_x: std::ops::Range<usize>,
    w_h: std::ops::Range<usize>,
    b: std::ops::Range<usize>,
    fusion_w: std::ops::Range<usize>,
    fusion_b: std::ops::Range<usize>,
    out_w: std::ops::Range<usize>,
    out_b: std::ops::Range<usize>,
}

impl Layout {
    fn new(shape: &Shape) -> Layout {
        let tensors = shape.tensors();
        let get = |name: &str| {
            tensors.iter().find(|t| t.name == name).map(TensorSpec::range).unwrap_or(0..0)
        };
        Layout {
            w_x: get("lstm.w_x"),
            w_h: get("lstm.w_h"),
            b: get("lstm.b"),
            fusion_w: get("fusion.w"),
            fusion_b: get("fusion.b"),
            out_w: get("out.w"),
            out_b: get("out.b"),
        }
    }
}

/// A network and its parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Net {
    shape: Shape,
    layout: Layout,
    params: Vec<f32>,
}

/// Activations of one step for a batch of `b` streams, each `[b, width]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepActs {
    /// LSTM input rows `[b, lstm_in]`.
    pub x_in: Vec<f32>,
    /// Gate activations after their non-linearity `[b, 4H]`: i, f, g, o.
    pub gates: Vec<f32>,
    pub c: Vec<f32>,
    pub tanh_c: Vec<f32>,
    pub h: Vec<f32>,
    /// Input of the fusion layer `[b, H + outside]` (fusion only).
    pub z: Vec<f32>,
    /// Fusion output `[b, fusion]` (fusion only).
    pub e: Vec<f32>,
    /// Output probabilities `[b, outputs]`.
    pub p: Vec<f32>,
}

impl StepActs {
    fn sized(shape: &Shape, b: usize) -> StepActs {
        let fused = shape.arch == Arch::Fusion;
        StepActs {
            x_in: vec![0.0; b * shape.lstm_in()],
            gates: vec![0.0; b * 4 * shape.hidden],
            c: vec![0.0; b * shape.hidden],
            tanh_c: vec![0.0; b * shape.hidden],
            h: vec![0.0; b * shape.hidden],
            z: vec![0.0; if fused { b * shape.head_in() } else { 0 }],
            e: vec![0.0; if fused { b * shape.fusion } else { 0 }],
            p: vec![0.0; b * shape.outputs],
        }
    }
}

/// A forward pass over `t` steps of a batch of `b` sequences, kept for BPTT.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub steps: Vec<StepActs>,
    pub batch: usize,
}

/// Per-step loss weights and targets of a batch, for [`Net::backward`].
pub struct Targets<'a> {
    /// `[t, b]`: 1 for a real step, 0 for a padding step (as in the forward).
    pub mask: &'a [f32],
    /// `[t, b]`: the loss weight of each step (0 for padding steps).
    pub weights: &'a [f32],
    /// `[b]`: the target output index of each sequence.
    pub labels: &'a [u8],
}

impl Net {
    /// Glorot-uniform weights, zero biases except the forget gate's (1, so
    /// the cell remembers from the start), from a seeded generator.
    pub fn init(shape: Shape, seed: u64) -> Net {
        let layout = Layout::new(&shape);
        let mut params = vec![0.0f32; shape.param_count()];
        let mut rng = SplitMix64::new(seed);
        for t in shape.tensors() {
            if t.rows == 1 {
                continue;
            }
            let limit = (6.0 / (t.rows + t.cols) as f64).sqrt();
            for v in &mut params[t.range()] {
                *v = ((rng.uniform() * 2.0 - 1.0) * limit) as f32;
            }
        }
        let h = shape.hidden;
        for v in &mut params[layout.b.start + h..layout.b.start + 2 * h] {
            *v = 1.0;
        }
        Net { shape, layout, params }
    }

    /// A network from its parameters; `None` when the count does not fit.
    pub fn from_params(shape: Shape, params: Vec<f32>) -> Option<Net> {
        (params.len() == shape.param_count()).then(|| Net { layout: Layout::new(&shape), shape, params })
    }

    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Activations sized for a batch of `b`.
    pub fn acts(&self, b: usize) -> StepActs {
        StepActs::sized(&self.shape, b)
    }

    /// One step for `b` streams. `x` is `[b, D]` (normalised features);
    /// `prev` holds the streams' previous `h` and `c` (`None`: zero state).
    /// `mask[i] == 0` marks a padding step: stream `i` keeps a zero state, so
    /// left-padded training sequences start like unpadded online ones.
    pub fn step(&self, x: &[f32], prev: Option<(&[f32], &[f32])>, mask: Option<&[f32]>, out: &mut StepActs, b: usize) {
        // The online step is a few small matrix-vector products and gate
        // loops; built for the baseline x86-64 (SSE2) they run at a third of
        // the speed AVX2 gives, so pick the AVX2 build at run time. Same
        // arithmetic, no FMA contraction: both give the same bits.
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present (checked just above).
            unsafe { self.step_avx2(x, prev, mask, out, b) };
            return;
        }
        self.step_impl(x, prev, mask, out, b);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&self, x: &[f32], prev: Option<(&[f32], &[f32])>, mask: Option<&[f32]>, out: &mut StepActs, b: usize) {
        self.step_impl(x, prev, mask, out, b);
    }

    #[inline(always)]
    fn step_impl(&self, x: &[f32], prev: Option<(&[f32], &[f32])>, mask: Option<&[f32]>, out: &mut StepActs, b: usize) {
        let s = &self.shape;
        let (d, hd, lin, outside) = (s.input_dims, s.hidden, s.lstm_in(), s.outside_dims);
        let g = 4 * hd;
        let p = &self.params;
        for (row_in, row_x) in out.x_in.chunks_exact_mut(lin).zip(x.chunks_exact(d)) {
            row_in.copy_from_slice(&row_x[..lin]);
        }
        // Pre-activations: x W_x + h W_h + b.
        matmul(&out.x_in, &p[self.layout.w_x.clone()], &mut out.gates, b, lin, g, 0.0);
        if let Some((h_prev, _)) = prev {
            matmul(h_prev, &p[self.layout.w_h.clone()], &mut out.gates, b, hd, g, 1.0);
        }
        add_bias(&mut out.gates, &p[self.layout.b.clone()]);
        for i in 0..b {
            let gates = &mut out.gates[i * g..(i + 1) * g];
            let (ig, rest) = gates.split_at_mut(hd);
            let (fg, rest) = rest.split_at_mut(hd);
            let (cg, og) = rest.split_at_mut(hd);
            ig.iter_mut().for_each(|v| *v = sigmoid(*v));
            fg.iter_mut().for_each(|v| *v = sigmoid(*v));
            cg.iter_mut().for_each(|v| *v = tanh(*v));
            og.iter_mut().for_each(|v| *v = sigmoid(*v));
            let keep = mask.is_none_or(|m| m[i] != 0.0);
            let c = &mut out.c[i * hd..(i + 1) * hd];
            let tc = &mut out.tanh_c[i * hd..(i + 1) * hd];
            let h = &mut out.h[i * hd..(i + 1) * hd];
            if !keep {
                c.fill(0.0);
                tc.fill(0.0);
                h.fill(0.0);
                continue;
            }
            let c_prev = prev.map(|(_, c)| &c[i * hd..(i + 1) * hd]);
            for j in 0..hd {
                let cp = c_prev.map_or(0.0, |c| c[j]);
                let cj = fg[j] * cp + ig[j] * cg[j];
                c[j] = cj;
                tc[j] = tanh(cj);
                h[j] = og[j] * tc[j];
            }
        }
        let probs_in: &[f32] = match s.arch {
            Arch::Fusion => {
                let hi = s.head_in();
                for i in 0..b {
                    let z = &mut out.z[i * hi..(i + 1) * hi];
                    z[..hd].copy_from_slice(&out.h[i * hd..(i + 1) * hd]);
                    z[hd..].copy_from_slice(&x[i * d + d - outside..(i + 1) * d]);
                }
                matmul(&out.z, &p[self.layout.fusion_w.clone()], &mut out.e, b, hi, s.fusion, 0.0);
                add_bias(&mut out.e, &p[self.layout.fusion_b.clone()]);
                out.e.iter_mut().for_each(|v| *v = tanh(*v));
                &out.e
            }
            Arch::Simple => &out.h,
        };
        matmul(probs_in, &p[self.layout.out_w.clone()], &mut out.p, b, s.out_in(), s.outputs, 0.0);
        add_bias(&mut out.p, &p[self.layout.out_b.clone()]);
        for row in out.p.chunks_exact_mut(s.outputs) {
            softmax_in_place(row);
        }
    }

    /// The forward pass over `[t, b, D]` inputs with a `[t, b]` mask,
    /// keeping every step's activations in `trace` (reused across calls).
    pub fn forward(&self, xs: &[f32], mask: &[f32], t: usize, b: usize, trace: &mut Trace) {
        let d = self.shape.input_dims;
        if trace.batch != b || trace.steps.len() != t {
            trace.steps = (0..t).map(|_| self.acts(b)).collect();
            trace.batch = b;
        }
        for step in 0..t {
            let (done, rest) = trace.steps.split_at_mut(step);
            let prev = done.last().map(|a| (a.h.as_slice(), a.c.as_slice()));
            let x = &xs[step * b * d..(step + 1) * b * d];
            self.step(x, prev, Some(&mask[step * b..(step + 1) * b]), &mut rest[0], b);
        }
    }

    /// The weighted cross-entropy of a traced batch, summed (callers divide).
    pub fn loss(&self, trace: &Trace, targets: &Targets) -> f64 {
        let (b, o) = (trace.batch, self.shape.outputs);
        let mut total = 0.0f64;
        for (step, acts) in trace.steps.iter().enumerate() {
            for i in 0..b {
                let w = targets.weights[step * b + i];
                if w != 0.0 {
                    let p = acts.p[i * o + usize::from(targets.labels[i])];
                    total -= f64::from(w) * f64::from(p.max(1e-30)).ln();
                }
            }
        }
        total
    }

    /// BPTT: adds to `grad` (flat, like the parameters) the gradient of
    /// `sum_t sum_i w[t, i] * -log p_t[i][label_i]` over the traced batch.
    pub fn backward(&self, trace: &Trace, targets: &Targets, grad: &mut [f32], scratch: &mut BackScratch) {
        // As in `step`: the element-wise loops run twice as wide with AVX2.
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present (checked just above).
            unsafe { self.backward_avx2(trace, targets, grad, scratch) };
            return;
        }
        self.backward_impl(trace, targets, grad, scratch);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn backward_avx2(&self, trace: &Trace, targets: &Targets, grad: &mut [f32], scratch: &mut BackScratch) {
        self.backward_impl(trace, targets, grad, scratch);
    }

    #[inline(always)]
    fn backward_impl(&self, trace: &Trace, targets: &Targets, grad: &mut [f32], scratch: &mut BackScratch) {
        let s = &self.shape;
        let (b, hd, o, lin) = (trace.batch, s.hidden, s.outputs, s.lstm_in());
        let g = 4 * hd;
        let p = &self.params;
        let l = &self.layout;
        scratch.resize(s, b);
        let BackScratch { d_logits, d_act, d_z, dh, dh_next, dc_next, da } = scratch;
        dh_next.fill(0.0);
        dc_next.fill(0.0);
        let t_len = trace.steps.len();
        for step in (0..t_len).rev() {
            let acts = &trace.steps[step];
            // Softmax + weighted cross-entropy: w * (p - onehot).
            for i in 0..b {
                let w = targets.weights[step * b + i];
                let row = &mut d_logits[i * o..(i + 1) * o];
                for (dv, &pv) in row.iter_mut().zip(&acts.p[i * o..(i + 1) * o]) {
                    *dv = w * pv;
                }
                row[usize::from(targets.labels[i])] -= w;
            }
            let act_in: &[f32] = match s.arch {
                Arch::Fusion => &acts.e,
                Arch::Simple => &acts.h,
            };
            matmul_at_b_acc(act_in, d_logits, &mut grad[l.out_w.clone()], b, s.out_in(), o);
            add_column_sums(d_logits, &mut grad[l.out_b.clone()]);
            matmul_a_bt(d_logits, &p[l.out_w.clone()], d_act, b, o, s.out_in(), 0.0);
            match s.arch {
                Arch::Fusion => {
                    let hi = s.head_in();
                    for (dv, &e) in d_act.iter_mut().zip(&acts.e) {
                        *dv *= 1.0 - e * e;
                    }
                    matmul_at_b_acc(&acts.z, d_act, &mut grad[l.fusion_w.clone()], b, hi, s.fusion);
                    add_column_sums(d_act, &mut grad[l.fusion_b.clone()]);
                    matmul_a_bt(d_act, &p[l.fusion_w.clone()], d_z, b, s.fusion, hi, 0.0);
                    for i in 0..b {
                        let dz = &d_z[i * hi..i * hi + hd];
                        let dn = &dh_next[i * hd..(i + 1) * hd];
                        for ((out, &a), &n) in dh[i * hd..(i + 1) * hd].iter_mut().zip(dz).zip(dn) {
                            *out = a + n;
                        }
                    }
                }
                Arch::Simple => {
                    for ((out, &a), &n) in dh.iter_mut().zip(d_act.iter()).zip(dh_next.iter()) {
                        *out = a + n;
                    }
                }
            }
            let c_prev = step.checked_sub(1).map(|k| trace.steps[k].c.as_slice());
            for i in 0..b {
                let gates = &acts.gates[i * g..(i + 1) * g];
                let (ig, fg, cg, og) = (&gates[..hd], &gates[hd..2 * hd], &gates[2 * hd..3 * hd], &gates[3 * hd..]);
                let da_row = &mut da[i * g..(i + 1) * g];
                // A padding step kept a zero state: nothing flows through it.
                if targets.mask[step * b + i] == 0.0 {
                    da_row.fill(0.0);
                    dc_next[i * hd..(i + 1) * hd].fill(0.0);
                    continue;
                }
                for j in 0..hd {
                    let dhj = dh[i * hd + j];
                    let tc = acts.tanh_c[i * hd + j];
                    let dc = dc_next[i * hd + j] + dhj * og[j] * (1.0 - tc * tc);
                    let cp = c_prev.map_or(0.0, |c| c[i * hd + j]);
                    da_row[j] = dc * cg[j] * ig[j] * (1.0 - ig[j]);
                    da_row[hd + j] = dc * cp * fg[j] * (1.0 - fg[j]);
                    da_row[2 * hd + j] = dc * ig[j] * (1.0 - cg[j] * cg[j]);
                    da_row[3 * hd + j] = dhj * tc * og[j] * (1.0 - og[j]);
                    dc_next[i * hd + j] = dc * fg[j];
                }
            }
            matmul_at_b_acc(&acts.x_in, da, &mut grad[l.w_x.clone()], b, lin, g);
            add_column_sums(da, &mut grad[l.b.clone()]);
            match step.checked_sub(1) {
                Some(k) => {
                    matmul_at_b_acc(&trace.steps[k].h, da, &mut grad[l.w_h.clone()], b, hd, g);
                    matmul_a_bt(da, &p[l.w_h.clone()], dh_next, b, g, hd, 0.0);
                }
                None => dh_next.fill(0.0),
            }
        }
    }
}

/// Buffers of [`Net::backward`], reused across epochs.
#[derive(Debug, Clone, Default)]
pub struct BackScratch {
    d_logits: Vec<f32>,
    d_act: Vec<f32>,
    d_z: Vec<f32>,
    dh: Vec<f32>,
    dh_next: Vec<f32>,
    dc_next: Vec<f32>,
    da: Vec<f32>,
}

impl BackScratch {
    fn resize(&mut self, s: &Shape, b: usize) {
        self.d_logits.resize(b * s.outputs, 0.0);
        self.d_act.resize(b * s.out_in(), 0.0);
        self.d_z.resize(b * s.head_in(), 0.0);
        self.dh.resize(b * s.hidden, 0.0);
        self.dh_next.resize(b * s.hidden, 0.0);
        self.dc_next.resize(b * s.hidden, 0.0);
        self.da.resize(b * 4 * s.hidden, 0.0);
    }
}
