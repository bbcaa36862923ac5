//! The anticipation stack of b4c: episodes, importers, feature extraction,
//! models, training and scoring. Knows nothing of SUMO or Python.

pub mod episode;
pub mod import;

pub use episode::{Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, Source};
