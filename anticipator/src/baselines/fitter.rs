//! The baselines as [`Fitter`]s of the `b4c paper` harness
//! ([`crate::train::paper`]): each hands every hyper-parameter setting it
//! cross-validates over as one candidate, so the harness picks it (and the
//! threshold) under either protocol exactly as it picks the deep models'
//! checkpoints.

use super::chance::Chance;
use super::em::EmConfig;
use super::forest::{Forest, ForestConfig};
use super::hmm::GaussianHmm;
use super::iohmm::{IoHmm, IoSequence};
use super::likelihood::{ClassModel, Encoding, LikelihoodClassifier};
use super::svm::{Svm, SvmConfig, SvmKernel};
use super::{BaselineError, FeatureView, Scaler};
use crate::import::fold_pickle::LabelledSequence;
use crate::scoring::Setting;
use crate::sequence_model::SequenceModel;
use crate::train::paper::{CandidateSink, Fitter, PaperError};

/// The baseline rows of Tables I and II.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BaselineKind {
    Chance,
    Svm,
    RandomForest,
    HmmE,
    HmmF,
    HmmEF,
    /// The paper's inference (its eq. for `P_M`): the likelihood of the
    /// inside *and* outside sequences, `P(x | M) P(z | x, M)`. The IOHMM
    /// gives `P(z | x, M)`; the paper leaves the form of `P(x | M)` open,
    /// and we take a per-class Gaussian HMM over the outside features.
    Iohmm,
    /// AIO-HMM scored the same way.
    AioHmm,
    /// IOHMM scored by `P(z | x, M)` alone, the quantity training
    /// maximises (beyond the paper's rows: it shows what `P(x | M)` adds).
    IohmmCond,
    /// AIO-HMM scored the same way.
    AioHmmCond,
}

impl BaselineKind {
    pub const ALL: [BaselineKind; 8] = [
        BaselineKind::Chance,
        BaselineKind::Svm,
        BaselineKind::RandomForest,
        BaselineKind::HmmE,
        BaselineKind::HmmF,
        BaselineKind::HmmEF,
        BaselineKind::Iohmm,
        BaselineKind::AioHmm,
    ];

    /// The row's model name in `paper.json`.
    pub fn name(self) -> &'static str {
        match self {
            BaselineKind::Chance => "chance",
            BaselineKind::Svm => "svm",
            BaselineKind::RandomForest => "random-forest",
            BaselineKind::HmmE => "hmm-e",
            BaselineKind::HmmF => "hmm-f",
            BaselineKind::HmmEF => "hmm-e+f",
            BaselineKind::Iohmm => "iohmm",
            BaselineKind::AioHmm => "aio-hmm",
            BaselineKind::IohmmCond => "iohmm-cond",
            BaselineKind::AioHmmCond => "aio-hmm-cond",
        }
    }

    /// Variants beyond the paper's rows.
    pub const EXTRA: [BaselineKind; 2] = [BaselineKind::IohmmCond, BaselineKind::AioHmmCond];

    pub fn from_name(name: &str) -> Option<BaselineKind> {
        BaselineKind::ALL.into_iter().chain(BaselineKind::EXTRA).find(|k| k.name() == name)
    }

    /// Every baseline's name, the paper's rows first: what help texts and
    /// error messages list.
    pub fn names() -> Vec<&'static str> {
        BaselineKind::ALL.iter().chain(&BaselineKind::EXTRA).map(|k| k.name()).collect()
    }

    fn autoregressive(self) -> bool {
        matches!(self, BaselineKind::AioHmm | BaselineKind::AioHmmCond)
    }

    fn input_likelihood(self) -> bool {
        matches!(self, BaselineKind::Iohmm | BaselineKind::AioHmm)
    }
}

/// One hyper-parameter setting of a baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Candidate {
    None,
    Svm(SvmConfig),
    Forest(ForestConfig),
    /// An EM model with this many hidden states.
    States(usize),
}

