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
        let w = p.natural_frequency_rad_s;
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
