//! The few dense-matrix operations the Gaussian models need, on small
//! symmetric matrices (at most D = 16 rows). Written out here because they
//! are tiny and the models need exact control over the variance floor.

/// A square matrix as rows.
pub type Matrix = Vec<Vec<f64>>;

pub fn zeros(n: usize) -> Matrix {
    vec![vec![0.0; n]; n]
}

pub fn identity(n: usize) -> Matrix {
    let mut m = zeros(n);
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub fn mat_vec(m: &Matrix, v: &[f64]) -> Vec<f64> {
    m.iter().map(|row| dot(row, v)).collect()
}

/// `m += w * v v^T`.
pub fn add_outer(m: &mut Matrix, v: &[f64], w: f64) {
    for (i, row) in m.iter_mut().enumerate() {
        let wi = w * v[i];
        for (j, x) in row.iter_mut().enumerate() {
            *x += wi * v[j];
        }
    }
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations:
/// `(eigenvalues, eigenvectors as columns)`. Jacobi is slow for big
/// matrices but exact to rounding and simple for D <= 16.
pub fn symmetric_eigen(m: &Matrix) -> (Vec<f64>, Matrix) {
    let n = m.len();
    let mut a = m.clone();
    let mut v = identity(n);
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let scale: f64 = (0..n).map(|i| a[i][i] * a[i][i]).sum::<f64>().max(1e-300);
        if off <= 1e-24 * scale || off < 1e-300 {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i][i]).collect(), v)
}

/// `U diag(f(lambda)) U^T` from an eigen-decomposition.
pub fn from_eigen(values: &[f64], vectors: &Matrix, f: impl Fn(f64) -> f64) -> Matrix {
    let n = values.len();
    let fl: Vec<f64> = values.iter().map(|&l| f(l)).collect();
    let mut m = zeros(n);
    for i in 0..n {
        for j in 0..n {
            m[i][j] = (0..n).map(|k| vectors[i][k] * fl[k] * vectors[j][k]).sum();
        }
    }
    m
}

/// The minimum-norm solution of `a x = b` for a symmetric positive
/// semi-definite `a` (pseudo-inverse): still a maximiser of the quadratic
/// it comes from when `a` is singular, which keeps the EM steps exact.
pub fn solve_psd(a: &Matrix, b: &[f64]) -> Vec<f64> {
    let (values, vectors) = symmetric_eigen(a);
    let max = values.iter().fold(0.0f64, |m, &l| m.max(l.abs()));
    let tol = max * 1e-10;
    let pinv = from_eigen(&values, &vectors, |l| if l > tol { 1.0 / l } else { 0.0 });
    mat_vec(&pinv, b)
}

/// `log(sum(exp(xs)))`, `-inf` for no terms or all `-inf`.
pub fn log_sum_exp(xs: impl IntoIterator<Item = f64> + Clone) -> f64 {
    let max = xs.clone().into_iter().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    max + xs.into_iter().map(|x| (x - max).exp()).sum::<f64>().ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigen_reconstructs_matrix() {
        let m = vec![vec![4.0, 1.0, 0.5], vec![1.0, 3.0, 0.2], vec![0.5, 0.2, 1.0]];
        let (values, vectors) = symmetric_eigen(&m);
        let back = from_eigen(&values, &vectors, |l| l);
        for i in 0..3 {
            for j in 0..3 {
                assert!((back[i][j] - m[i][j]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn psd_solve_is_minimum_norm_on_singular() {
        // Rank 1: [1 1; 1 1] x = [2 2] has minimum-norm solution [1 1].
        let x = solve_psd(&vec![vec![1.0, 1.0], vec![1.0, 1.0]], &[2.0, 2.0]);
        assert!((x[0] - 1.0).abs() < 1e-9 && (x[1] - 1.0).abs() < 1e-9);
    }
}
