//! Which turn a connection through a junction makes: the one rule the
//! driver (choosing a junction's way out) and the detector (naming what the
//! car did) share.

use anticipator::Maneuver;

use super::network::{wrap_angle, RoadNet};

/// Smallest heading change through a junction that is a turn.
pub const TURN_MIN_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// The turn a heading change through a junction makes, if it is one.
pub fn turn_of(heading_change_rad: f64) -> Option<Maneuver> {
    if heading_change_rad >= TURN_MIN_RAD {
        Some(Maneuver::LTurn)
    } else if heading_change_rad <= -TURN_MIN_RAD {
        Some(Maneuver::RTurn)
    } else {
        None
    }
}

/// Heading change (rad, left positive) from the end of lane `from` to the
/// start of lane `to`: what a car taking that connection turns through.
pub fn heading_change_rad(net: &RoadNet, from: usize, to: usize) -> f64 {
    let a = &net.lanes[from].shape;
    let b = &net.lanes[to].shape;
    wrap_angle(b.heading_at(0.0) - a.heading_at(a.length()))
}
