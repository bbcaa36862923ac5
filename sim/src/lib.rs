//! The b4c simulator: SUMO traffic in-process, the ego car, the driver's head
//! and the cabin camera, producing episodes in the `anticipator` form.
//!
//! One run ([`run::run`]) is a loop of named stages per 0.04 s frame (SUMO,
//! driver, ego physics, coupling, observe, record), each timed; see
//! `run.rs`.

pub use anticipator;

pub mod demand;
pub mod driver;
pub mod ego;
pub mod error;
pub mod following;
pub mod labels;
pub mod netgen;
pub mod network;
pub mod python_env;
pub mod record;
pub mod rng;
pub mod run;
pub mod scenario;
pub mod stepper;
pub mod sumo;

pub use error::SimError;
pub use scenario::Scenario;
pub mod head;
pub mod knobs;
pub mod cabin;
pub mod detect;
pub mod calibrate;
pub mod generate;
