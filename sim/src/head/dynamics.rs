//! The head: a second-order system per axis pulled toward the plan's gaze
//! direction, with a rate limit, so glances are smooth and physically
//! plausible (a 0.8 rad turn takes about 0.4 s and peaks near 3 rad/s).

use serde::{Deserialize, Serialize};

use super::plan::GazePlan;
use super::params::HeadDynamics;
use super::sample::normal;
use anticipator::rng::SplitMix64 as Rng;

/// Head orientation in the driver frame (x forward, y left, z up): yaw
/// positive to the left, pitch positive up, roll positive right ear down.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HeadPose {
    pub yaw_rad: f64,
    pub pitch_rad: f64,
    pub roll_rad: f64,
}

/// Everything the head model carries from one step to the next.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HeadState {
    pub t_s: f64,
    pub pose: HeadPose,
    pub yaw_rate_rad_s: f64,
    pub pitch_rate_rad_s: f64,
    /// Slow drift of the fixation point (Ornstein-Uhlenbeck).
    pub sway_yaw_rad: f64,
    pub sway_pitch_rad: f64,
    /// Fixations of the plan started so far, and the log of the current
    /// glance's speed factor ([`HeadDynamics::glance_speed_log_sd`]).
    #[serde(default)]
    pub fixations_started: usize,
    #[serde(default)]
    pub speed_log: f64,
}

impl HeadState {
    /// At rest, looking where the plan says at `t_s`.
    pub fn at_rest(plan: &GazePlan, t_s: f64) -> HeadState {
        let d = plan.direction_at(t_s);
        HeadState { t_s, pose: HeadPose { yaw_rad: d.yaw_rad, pitch_rad: d.pitch_rad, roll_rad: 0.0 }, ..HeadState::default() }
    }
}

/// Internal integration steps per call: 25 Hz frames are coarse for a 10
/// rad/s system; 8 substeps keep semi-implicit Euler well inside stability.
const SUBSTEPS: usize = 8;

pub struct HeadModel<'p> {
    pub params: &'p HeadDynamics,
}

impl HeadModel<'_> {
    /// Advances the head by `dt_s` and returns the pose at the new time.
    pub fn step(&self, state: &mut HeadState, plan: &GazePlan, dt_s: f64, rng: &mut Rng) -> HeadPose {
        let p = self.params;
        let h = dt_s / SUBSTEPS as f64;
        // A glance that starts within this step draws its speed (only for
        // a profile that has a spread, so one without keeps its stream).
        let started = plan.fixations.partition_point(|f| f.start_s <= state.t_s + dt_s);
        if started > state.fixations_started {
            state.fixations_started = started;
            if p.glance_speed_log_sd > 0.0 {
                state.speed_log = p.glance_speed_log_sd * normal(rng);
            }
        }
        let w = p.natural_frequency_rad_s * state.speed_log.exp();
        let z = p.damping_ratio;
        // Exact OU update over dt (stationary sd = sway_sd_rad).
        let a = (-dt_s / p.sway_time_constant_s).exp();
        let s = p.sway_sd_rad * (1.0 - a * a).sqrt();
        state.sway_yaw_rad = a * state.sway_yaw_rad + s * normal(rng);
        state.sway_pitch_rad = a * state.sway_pitch_rad + s * normal(rng);
        for _ in 0..SUBSTEPS {
            let target = plan.direction_at(state.t_s + h);
            let ty = target.yaw_rad + state.sway_yaw_rad;
            let tp = target.pitch_rad + state.sway_pitch_rad;
            let acc_y = w * w * (ty - state.pose.yaw_rad) - 2.0 * z * w * state.yaw_rate_rad_s;
            let acc_p = w * w * (tp - state.pose.pitch_rad) - 2.0 * z * w * state.pitch_rate_rad_s;
            state.yaw_rate_rad_s = (state.yaw_rate_rad_s + h * acc_y).clamp(-p.max_rate_rad_s, p.max_rate_rad_s);
            state.pitch_rate_rad_s = (state.pitch_rate_rad_s + h * acc_p).clamp(-p.max_rate_rad_s, p.max_rate_rad_s);
            state.pose.yaw_rad += h * state.yaw_rate_rad_s;
            state.pose.pitch_rad += h * state.pitch_rate_rad_s;
            state.t_s += h;
        }
        state.pose.roll_rad = p.roll_per_yaw * state.pose.yaw_rad;
        state.pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::params::Direction;
    use crate::head::plan::{Fixation, FixationCause};
    use crate::head::GazeTarget;

    /// The fastest yaw rate of each of 12 equal glances (0.5 rad, 1 s,
    /// every 3 s), the sway off.
    fn peak_rates(speed_log_sd: f64) -> Vec<f64> {
        let fixations = (0..12)
            .map(|k| {
                let start_s = 1.0 + 3.0 * k as f64;
                Fixation { start_s, end_s: start_s + 1.0, target: GazeTarget::LeftMirror, direction: Direction { yaw_rad: 0.5, pitch_rad: 0.0 }, cause: FixationCause::Distraction }
            })
            .collect();
        let plan = GazePlan { road: None, fixations, sweeps: Vec::new() };
        let params = HeadDynamics { sway_sd_rad: 0.0, max_rate_rad_s: 50.0, glance_speed_log_sd: speed_log_sd, ..HeadDynamics::default() };
        let model = HeadModel { params: &params };
        let mut state = HeadState::at_rest(&plan, 0.0);
        let mut rng = Rng::new(5);
        let mut peaks = vec![0.0f64; 12];
        for _ in 0..(37.0 * 25.0) as usize {
            model.step(&mut state, &plan, 0.04, &mut rng);
            let k = (((state.t_s - 1.0) / 3.0).floor().max(0.0) as usize).min(11);
            peaks[k] = peaks[k].max(state.yaw_rate_rad_s.abs());
        }
        peaks
    }

    #[test]
    fn each_glance_draws_its_own_speed_only_with_a_spread() {
        let spread = |p: &[f64]| p.iter().copied().fold(0.0, f64::max) / p.iter().copied().fold(f64::INFINITY, f64::min);
        let one = peak_rates(0.0);
        // (within the step grid: a glance starts between two steps)
        assert!(spread(&one) < 1.01, "one speed: {one:?}");
        let many = peak_rates(0.5);
        assert!(spread(&many) > 1.5, "a spread of 0.5: {many:?}");
        // The median glance keeps the profile's speed.
        let mut sorted = many.clone();
        sorted.sort_by(f64::total_cmp);
        let median = (sorted[5] + sorted[6]) / 2.0;
        assert!((median / one[0]).ln().abs() < 0.5, "median {median} against {}", one[0]);
    }
}
