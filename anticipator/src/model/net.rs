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
    add_bias, add_column_sums, matmul, matmul_a_bt, matmul_at_b_acc, matmul_at_b_acc_lda, matmul_lda, sigmoid,
    softmax_in_place, tanh,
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
        let layout = Layout {
            w_x: get("lstm.w_x"),
            w_h: get("lstm.w_h"),
            b: get("lstm.b"),
            fusion_w: get("fusion.w"),
            fusion_b: get("fusion.b"),
            out_w: get("out.w"),
            out_b: get("out.b"),
        };
        // `step` and `backward` treat W_x and W_h as one stacked matrix.
        assert_eq!(layout.w_x.end, layout.w_h.start, "W_h must follow W_x in the parameters");
        layout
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
    /// LSTM input rows and the previous state, `[b, lstm_in + H]`: one
    /// product with the stacked `[W_x; W_h]` (adjacent in the parameters)
    /// instead of two, the first of only `lstm_in` (9) columns.
    pub xh: Vec<f32>,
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
            xh: vec![0.0; b * (shape.lstm_in() + shape.hidden)],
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
    /// Rows after the last unmasked one are not computed at all (the trainer
    /// orders its sequences longest first, so a step's padding rows are the
    /// tail); their state is zero and their probabilities are zero.
    pub fn step(&self, x: &[f32], prev: Option<(&[f32], &[f32])>, mask: Option<&[f32]>, out: &mut StepActs, b: usize) {
        // The online step is a few small matrix-vector products and gate
        // loops; built for the baseline x86-64 (SSE2) they run at a third of
        // the speed AVX2 gives, so pick the widest build at run time. Same
        // arithmetic, no FMA contraction: every build gives the same bits.
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: AVX-512F is present (checked just above).
                unsafe { self.step_avx512(x, prev, mask, out, b) };
                return;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present (checked just above).
                unsafe { self.step_avx2(x, prev, mask, out, b) };
                return;
            }
        }
        self.step_impl(x, prev, mask, out, b);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn step_avx512(&self, x: &[f32], prev: Option<(&[f32], &[f32])>, mask: Option<&[f32]>, out: &mut StepActs, b: usize) {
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
        let (g, xw) = (4 * hd, lin + hd);
        let p = &self.params;
        let act = active_rows(mask, b);
        for (i, row) in out.xh.chunks_exact_mut(xw).take(act).enumerate() {
            row[..lin].copy_from_slice(&x[i * d..i * d + lin]);
            if let Some((h_prev, _)) = prev {
                row[lin..].copy_from_slice(&h_prev[i * hd..(i + 1) * hd]);
            }
        }
        // Pre-activations: [x; h] [W_x; W_h] + b (x W_x alone at the first
        // step, whose previous state is zero).
        match prev {
            Some(_) => matmul(&out.xh[..act * xw], &p[self.layout.w_x.start..self.layout.w_h.end], &mut out.gates, act, xw, g, 0.0),
            None => matmul_lda(&out.xh, xw, &p[self.layout.w_x.clone()], &mut out.gates, act, lin, g, 0.0),
        }
        add_bias(&mut out.gates[..act * g], &p[self.layout.b.clone()]);
        for i in 0..act {
            let gates = &mut out.gates[i * g..(i + 1) * g];
            let (ig, rest) = gates.split_at_mut(hd);
            let (fg, rest) = rest.split_at_mut(hd);
            let (cg, og) = rest.split_at_mut(hd);
            assert_eq!(og.len(), hd);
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
            match prev {
                Some((_, c_prev)) => {
                    let cp = &c_prev[i * hd..(i + 1) * hd];
                    for j in 0..hd {
                        let cj = fg[j] * cp[j] + ig[j] * cg[j];
                        c[j] = cj;
                        tc[j] = tanh(cj);
                        h[j] = og[j] * tc[j];
                    }
                }
                // A zero previous cell: `fg * 0.0` kept so the bits are
                // those of the general case.
                None => {
                    for j in 0..hd {
                        let cj = fg[j] * 0.0 + ig[j] * cg[j];
                        c[j] = cj;
                        tc[j] = tanh(cj);
                        h[j] = og[j] * tc[j];
                    }
                }
            }
        }
        out.c[act * hd..].fill(0.0);
        out.tanh_c[act * hd..].fill(0.0);
        out.h[act * hd..].fill(0.0);
        let probs_in: &[f32] = match s.arch {
            Arch::Fusion => {
                let hi = s.head_in();
                for i in 0..act {
                    let z = &mut out.z[i * hi..(i + 1) * hi];
                    z[..hd].copy_from_slice(&out.h[i * hd..(i + 1) * hd]);
                    z[hd..].copy_from_slice(&x[i * d + d - outside..(i + 1) * d]);
                }
                matmul(&out.z, &p[self.layout.fusion_w.clone()], &mut out.e, act, hi, s.fusion, 0.0);
                add_bias(&mut out.e[..act * s.fusion], &p[self.layout.fusion_b.clone()]);
                out.e[..act * s.fusion].iter_mut().for_each(|v| *v = tanh(*v));
                &out.e
            }
            Arch::Simple => &out.h,
        };
        let o = s.outputs;
        matmul(probs_in, &p[self.layout.out_w.clone()], &mut out.p, act, s.out_in(), o, 0.0);
        add_bias(&mut out.p[..act * o], &p[self.layout.out_b.clone()]);
        for row in out.p[..act * o].chunks_exact_mut(o) {
            softmax_in_place(row);
        }
        out.p[act * o..].fill(0.0);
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
        // As in `step`: the element-wise loops run wider with AVX2/AVX-512.
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: AVX-512F is present (checked just above).
                unsafe { self.backward_avx512(trace, targets, grad, scratch) };
                return;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present (checked just above).
                unsafe { self.backward_avx2(trace, targets, grad, scratch) };
                return;
            }
        }
        self.backward_impl(trace, targets, grad, scratch);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn backward_avx512(&self, trace: &Trace, targets: &Targets, grad: &mut [f32], scratch: &mut BackScratch) {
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
        let (g, xw) = (4 * hd, lin + hd);
        let p = &self.params;
        let l = &self.layout;
        scratch.resize(s, b);
        let BackScratch { d_logits, d_act, d_z, dh, dh_next, dc_next, da, zeros } = scratch;
        dh_next.fill(0.0);
        dc_next.fill(0.0);
        let t_len = trace.steps.len();
        for step in (0..t_len).rev() {
            let acts = &trace.steps[step];
            let mask = &targets.mask[step * b..(step + 1) * b];
            // Rows past the last real one were not computed forward and
            // carry no gradient: every product below stops at `act`.
            let act = active_rows(Some(mask), b);
            // Softmax + weighted cross-entropy: w * (p - onehot).
            for i in 0..act {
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
            let d_logits = &d_logits[..act * o];
            matmul_at_b_acc(act_in, d_logits, &mut grad[l.out_w.clone()], act, s.out_in(), o);
            add_column_sums(d_logits, &mut grad[l.out_b.clone()]);
            matmul_a_bt(d_logits, &p[l.out_w.clone()], d_act, act, o, s.out_in(), 0.0);
            match s.arch {
                Arch::Fusion => {
                    let hi = s.head_in();
                    for (dv, &e) in d_act[..act * s.fusion].iter_mut().zip(&acts.e) {
                        *dv *= 1.0 - e * e;
                    }
                    let d_act = &d_act[..act * s.fusion];
                    matmul_at_b_acc(&acts.z, d_act, &mut grad[l.fusion_w.clone()], act, hi, s.fusion);
                    add_column_sums(d_act, &mut grad[l.fusion_b.clone()]);
                    matmul_a_bt(d_act, &p[l.fusion_w.clone()], d_z, act, s.fusion, hi, 0.0);
                    for i in 0..act {
                        let dz = &d_z[i * hi..i * hi + hd];
                        let dn = &dh_next[i * hd..(i + 1) * hd];
                        for ((out, &a), &n) in dh[i * hd..(i + 1) * hd].iter_mut().zip(dz).zip(dn) {
                            *out = a + n;
                        }
                    }
                }
                Arch::Simple => {
                    for ((out, &a), &n) in dh[..act * hd].iter_mut().zip(d_act.iter()).zip(dh_next.iter()) {
                        *out = a + n;
                    }
                }
            }
            let c_prev = step.checked_sub(1).map(|k| trace.steps[k].c.as_slice());
            for i in 0..act {
                let gates = &acts.gates[i * g..(i + 1) * g];
                let (ig, fg, cg, og) = (&gates[..hd], &gates[hd..2 * hd], &gates[2 * hd..3 * hd], &gates[3 * hd..]);
                let da_row = &mut da[i * g..(i + 1) * g];
                // A padding step kept a zero state: nothing flows through it.
                if mask[i] == 0.0 {
                    da_row.fill(0.0);
                    dc_next[i * hd..(i + 1) * hd].fill(0.0);
                    continue;
                }
                let rows = i * hd..(i + 1) * hd;
                let cp = c_prev.map_or(&zeros[..], |c| &c[rows.clone()]);
                let (da_i, rest) = da_row.split_at_mut(hd);
                let (da_f, rest) = rest.split_at_mut(hd);
                let (da_g, da_o) = rest.split_at_mut(hd);
                cell_backward(
                    CellActs { i: ig, f: fg, g: cg, o: og, tanh_c: &acts.tanh_c[rows.clone()], c_prev: cp },
                    &dh[rows.clone()],
                    &mut dc_next[rows],
                    [da_i, da_f, da_g, da_o],
                );
            }
            // The padding rows' state was zero: nothing flows back from them.
            dc_next[act * hd..].fill(0.0);
            let da = &da[..act * g];
            add_column_sums(da, &mut grad[l.b.clone()]);
            if step == 0 {
                matmul_at_b_acc_lda(&acts.xh, xw, da, &mut grad[l.w_x.clone()], act, lin, g);
                dh_next.fill(0.0);
            } else {
                // [x; h_prev]^T da into the adjacent W_x and W_h at once.
                matmul_at_b_acc(&acts.xh, da, &mut grad[l.w_x.start..l.w_h.end], act, xw, g);
                matmul_a_bt(da, &p[l.w_h.clone()], dh_next, act, g, hd, 0.0);
                dh_next[act * hd..].fill(0.0);
            }
        }
    }
}

