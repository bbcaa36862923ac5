//! The ego's own check on the vehicle ahead.
//!
//! SUMO's target speed for the ego (`getSpeedWithoutTraCI`) is its car
//! following for a vehicle that `moveToXY` places every frame, and it can
//! miss a leader that `getLeader` reports on the same lane: approaching a
//! queue at a red light, SUMO's target fell gently toward the stop line
//! while the ego closed on the standing last car of the queue at 10 m/s and
//! drove into it (seed 41 of the default scenario, 3 collisions in 600 s).
//! The body therefore also holds a safe speed for the leader it sees, in
//! the form of SUMO's own default model (Krauss): the fastest speed from
//! which, braking at `decel_ms2` after `reaction_s`, it stops behind where
//! the leader stops when braking at `leader_decel_ms2`.

/// The leader as the outside stream saw it at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderSighting<'a> {
    pub id: &'a str,
    /// Gap along the lane beyond SUMO's minimum gap (m): SUMO reports a
    /// collision below 0.
    pub gap_m: f64,
    /// Its front bumper, network coordinates (m).
    pub xy_m: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeFollowing {
    /// Time before the braking starts (s): SUMO's default `tau`, which also
    /// covers the body's lag behind its target (0.5 s at the controller's
    /// speed gain).
    pub reaction_s: f64,
    /// The ego's braking (m/s^2), below the body's 7.5 so the lag can be
    /// made up.
    pub decel_ms2: f64,
    /// The braking assumed of the leader (m/s^2): SUMO's traffic brakes at
    /// up to 4.5.
    pub leader_decel_ms2: f64,
    /// Kept free beyond SUMO's minimum gap (m), against the body's
    /// overshoot.
    pub margin_m: f64,
}

impl Default for SafeFollowing {
    fn default() -> Self {
        SafeFollowing { reaction_s: 1.0, decel_ms2: 4.5, leader_decel_ms2: 4.5, margin_m: 1.0 }
    }
}

impl SafeFollowing {
    /// The highest speed (m/s) at which the ego can follow a leader `gap_m`
    /// ahead driving at `leader_speed_ms`.
    pub fn safe_speed_ms(&self, gap_m: f64, leader_speed_ms: f64) -> f64 {
        let b = self.decel_ms2;
        let g = (gap_m - self.margin_m).max(0.0);
        let vl = leader_speed_ms.max(0.0);
        let tb = self.reaction_s * b;
        // v * tau + v^2 / (2 b) = g + vl^2 / (2 b_l), solved for v.
        (tb * tb + vl * vl * b / self.leader_decel_ms2 + 2.0 * b * g).sqrt() - tb
    }
}

/// Follows the leader from frame to frame, for its speed: the distance its
/// front bumper moved over the frame (SUMO moves it along its lane; a
/// vehicle that changes lanes leaves or joins as a new leader).
#[derive(Debug, Clone, Default)]
pub struct LeaderWatch {
    last: Option<(String, [f64; 2])>,
}

impl LeaderWatch {
    /// The speed cap for this frame: none without a leader, and none in the
    /// first frame of a new one, whose speed is not known yet (SUMO's own
    /// planning is a frame behind too).
    pub fn cap_ms(&mut self, rule: &SafeFollowing, leader: Option<LeaderSighting<'_>>, dt_s: f64) -> Option<f64> {
        let Some(l) = leader else {
            self.last = None;
            return None;
        };
        let cap = match &self.last {
            Some((id, xy)) if id == l.id && dt_s > 0.0 => {
                let moved_m = ((l.xy_m[0] - xy[0]).powi(2) + (l.xy_m[1] - xy[1]).powi(2)).sqrt();
                Some(rule.safe_speed_ms(l.gap_m, moved_m / dt_s))
            }
            _ => None,
        };
        match &mut self.last {
            Some((id, xy)) if id == l.id => *xy = l.xy_m,
            _ => self.last = Some((l.id.to_string(), l.xy_m)),
        }
        cap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_standing_leader_at_the_margin_stops_the_ego() {
        let r = SafeFollowing::default();
        assert_eq!(r.safe_speed_ms(r.margin_m, 0.0), 0.0);
        assert_eq!(r.safe_speed_ms(-3.0, 0.0), 0.0);
    }

    #[test]
    fn the_safe_speed_stops_within_the_gap() {
        let r = SafeFollowing::default();
        for gap in [2.0, 10.0, 30.0, 80.0] {
            let v = r.safe_speed_ms(gap, 0.0);
            let stop_m = v * r.reaction_s + v * v / (2.0 * r.decel_ms2);
            assert!((stop_m - (gap - r.margin_m)).abs() < 1e-9, "gap {gap}: v {v} stops in {stop_m}");
        }
        // A moving leader leaves room for its own braking distance.
        assert!(r.safe_speed_ms(10.0, 15.0) > r.safe_speed_ms(10.0, 0.0));
        // Behind a leader at the same speed with a second of headway the
        // ego may keep that speed.
        let v = 14.0;
        assert!(r.safe_speed_ms(v * r.reaction_s + r.margin_m, v) >= v - 1e-9);
    }

    #[test]
    fn the_cap_waits_for_a_second_sighting_of_the_same_leader() {
        let r = SafeFollowing::default();
        let mut w = LeaderWatch::default();
        let at = |id, x: f64, gap_m| Some(LeaderSighting { id, gap_m, xy_m: [x, 0.0] });
        assert_eq!(w.cap_ms(&r, at("a", 100.0, 5.0), 0.04), None);
        // 0.4 m in 0.04 s: 10 m/s.
        let cap = w.cap_ms(&r, at("a", 100.4, 5.0), 0.04).unwrap_or(f64::NAN);
        assert!((cap - r.safe_speed_ms(5.0, 10.0)).abs() < 1e-9, "{cap}");
        assert_eq!(w.cap_ms(&r, at("b", 50.0, 5.0), 0.04), None);
        assert_eq!(w.cap_ms(&r, None, 0.04), None);
        assert_eq!(w.cap_ms(&r, at("b", 50.0, 5.0), 0.04), None);
        let standing = w.cap_ms(&r, at("b", 50.0, 5.0), 0.04).unwrap_or(f64::NAN);
        assert!((standing - r.safe_speed_ms(5.0, 0.0)).abs() < 1e-9, "{standing}");
    }
}
