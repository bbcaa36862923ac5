//! How a driver comes up to a junction they turn at: slowed early, then
//! rolling in at a speed of their own.
//!
//! Left to SUMO, a car keeps its lane's speed until the junction's own
//! turn speed makes it brake, late and at its full deceleration. The real
//! Brain4Cars turns are not taken so: over the 6 s before a turn starts
//! their speed barely changes (the last window's minus the first's has a
//! median of 0.0 km/h for left turns and -1.1 for right ones, the 10th
//! percentile -10 and -12), at an event mean of 15.9 km/h for left turns
//! and 21.9 for right ones (medians over the known-speed events; quartiles
//! 5.0-31.4 and 6.7-51.1). Generated turns braked through those 6 s
//! instead: from a median of 41 km/h to 28, the within-event spread 4.3-4.5
//! km/h against 1.9-2.4 real.
//!
//! So the driver who means to turn caps their own speed on the way in: a
//! speed for this turn (log-normal about a median per side), held over
//! the last stretch before the junction (a length drawn for the turn),
//! and reached before it at a gentle deceleration. Both draws come from
//! the drive's seed and the junction, so a turn's approach does not
//! depend on what else the drive drew before it.
//!
//! The defaults were set on 700 generated episodes (seed 1): 16 km/h for
//! left turns gave a last-window median of 14.2 km/h (real 13.5); 22 for
//! right ones gave 13.0 (real 20.7), since a right turn's tight corner
//! (netconvert's turn-speed limit) and its red lights slow the car below
//! the approach, so the right median is 30, which gave 19.7. With a
//! spread of 0.5 and a held stretch of 20-50 m the turns were calmer than
//! the real ones (within-event spread of the speed, median 0.6 km/h
//! against 1.9 in left turns); 0.8 and 10-40 m gave 1.4 and 2.6 (real
//! 1.9 and 2.4), last-window medians 13.6 and 24.0.

use anticipator::Maneuver;
use anticipator::rng::SplitMix64 as Rng;
use serde::{Deserialize, Serialize};

/// A scenario's `[ego.turn_approach]`. Absent, SUMO's own approach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurnApproachSpec {
    /// Median speed (km/h) held into a left turn.
    #[serde(default = "default_left_kmh")]
    pub left_median_kmh: f64,
    /// Median speed (km/h) held into a right turn.
    #[serde(default = "default_right_kmh")]
    pub right_median_kmh: f64,
    /// Spread of a turn's speed about its median (sd of its log).
    #[serde(default = "default_log_sd")]
    pub log_sd: f64,
    /// The stretch (m) before the junction over which the speed is held:
    /// drawn uniformly between these.
    #[serde(default = "default_hold_min_m")]
    pub hold_min_m: f64,
    #[serde(default = "default_hold_max_m")]
    pub hold_max_m: f64,
    /// Deceleration (m/s^2) down to the held speed.
    #[serde(default = "default_decel_ms2")]
    pub decel_ms2: f64,
}

fn default_left_kmh() -> f64 {
    16.0
}
fn default_right_kmh() -> f64 {
    30.0
}
fn default_log_sd() -> f64 {
    0.8
}
fn default_hold_min_m() -> f64 {
    10.0
}
fn default_hold_max_m() -> f64 {
    40.0
}
fn default_decel_ms2() -> f64 {
    1.0
}

impl Default for TurnApproachSpec {
    fn default() -> Self {
        TurnApproachSpec {
            left_median_kmh: default_left_kmh(),
            right_median_kmh: default_right_kmh(),
            log_sd: default_log_sd(),
            hold_min_m: default_hold_min_m(),
            hold_max_m: default_hold_max_m(),
            decel_ms2: default_decel_ms2(),
        }
    }
}

/// The draws of a turn's speed are clipped at this many sds (4.8-53 km/h
/// about the left median's 16): a driver who stops for a turn stops for
/// traffic or a light, which the other caps make, not at a crawl of
/// their own.
const LOG_SD_CLIP: f64 = 1.5;

/// Salt of the approach draws, apart from the drive's other seeded parts.
const APPROACH_SALT: u64 = 0x7A2B_0AC4;

