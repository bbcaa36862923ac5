//! The driver's own cruising speed, which wanders.
//!
//! SUMO's target for a car alone on its lane is the lane's limit times the
//! car's speed factor, held to the km/h: a generated straight event had a
//! speed spread of 0.0 km/h in most drives, where the real events' median
//! is 2.5 km/h whatever the speed (straight and lane-change events with a
//! known speed, 10-200 km/h), and the change from an event's first window
//! to its last about 4-7 km/h. A human holds a speed only roughly: the
//! desired speed here drifts by a slow random process around the car's
//! own factor, in m/s rather than in a share of the limit because the
//! real spread does not grow with speed.
//!
//! The drift is an Ornstein-Uhlenbeck process seen through a first-order
//! lag: the process alone is rough at the frame scale (its change over a
//! frame grows with the root of the step), and a foot on the pedal is not.
//! It moves SUMO's own desired speed (its speed factor), so SUMO's car
//! following, signals and junction speeds still bound the target: a drift
//! added to SUMO's target instead ran away, since in free driving that
//! target is the ego's own speed plus one step of acceleration.
//!
//! That free target also made every pick-up of speed the same slow ramp:
//! the body follows a target one step ahead with its speed gain, which is
//! 0.24 m/s^2 (every generated event below its desired speed rose by
//! 0.58 km/h a window). Where SUMO's target allows what the driver wants,
//! the driver instead closes on the desired speed within `response_s`
//! (the acceleration capped at `free_accel_ms2` either way): a fixed time
//! rather than the intelligent driver model's `a (1 - (v / v0)^4)`, whose
//! easing in near the desired speed slows with speed (4.7 s at 100 km/h),
//! where the real spread does not shrink with speed.
//!
//! The defaults (sd 2.5 m/s, 5 s, smoothed over 0.7 s, closed on in 1.2 s)
//! give, in a simulation of the process alone, a median spread of 2.2 km/h
//! over an event's seven windows and a median change of 4.7 km/h from its
//! first window to its last; the real straight events: 2.5 and 4-7.

use anticipator::rng::SplitMix64 as Rng;
use serde::{Deserialize, Serialize};

use crate::road::demand::{EGO_ACCEL_MS2, EGO_MAX_SPEED_MS};

/// How a driver's desired speed wanders (a scenario's `[ego.speed_wander]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WanderSpec {
    /// Standard deviation (m/s) of the drift of the desired speed.
    pub sd_ms: f64,
    /// Its correlation time (s): how long a drift lasts.
    pub tau_s: f64,
    /// The pedal's lag (s) that smooths the drift.
    #[serde(default = "default_smooth_s")]
    pub smooth_s: f64,
    /// Largest acceleration and deceleration (m/s^2) toward the desired
    /// speed on a free road.
    #[serde(default = "default_free_accel_ms2")]
    pub free_accel_ms2: f64,
    /// Time (s) in which the driver closes on the desired speed.
    #[serde(default = "default_response_s")]
    pub response_s: f64,
}

fn default_smooth_s() -> f64 {
    0.7
}
fn default_response_s() -> f64 {
    1.2
}
fn default_free_accel_ms2() -> f64 {
    1.5
}

impl WanderSpec {
    /// A spec's values out of range, said in words.
    pub fn check(&self) -> Result<(), String> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.sd_ms, 0.0, 10.0) {
            return Err(format!("speed_wander.sd_ms must be between 0 and 10, got {}", self.sd_ms));
        }
        if !ok(self.tau_s, 0.5, 600.0) {
            return Err(format!("speed_wander.tau_s must be between 0.5 and 600, got {}", self.tau_s));
        }
        if !ok(self.smooth_s, 0.0, 60.0) {
            return Err(format!("speed_wander.smooth_s must be between 0 and 60, got {}", self.smooth_s));
        }
        if !ok(self.response_s, 0.2, 60.0) {
            return Err(format!("speed_wander.response_s must be between 0.2 and 60, got {}", self.response_s));
        }
        // SUMO plans the ego's free acceleration at its type's rate; the
        // driver may not exceed it.
        if !ok(self.free_accel_ms2, 0.1, EGO_ACCEL_MS2) {
            return Err(format!(
                "speed_wander.free_accel_ms2 must be between 0.1 and {}, got {}",
                EGO_ACCEL_MS2,
                self.free_accel_ms2
            ));
        }
        Ok(())
    }
}

