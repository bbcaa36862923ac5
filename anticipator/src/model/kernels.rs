//! The few dense kernels the recurrent models need, on plain `f32` rows.
//!
//! Batched products go to `matrixmultiply`'s sgemm (packed, SIMD, one
//! thread, so a fixed reduction order and bit-identical reruns). A product
//! with very few rows (the online step, batch 1) would spend more time in
//! sgemm's packing than in the arithmetic, so it takes a plain loop that the
//! compiler vectorises over the output columns.

/// Below this many rows a product uses the plain loop.
const SMALL_ROWS: usize = 4;

/// Output columns the plain loop keeps in registers at once: 64 floats are
/// 8 AVX2 or 4 AVX-512 registers, so the sum over `k` never goes through
/// memory (it did, one load and store per multiply-add, at half the speed).
const BLOCK: usize = 64;

/// `C[m x n] = beta * C + A[m x k] * B[k x n]`, all row-major and dense.
/// Inlined so that a caller compiled for AVX2 (see `Net::step`) gets the
/// small-batch loop in AVX2 too.
#[inline(always)]
pub fn matmul(a: &[f32], b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize, beta: f32) {
    matmul_lda(a, k, b, c, m, k, n, beta);
}

/// [`matmul`] with A's rows `lda >= k` apart: the first `k` columns of a
/// wider matrix (the LSTM's `[x; h]` rows when there is no `h` yet).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn matmul_lda(a: &[f32], lda: usize, b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize, beta: f32) {
    debug_assert!(lda >= k && (m == 0 || a.len() >= (m - 1) * lda + k) && b.len() >= k * n && c.len() >= m * n);
    if m == 0 {
        return;
    }
    if m <= SMALL_ROWS {
        for i in 0..m {
            small_row(&a[i * lda..i * lda + k], b, &mut c[i * n..(i + 1) * n], beta);
        }
        return;
    }
    // SAFETY: the slices hold the m rows of A (lda apart), k*n and m*n
    // elements (asserted in debug, guaranteed by every caller's buffer
    // sizing), and the strides describe row-major matrices within them.
    unsafe {
        matrixmultiply::sgemm(
            m, k, n, 1.0, a.as_ptr(), lda as isize, 1, b.as_ptr(), n as isize, 1, beta,
            c.as_mut_ptr(), n as isize, 1,
        );
    }
}

/// One row of [`matmul`]'s plain loop: `c = beta * c + a B`, each output
/// summed over `k` in order (the same bits whatever the blocking).
#[inline(always)]
fn small_row(a: &[f32], b: &[f32], c: &mut [f32], beta: f32) {
    let n = c.len();
    let start = |v: f32| if beta == 0.0 { 0.0 } else if beta == 1.0 { v } else { v * beta };
    let mut j0 = 0;
    while j0 + BLOCK <= n {
        let mut acc = [0.0f32; BLOCK];
        for (s, &v) in acc.iter_mut().zip(&c[j0..j0 + BLOCK]) {
            *s = start(v);
        }
        for (p, &x) in a.iter().enumerate() {
            let row_b: &[f32; BLOCK] = b[p * n + j0..p * n + j0 + BLOCK].try_into().expect("BLOCK columns");
            for (s, &bv) in acc.iter_mut().zip(row_b) {
                *s += x * bv;
            }
        }
        c[j0..j0 + BLOCK].copy_from_slice(&acc);
        j0 += BLOCK;
    }
    if j0 < n {
        let tail = &mut c[j0..];
        tail.iter_mut().for_each(|v| *v = start(*v));
        for (p, &x) in a.iter().enumerate() {
            for (cv, &bv) in tail.iter_mut().zip(&b[p * n + j0..(p + 1) * n]) {
                *cv += x * bv;
            }
        }
    }
}

/// `C[k x n] += A[m x k]^T * B[m x n]` (a weight gradient: inputs^T * deltas).
pub fn matmul_at_b_acc(a: &[f32], b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize) {
    matmul_at_b_acc_lda(a, k, b, c, m, k, n);
}

