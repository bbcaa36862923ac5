//! The ego stops for red lights by itself.
//!
//! SUMO's target speed for the ego (`getSpeedWithoutTraCI`) does not stop
//! it at a red light once `moveToXY` places it: on a city grid its target
//! stayed at the lane's 14.7 m/s up to the stop line of a red signal
//! (`getNextTLS` reporting `r` 1.9 m ahead) and the ego drove through,
//! where the same car left to SUMO stopped. So every generated and
//! scenario drive ran its red lights, and no turn waited at one. The
//! driver reads the next signal with SUMO's target and holds a speed from
//! which it stops short of the stop line at a comfortable deceleration:
//! at red, and at amber unless it is too close to stop.

use crate::ego::following::SafeFollowing;
use crate::sumo::SignalAhead;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalStop {
    /// How the driver brakes for a light: reaction, deceleration and how
    /// far short of the line the car stands.
    pub braking: SafeFollowing,
    /// At amber the driver stops only if that takes no more than this
    /// deceleration (m/s^2); nearer, it clears the junction.
    pub amber_max_decel_ms2: f64,
}

impl Default for SignalStop {
    fn default() -> Self {
        SignalStop {
            braking: SafeFollowing { reaction_s: 0.5, decel_ms2: 2.5, leader_decel_ms2: 2.5, margin_m: 1.0 },
            amber_max_decel_ms2: 3.5,
        }
    }
}

impl SignalStop {
    /// The speed cap (m/s) that stops the ego short of the stop line of
    /// `signal`, or none when it may go.
    pub fn cap_ms(&self, signal: Option<SignalAhead>, speed_ms: f64) -> Option<f64> {
        let s = signal?;
        let stop = match s.state {
            'r' | 'R' | 's' | 'u' => true,
            'y' | 'Y' => {
                let room_m = s.distance_m - self.braking.margin_m;
                room_m > 0.0 && speed_ms * speed_ms / (2.0 * self.amber_max_decel_ms2) <= room_m
            }
            _ => false,
        };
        stop.then(|| self.braking.safe_speed_ms(s.distance_m, 0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(distance_m: f64, state: char) -> Option<SignalAhead> {
        Some(SignalAhead { distance_m, state })
    }

    #[test]
    fn green_and_no_signal_leave_the_speed_alone() {
        let s = SignalStop::default();
        assert_eq!(s.cap_ms(None, 14.0), None);
        assert_eq!(s.cap_ms(at(20.0, 'G'), 14.0), None);
        assert_eq!(s.cap_ms(at(20.0, 'g'), 14.0), None);
        assert_eq!(s.cap_ms(at(20.0, 'O'), 14.0), None);
    }

    #[test]
    fn red_stops_the_car_short_of_the_line() {
        let s = SignalStop::default();
        let far = s.cap_ms(at(100.0, 'r'), 14.0).unwrap();
        assert!(far > 14.0, "a far red light does not brake yet: {far}");
        let near = s.cap_ms(at(20.0, 'r'), 14.0).unwrap();
        assert!(near < 10.0, "{near}");
        // At the margin the cap is a stop.
        assert!(s.cap_ms(at(1.0, 'r'), 0.5).unwrap() < 1e-9);
        // Braking from that cap at the planned rate stops within the room.
        let v = s.cap_ms(at(40.0, 'r'), 14.0).unwrap();
        let b = s.braking;
        assert!(v * b.reaction_s + v * v / (2.0 * b.decel_ms2) <= 40.0 - b.margin_m + 1e-9);
    }

    #[test]
    fn amber_stops_the_car_only_when_it_can_stop_in_comfort() {
        let s = SignalStop::default();
        // 14 m/s needs 28 m at 3.5 m/s^2.
        assert!(s.cap_ms(at(60.0, 'y'), 14.0).is_some());
        assert_eq!(s.cap_ms(at(15.0, 'y'), 14.0), None);
    }
}