impl TurnApproachSpec {
    /// A spec's values out of range, said in words.
    pub fn check(&self) -> Result<(), String> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        for (name, v) in [("left_median_kmh", self.left_median_kmh), ("right_median_kmh", self.right_median_kmh)] {
            if !ok(v, 3.0, 150.0) {
                return Err(format!("turn_approach.{name} must be between 3 and 150, got {v}"));
            }
        }
        if !ok(self.log_sd, 0.0, 2.0) {
            return Err(format!("turn_approach.log_sd must be between 0 and 2, got {}", self.log_sd));
        }
        if !ok(self.hold_min_m, 0.0, 500.0) || !ok(self.hold_max_m, 0.0, 500.0) || self.hold_min_m > self.hold_max_m {
            return Err(format!(
                "turn_approach.hold_min_m and hold_max_m must be between 0 and 500 with min <= max, got {} and {}",
                self.hold_min_m, self.hold_max_m
            ));
        }
        if !ok(self.decel_ms2, 0.2, 5.0) {
            return Err(format!("turn_approach.decel_ms2 must be between 0.2 and 5, got {}", self.decel_ms2));
        }
        Ok(())
    }

    /// This drive's approach to the turn onto route index `route_index`:
    /// the speed held (m/s) and the stretch held over (m).
    pub fn draw(&self, seed: u64, route_index: usize, turn: Maneuver) -> Approach {
        let mut rng = Rng::new(seed ^ APPROACH_SALT ^ (route_index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let median_kmh = if turn == Maneuver::LTurn { self.left_median_kmh } else { self.right_median_kmh };
        let z = rng.normal().clamp(-LOG_SD_CLIP, LOG_SD_CLIP);
        let speed_ms = median_kmh * (self.log_sd * z).exp() / 3.6;
        let hold_m = self.hold_min_m + rng.uniform() * (self.hold_max_m - self.hold_min_m);
        Approach { speed_ms, hold_m, decel_ms2: self.decel_ms2 }
    }
}

/// One turn's approach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    pub speed_ms: f64,
    pub hold_m: f64,
    pub decel_ms2: f64,
}

impl Approach {
    /// The speed cap (m/s) with the junction `to_junction_m` ahead: the
    /// held speed over the held stretch, and before it the speed from
    /// which the deceleration reaches it there. None once the car is in
    /// the junction, where the corner's own speed (SUMO's) takes over: a
    /// cap held through a wide junction made a town drive's turn at 6 km/h
    /// last 25 s, its intention 11 s before the turn the detector saw.
    pub fn cap_ms(&self, to_junction_m: f64) -> Option<f64> {
        if to_junction_m <= 0.0 {
            return None;
        }
        let before_hold_m = (to_junction_m - self.hold_m).max(0.0);
        Some((self.speed_ms * self.speed_ms + 2.0 * self.decel_ms2 * before_hold_m).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_holds_the_turn_speed_near_the_junction_and_rises_gently_before_it() {
        let a = Approach { speed_ms: 4.0, hold_m: 20.0, decel_ms2: 1.0 };
        assert_eq!(a.cap_ms(-3.0), None, "in the junction the corner's speed rules");
        assert_eq!(a.cap_ms(0.5), Some(4.0));
        assert_eq!(a.cap_ms(20.0), Some(4.0));
        // 14 m/s (50 km/h) is reached 90 m before the held stretch.
        assert!(a.cap_ms(110.0).is_some_and(|c| (c - 14.0).abs() < 1e-9));
        assert!(a.cap_ms(60.0) > a.cap_ms(40.0));
    }

    #[test]
    fn draws_follow_the_side_and_the_junction_and_repeat_for_the_same_seed() {
        let s = TurnApproachSpec::default();
        let left: Vec<f64> = (0..400).map(|k| s.draw(7, k, Maneuver::LTurn).speed_ms * 3.6).collect();
        let right: Vec<f64> = (0..400).map(|k| s.draw(7, k, Maneuver::RTurn).speed_ms * 3.6).collect();
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        assert!((median(&left) - 16.0).abs() < 2.5, "{}", median(&left));
        assert!((median(&right) - 30.0).abs() < 4.0, "{}", median(&right));
        let spread = (LOG_SD_CLIP * 0.8).exp();
        assert!(left.iter().all(|&v| v <= 16.0 * spread + 1e-9 && v >= 16.0 / spread - 1e-9));
        assert_eq!(s.draw(7, 3, Maneuver::LTurn), s.draw(7, 3, Maneuver::LTurn));
        assert_ne!(s.draw(7, 3, Maneuver::LTurn), s.draw(8, 3, Maneuver::LTurn));
        let holds: Vec<f64> = (0..400).map(|k| s.draw(1, k, Maneuver::RTurn).hold_m).collect();
        assert!(holds.iter().all(|&h| (10.0..=40.0).contains(&h)));
    }

    #[test]
    fn out_of_range_specs_are_refused() {
        assert!(TurnApproachSpec::default().check().is_ok());
        for bad in [
            TurnApproachSpec { left_median_kmh: 0.0, ..Default::default() },
            TurnApproachSpec { right_median_kmh: f64::NAN, ..Default::default() },
            TurnApproachSpec { log_sd: -0.1, ..Default::default() },
            TurnApproachSpec { hold_min_m: 50.0, hold_max_m: 40.0, ..Default::default() },
            TurnApproachSpec { decel_ms2: 0.0, ..Default::default() },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
    }
}