/// [`matmul_at_b_acc`] with A's rows `lda >= k` apart.
pub fn matmul_at_b_acc_lda(a: &[f32], lda: usize, b: &[f32], c: &mut [f32], m: usize, k: usize, n: usize) {
    if m == 0 {
        return;
    }
    assert!(
        lda >= k && a.len() >= (m - 1) * lda + k && b.len() >= m * n && c.len() >= k * n,
        "matmul_at_b_acc: buffers too small"
    );
    // SAFETY: sizes checked above; A is read through transposed strides.
    unsafe {
        matrixmultiply::sgemm(
            k, m, n, 1.0, a.as_ptr(), 1, lda as isize, b.as_ptr(), n as isize, 1, 1.0,
            c.as_mut_ptr(), n as isize, 1,
        );
    }
}

/// `C[m x k] = beta * C + A[m x n] * B[k x n]^T` (back through a layer:
/// deltas * weights^T).
pub fn matmul_a_bt(a: &[f32], b: &[f32], c: &mut [f32], m: usize, n: usize, k: usize, beta: f32) {
    if m == 0 {
        return;
    }
    assert!(a.len() >= m * n && b.len() >= k * n && c.len() >= m * k, "matmul_a_bt: buffers too small");
    // SAFETY: sizes checked above; B is read through transposed strides.
    unsafe {
        matrixmultiply::sgemm(
            m, n, k, 1.0, a.as_ptr(), n as isize, 1, b.as_ptr(), 1, n as isize, beta,
            c.as_mut_ptr(), k as isize, 1,
        );
    }
}

/// Adds the bias row to each of the rows of `x`.
pub fn add_bias(x: &mut [f32], bias: &[f32]) {
    for row in x.chunks_exact_mut(bias.len()) {
        for (v, &b) in row.iter_mut().zip(bias) {
            *v += b;
        }
    }
}

