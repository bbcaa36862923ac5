//! The baselines as [`Fitter`]s of the `b4c paper` harness
//! ([`crate::paper`]): each hands every hyper-parameter setting it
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
use crate::train::data::LabelledSequence;
use crate::setting::Setting;
use crate::sequence_model::SequenceModel;
use crate::paper::{CandidateSink, Fitter, PaperError};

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
            // A grid is short and unordered: every setting is tried.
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
