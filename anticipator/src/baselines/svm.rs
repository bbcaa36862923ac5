//! The SVM baseline (Morris et al.) on concatenated windows, with
//! smartcore's SVC (an approximate LaSVM solver; light to build, no BLAS).
//!
//! smartcore's SVC is binary and gives a decision value but no probability,
//! so the multi-class model is one-vs-rest: one SVC per class, each decision
//! value mapped to a probability by Platt scaling (a sigmoid fitted on the
//! training decision values), then normalised over the classes. The scorer
//! thresholds those probabilities like any other model's.
//!
//! smartcore's `SVC<'a>` borrows its parameters and training matrix for its
//! whole life, so the machines live in a self-referential cell beside the
//! data they borrow.

use self_cell::self_cell;
use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::svm::svc::{SVCParameters, SVC};
use smartcore::svm::Kernels;

use super::concat::{concat_prefix, window_step, Standardizer, WindowState};
use super::BaselineError;
use crate::setting::Setting;
use crate::sequence_model::{SequenceModel, StepError, StepState};

type Params = SVCParameters<f64, i32, DenseMatrix<f64>, Vec<i32>>;
type Machine<'a> = SVC<'a, f64, i32, DenseMatrix<f64>, Vec<i32>>;
type Machines<'a> = Vec<Machine<'a>>;

/// The kernels the paper cross-validates over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SvmKernel {
    /// `exp(-gamma |x - y|^2)`, gamma = 1 / dim (libsvm's default).
    Rbf,
    /// `(gamma <x, y> + 1)^degree`, gamma = 1 / dim.
    Polynomial { degree: u32 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvmConfig {
    pub kernel: SvmKernel,
    pub c: f64,
    /// LaSVM passes over the data (smartcore's `epoch`).
    pub epochs: usize,
    /// Train on at most this many vectors (a seeded subsample, every class
    /// kept in proportion): smartcore's solver grows faster than linearly
    /// in N and the augmented folds hold ~6000 sequences.
    pub max_train_vectors: usize,
    pub seed: u64,
}

impl SvmConfig {
    pub fn label(&self) -> String {
        match self.kernel {
            SvmKernel::Rbf => format!("rbf C={}", self.c),
            SvmKernel::Polynomial { degree } => format!("poly{degree} C={}", self.c),
        }
    }
}

struct Owner {
    x: DenseMatrix<f64>,
    /// One-vs-rest labels per class: +1 for the class, -1 otherwise.
    ys: Vec<Vec<i32>>,
    params: Params,
}

self_cell!(
    struct Cell {
        owner: Owner,
        #[covariant]
        dependent: Machines,
    }
);

/// `p = 1 / (1 + exp(a f + b))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Platt {
    pub a: f64,
    pub b: f64,
}

impl Platt {
    pub fn prob(&self, f: f64) -> f64 {
        let z = self.a * f + self.b;
        if z >= 0.0 {
            (-z).exp() / (1.0 + (-z).exp())
        } else {
            1.0 / (1.0 + z.exp())
        }
    }

    /// Platt's method with Lin, Lin and Weng's Newton iteration and
    /// smoothed targets.
    pub fn fit(decisions: &[f64], positive: &[bool]) -> Platt {
        let n_pos = positive.iter().filter(|&&p| p).count() as f64;
        let n_neg = positive.len() as f64 - n_pos;
        let hi = (n_pos + 1.0) / (n_pos + 2.0);
        let lo = 1.0 / (n_neg + 2.0);
        let t: Vec<f64> = positive.iter().map(|&p| if p { hi } else { lo }).collect();
        let (mut a, mut b) = (0.0, ((n_neg + 1.0) / (n_pos + 1.0)).ln());
        let objective = |a: f64, b: f64| -> f64 {
            decisions
                .iter()
                .zip(&t)
                .map(|(f, ti)| {
                    let z = a * f + b;
                    if z >= 0.0 { ti * z + (1.0 + (-z).exp()).ln() } else { (ti - 1.0) * z + (1.0 + z.exp()).ln() }
                })
                .sum()
        };
        let mut value = objective(a, b);
        for _ in 0..100 {
            let (mut h11, mut h22, mut h21, mut g1, mut g2) = (1e-12, 1e-12, 0.0, 0.0, 0.0);
            for (f, ti) in decisions.iter().zip(&t) {
                let p = Platt { a, b }.prob(*f);
                let q = 1.0 - p;
                let d2 = p * q;
                h11 += f * f * d2;
                h22 += d2;
                h21 += f * d2;
                let d1 = ti - p;
                g1 += f * d1;
                g2 += d1;
            }
            if g1.abs() < 1e-5 && g2.abs() < 1e-5 {
                break;
            }
            let det = h11 * h22 - h21 * h21;
            let da = -(h22 * g1 - h21 * g2) / det;
            let db = -(-h21 * g1 + h11 * g2) / det;
            let gd = g1 * da + g2 * db;
            let mut step = 1.0;
            let mut moved = false;
            while step >= 1e-10 {
                let (na, nb) = (a + step * da, b + step * db);
                let v = objective(na, nb);
                if v < value + 1e-4 * step * gd {
                    a = na;
                    b = nb;
                    value = v;
                    moved = true;
                    break;
                }
                step /= 2.0;
            }
            if !moved {
                break;
            }
        }
        Platt { a, b }
    }
}

