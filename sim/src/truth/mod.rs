//! A run's ground truth: the maneuvers the ego physically made, detected
//! from its track and the lane geometry, and the labels and episodes cut
//! from them and the driver's intentions.

pub mod detect;
pub mod labels;
