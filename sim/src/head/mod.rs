//! The driver's head: gaze targets, the cue and distraction processes that
//! plan where the driver looks, and the head dynamics that follow the plan.
//! Every parameter lives in a [`DriverProfile`], which [`calibrate`] fits
//! to the real data.

pub mod calibrate;
pub mod dynamics;
pub mod plan;
pub mod profile;
pub mod sample;
pub mod target;

pub use dynamics::{HeadModel, HeadPose, HeadState};
pub use plan::{plan_drive, CueIntention, CueOnset, CuePlanner, DistractionProcess, Fixation, FixationCause, GazePlan};
pub use profile::{DriverProfile, ProfileError};
pub use target::GazeTarget;