/// At most `max` items, each kept with the same probability (so classes
/// stay in proportion), chosen by a seeded shuffle; order preserved.
fn subsample<'a>(items: &[(&'a [Vec<f32>], usize)], max: usize, seed: u64) -> Vec<(&'a [Vec<f32>], usize)> {
    if items.len() <= max {
        return items.to_vec();
    }
    let mut rng = crate::rng::SplitMix64::new(seed ^ 0x5356_4d00);
    let mut keys: Vec<(u64, usize)> = (0..items.len()).map(|i| (rng.next_u64(), i)).collect();
    keys.sort_unstable();
    let mut keep: Vec<usize> = keys.iter().take(max).map(|&(_, i)| i).collect();
    keep.sort_unstable();
    keep.into_iter().map(|i| items[i]).collect()
}

/// A trained one-vs-rest SVM with Platt-scaled outputs.
pub struct Svm {
    name: String,
    setting: Setting,
    dim: usize,
    standardizer: Standardizer,
    platt: Vec<Platt>,
    cell: Cell,
}

impl std::fmt::Debug for Svm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Svm").field("name", &self.name).field("platt", &self.platt).finish_non_exhaustive()
    }
}

fn smartcore_error(e: smartcore::error::Failed) -> BaselineError {
    BaselineError::Smartcore(e.to_string())
}

impl Svm {
    /// `sequences` are training sequences (left-padded or not) with their
    /// class index in `setting.classes()`.
    pub fn fit(
        name: &str,
        setting: Setting,
        sequences: &[(&[Vec<f32>], usize)],
        config: &SvmConfig,
    ) -> Result<Svm, BaselineError> {
        let dim = sequences.iter().find_map(|(s, _)| s.first()).map(Vec::len).ok_or(BaselineError::NoTrainingData)?;
        let sequences = subsample(sequences, config.max_train_vectors, config.seed);
        let sequences = sequences.as_slice();
        let raw: Vec<Vec<f64>> = sequences.iter().map(|(s, _)| concat_prefix(s, dim)).collect();
        let standardizer = Standardizer::fit(&raw);
        let rows: Vec<Vec<f64>> = raw.iter().map(|v| standardizer.apply(v)).collect();
        let k = setting.classes().len();
        for c in 0..k {
            if !sequences.iter().any(|(_, y)| *y == c) {
                return Err(BaselineError::MissingClass(setting.classes()[c].name().to_string()));
            }
        }
        let ys: Vec<Vec<i32>> = (0..k).map(|c| sequences.iter().map(|(_, y)| if *y == c { 1 } else { -1 }).collect()).collect();
        let gamma = 1.0 / rows.first().map(Vec::len).unwrap_or(1).max(1) as f64;
        let kernel = match config.kernel {
            SvmKernel::Rbf => Kernels::rbf().with_gamma(gamma),
            SvmKernel::Polynomial { degree } => Kernels::polynomial().with_gamma(gamma).with_degree(f64::from(degree)).with_coef0(1.0),
        };
        let params = Params::default()
            .with_c(config.c)
            .with_epoch(config.epochs)
            .with_kernel(kernel)
            .with_seed(Some(config.seed));
        // smartcore 0.7.0's solver copies only the first N values of each
        // row (`take(n)` with n the sample count), which would silently
        // truncate vectors when N < dim and later panic; refuse instead.
        let width = rows.first().map_or(0, Vec::len);
        if rows.len() < width {
            return Err(BaselineError::Config(format!("SVM needs at least as many training vectors ({}) as dimensions ({width})", rows.len())));
        }
        let x = DenseMatrix::from_2d_vec(&rows).map_err(smartcore_error)?;
        let cell = Cell::try_new(Owner { x, ys, params }, |o| {
            o.ys.iter().map(|y| SVC::fit(&o.x, y, &o.params)).collect::<Result<Machines<'_>, _>>()
        })
        .map_err(smartcore_error)?;
        let platt = cell
            .with_dependent(|o, machines| {
                machines
                    .iter()
                    .zip(&o.ys)
                    .map(|(m, y)| {
                        let f = m.decision_function(&o.x)?;
                        let pos: Vec<bool> = y.iter().map(|&v| v > 0).collect();
                        Ok(Platt::fit(&f, &pos))
                    })
                    .collect::<Result<Vec<_>, smartcore::error::Failed>>()
            })
            .map_err(smartcore_error)?;
        Ok(Svm { name: name.to_string(), setting, dim, standardizer, platt, cell })
    }

    /// Class probabilities (K, the setting's order) of one concatenated
    /// vector: Platt-scaled one-vs-rest decisions, normalised. When every
    /// machine puts the vector at probability 0 there is no answer, and
    /// that is an error, not a uniform guess.
    fn class_probs(&self, vector: &[f64]) -> Result<Vec<f64>, BaselineError> {
        let row = self.standardizer.apply(vector);
        let x = DenseMatrix::from_2d_vec(&vec![row]).map_err(smartcore_error)?;
        let p = self
            .cell
            .borrow_dependent()
            .iter()
            .zip(&self.platt)
            .map(|(m, pl)| {
                let d = m.decision_function(&x)?;
                Ok(pl.prob(d.first().copied().unwrap_or(f64::NAN)))
            })
            .collect::<Result<Vec<f64>, smartcore::error::Failed>>()
            .map_err(smartcore_error)?;
        let total: f64 = p.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(BaselineError::Score(format!("every one-vs-rest machine gives probability {total} (sum)")));
        }
        Ok(p.iter().map(|x| x / total).collect())
    }
}

impl SequenceModel for Svm {
    fn name(&self) -> &str {
        &self.name
    }

    fn setting(&self) -> Setting {
        self.setting
    }

    fn zero_state(&self) -> StepState {
        StepState::new(WindowState::new(self.dim))
    }

    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        window_step(&self.name, self.dim, state, window, |v| self.class_probs(v))
    }
}
