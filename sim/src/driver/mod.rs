//! The simulated driver as a whole: the driver profile (every parameter of
//! the head model and of the cabin camera and tracker, one TOML file), the
//! population of drivers a drive draws its profile from, the inside stream
//! of a drive (the head model seen by the cabin camera, through the
//! tracker) and the calibration of the profile and the population to the
//! real data. Above [`crate::head`] and [`crate::cabin`], which know nothing
//! of each other's parameters.

pub mod calibrate;
pub mod cue_glance_fit;
pub mod head_speed_fit;
pub mod inside;
pub mod pose_error_fit;
pub mod population;
pub mod profile;
pub mod spread;
pub mod sweep_fit;

pub use inside::{inside_stream, simulate_inside, simulate_inside_on_road, InsideStream, InsideTrace};
pub use population::DriverPopulation;
pub use profile::{DriverProfile, ProfileError};
