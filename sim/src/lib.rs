//! The b4c simulator: SUMO traffic in-process, the ego car, the driver's head
//! and the cabin camera, producing episodes in the `anticipator` form.

pub use anticipator;

pub mod python_env;
pub mod sumo;