/// One stream's LSTM activations at one step, each `hidden` long.
struct CellActs<'a> {
    i: &'a [f32],
    f: &'a [f32],
    g: &'a [f32],
    o: &'a [f32],
    tanh_c: &'a [f32],
    c_prev: &'a [f32],
}

/// Back through one stream's LSTM cell: the gate pre-activation deltas
/// `[i, f, g, o]` from `dh`, and `dc` (the cell delta from the next step
/// in, the one to the previous step out). Its own function so that the
/// slices are known not to overlap: inline in `backward` the loop stayed
/// scalar, a sixth of an epoch.
#[inline(always)]
fn cell_backward(a: CellActs, dh: &[f32], dc: &mut [f32], da: [&mut [f32]; 4]) {
    let hd = dh.len();
    let [da_i, da_f, da_g, da_o] = da;
    assert!([a.i, a.f, a.g, a.o, a.tanh_c, a.c_prev].iter().all(|v| v.len() == hd) && dc.len() == hd);
    assert!(da_i.len() == hd && da_f.len() == hd && da_g.len() == hd && da_o.len() == hd);
    for j in 0..hd {
        let (ig, fg, cg, og, tc) = (a.i[j], a.f[j], a.g[j], a.o[j], a.tanh_c[j]);
        let dhj = dh[j];
        let dcj = dc[j] + dhj * og * (1.0 - tc * tc);
        da_i[j] = dcj * cg * ig * (1.0 - ig);
        da_f[j] = dcj * a.c_prev[j] * fg * (1.0 - fg);
        da_g[j] = dcj * ig * (1.0 - cg * cg);
        da_o[j] = dhj * tc * og * (1.0 - og);
        dc[j] = dcj * fg;
    }
}

