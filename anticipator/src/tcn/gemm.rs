//! The one product the TCN's training needs, `C = beta C + op(A) op(B)`
//! over row-major `f32` matrices, on `matrixmultiply`'s single-threaded
//! sgemm (a fixed reduction order: same bits on every rerun). Kept here
//! rather than shared with the RNN kernels so the two families can change
//! apart.

/// A row-major matrix view, read as itself or transposed.
#[derive(Clone, Copy)]
pub struct Mat<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub transposed: bool,
}

impl<'a> Mat<'a> {
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Mat<'a> {
        Mat { data, rows, cols, transposed: false }
    }

    pub fn t(self) -> Mat<'a> {
        Mat { transposed: !self.transposed, ..self }
    }

    /// Rows and columns as the product reads it.
    fn dims(&self) -> (usize, usize) {
        if self.transposed { (self.cols, self.rows) } else { (self.rows, self.cols) }
    }

    /// Row and column strides as the product reads it.
    fn strides(&self) -> (isize, isize) {
        if self.transposed { (1, self.cols as isize) } else { (self.cols as isize, 1) }
    }
}

/// `c (m x n, row-major) = beta * c + a * b`.
pub fn gemm(a: Mat, b: Mat, c: &mut [f32], beta: f32) {
    let (m, k) = a.dims();
    let (k2, n) = b.dims();
    assert!(k == k2, "gemm: inner dimensions {k} and {k2} differ");
    assert!(a.data.len() >= a.rows * a.cols && b.data.len() >= b.rows * b.cols && c.len() >= m * n, "gemm: buffers too small");
    if m == 0 || n == 0 {
        return;
    }
    let (rsa, csa) = a.strides();
    let (rsb, csb) = b.strides();
    // SAFETY: every buffer holds its matrix (asserted above) and the
    // strides address only elements inside it.
    unsafe {
        matrixmultiply::sgemm(m, k, n, 1.0, a.data.as_ptr(), rsa, csa, b.data.as_ptr(), rsb, csb, beta, c.as_mut_ptr(), n as isize, 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_and_transposes_match_the_definition() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // 2 x 3
        let b = [1.0, 0.0, -1.0, 2.0, 0.5, 1.0]; // 3 x 2
        let mut c = [0.0; 4];
        gemm(Mat::new(&a, 2, 3), Mat::new(&b, 3, 2), &mut c, 0.0);
        assert_eq!(c, [1.0 - 2.0 + 1.5, 4.0 + 3.0, 4.0 - 5.0 + 3.0, 10.0 + 6.0]);
        // a^T (3 x 2) times a (2 x 3), accumulated onto ones.
        let mut d = [1.0; 9];
        gemm(Mat::new(&a, 2, 3).t(), Mat::new(&a, 2, 3), &mut d, 1.0);
        assert_eq!(d[0], 1.0 + 1.0 + 16.0);
        assert_eq!(d[5], 1.0 + 2.0 * 3.0 + 5.0 * 6.0);
    }
}
