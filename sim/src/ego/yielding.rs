//! The ego's right of way in junctions.
//!
//! SUMO's target speed for the ego (`getSpeedWithoutTraCI`) plans the ego's
//! passage through a junction from the approach SUMO expects of it, but
//! the body, placed by `moveToXY`, slows for its turn later and harder
//! than SUMO's own car would. A foe that SUMO let start from the stop line
//! then reached the merge with the ego still in it: default seed 1001 of
//! the fresh-seed soak, a right turn merging with a car from the left that
//! had the right of way (a `junction` collision at t = 436 s). So the ego
//! also yields by itself: to a foe that SUMO says it must yield to, when
//! that foe could reach the conflict before the ego has cleared it, the
//! ego stops short of the conflict, unless it is too close to stop there.

use crate::ego::following::SafeFollowing;
use crate::sumo::JunctionFoe;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JunctionYield {
    /// A foe's acceleration toward the conflict (m/s^2): SUMO's default
    /// passenger car's.
    pub foe_accel_ms2: f64,
    /// Time the ego keeps between clearing the conflict and the foe's
    /// arrival there (s): the critical gap of a turn is 4-7 s, of which
    /// the ego's own crossing time is counted apart.
    pub clear_margin_s: f64,
    /// The ego's speed assumed for its crossing when slower (m/s): it
    /// starts again from a stop.
    pub min_crossing_speed_ms: f64,
    /// Braking beyond which the ego no longer stops short of the conflict
    /// but clears it (m/s^2), below the body's 7.5.
    pub max_decel_ms2: f64,
}

impl Default for JunctionYield {
    fn default() -> Self {
        JunctionYield { foe_accel_ms2: 2.6, clear_margin_s: 2.0, min_crossing_speed_ms: 1.5, max_decel_ms2: 6.0 }
    }
}

impl JunctionYield {
    /// The speed cap (m/s) that stops the ego short of the nearest conflict
    /// it must yield at, or none.
    pub fn cap_ms(&self, foes: &[JunctionFoe], ego_speed_ms: f64, following: &SafeFollowing) -> Option<f64> {
        foes.iter()
            .filter(|f| self.must_wait_for(f, ego_speed_ms, following.margin_m))
            .map(|f| following.safe_speed_ms(f.ego_dist_m, 0.0))
            .min_by(f64::total_cmp)
    }

    /// `stop_short_m`: the gap the ego stops short of the conflict by (the
    /// safe-following margin); a conflict nearer than that is one it can
    /// no longer stop for.
    fn must_wait_for(&self, f: &JunctionFoe, ego_speed_ms: f64, stop_short_m: f64) -> bool {
        // Only the foe with the right of way over the ego; where both or
        // neither must yield, waiting could hold both for ever.
        if !f.ego_yields || f.foe_yields || f.foe_exit_dist_m <= 0.0 || f.ego_dist_m <= 0.0 {
            return false;
        }
        let stop_m = ego_speed_ms * ego_speed_ms / (2.0 * self.max_decel_ms2);
        if stop_m >= f.ego_dist_m - stop_short_m {
            return false;
        }
        let foe_arrives_s = self.time_to_cover_s(f.foe_dist_m.max(0.0), f.foe_speed_ms.max(0.0));
        let ego_clears_s = f.ego_exit_dist_m / ego_speed_ms.max(self.min_crossing_speed_ms);
        foe_arrives_s < ego_clears_s + self.clear_margin_s
    }

    /// Time to cover `d_m` from `v_ms`, accelerating at `foe_accel_ms2`.
    fn time_to_cover_s(&self, d_m: f64, v_ms: f64) -> f64 {
        let a = self.foe_accel_ms2;
        ((v_ms * v_ms + 2.0 * a * d_m).sqrt() - v_ms) / a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn foe(ego_dist_m: f64, foe_dist_m: f64, foe_speed_ms: f64) -> JunctionFoe {
        JunctionFoe {
            id: "f".into(),
            ego_dist_m,
            foe_dist_m,
            ego_exit_dist_m: ego_dist_m + 3.2,
            foe_exit_dist_m: foe_dist_m + 3.2,
            ego_yields: true,
            foe_yields: false,
            foe_speed_ms,
        }
    }

    #[test]
    fn the_ego_stops_short_of_a_merge_a_foe_with_the_right_of_way_is_starting_for() {
        // Seed 1001's right turn at t = 430.24 s, as SUMO reported it.
        let (rule, follow) = (JunctionYield::default(), SafeFollowing::default());
        let f = foe(24.46, 25.71, 0.41);
        let cap = rule.cap_ms(std::slice::from_ref(&f), 8.63, &follow).expect("waits");
        assert!((cap - follow.safe_speed_ms(24.46, 0.0)).abs() < 1e-12);
        // Nearer, the cap stops it before the conflict.
        let near = rule.cap_ms(&[foe(1.5, 20.0, 5.0)], 2.0, &follow).expect("waits");
        let stop_m = near * follow.reaction_s + near * near / (2.0 * follow.decel_ms2);
        assert!(stop_m <= 1.5 - follow.margin_m + 1e-9, "stops in {stop_m}");
    }

    #[test]
    fn no_wait_for_a_far_foe_a_foe_that_yields_or_a_conflict_too_near_to_stop_for() {
        let (rule, follow) = (JunctionYield::default(), SafeFollowing::default());
        // The other car of that moment: 200 m from the merge.
        assert_eq!(rule.cap_ms(&[foe(24.46, 200.76, 13.9)], 8.63, &follow), None);
        let mut yields = foe(24.46, 25.71, 0.41);
        yields.foe_yields = true;
        assert_eq!(rule.cap_ms(&[yields.clone()], 8.63, &follow), None);
        yields.foe_yields = false;
        yields.ego_yields = false;
        assert_eq!(rule.cap_ms(&[yields], 8.63, &follow), None);
        // 3 m from the conflict at 8 m/s: it needs 5.3 m to stop.
        assert_eq!(rule.cap_ms(&[foe(3.0, 10.0, 8.0)], 8.0, &follow), None);
        // A foe that has left the conflict.
        let mut gone = foe(10.0, -6.0, 8.0);
        gone.foe_exit_dist_m = -2.8;
        assert_eq!(rule.cap_ms(&[gone], 5.0, &follow), None);
    }

    #[test]
    fn the_nearest_conflict_sets_the_cap() {
        let (rule, follow) = (JunctionYield::default(), SafeFollowing::default());
        let cap = rule.cap_ms(&[foe(30.0, 20.0, 5.0), foe(12.0, 15.0, 5.0)], 6.0, &follow);
        assert_eq!(cap, Some(follow.safe_speed_ms(12.0, 0.0)));
    }
}