/// Rows up to the last unmasked one (all `b` without a mask).
fn active_rows(mask: Option<&[f32]>, b: usize) -> usize {
    mask.map_or(b, |m| m[..b].iter().rposition(|&v| v != 0.0).map_or(0, |i| i + 1))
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
    /// `hidden` zeros: the cell state before the first step.
    zeros: Vec<f32>,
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
        self.zeros.clear();
        self.zeros.resize(s.hidden, 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch whose padding is anywhere (left, right, in between), in two
    /// row orders: the gradient must not depend on the order, whether the
    /// padding rows are a step's tail (skipped) or not (masked).
    #[test]
    fn skipping_tail_padding_rows_gives_the_masked_gradient() {
        let shape = Shape { arch: Arch::Fusion, input_dims: 7, outside_dims: 3, hidden: 5, fusion: 4, outputs: 4 };
        let net = Net::init(shape, 3);
        let (t, b, d) = (4, 7, 7);
        // Real steps per row: left-padded, right-padded and holed rows.
        let real = |i: usize, step: usize| match i % 4 {
            0 => step >= i % 3,
            1 => step < 3,
            2 => step != 1,
            _ => true,
        };
        let mut rng = SplitMix64::new(9);
        let feats: Vec<f32> = (0..t * b * d).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
        let run = |order: &[usize]| {
            let mut xs = vec![0.0f32; t * b * d];
            let mut mask = vec![0.0f32; t * b];
            let mut weights = vec![0.0f32; t * b];
            let labels: Vec<u8> = order.iter().map(|&i| 1 + (i % 3) as u8).collect();
            for step in 0..t {
                for (r, &i) in order.iter().enumerate() {
                    let src = &feats[(step * b + i) * d..(step * b + i + 1) * d];
                    xs[(step * b + r) * d..(step * b + r + 1) * d].copy_from_slice(src);
                    let m = if real(i, step) { 1.0 } else { 0.0 };
                    mask[step * b + r] = m;
                    weights[step * b + r] = m * (0.5 + step as f32 * 0.25);
                }
            }
            let mut trace = Trace::default();
            net.forward(&xs, &mask, t, b, &mut trace);
            let targets = Targets { mask: &mask, weights: &weights, labels: &labels };
            let mut grad = vec![0.0f32; net.params().len()];
            net.backward(&trace, &targets, &mut grad, &mut BackScratch::default());
            (net.loss(&trace, &targets), grad)
        };
        let (loss_a, grad_a) = run(&[0, 1, 2, 3, 4, 5, 6]);
        // The holed rows (i % 4 == 2) last: at step 1 they are the skipped
        // tail between real steps, so the gradient that reached them from
        // step 2 must stop there; the right-padded rows sit in between.
        let (loss_b, grad_b) = run(&[0, 3, 4, 1, 5, 2, 6]);
        assert!((loss_a - loss_b).abs() < 1e-5 * loss_a.abs(), "{loss_a} vs {loss_b}");
        for (k, (x, y)) in grad_a.iter().zip(&grad_b).enumerate() {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "parameter {k}: {x} vs {y}");
        }
        assert!(grad_a.iter().any(|g| g.abs() > 1e-3));
    }
}
