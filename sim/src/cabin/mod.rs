//! The cabin: a dashboard camera seeing the driver's 3D face, a face
//! tracker model and their specs ([`spec`], sections of the driver
//! profile). `crate::driver::inside` puts them behind the head model to make
//! a drive's inside stream, in the form of the real `params` frames, so the
//! one feature extractor (`anticipator::features::extract`) runs on both.

pub mod camera;
pub mod face;
pub mod spec;
pub mod tracker;

use anticipator::{Episode, InsideFrame, Maneuver, OutsideFrame, Source};

pub use camera::CabinCamera;
pub use face::Face3d;
pub use tracker::{Tracker, TrackerState};

/// An episode from an inside stream and outside frames of equal length,
/// e.g. for running `anticipator::features::extract` on synthetic data.
/// The first tracked frame is the first with landmarks.
pub fn synthetic_episode(
    scenario: &str,
    seed: u64,
    maneuver: Maneuver,
    maneuver_start_frame: usize,
    inside: Vec<InsideFrame>,
    outside: Vec<OutsideFrame>,
) -> Result<Episode, String> {
    let first_tracked_frame = inside.iter().position(|f| !f.landmarks_px.is_empty()).unwrap_or(0).min(maneuver_start_frame);
    let ep = Episode {
        id: format!("{scenario}_{seed}_{maneuver_start_frame}"),
        source: Source::Synthetic { scenario: scenario.into(), seed },
        maneuver,
        frame_rate_hz: 25.0,
        first_tracked_frame,
        maneuver_start_frame,
        inside,
        outside,
    };
    ep.validate()?;
    Ok(ep)
}
