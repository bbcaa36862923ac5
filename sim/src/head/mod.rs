//! The driver's head: gaze targets, the cue and distraction processes that
//! plan where the driver looks, and the head dynamics that follow the plan.
//! Its parameters ([`params`]) are sections of the driver profile
//! ([`crate::driver::DriverProfile`]), which `driver::calibrate` fits to the
//! real data.

pub mod dynamics;
pub mod params;
pub mod plan;
pub mod sample;
pub mod target;

pub use dynamics::{HeadModel, HeadPose, HeadState};
pub use plan::{plan_drive, CueIntention, CueOnset, CuePlanner, DistractionProcess, Fixation, FixationCause, GazePlan};
pub use target::GazeTarget;