/// Lowest speed factor the drift may set: a drift never stops the car.
const MIN_FACTOR: f64 = 0.3;

/// The drift's state for one drive.
#[derive(Debug, Clone)]
pub struct Cruise {
    spec: WanderSpec,
    rng: Rng,
    /// The process (m/s) and its smoothed value.
    raw_ms: f64,
    drift_ms: f64,
    /// The car's own speed factor, which the drift moves about.
    base_factor: f64,
}

impl Cruise {
    /// Starts from the process's stationary spread, so a drive's first
    /// minutes are not calmer than its later ones.
    pub fn new(spec: WanderSpec, base_factor: f64, seed: u64) -> Cruise {
        let mut rng = Rng::new(seed ^ 0xC2_0153);
        let raw_ms = spec.sd_ms * rng.normal();
        Cruise { spec, rng, raw_ms, drift_ms: raw_ms, base_factor }
    }

    /// The drift (m/s) after `dt_s` more seconds.
    pub fn step(&mut self, dt_s: f64) -> f64 {
        let a = (-dt_s / self.spec.tau_s).exp();
        self.raw_ms = a * self.raw_ms + self.spec.sd_ms * (1.0 - a * a).sqrt() * self.rng.normal();
        let b = if self.spec.smooth_s > 0.0 { (-dt_s / self.spec.smooth_s).exp() } else { 0.0 };
        self.drift_ms = b * self.drift_ms + (1.0 - b) * self.raw_ms;
        self.drift_ms
    }

    /// The speed factor that puts the desired speed on a lane of limit
    /// `lane_speed_ms` at the car's own plus the drift.
    pub fn speed_factor(&self, lane_speed_ms: f64) -> f64 {
        if lane_speed_ms <= 0.0 {
            return self.base_factor;
        }
        (self.base_factor + self.drift_ms / lane_speed_ms).max(MIN_FACTOR)
    }

    /// The desired speed (m/s) on a lane of limit `lane_speed_ms`, as SUMO
    /// computes it from the factor: capped by the ego type's top speed.
    pub fn desired_ms(&self, lane_speed_ms: f64) -> f64 {
        (lane_speed_ms * self.speed_factor(lane_speed_ms)).min(EGO_MAX_SPEED_MS)
    }

    /// The driver's acceleration (m/s^2) at `speed_ms` on a free road
    /// toward `desired_ms`.
    pub fn free_accel_ms2(&self, speed_ms: f64, desired_ms: f64) -> f64 {
        let a = self.spec.free_accel_ms2;
        ((desired_ms - speed_ms) / self.spec.response_s).clamp(-a, a)
    }
}

/// Does SUMO's target `target_ms` (for the step of `dt_s` from the ego's
/// speed as SUMO has it, `sumo_speed_ms`) allow the acceleration the
/// driver wants, `own_ms2`? Then nothing ahead (leader, signal, junction)
/// binds the driver: SUMO's free target is one step of its type's
/// acceleration (2.8 m/s^2 here, above any `free_accel_ms2`), or the
/// desired speed once there.
pub fn sumo_allows(target_ms: f64, sumo_speed_ms: f64, own_ms2: f64, dt_s: f64) -> bool {
    (target_ms - sumo_speed_ms) / dt_s >= own_ms2 - ALLOW_TOLERANCE_MS2
}

