//! Multivariate normal densities with full covariance and an eigenvalue
//! floor. The floor matters on this data: the outside features are mostly
//! binary lane flags that are constant within a maneuver class, so their
//! sample covariance is singular.

use super::linalg::{from_eigen, symmetric_eigen, Matrix};

const LOG_TWO_PI: f64 = 1.837_877_066_409_345_5;

/// `N(mean, covariance)` with the precision and normaliser cached.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    pub mean: Vec<f64>,
    pub covariance: Matrix,
    precision: Matrix,
    /// `-0.5 * (D log 2 pi + log det covariance)`.
    log_norm: f64,
}

impl Gaussian {
    /// Clips the covariance's eigenvalues at `variance_floor`. That is the
    /// exact maximiser of the Gaussian likelihood under the constraint
    /// `covariance >= floor * I`, so EM with this floor still never lowers
    /// its objective.
    pub fn new(mean: Vec<f64>, covariance: &Matrix, variance_floor: f64) -> Gaussian {
        let (values, vectors) = symmetric_eigen(covariance);
        let clipped: Vec<f64> = values.iter().map(|&l| l.max(variance_floor)).collect();
        let covariance = from_eigen(&clipped, &vectors, |l| l);
        let precision = from_eigen(&clipped, &vectors, |l| 1.0 / l);
        let log_det: f64 = clipped.iter().map(|l| l.ln()).sum();
        let log_norm = -0.5 * (mean.len() as f64 * LOG_TWO_PI + log_det);
        Gaussian { mean, covariance, precision, log_norm }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    pub fn precision(&self) -> &Matrix {
        &self.precision
    }

    pub fn log_density(&self, x: &[f64]) -> f64 {
        self.log_density_with_mean(x, &self.mean)
    }

    /// The density with another mean and this covariance (the AIO-HMM's
    /// per-step mean).
    pub fn log_density_with_mean(&self, x: &[f64], mean: &[f64]) -> f64 {
        let d: Vec<f64> = x.iter().zip(mean).map(|(a, b)| a - b).collect();
        let mut q = 0.0;
        for (i, row) in self.precision.iter().enumerate() {
            let mut s = 0.0;
            for (j, p) in row.iter().enumerate() {
                s += p * d[j];
            }
            q += d[i] * s;
        }
        self.log_norm - 0.5 * q
    }
}