impl Candidate {
    pub fn label(&self) -> String {
        match self {
            Candidate::None => "-".into(),
            Candidate::Svm(c) => c.label(),
            Candidate::Forest(c) => format!("{} trees depth {}", c.trees, c.max_depth),
            Candidate::States(s) => format!("{s} states"),
        }
    }
}

/// What the baselines cross-validate over, and how hard they train.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineConfig {
    pub seed: u64,
    /// Hidden-state counts tried for every HMM-family model (the paper
    /// cross-validates it for the AIO-HMM; we do it for all of them).
    pub states: Vec<usize>,
    pub em: EmConfig,
    /// SVM: penalty C values, each tried with every kernel.
    pub svm_c: Vec<f64>,
    pub svm_kernels: Vec<SvmKernel>,
    pub svm_epochs: usize,
    pub svm_max_train_vectors: usize,
    pub forest: ForestConfig,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        BaselineConfig {
            seed: 1,
            states: vec![2, 3, 4],
            em: EmConfig::default(),
            svm_c: vec![1.0, 10.0],
            svm_kernels: vec![SvmKernel::Rbf, SvmKernel::Polynomial { degree: 2 }],
            svm_epochs: 2,
            svm_max_train_vectors: 400,
            forest: ForestConfig::default(),
        }
    }
}

/// A baseline family for the harness.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineFitter {
    pub kind: BaselineKind,
    pub config: BaselineConfig,
}

impl BaselineFitter {
    pub fn new(kind: BaselineKind, config: BaselineConfig) -> Self {
        BaselineFitter { kind, config }
    }

    /// The candidates the harness chooses among, in order (ties go to the
    /// earlier one, so simpler settings come first).
    pub fn candidates(&self) -> Vec<Candidate> {
        let c = &self.config;
        match self.kind {
            BaselineKind::Chance => vec![Candidate::None],
            BaselineKind::Svm => c
                .svm_kernels
                .iter()
                .flat_map(|&kernel| {
                    c.svm_c.iter().map(move |&cv| Candidate::Svm(SvmConfig { kernel, c: cv, epochs: c.svm_epochs, max_train_vectors: c.svm_max_train_vectors, seed: c.seed }))
                })
                .collect(),
            BaselineKind::RandomForest => vec![Candidate::Forest(ForestConfig { seed: c.seed, ..c.forest })],
            _ => c.states.iter().map(|&s| Candidate::States(s)).collect(),
        }
    }

    /// Trains one candidate on a fold's training sequences.
    pub fn train(&self, setting: Setting, train: &[LabelledSequence], candidate: &Candidate, fold: usize) -> Result<Box<dyn SequenceModel>, BaselineError> {
        let examples = examples(setting, train)?;
        let name = self.kind.name();
        Ok(match (self.kind, candidate) {
            (BaselineKind::Chance, _) => Box::new(Chance { setting, seed: self.config.seed ^ (fold as u64).wrapping_mul(0x9E37_79B9) }),
            (BaselineKind::Svm, Candidate::Svm(cfg)) => Box::new(Svm::fit(name, setting, &borrowed(&examples), cfg)?),
            (BaselineKind::RandomForest, Candidate::Forest(cfg)) => Box::new(Forest::fit(name, setting, &borrowed(&examples), cfg)?),
            (kind, Candidate::States(states)) => {
                let em = EmConfig { states: *states, seed: self.config.seed, ..self.config.em };
                Box::new(fit_likelihood(kind, setting, &examples, &em)?)
            }
            (kind, c) => return Err(BaselineError::Config(format!("{} cannot train candidate {}", kind.name(), c.label()))),
        })
    }
}

impl Fitter for BaselineFitter {
    fn name(&self) -> String {
        self.kind.name().to_string()
    }

    fn fit(&self, setting: Setting, train: &[LabelledSequence], fold: usize, sink: &mut CandidateSink) -> Result<(), PaperError> {
        for candidate in self.candidates() {
            let model = self.train(setting, train, &candidate, fold).map_err(|e| PaperError::Fit(format!("{}: {e}", self.kind.name())))?;
            sink(&candidate.label(), model.as_ref())?;
        }
        Ok(())
    }
}

