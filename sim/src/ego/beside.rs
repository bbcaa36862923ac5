//! Whether the lane beside the ego has room to change into: the gap to
//! that lane's nearest car ahead and behind, judged with how fast each is
//! closing, as a driver who checks the mirror does.
//!
//! SUMO's traffic brakes for the ego only once SUMO has moved the ego into
//! their lane, which `moveToXY` does about half-way across the marking; a
//! gap that is merely clear when the change starts (the first check b4c
//! had) lets a faster car behind, or a slower one ahead, be run into
//! before anyone brakes. So the gap must still hold, half-way through, the
//! rear car's braking distance for the speed difference and a short
//! headway.

/// A car in a neighbouring lane as the driver sees it over a short look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    /// Gap along the lane, beyond SUMO's minimum gap (m); negative when it
    /// overlaps the ego.
    pub gap_m: f64,
    /// How fast the gap shrinks (m/s, negative when it grows); `None` when
    /// the car only just came into view and its speed is not known yet.
    pub closing_ms: Option<f64>,
}

/// One side's nearest car ahead and behind in its lane.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Side {
    pub leader: Option<Seen>,
    pub follower: Option<Seen>,
}

/// What keeps the driver out of a lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Room {
    Clear,
    /// The car ahead in that lane is too close or too slow: dropping back
    /// makes room.
    Leader,
    /// The car behind comes too fast or too close: holding speed lets it
    /// pass.
    Follower,
}

/// Room in the lane to the left and to the right.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Beside {
    pub left: Room,
    pub right: Room,
}

/// The headway a merging driver leaves to the car ahead (and expects the
/// car behind to keep): short, as in dense traffic.
const MERGE_HEADWAY_S: f64 = 0.5;
/// The braking the rear car of a pair may be asked for to absorb the speed
/// difference: firm but comfortable (SUMO's default decel is 4.5 m/s²).
const ABSORB_DECEL_MS2: f64 = 3.0;
/// A margin beyond SUMO's minimum gap.
const MARGIN_M: f64 = 1.0;

impl Beside {
    pub const CLEAR: Beside = Beside { left: Room::Clear, right: Room::Clear };

    /// Judges both sides for an ego at `ego_speed_ms` whose change takes
    /// `lane_change_s`.
    pub fn judge(left: Side, right: Side, ego_speed_ms: f64, lane_change_s: f64) -> Beside {
        Beside {
            left: room(&left, ego_speed_ms, lane_change_s),
            right: room(&right, ego_speed_ms, lane_change_s),
        }
    }

    pub fn toward(&self, dir: i32) -> Room {
        if dir > 0 {
            self.left
        } else {
            self.right
        }
    }
}

fn room(side: &Side, ego_speed_ms: f64, lane_change_s: f64) -> Room {
    let half_s = 0.5 * lane_change_s;
    if let Some(l) = side.leader {
        // The ego is the rear car.
        if !holds(l, ego_speed_ms, half_s) {
            return Room::Leader;
        }
    }
    if let Some(f) = side.follower {
        let rear_speed_ms = ego_speed_ms + f.closing_ms.unwrap_or(0.0);
        if !holds(f, rear_speed_ms, half_s) {
            return Room::Follower;
        }
    }
    Room::Clear
}

/// Whether a gap still leaves the rear car (at `rear_speed_ms`) its
/// headway and the braking distance of the speed difference, `half_s`
/// from now. A car of unknown speed holds only if it overlaps nothing now
/// and is far enough for any likely speed difference; otherwise the
/// driver looks again a moment later.
fn holds(seen: Seen, rear_speed_ms: f64, half_s: f64) -> bool {
    let Some(closing_ms) = seen.closing_ms else {
        return false;
    };
    let closing_ms = closing_ms.max(0.0);
    let gap_then_m = seen.gap_m - closing_ms * half_s;
    let need_m = MARGIN_M + MERGE_HEADWAY_S * rear_speed_ms.max(0.0) + closing_ms * closing_ms / (2.0 * ABSORB_DECEL_MS2);
    gap_then_m >= need_m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(gap_m: f64, closing_ms: f64) -> Option<Seen> {
        Some(Seen { gap_m, closing_ms: Some(closing_ms) })
    }

    #[test]
    fn an_empty_lane_has_room() {
        assert_eq!(Beside::judge(Side::default(), Side::default(), 30.0, 4.0), Beside::CLEAR);
    }

    #[test]
    fn a_car_alongside_blocks() {
        let left = Side { leader: None, follower: seen(-3.5, 0.0) };
        let b = Beside::judge(left, Side::default(), 10.0, 4.0);
        assert_eq!(b, Beside { left: Room::Follower, right: Room::Clear });
    }

    // Freeway seed 27 of the soak: the ego at 36.5 m/s began a change to
    // the right behind a car 7.9 m ahead going 4.4 m/s slower, and hit it.
    #[test]
    fn a_slower_car_ahead_at_a_short_gap_blocks() {
        let right = Side { leader: seen(7.9, 4.4), follower: None };
        assert_eq!(Beside::judge(Side::default(), right, 36.5, 4.0).right, Room::Leader);
        // Far enough ahead, the same car leaves room.
        let right = Side { leader: seen(60.0, 4.4), follower: None };
        assert_eq!(Beside::judge(Side::default(), right, 36.5, 4.0).right, Room::Clear);
    }

    // Default seed 21: the ego at 4.3 m/s moved left 10.7 m ahead of a car
    // coming at 12 m/s, which ran into it.
    #[test]
    fn a_fast_car_behind_blocks_until_it_has_passed() {
        let left = Side { leader: seen(6.0, -5.0), follower: seen(10.7, 7.7) };
        assert_eq!(Beside::judge(left, Side::default(), 4.3, 4.0).left, Room::Follower);
        // Once it is ahead and pulling away, the lane is free.
        let left = Side { leader: seen(4.0, -7.7), follower: None };
        assert_eq!(Beside::judge(left, Side::default(), 4.3, 4.0).left, Room::Clear);
    }

    #[test]
    fn a_car_of_unknown_speed_is_looked_at_again() {
        let right = Side { leader: Some(Seen { gap_m: 80.0, closing_ms: None }), follower: None };
        assert_eq!(Beside::judge(Side::default(), right, 20.0, 4.0).right, Room::Leader);
    }
}
