//! Stress sweeps (`b4c stress`): one knob at a time over a grid of values,
//! a generated data set per point, the anticipator scored on each with
//! bootstrap intervals, and the expected-monotone curves checked.

pub mod grid;
pub mod monotone;
pub mod report;
pub mod stats;
