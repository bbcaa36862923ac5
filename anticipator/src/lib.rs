//! The anticipation stack of b4c: episodes, importers, feature extraction,
//! models, training and scoring. Knows nothing of SUMO or Python.

pub mod episode;
pub mod episode_mcap;
pub mod features;
pub mod import;
pub mod reference_check;
pub mod scoring;
pub mod sequence_model;
pub mod splits;

pub use episode::{Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, Source};