/// A training sequence without padding and its class index in
/// `setting.classes()`.
pub struct Example {
    pub features: Vec<Vec<f32>>,
    pub class: usize,
}

/// Unpadded training sequences with their class (the last step's label).
pub fn examples(setting: Setting, train: &[LabelledSequence]) -> Result<Vec<Example>, BaselineError> {
    let k = setting.classes().len();
    let out: Vec<Example> = train
        .iter()
        .filter_map(|s| {
            let u = s.unpadded();
            let label = usize::from(*u.labels.last()?);
            (1..=k).contains(&label).then_some(Example { features: u.features, class: label - 1 })
        })
        .collect();
    if out.is_empty() {
        return Err(BaselineError::NoTrainingData);
    }
    Ok(out)
}

fn borrowed(examples: &[Example]) -> Vec<(&[Vec<f32>], usize)> {
    examples.iter().map(|e| (e.features.as_slice(), e.class)).collect()
}

/// One generative model per class, all on one feature scaling fitted on
/// the whole training fold (so their likelihoods are comparable).
pub fn fit_likelihood(kind: BaselineKind, setting: Setting, examples: &[Example], em: &EmConfig) -> Result<LikelihoodClassifier, BaselineError> {
    let classes = setting.classes();
    let dim = examples.iter().find_map(|e| e.features.first()).map(Vec::len).ok_or(BaselineError::NoTrainingData)?;
    let view = match kind {
        BaselineKind::HmmE => Some(FeatureView::Outside),
        BaselineKind::HmmF => Some(FeatureView::Face),
        BaselineKind::HmmEF => Some(FeatureView::Both),
        BaselineKind::Iohmm | BaselineKind::AioHmm | BaselineKind::IohmmCond | BaselineKind::AioHmmCond => None,
        other => return Err(BaselineError::Config(format!("{} is not a likelihood model", other.name()))),
    };
    let select_all = |v: FeatureView| -> Vec<Vec<f64>> { examples.iter().flat_map(|e| e.features.iter().map(move |w| v.select(w))).collect() };
    let encoding = match view {
        Some(view) => {
            let frames = select_all(view);
            Encoding::Joint { view, scaler: Scaler::fit(frames.iter().map(Vec::as_slice)) }
        }
        None => {
            let x = select_all(FeatureView::Outside);
            let z = select_all(FeatureView::Face);
            Encoding::InputOutput { inputs: Scaler::fit(x.iter().map(Vec::as_slice)), outputs: Scaler::fit(z.iter().map(Vec::as_slice)) }
        }
    };
    let mut models = Vec::with_capacity(classes.len());
    let mut input_models = Vec::new();
    for (c, maneuver) in classes.iter().enumerate() {
        let mine: Vec<&Example> = examples.iter().filter(|e| e.class == c).collect();
        if mine.is_empty() {
            return Err(BaselineError::MissingClass(maneuver.name().to_string()));
        }
        let model = match view {
            None => {
                let seqs: Vec<IoSequence> = mine.iter().map(|e| encoding.io_sequence(&e.features)).collect();
                if kind.input_likelihood() {
                    let refs: Vec<&[Vec<f64>]> = seqs.iter().map(|q| q.inputs.as_slice()).collect();
                    input_models.push(GaussianHmm::fit(&refs, em)?.0);
                }
                ClassModel::Io(IoHmm::fit(&seqs, kind.autoregressive(), em)?.0)
            }
            _ => {
                let seqs: Vec<Vec<Vec<f64>>> = mine.iter().map(|e| encoding.hmm_sequence(&e.features)).collect();
                let refs: Vec<&[Vec<f64>]> = seqs.iter().map(Vec::as_slice).collect();
                ClassModel::Hmm(GaussianHmm::fit(&refs, em)?.0)
            }
        };
        models.push(model);
    }
    let input_models = kind.input_likelihood().then_some(input_models);
    Ok(LikelihoodClassifier { name: kind.name().to_string(), setting, dim, encoding, models, input_models })
}

