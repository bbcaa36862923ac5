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
    simulate_inside_on_road(frame_count, intentions, &[], profile, seed)
}

/// [`simulate_inside`] on a road with intersections: `near_intersections_s`
/// are the spans (s, sorted, disjoint) where the car drives straight
/// toward or through one, where the driver glances more
/// (`distraction.intersection_rate_factor`).
pub fn simulate_inside_on_road(
    frame_count: usize,
    intentions: &[CueIntention],
    near_intersections_s: &[(f64, f64)],
    profile: &DriverProfile,
    seed: u64,
) -> InsideTrace {
    let mut stream = InsideStream::new(frame_count, intentions, near_intersections_s, profile, seed);
    let mut head_poses = Vec::with_capacity(frame_count);
    let mut frames = Vec::with_capacity(frame_count);
    for (pose, frame) in stream.by_ref() {
        head_poses.push(pose);
        frames.push(frame);
    }
    let track_losses = stream.track_losses();
    let InsideStream { plan, cue_onsets, .. } = stream;
    InsideTrace { plan, cue_onsets, head_poses, frames, track_losses }
}

/// The inside stream frame by frame: each true head pose and the tracker's
/// frame of it, made as they are asked for, so that a long drive need not
/// hold them all (the same frames as [`simulate_inside`], which collects
/// them).
pub struct InsideStream<'p> {
    pub plan: GazePlan,
    pub cue_onsets: Vec<CueOnset>,
    profile: &'p DriverProfile,
    face: Face3d,
    camera: CabinCamera,
    rest_yaw_rad: f64,
    head_rng: Rng,
    tracker_rng: Rng,
    head_state: HeadState,
    tracker_state: TrackerState,
    dt_s: f64,
    rate_hz: f64,
    next: usize,
    frame_count: usize,
}

impl<'p> InsideStream<'p> {
    pub fn new(
        frame_count: usize,
        intentions: &[CueIntention],
        near_intersections_s: &[(f64, f64)],
        profile: &'p DriverProfile,
        seed: u64,
    ) -> InsideStream<'p> {
        let rate_hz = profile.camera.frame_rate_hz;
        let dt_s = 1.0 / rate_hz;
        let duration_s = frame_count as f64 * dt_s;
        let (plan, cue_onsets) = plan_drive(profile.gaze(), duration_s, intentions, near_intersections_s, &mut stream_rng(seed, 1));
        let face = Face3d::from_spec(&profile.face);
        let camera = CabinCamera::new(&profile.camera, &face);
        let rest_yaw_rad = camera.head_euler_in_camera(&HeadPose::default())[1];
        let head_state = HeadState::at_rest(&plan, 0.0);
        InsideStream {
            plan,
            cue_onsets,
            profile,
            face,
            camera,
            rest_yaw_rad,
            head_rng: stream_rng(seed, 2),
            tracker_rng: stream_rng(seed, 3),
            head_state,
            tracker_state: TrackerState::default(),
            dt_s,
            rate_hz,
            next: 0,
            frame_count,
        }
    }

    /// Track losses so far.
    pub fn track_losses(&self) -> usize {
        self.tracker_state.losses
    }
}

impl Iterator for InsideStream<'_> {
    type Item = (HeadPose, InsideFrame);

    fn next(&mut self) -> Option<(HeadPose, InsideFrame)> {
        if self.next >= self.frame_count {
            return None;
        }
        let head = HeadModel { params: &self.profile.head };
        let pose = if self.next == 0 { self.head_state.pose } else { head.step(&mut self.head_state, &self.plan, self.dt_s, &mut self.head_rng) };
        let landmarks = self.camera.project(&self.face, &pose);
        let euler = self.camera.head_euler_in_camera(&pose);
        let tracker = Tracker { spec: &self.profile.tracker, frame_rate_hz: self.rate_hz, rest_yaw_rad: self.rest_yaw_rad };
        let frame = tracker.observe(&mut self.tracker_state, &landmarks, euler, &mut self.tracker_rng);
        self.next += 1;
        Some((pose, frame))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.frame_count - self.next;
        (left, Some(left))
    }
}
