//! The recurrent models of [`crate::train`] as a [`Fitter`] of the
//! paper's harness.

use std::cell::Cell;

use super::{CandidateSink, Fitter, Flow, PaperError};
use crate::setting::Setting;
use crate::train::data::LabelledSequence;
use crate::train::{train, Checkpoint, TrainConfig, TrainError};

/// The recurrent models as a [`Fitter`]: every checkpoint is a
/// candidate.
pub struct RnnFitter<'a> {
    pub cfg: TrainConfig,
    /// Called after every epoch with `(fold, epoch, loss)`.
    pub on_epoch: &'a dyn Fn(usize, usize, f64),
}

impl Fitter for RnnFitter<'_> {
    fn name(&self) -> String {
        self.cfg.kind.name().to_string()
    }

    fn fit(
        &self,
        setting: Setting,
        train_set: &[LabelledSequence],
        fold: usize,
        sink: &mut CandidateSink,
    ) -> Result<(), PaperError> {
        let mut cfg = self.cfg.clone();
        cfg.setting = setting;
        let mut on_epoch = |epoch: usize, loss: f64| (self.on_epoch)(fold, epoch, loss);
        // The training loop stops on a callback error; a stop the sink
        // asked for is told apart from a real error by this flag.
        let stopped = Cell::new(false);
        let mut on_checkpoint = |c: Checkpoint| match sink(&format!("epoch {}", c.epoch), c.model).map(|v| v.flow) {
            Ok(Flow::Continue) => Ok(()),
            Ok(Flow::Stop) => {
                stopped.set(true);
                Err(TrainError::Callback(format!("stopped early at epoch {}", c.epoch)))
            }
            Err(e) => Err(TrainError::Callback(e.to_string())),
        };
        match train(&cfg, train_set, &mut on_epoch, &mut on_checkpoint) {
            Ok(_) => Ok(()),
            Err(_) if stopped.get() => Ok(()),
            Err(e) => Err(PaperError::Fit(e.to_string())),
        }
    }
}