/// Column sums of `x` (rows of `out.len()`) added into `out`.
pub fn add_column_sums(x: &[f32], out: &mut [f32]) {
    for row in x.chunks_exact(out.len()) {
        for (o, &v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// `e^x` for f32, accurate to about 2 ulp over the range that matters
/// (inputs are clamped to [-87, 88], where f32 neither overflows nor goes
/// subnormal). Written branch-free so the gate loops vectorise: libm's
/// `expf`/`tanhf` are scalar calls and were 40% of a training epoch.
#[inline(always)]
pub fn fast_exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // e^x = 2^n * e^r, n = round(x / ln 2), |r| <= ln2 / 2. Rounding by
    // adding 1.5 * 2^23 (no libm call, so it vectorises); n then sits in
    // the low mantissa bits of `t`.
    const MAGIC: f32 = 12_582_912.0;
    let t = x * std::f32::consts::LOG2_E + MAGIC;
    let n = t - MAGIC;
    let n_int = (t.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    // ln 2 split in two so that x - n ln 2 is exact enough (Cody-Waite).
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    // Degree-6 Taylor polynomial of e^r on |r| <= 0.35: error < 1e-7.
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let bits = (n_int.wrapping_add(127) as u32) << 23;
    p * f32::from_bits(bits)
}

#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + fast_exp(-x))
}

/// `tanh(x) = 2 sigmoid(2x) - 1`, through [`fast_exp`].
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    2.0 / (1.0 + fast_exp(-2.0 * x)) - 1.0
}

/// Softmax of one row in place, max-shifted so large logits do not overflow.
pub fn softmax_in_place(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for v in row.iter_mut() {
        *v = fast_exp(*v - max);
        sum += *v;
    }
    let inv = 1.0 / sum;
    row.iter_mut().for_each(|v| *v *= inv);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        c
    }

    fn seq(n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|i| ((i * 7 % 13) as f32 - 6.0) * scale).collect()
    }

    #[test]
    fn products_match_the_naive_loop_for_small_and_large_batches() {
        for &(m, k, n) in &[(1, 9, 256), (3, 5, 7), (2, 73, 70), (1, 73, 256), (37, 9, 256), (64, 68, 64)] {
            let (a, b) = (seq(m * k, 0.1), seq(k * n, 0.05));
            let want = naive(&a, &b, m, k, n);
            let mut c = vec![1.0; m * n];
            matmul(&a, &b, &mut c, m, k, n, 0.0);
            for (x, y) in c.iter().zip(&want) {
                assert!((x - y).abs() < 1e-4, "{m}x{k}x{n}: {x} vs {y}");
            }
            // A^T B with A = [m x k] gives [k x n] from B [m x n].
            let bm = seq(m * n, 0.03);
            let mut g = vec![0.0; k * n];
            matmul_at_b_acc(&a, &bm, &mut g, m, k, n);
            let at: Vec<f32> = (0..k * m).map(|idx| a[(idx % m) * k + idx / m]).collect();
            let want = naive(&at, &bm, k, m, n);
            for (x, y) in g.iter().zip(&want) {
                assert!((x - y).abs() < 1e-4);
            }
            // A B^T with A = [m x n], B = [k x n] gives [m x k].
            let bk = seq(k * n, 0.02);
            let mut d = vec![0.0; m * k];
            matmul_a_bt(&bm, &bk, &mut d, m, n, k, 0.0);
            let bt: Vec<f32> = (0..n * k).map(|idx| bk[(idx % k) * n + idx / k]).collect();
            let want = naive(&bm, &bt, m, n, k);
            for (x, y) in d.iter().zip(&want) {
                assert!((x - y).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn strided_rows_read_only_their_first_k_columns() {
        for &(m, k, lda, n) in &[(1, 9, 73, 256), (3, 9, 73, 70), (37, 9, 73, 256)] {
            let wide = seq(m * lda, 0.1);
            let dense: Vec<f32> = (0..m).flat_map(|i| wide[i * lda..i * lda + k].to_vec()).collect();
            let b = seq(k * n, 0.05);
            let (mut c_wide, mut c_dense) = (vec![0.5; m * n], vec![0.5; m * n]);
            matmul_lda(&wide, lda, &b, &mut c_wide, m, k, n, 1.0);
            matmul(&dense, &b, &mut c_dense, m, k, n, 1.0);
            assert_eq!(c_wide, c_dense, "{m}x{k} (lda {lda}) x{n}");
            let bm = seq(m * n, 0.03);
            let (mut g_wide, mut g_dense) = (vec![0.0; k * n], vec![0.0; k * n]);
            matmul_at_b_acc_lda(&wide, lda, &bm, &mut g_wide, m, k, n);
            matmul_at_b_acc(&dense, &bm, &mut g_dense, m, k, n);
            assert_eq!(g_wide, g_dense);
        }
    }

    #[test]
    fn the_plain_loop_sums_in_order_whatever_the_blocking() {
        // One row, k in order: the bits of a left-to-right scalar sum, in
        // the register blocks and in the tail columns alike.
        let (k, n) = (73, 70);
        let (a, b) = (seq(k, 0.37), seq(k * n, 0.011));
        let mut c = vec![0.0; n];
        matmul(&a, &b, &mut c, 1, k, n, 0.0);
        for (j, &v) in c.iter().enumerate() {
            let want = (0..k).fold(0.0f32, |s, p| s + a[p] * b[p * n + j]);
            assert_eq!(v.to_bits(), want.to_bits(), "column {j}");
        }
    }

    #[test]
    fn fast_exp_sigmoid_and_tanh_match_libm() {
        let mut worst = [0.0f32; 3];
        for i in -20_000..=20_000 {
            let x = i as f32 * 1e-3;
            let e = (fast_exp(x) - x.exp()).abs() / x.exp();
            let s = (sigmoid(x) - 1.0 / (1.0 + (-x).exp())).abs();
            let t = (tanh(x) - x.tanh()).abs();
            worst = [worst[0].max(e), worst[1].max(s), worst[2].max(t)];
        }
        assert!(worst[0] < 1e-6 && worst[1] < 1e-6 && worst[2] < 1e-6, "{worst:?}");
        assert!((fast_exp(-1000.0) / (-87.0f32).exp() - 1.0).abs() < 1e-6);
        assert!(fast_exp(1000.0).is_finite());
        assert!((tanh(50.0) - 1.0).abs() < 1e-7 && (tanh(-50.0) + 1.0).abs() < 1e-7);
    }

    #[test]
    fn softmax_is_stable_and_sums_to_one() {
        let mut row = [1000.0, 1001.0, -5.0];
        softmax_in_place(&mut row);
        assert!(row.iter().all(|p| p.is_finite()));
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(row[1] > row[0]);
    }
}
