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
    /// `blend` with F-RNN-EL at [`BLEND_PLUS_SEEDS`] seeds, each seed's
    /// checkpoint picked on the validation events, the seeds weighed as
    /// one family beside `tcn+`, each member the average of its
    /// [`BLEND_PLUS_TOP_K`] best checkpoints; the row picks one of its
    /// blends (each family alone among them), never a lone checkpoint.
    BlendPlus,
}

/// The member families of `blend`, in training order (F-RNN-EL first, so
/// its early stop is the one it has alone).
const BLEND_MEMBERS: [PaperModel; 2] = [PaperModel::Rnn(ModelKind::FRnnEl), PaperModel::TcnPlus];

/// F-RNN-EL seeds in `blend+`: its member `k` is seeded `seed + k *
/// SEED_STRIDE`, so member 0 is the F-RNN-EL row of the same `--seed` and
/// the members of `--seed 1` and `--seed 2` never share a seed.
const BLEND_PLUS_SEEDS: usize = 3;
const SEED_STRIDE: u64 = 1000;

/// Checkpoints averaged per `blend+` member: its best few on the
/// validation events rather than its single best.
const BLEND_PLUS_TOP_K: usize = 3;

/// The seeds a family of `blend+` trains at: F-RNN-EL at several, `tcn+`
/// (an ensemble of seeds already) at one.
fn family_seeds(model: PaperModel, seed: u64) -> Vec<u64> {
    match model {
        PaperModel::Rnn(_) => (0..BLEND_PLUS_SEEDS as u64).map(|k| seed.wrapping_add(k * SEED_STRIDE)).collect(),
        _ => vec![seed],
    }
}

/// The TCN's hyper-parameter grid, `(hidden units, learning rate)`: each
/// point's checkpoints are candidates picked on the validation events.
const TCN_GRID: [(usize, f64); 6] = [(16, 1e-3), (16, 5e-3), (32, 1e-3), (32, 5e-3), (64, 1e-3), (64, 5e-3)];

/// TCN epochs that cost one recurrent epoch, for the progress bar: a
/// `tcn+` grid on `lane`'s drive-grouped folds took 45 s here where the
/// recurrent rate estimated 678 s, against 12.5 s for 37.7 s for
/// F-RNN-EL (its prefixes folded into each event, a TCN epoch is about a
/// fifth of the work).
const TCN_EPOCHS_PER_RNN_EPOCH: usize = 5;

/// Members of `tcn+`.
const TCN_PLUS_MEMBERS: usize = 3;

impl PaperModel {
    pub fn name(self) -> &'static str {
        match self {
            PaperModel::Rnn(k) => k.name(),
            PaperModel::Tcn => "tcn",
            PaperModel::TcnPlus => "tcn+",
            PaperModel::Blend => "blend",
            PaperModel::BlendPlus => "blend+",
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
                (epochs.unwrap_or(TcnConfig::new(Setting::All).epochs), (members * TCN_GRID.len()).div_ceil(TCN_EPOCHS_PER_RNN_EPOCH))
            }
            PaperModel::Blend | PaperModel::BlendPlus => {
                // In the first member's epochs, the others' work added as runs.
                let seeds = |m: PaperModel| if self == PaperModel::BlendPlus { family_seeds(m, seed).len() } else { 1 };
                let costs: Vec<(usize, usize)> = BLEND_MEMBERS
                    .iter()
                    .map(|&m| {
                        let (e, r) = m.cost_epochs(epochs, seed, threads);
                        (e, r * seeds(m))
                    })
                    .collect();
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
                families: BLEND_MEMBERS.iter().map(|m| vec![m.fitter(epochs, seed, threads, patience, on_epoch)]).collect(),
                patience,
                blends_only: false,
                top_k: 1,
            }),
            PaperModel::BlendPlus => Box::new(BlendFitter {
                name: self.name().to_string(),
                families: BLEND_MEMBERS
                    .iter()
                    .map(|&m| family_seeds(m, seed).into_iter().map(|s| m.fitter(epochs, s, threads, patience, on_epoch)).collect())
                    .collect(),
                patience,
                blends_only: true,
                top_k: BLEND_PLUS_TOP_K,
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
            "blend+" => Ok(PaperModel::BlendPlus),
            _ => s.parse::<ModelKind>().map(PaperModel::Rnn).map_err(|_| {
                format!("unknown model {s:?}: expected s-rnn, f-rnn-ul, f-rnn-el, f-rnn-el+, tcn, tcn+, blend or blend+")
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for m in [PaperModel::Rnn(ModelKind::FRnnEl), PaperModel::Rnn(ModelKind::SRnn), PaperModel::Tcn, PaperModel::TcnPlus, PaperModel::Blend, PaperModel::BlendPlus] {
            assert_eq!(m.name().parse::<PaperModel>(), Ok(m));
        }
        assert!("gru".parse::<PaperModel>().unwrap_err().contains("tcn, tcn+, blend or blend+"));
    }

    #[test]
    fn blend_plus_seeds_f_rnn_el_apart_from_other_runs_and_tcn_plus_once() {
        assert_eq!(family_seeds(PaperModel::Rnn(ModelKind::FRnnEl), 1), [1, 1001, 2001]);
        assert_eq!(family_seeds(PaperModel::Rnn(ModelKind::FRnnEl), 2), [2, 1002, 2002]);
        assert_eq!(family_seeds(PaperModel::TcnPlus, 2), [2]);
        let (_, blend_runs) = PaperModel::Blend.cost_epochs(Some(10), 1, 1);
        let (_, plus_runs) = PaperModel::BlendPlus.cost_epochs(Some(10), 1, 1);
        assert!(plus_runs > blend_runs, "{plus_runs} runs against {blend_runs}");
        // F-RNN-EL's one run plus tcn+'s 18 at a fifth of the cost each.
        assert_eq!(blend_runs, 1 + 4);
    }
}
