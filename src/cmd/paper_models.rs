//! The model names `b4c paper --models` takes: the recurrent kinds of
//! `anticipator::model` and the other causal families (the TCN of
//! `anticipator::tcn`), each made into the report's `Fitter`.

use std::fmt;
use std::str::FromStr;

use anticipator::model::ModelKind;
use anticipator::paper::blend_fitter::BlendFitter;
use anticipator::paper::rnn_fitter::RnnFitter;
use anticipator::paper::Fitter;
use anticipator::setting::Setting;
use anticipator::tcn::fitter::TcnFitter;
use anticipator::tcn::train::TcnConfig;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperModel {
    Rnn(ModelKind),
    /// The dilated causal convolution, one seed.
    Tcn,
    /// Its ensemble of three seeds.
    TcnPlus,
    /// F-RNN-EL and `tcn+` averaged per window, each member's checkpoint
    /// and the weights picked on the validation events.
    Blend,
}

/// The members of `blend`, in training order (F-RNN-EL first, so its
/// early stop is the one it has alone).
const BLEND_MEMBERS: [PaperModel; 2] = [PaperModel::Rnn(ModelKind::FRnnEl), PaperModel::TcnPlus];

/// The TCN's hyper-parameter grid, `(hidden units, learning rate)`: each
/// point's checkpoints are candidates picked on the validation events.
const TCN_GRID: [(usize, f64); 6] = [(16, 1e-3), (16, 5e-3), (32, 1e-3), (32, 5e-3), (64, 1e-3), (64, 5e-3)];

/// Members of `tcn+`.
const TCN_PLUS_MEMBERS: usize = 3;

impl PaperModel {
    pub fn name(self) -> &'static str {
        match self {
            PaperModel::Rnn(k) => k.name(),
            PaperModel::Tcn => "tcn",
            PaperModel::TcnPlus => "tcn+",
            PaperModel::Blend => "blend",
        }
    }

    /// The recurrent kind, for what only the RNNs support (synthetic
    /// pre-training).
    pub fn rnn(self) -> Option<ModelKind> {
        match self {
            PaperModel::Rnn(k) => Some(k),
            _ => None,
        }
    }

    /// Epochs per training run and the runs per epoch (ensemble members,
    /// grid points), for the progress bar's estimate of the cost.
    pub fn cost_epochs(self, epochs: Option<usize>, seed: u64, threads: usize) -> (usize, usize) {
        match self {
            PaperModel::Rnn(kind) => {
                let cfg = super::train::config(kind, Setting::All, epochs, None, seed, threads);
                (cfg.epochs, cfg.members.max(1))
            }
            PaperModel::Tcn | PaperModel::TcnPlus => {
                let members = if self == PaperModel::TcnPlus { TCN_PLUS_MEMBERS } else { 1 };
                (epochs.unwrap_or(TcnConfig::new(Setting::All).epochs), members * TCN_GRID.len())
            }
            PaperModel::Blend => {
                // In the first member's epochs, the others' work added as runs.
                let costs: Vec<(usize, usize)> = BLEND_MEMBERS.iter().map(|m| m.cost_epochs(epochs, seed, threads)).collect();
                let first = costs.first().map_or(1, |c| c.0.max(1));
                (first, costs.iter().map(|&(e, r)| (e * r).div_ceil(first)).sum())
            }
        }
    }

    /// `patience` is the report's early stop, which a blend applies to each
    /// member on its own.
    pub fn fitter<'a>(self, epochs: Option<usize>, seed: u64, threads: usize, patience: Option<usize>, on_epoch: &'a dyn Fn(usize, usize, f64)) -> Box<dyn Fitter + 'a> {
        match self {
            PaperModel::Rnn(kind) => {
                let cfg = super::train::config(kind, Setting::All, epochs, None, seed, threads);
                Box::new(RnnFitter { cfg, on_epoch })
            }
            PaperModel::Tcn | PaperModel::TcnPlus => {
                let defaults = TcnConfig::new(Setting::All);
                let members = if self == PaperModel::TcnPlus { TCN_PLUS_MEMBERS } else { 1 };
                let grid = TCN_GRID
                    .iter()
                    .map(|&(hidden, learning_rate)| TcnConfig { hidden, learning_rate, epochs: epochs.unwrap_or(defaults.epochs), seed, members, ..defaults.clone() })
                    .collect();
                Box::new(TcnFitter { name: self.name().to_string(), grid })
            }
            PaperModel::Blend => Box::new(BlendFitter {
                name: self.name().to_string(),
                members: BLEND_MEMBERS.iter().map(|m| m.fitter(epochs, seed, threads, patience, on_epoch)).collect(),
                patience,
            }),
        }
    }
}

impl fmt::Display for PaperModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PaperModel {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "tcn" => Ok(PaperModel::Tcn),
            "tcn+" => Ok(PaperModel::TcnPlus),
            "blend" => Ok(PaperModel::Blend),
            _ => s.parse::<ModelKind>().map(PaperModel::Rnn).map_err(|_| {
                format!("unknown model {s:?}: expected s-rnn, f-rnn-ul, f-rnn-el, f-rnn-el+, tcn, tcn+ or blend")
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for m in [PaperModel::Rnn(ModelKind::FRnnEl), PaperModel::Rnn(ModelKind::SRnn), PaperModel::Tcn, PaperModel::TcnPlus, PaperModel::Blend] {
            assert_eq!(m.name().parse::<PaperModel>(), Ok(m));
        }
        assert!("gru".parse::<PaperModel>().unwrap_err().contains("tcn, tcn+ or blend"));
    }
}
