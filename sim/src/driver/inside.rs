//! The inside stream of a drive: the gaze plan, the head model stepping
//! through it, the cabin camera projecting the face, the tracker's frames,
//! in the form of the real `params` frames.

use anticipator::rng::SplitMix64 as Rng;
use anticipator::InsideFrame;

use super::DriverProfile;
use crate::cabin::{CabinCamera, Face3d, Tracker, TrackerState};
use crate::head::{plan_drive, CueIntention, CueOnset, GazePlan, HeadModel, HeadPose, HeadState};

/// Everything one simulated inside stream is made of: the plan, the true
/// head poses (one per frame) and the tracker's frames.
#[derive(Debug, Clone, PartialEq)]
pub struct InsideTrace {
    pub plan: GazePlan,
    pub cue_onsets: Vec<CueOnset>,
    pub head_poses: Vec<HeadPose>,
    pub frames: Vec<InsideFrame>,
    pub track_losses: usize,
}

/// Independent streams per stage, so a tracker knob does not move the
/// glances and a head knob does not move the plan.
fn stream_rng(seed: u64, stage: u64) -> Rng {
    let mut r = Rng::new(seed ^ stage.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.next_u64();
    r
}

/// The inside stream of a drive of `frame_count` frames at the camera's
/// frame rate (25 fps), frame k at time k / rate; deterministic per seed.
pub fn inside_stream(frame_count: usize, intentions: &[CueIntention], profile: &DriverProfile, seed: u64) -> Vec<InsideFrame> {
    simulate_inside(frame_count, intentions, profile, seed).frames
}

/// [`inside_stream`] with the ground truth behind it.
pub fn simulate_inside(frame_count: usize, intentions: &[CueIntention], profile: &DriverProfile, seed: u64) -> InsideTrace {
    let rate_hz = profile.camera.frame_rate_hz;
    let dt_s = 1.0 / rate_hz;
    let duration_s = frame_count as f64 * dt_s;
    let (plan, cue_onsets) = plan_drive(profile.gaze(), duration_s, intentions, &mut stream_rng(seed, 1));
    let mut head_rng = stream_rng(seed, 2);
    let mut tracker_rng = stream_rng(seed, 3);
    let face = Face3d::from_spec(&profile.face);
    let camera = CabinCamera::new(&profile.camera, &face);
    let head = HeadModel { params: &profile.head };
    let rest_yaw_rad = camera.head_euler_in_camera(&HeadPose::default())[1];
    let tracker = Tracker { spec: &profile.tracker, frame_rate_hz: rate_hz, rest_yaw_rad };
    let mut head_state = HeadState::at_rest(&plan, 0.0);
    let mut tracker_state = TrackerState::default();
    let mut head_poses = Vec::with_capacity(frame_count);
    let mut frames = Vec::with_capacity(frame_count);
    for k in 0..frame_count {
        let pose = if k == 0 { head_state.pose } else { head.step(&mut head_state, &plan, dt_s, &mut head_rng) };
        let landmarks = camera.project(&face, &pose);
        let euler = camera.head_euler_in_camera(&pose);
        frames.push(tracker.observe(&mut tracker_state, &landmarks, euler, &mut tracker_rng));
        head_poses.push(pose);
    }
    InsideTrace { plan, cue_onsets, head_poses, frames, track_losses: tracker_state.losses }
}

