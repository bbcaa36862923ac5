//! `--model`, defined once for every command that runs an anticipator
//! (`eval`, `stress`, `suite run`, `run --rerun`): a weights file, or a
//! baseline's name, fitted here before the command starts.
//!
//! A baseline is fitted on the training part of published fold 1 of
//! `all_new_features`, the shipped F-RNN-EL's own fold and setting (its
//! layout is what the extractor gives simulated drives too), and its
//! candidate and threshold are picked on held-out training events, as
//! `b4c paper`'s validation protocol does
//! ([`anticipator::baselines::deploy`]). `--fit-seed` fixes everything
//! random in it, so the same seed gives the same model.

use std::path::PathBuf;
use std::str::FromStr;
use std::time::Instant;

use anticipator::baselines::deploy::fit_deployed;
use anticipator::baselines::{BaselineConfig, BaselineKind};
use anticipator::import::fold_pickle::read_fold;
use anticipator::model::load;
use anticipator::setting::Setting;
use anticipator::sequence_model::SequenceModel;
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use crate::data_dir;

/// The published setting and fold a baseline named by `--model` is fitted
/// on: the shipped anticipator's.
pub const FIT_SETTING: Setting = Setting::AllNewFeatures;
pub const FIT_FOLD: usize = 1;

/// What `--model` names.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelChoice {
    /// A weights file, its JSON card beside it.
    Weights(PathBuf),
    Baseline(BaselineKind),
}

impl FromStr for ModelChoice {
    type Err = std::convert::Infallible;

    /// A baseline's name wins over a file of that name; `./svm` is the file.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(BaselineKind::from_name(s).map_or_else(|| ModelChoice::Weights(PathBuf::from(s)), ModelChoice::Baseline))
    }
}

fn model_help() -> String {
    format!(
        "The anticipator: a weights file (its .json card beside it) or a baseline, one of {}; a baseline is \
         fitted first on the training part of published fold {FIT_FOLD} of {FIT_SETTING} (the shipped model's), \
         its candidate and threshold picked on held-out training events as `b4c paper --protocols validation` \
         does [default: the shipped F-RNN-EL]",
        BaselineKind::names().join(", ")
    )
}

#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    #[arg(long, value_name = "FILE|BASELINE", help = model_help())]
    pub model: Option<ModelChoice>,
    /// Seed of a baseline's fit (--model BASELINE): its EM starts,
    /// subsamples and validation split
    #[arg(long, default_value_t = 1)]
    pub fit_seed: u64,
}

/// How a baseline was fitted, for reports.
#[derive(Debug, Clone, Serialize)]
pub struct Fit {
    pub setting: &'static str,
    pub fold: usize,
    pub seed: u64,
    pub train_sequences: usize,
    pub candidate: String,
    pub validation_f1: f64,
    /// Wall time, kept out of reports that must repeat byte for byte.
    #[serde(skip)]
    pub fit_s: f64,
}

/// The model a command runs and the threshold it runs at.
pub struct Anticipator {
    pub model: Box<dyn SequenceModel>,
    pub threshold: f32,
    /// What `--model` named: the weights file's path or the baseline's name.
    pub source: String,
    /// Set for a baseline.
    pub fit: Option<Fit>,
}

impl ModelArgs {
    /// Loads the weights, or fits the baseline (seconds to a minute or so;
    /// see the README's baseline table).
    pub fn load(&self) -> Result<Anticipator> {
        match &self.model {
            Some(ModelChoice::Baseline(kind)) => fit_baseline(*kind, self.fit_seed),
            Some(ModelChoice::Weights(path)) => load_weights(path.clone()),
            None => load_weights(data_dir::default_model_path()),
        }
    }
}

fn load_weights(path: PathBuf) -> Result<Anticipator> {
    let model = load(&path).with_context(|| format!("cannot load the model {}", path.display()))?;
    Ok(Anticipator { threshold: model.threshold(), model: Box::new(model), source: path.display().to_string(), fit: None })
}

fn fit_baseline(kind: BaselineKind, seed: u64) -> Result<Anticipator> {
    let dir = data_dir::or_default(None, "folds")?.join(FIT_SETTING.name()).join(format!("fold_{FIT_FOLD}"));
    data_dir::require_dir(&dir, "fold")?;
    let fold = read_fold(&dir).with_context(|| format!("cannot read the fold {}", dir.display()))?;
    let start = Instant::now();
    let config = BaselineConfig { seed, ..BaselineConfig::default() };
    let deployed = fit_deployed(kind, &config, FIT_SETTING, &fold.train.sequences)
        .with_context(|| format!("cannot fit {} on {}", kind.name(), dir.display()))?;
    let fit = Fit {
        setting: FIT_SETTING.name(),
        fold: FIT_FOLD,
        seed,
        train_sequences: fold.train.sequences.len(),
        candidate: deployed.candidate,
        validation_f1: deployed.validation_f1,
        fit_s: start.elapsed().as_secs_f64(),
    };
    Ok(Anticipator { model: deployed.model, threshold: deployed.threshold, source: kind.name().to_string(), fit: Some(fit) })
}

/// Parses a baseline name; clap lists the names (from [`BaselineKind`])
/// in the help and in its errors.
pub fn baseline_parser() -> impl clap::builder::TypedValueParser<Value = BaselineKind> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(BaselineKind::names()).try_map(|s| s.parse::<BaselineKind>())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_baseline_name_is_a_baseline_and_anything_else_a_file() {
        for kind in BaselineKind::ALL.into_iter().chain(BaselineKind::EXTRA) {
            assert_eq!(kind.name().parse::<ModelChoice>(), Ok(ModelChoice::Baseline(kind)));
        }
        assert_eq!("./svm".parse::<ModelChoice>(), Ok(ModelChoice::Weights(PathBuf::from("./svm"))));
        assert_eq!("m.safetensors".parse::<ModelChoice>(), Ok(ModelChoice::Weights(PathBuf::from("m.safetensors"))));
    }

    #[test]
    fn the_help_lists_every_baseline() {
        let help = model_help();
        for name in BaselineKind::names() {
            assert!(help.contains(name), "{name} missing from {help}");
        }
    }
}
