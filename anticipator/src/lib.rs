//! The anticipation stack of b4c: episodes, importers, feature extraction,
//! models, training and scoring. Knows nothing of SUMO or Python.

pub mod atomic_file;
pub mod baselines;
pub mod blend;
pub mod causality;
pub mod class_mix;
pub mod dataset;
pub mod episode;
pub mod episode_eval;
pub mod episode_mcap;
pub mod features;
pub mod features_motion;
pub mod horizon_metrics;
pub mod import;
pub mod model;
pub mod paper;
pub mod realism;
pub mod reference_check;
pub mod rng;
pub mod scoring;
pub mod sequence_model;
pub mod setting;
pub mod splits;
pub mod tcn;
pub mod train;

pub use episode::{Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, Source};
