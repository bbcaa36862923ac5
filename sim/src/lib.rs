//! The b4c simulator: SUMO traffic in-process, the ego car, the driver's head
//! and the cabin camera, producing episodes in the `anticipator` form.
//!
//! One run ([`run::run`]) is a loop of named stages per 0.04 s frame (SUMO,
//! driver, ego physics, coupling, observe), then the drive's labels, inside
//! stream and recording; see [`run`]. The rooms, by concern:
//!
//! - [`scenario`]: what to drive (the scenario file) and the stress knobs.
//! - [`road`]: the network (read or generated), its turns, the demand.
//! - [`sumo`]: SUMO in-process and the Python environment that holds it.
//! - [`ego`]: the car's body, controller, stepper, safe following, driver.
//! - [`head`]: the driver's head model, its profile and its calibration.
//! - [`cabin`]: the cabin camera, the face it sees and the face tracker.
//! - [`truth`]: the maneuvers detected in a run, its labels and episodes.
//! - [`record`]: the recording file a run writes and reads back.
//! - [`run`]: one run as its stages, and datasets of many
//!   ([`run::generate`]).

pub use anticipator;

pub mod cabin;
pub mod driver;
pub mod ego;
pub mod error;
pub mod head;
pub mod record;
pub mod road;
pub mod run;
pub mod scenario;
pub mod sumo;
pub mod truth;

pub use error::SimError;
pub use scenario::Scenario;