/// The paper's figures for a baseline row: `(Pr, Re, TTM, fpp)` in percent
/// and seconds (Tables I and II); `None` for other models. Chance has no
/// TTM or fpp in the paper (reported as 0 / `None`).
pub fn paper_figures(setting: &str, model: &str) -> Option<(f64, f64, f64, Option<f64>)> {
    Some(match (setting, model) {
        ("lane", "chance") => (33.3, 33.3, 0.0, None),
        ("turns", "chance") => (33.3, 33.3, 0.0, None),
        ("all", "chance") => (20.0, 20.0, 0.0, None),
        ("lane", "svm") => (73.7, 57.8, 2.40, Some(15.3)),
        ("turns", "svm") => (64.7, 47.2, 2.40, Some(13.3)),
        ("all", "svm") => (43.7, 37.7, 1.20, Some(24.0)),
        ("lane", "random-forest") => (71.2, 53.4, 3.00, Some(16.2)),
        ("turns", "random-forest") => (68.6, 44.4, 1.20, Some(12.9)),
        ("all", "random-forest") => (51.9, 27.7, 1.20, Some(17.5)),
        ("lane", "hmm-e") => (75.0, 60.4, 3.46, Some(36.2)),
        ("turns", "hmm-e") => (74.4, 66.6, 4.04, Some(33.3)),
        ("all", "hmm-e") => (63.9, 60.2, 3.26, Some(63.8)),
        ("lane", "hmm-f") => (76.4, 75.2, 3.62, Some(23.1)),
        ("turns", "hmm-f") => (75.6, 60.1, 3.58, Some(23.3)),
        ("all", "hmm-f") => (64.2, 36.8, 2.61, Some(11.5)),
        ("lane", "hmm-e+f") => (80.9, 79.6, 3.61, Some(30.0)),
        ("turns", "hmm-e+f") => (73.5, 75.3, 4.53, Some(21.2)),
        ("all", "hmm-e+f") => (67.8, 67.7, 3.72, Some(40.7)),
        ("lane", "iohmm") => (81.6, 79.6, 3.98, Some(28.4)),
        ("turns", "iohmm") => (77.6, 75.9, 4.42, Some(25.0)),
        ("all", "iohmm") => (74.2, 71.2, 3.83, Some(40.0)),
        ("lane", "aio-hmm") => (83.8, 79.2, 3.80, Some(24.6)),
        ("turns", "aio-hmm") => (80.8, 75.2, 4.16, Some(20.0)),
        ("all", "aio-hmm") => (77.4, 71.2, 3.53, Some(30.7)),
        _ => return None,
    })
}

/// The published folds of a setting (`<data_root>/folds/<setting>/fold_k`)
/// as the harness's [`FoldData`](crate::train::paper::FoldData).
pub fn load_published_folds(data_root: &std::path::Path, setting: Setting) -> Result<Vec<crate::train::paper::FoldData>, BaselineError> {
    use crate::import::fold_pickle::{fold_dirs, read_fold};
    let fold_error = |e: &dyn std::fmt::Display| BaselineError::Fold(e.to_string());
    let dirs = fold_dirs(&data_root.join("folds").join(setting.name())).map_err(|e| fold_error(&e))?;
    dirs.iter()
        .enumerate()
        .map(|(i, dir)| {
            let fold = read_fold(dir).map_err(|e| fold_error(&e))?;
            crate::train::data::check_actions(&fold.train, setting).map_err(|e| fold_error(&e))?;
            let test = crate::train::data::events_from_split(&fold.test, setting).map_err(|e| fold_error(&e))?;
            Ok(crate::train::paper::FoldData { fold: i + 1, train: fold.train.sequences, test })
        })
        .collect()
}

/// Every baseline of Tables I and II as a fitter, in table order: what the
/// `b4c paper` command adds to its deep-model fitters.
pub fn all_fitters(config: &BaselineConfig) -> Vec<BaselineFitter> {
    BaselineKind::ALL.iter().map(|&k| BaselineFitter::new(k, config.clone())).collect()
}

impl std::str::FromStr for BaselineKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BaselineKind::from_name(s).ok_or_else(|| format!("unknown baseline {s:?}: expected one of {}", BaselineKind::names().join(", ")))
    }
}

impl std::fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