/// Near the desired speed both wish about nothing; SUMO's speeds come
/// back rounded in its own arithmetic.
const ALLOW_TOLERANCE_MS2: f64 = 0.1;

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.04;

    fn spec() -> WanderSpec {
        WanderSpec { sd_ms: 2.0, tau_s: 5.0, smooth_s: 1.5, free_accel_ms2: 1.5, response_s: 1.2 }
    }

    #[test]
    fn the_drift_has_about_its_spread_and_no_trend() {
        let mut c = Cruise::new(spec(), 1.0, 7);
        let xs: Vec<f64> = (0..200_000).map(|_| c.step(DT)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / xs.len() as f64).sqrt();
        // The lag narrows it by sqrt(tau / (tau + smooth)) = 0.877.
        assert!((sd - 2.0 * 0.877).abs() < 0.25, "sd {sd}");
        assert!(mean.abs() < 0.3, "mean {mean}");
    }

    #[test]
    fn the_drift_is_smooth_at_the_frame_scale() {
        let mut c = Cruise::new(spec(), 1.0, 3);
        let (mut worst_raw, mut worst): (f64, f64) = (0.0, 0.0);
        for _ in 0..50_000 {
            let (raw0, x0) = (c.raw_ms, c.drift_ms);
            let x = c.step(DT);
            worst_raw = worst_raw.max((c.raw_ms - raw0).abs());
            worst = worst.max((x - x0).abs());
        }
        // The process alone jumps by up to about 4 sd of 2 * sqrt(2 * 0.04 / 5) = 1 m/s a frame.
        assert!(worst_raw > 0.6, "{worst_raw}");
        assert!(worst < worst_raw / 5.0, "largest change in a frame {worst} m/s against {worst_raw}");
    }

    #[test]
    fn the_factor_moves_the_desired_speed_by_the_drift_and_never_stops_the_car() {
        let mut c = Cruise::new(spec(), 1.1, 1);
        c.drift_ms = 1.5;
        assert!((c.speed_factor(15.0) * 15.0 - (16.5 + 1.5)).abs() < 1e-9);
        c.drift_ms = -20.0;
        assert_eq!(c.speed_factor(10.0), MIN_FACTOR);
        assert_eq!(c.speed_factor(0.0), 1.1);
    }

    #[test]
    fn the_same_seed_gives_the_same_drift() {
        let run = |seed| {
            let mut c = Cruise::new(spec(), 1.0, seed);
            (0..100).map(|_| c.step(DT)).collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn out_of_range_specs_are_refused() {
        assert!(spec().check().is_ok());
        assert!(WanderSpec { sd_ms: -1.0, ..spec() }.check().is_err());
        assert!(WanderSpec { tau_s: 0.0, ..spec() }.check().is_err());
        assert!(WanderSpec { smooth_s: f64::NAN, ..spec() }.check().is_err());
        assert!(WanderSpec { free_accel_ms2: 4.0, ..spec() }.check().is_err());
        assert!(WanderSpec { response_s: 0.0, ..spec() }.check().is_err());
    }

    #[test]
    fn the_driver_closes_on_the_desired_speed_in_the_response_time_and_no_harder() {
        let c = Cruise::new(spec(), 1.0, 1);
        assert!((c.free_accel_ms2(0.0, 14.0) - 1.5).abs() < 1e-12);
        assert!((c.free_accel_ms2(13.4, 14.0) - 0.5).abs() < 1e-12);
        assert!((c.free_accel_ms2(14.6, 14.0) + 0.5).abs() < 1e-12);
        assert!((c.free_accel_ms2(30.0, 14.0) + 1.5).abs() < 1e-12);
    }

    #[test]
    fn a_target_below_the_drivers_wish_is_bound_by_something_ahead() {
        // SUMO's free target: one step of 2.8 m/s^2 above its speed of the ego.
        assert!(sumo_allows(10.112, 10.0, 1.5, DT));
        // At the desired speed, holding it.
        assert!(sumo_allows(14.0, 14.0, 0.0, DT));
        // A leader or a junction holds it below the wish.
        assert!(!sumo_allows(10.02, 10.0, 1.5, DT));
        assert!(!sumo_allows(9.9, 10.0, 0.0, DT));
    }
}
