//! The ego's controller: steering along the driver's path (and a lane
//! change's planned offset from it) and throttle or brake toward the target
//! speed, turned into the [`Command`] the body holds over one frame.

use super::body::{CarParams, Command, EgoState};
use crate::road::network::{wrap_angle, Polyline};

/// Path follower with speed-scheduled gains, and a proportional speed
/// controller.
///
/// Steering = feed-forward of the reference's curvature (the lane's,
/// looked up `preview_s` ahead to cover the steering and yaw lag, plus the
/// lateral offset's own curvature during a lane change) and feedback on
/// the centre's lateral error as a lateral acceleration,
/// `-(w^2 e + 2 zeta w e')`, turned into curvature by dividing by v^2.
/// The error dynamics are thereby the same second-order loop at every speed
/// (w in rad/s of time, not of distance): plain Stanley or pure pursuit
/// gains fixed in distance get faster with speed and ring against the tyres'
/// lag at freeway speed. An understeer term makes the feed-forward exact in
/// steady cornering. The feed-forward acts from the reference's own start,
/// so a lane change's lateral motion starts when the plan says, not earlier
/// (as a look-ahead point would make it) nor lagging (as feedback alone).
#[derive(Debug, Clone, Copy)]
pub struct Controller {
    /// Natural frequency of the lateral-error loop (rad/s).
    pub lateral_omega_rad_s: f64,
    pub lateral_damping: f64,
    /// How far ahead (s) the lane's curvature is taken.
    pub preview_s: f64,
    /// Steering (rad) per rad/s of yaw-rate error against the commanded
    /// yaw rate: damps the yaw mode at speed.
    pub gain_yaw: f64,
    /// Acceleration (m/s^2) per m/s of speed error.
    pub gain_speed: f64,
    /// Seconds, per m/s of speed, that the offset's acceleration is fed
    /// forward ahead of time.
    pub lateral_lead_s_per_ms: f64,
    /// Lateral acceleration the driver accepts in bends (m/s^2).
    pub max_lateral_accel_ms2: f64,
    /// Deceleration used to slow for a bend ahead (m/s^2). Drivers slow
    /// early and gently for a turn: the real events enter their last 6 s
    /// before a turn at 27-33 km/h on average; at 2.5 m/s^2 the simulated
    /// car held 48 km/h until the last 2 s.
    pub comfort_decel_ms2: f64,
}

impl Default for Controller {
    fn default() -> Self {
        Controller {
            lateral_omega_rad_s: 1.2,
            lateral_damping: 1.0,
            preview_s: 0.2,
            gain_yaw: 0.02,
            gain_speed: 2.0,
            lateral_lead_s_per_ms: 0.005,
            max_lateral_accel_ms2: 3.0,
            comfort_decel_ms2: 1.0,
        }
    }
}

/// What the controller follows: a path, a lateral offset from it (used
/// during a lane change) and a target speed.
pub struct Reference<'a> {
    pub path: &'a Polyline,
    /// The planned offset (m, left positive), its rate (m/s) and
    /// acceleration (m/s^2), `dt_s` seconds from now.
    pub offset: &'a dyn Fn(f64) -> (f64, f64, f64),
    pub target_speed_ms: f64,
}

/// No lane change: zero offset.
pub fn no_offset(_dt_s: f64) -> (f64, f64, f64) {
    (0.0, 0.0, 0.0)
}

/// The lane's curvature is its heading change over this much either side.
pub const CURVATURE_HALF_WINDOW_M: f64 = 2.0;

/// Below this speed the curvature feedback's 1/v^2 is held.
const MIN_CONTROL_SPEED_MS: f64 = 3.0;

impl Controller {
    pub fn command(&self, st: &EgoState, p: &CarParams, r: &Reference<'_>) -> Command {
        let proj = r.path.project(st.xy);
        let v = st.speed_ms.max(0.0);
        let v_eff = v.max(MIN_CONTROL_SPEED_MS);
        // The path's heading here, smoothed over a metre each side so the
        // polyline's vertices do not kick the steering.
        let (a, _) = r.path.at(proj.s - 1.0);
        let (b, _) = r.path.at(proj.s + 1.0);
        let path_heading = (b[1] - a[1]).atan2(b[0] - a[0]);
        let dpsi = wrap_angle(st.heading_rad - path_heading);
        // Lateral velocity across the path (the body's sideslip included).
        let lateral_speed = v * dpsi.sin() + st.lateral_speed_ms * dpsi.cos();
        let (offset, offset_rate, _) = (r.offset)(0.0);
        // The offset's acceleration is fed forward early by the lag of the
        // lateral force behind the steering (tyre slip builds up over a
        // distance, so the lag grows with speed).
        let (_, _, offset_accel) = (r.offset)(self.lateral_lead_s_per_ms * v);
        let e = proj.lateral_m - offset;
        let e_rate = lateral_speed - offset_rate;
        let w = self.lateral_omega_rad_s;
        let accel_fb = -(w * w * e + 2.0 * self.lateral_damping * w * e_rate);
        let kappa_lane = r.path.curvature(proj.s + v * self.preview_s, CURVATURE_HALF_WINDOW_M);
        let kappa = kappa_lane + (offset_accel + accel_fb) / (v_eff * v_eff);
        let wheelbase = p.lf_m + p.lr_m;
        // Understeer gradient (rad per m/s^2 of lateral acceleration).
        let k_us = p.mass_kg / wheelbase * (p.lr_m / p.cornering_front - p.lf_m / p.cornering_rear);
        let yaw_damping = self.gain_yaw * (kappa * v - st.yaw_rate);
        let steer = (wheelbase * kappa).atan() + k_us * v * v * kappa + yaw_damping;
        let target = r.target_speed_ms.min(self.curve_speed_limit(r.path, proj.s));
        let accel = self.gain_speed * (target - v);
        Command { steer_rad: steer, accel }
    }

    /// How far past the centre (m, along the path) the steering looks at
    /// speed `v`: where a bend begins to turn the wheels.
    pub fn steering_reach_m(&self, v: f64) -> f64 {
        v.max(0.0) * self.preview_s + CURVATURE_HALF_WINDOW_M
    }

    /// The speed a driver allows at path arc length `s`: every bend within
    /// reach taken at no more than `max_lateral_accel_ms2`, braking for it
    /// at `comfort_decel_ms2`. SUMO's target speed knows the junction's
    /// speed limit but not the body's grip, and a turn decided late (a
    /// script's) leaves SUMO no time; without this the body slid wide.
    pub fn curve_speed_limit(&self, path: &Polyline, s: f64) -> f64 {
        let mut limit = f64::INFINITY;
        let mut d = 0.0;
        while d <= CURVE_LOOKAHEAD_M {
            let kappa = path.curvature(s + d, 2.0).abs();
            if kappa > 1e-4 {
                let v_curve = (self.max_lateral_accel_ms2 / kappa).sqrt();
                limit = limit.min((v_curve * v_curve + 2.0 * self.comfort_decel_ms2 * d).sqrt());
            }
            d += 2.0;
        }
        limit
    }
}

/// How far ahead bends are looked for (m): braking from 40 m/s at the
/// comfortable deceleration takes about this long.
const CURVE_LOOKAHEAD_M: f64 = 120.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ego::body::EgoBody;

    #[test]
    fn body_follows_a_straight_lane_and_holds_speed() {
        let path = Polyline::new(vec![[0.0, 0.0], [2000.0, 0.0]]);
        let mut body = EgoBody::new(CarParams::default(), [10.0, 1.0], 0.05, 20.0);
        let ctl = Controller::default();
        for _ in 0..500 {
            let st = body.state();
            let cmd = ctl.command(
                &st,
                &body.params,
                &Reference { path: &path, offset: &no_offset, target_speed_ms: 25.0 },
            );
            body.step(cmd);
        }
        let st = body.state();
        assert!(st.xy[1].abs() < 0.05, "{st:?}");
        assert!((st.speed_ms - 25.0).abs() < 0.3, "{st:?}");
        assert!(st.xy[0] > 400.0);
    }

    #[test]
    fn same_inputs_same_bits() {
        let run = || {
            let path = Polyline::new(vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]);
            let mut body = EgoBody::new(CarParams::default(), [0.0, 0.0], 0.0, 8.0);
            for _ in 0..300 {
                let st = body.state();
                let r = Reference { path: &path, offset: &no_offset, target_speed_ms: 8.0 };
                body.step(Controller::default().command(&st, &body.params, &r));
            }
            body.state()
        };
        assert_eq!(run(), run());
    }
}

#[cfg(test)]
mod lane_change_tests {
    use super::*;
    use crate::ego::body::EgoBody;

    /// Cosine lane-change offset of `amp` m over `dur` s from `t0`: offset,
    /// rate and acceleration at `t` (the driver's profile).
    fn cosine(t: f64, t0: f64, dur: f64, amp: f64) -> (f64, f64, f64) {
        let pi = std::f64::consts::PI;
        let tau = ((t - t0) / dur).clamp(0.0, 1.0);
        let inside = t > t0 && tau < 1.0;
        let off = amp * 0.5 * (1.0 + (pi * tau).cos());
        let rate = if inside { -amp * 0.5 * pi * (pi * tau).sin() / dur } else { 0.0 };
        let accel = if inside { -amp * 0.5 * pi * pi * (pi * tau).cos() / (dur * dur) } else { 0.0 };
        (off, rate, accel)
    }

    struct Trace {
        max_heading_rad: f64,
        final_lateral_m: f64,
        /// Largest distance from the planned lateral position.
        max_tracking_error_m: f64,
        /// First time the centre moves toward the new lane faster than 0.03 m/s.
        motion_start_s: f64,
    }

    /// A 3.2 m cosine lane change at `v` m/s starting at 2 s (the reference
    /// starts 3.2 m off, in the old lane, and goes to 0).
    fn lane_change(v: f64) -> Trace {
        let path = Polyline::new(vec![[0.0, 0.0], [5000.0, 0.0]]);
        let mut body = EgoBody::new(CarParams::default(), [10.0, 3.2], 0.0, v);
        let ctl = Controller::default();
        let mut tr = Trace { max_heading_rad: 0.0, final_lateral_m: 0.0, max_tracking_error_m: 0.0, motion_start_s: f64::NAN };
        let mut last_y = 3.2;
        for k in 0..500 {
            let t = k as f64 * 0.04;
            let (off, _, _) = cosine(t, 2.0, 4.0, 3.2);
            let plan = |dt: f64| cosine(t + dt, 2.0, 4.0, 3.2);
            let st = body.state();
            tr.max_heading_rad = tr.max_heading_rad.max(st.heading_rad.abs());
            tr.max_tracking_error_m = tr.max_tracking_error_m.max((st.xy[1] - off).abs());
            if tr.motion_start_s.is_nan() && (last_y - st.xy[1]) / 0.04 > 0.03 {
                tr.motion_start_s = t - 0.04;
            }
            last_y = st.xy[1];
            let r = Reference { path: &path, offset: &plan, target_speed_ms: v };
            body.step(ctl.command(&st, &body.params, &r));
        }
        tr.final_lateral_m = body.state().xy[1];
        tr
    }

    #[test]
    fn lane_changes_are_smooth_at_city_and_freeway_speeds() {
        for v in [8.0, 14.0, 25.0, 33.0, 40.0] {
            let tr = lane_change(v);
            let needed = 3.2 * std::f64::consts::PI / 8.0 / v;
            assert!(tr.max_heading_rad < 1.3 * needed + 0.01, "{v} m/s: heading {}, needs {needed}", tr.max_heading_rad);
            assert!(tr.final_lateral_m.abs() < 0.05, "{v} m/s: ends {} m off", tr.final_lateral_m);
            assert!(tr.max_tracking_error_m < 0.1, "{v} m/s: {} m off the plan", tr.max_tracking_error_m);
            // The lateral motion starts with the plan (the labels depend on it).
            assert!((tr.motion_start_s - 2.0).abs() <= 0.08, "{v} m/s: moves at {} s, planned 2 s", tr.motion_start_s);
        }
    }

    /// Straight, a quarter circle of radius `radius` to the left or right,
    /// straight again: the body keeps to it at `v` and leaves it aligned.
    fn turn(radius: f64, v: f64, left: bool) -> (f64, f64) {
        let sign = if left { 1.0 } else { -1.0 };
        let mut pts = vec![[-100.0, 0.0], [0.0, 0.0]];
        // Vertices at most 2 m apart, as lane shapes are: on a coarser
        // polyline the bend-speed look-ahead reads each vertex's kink as a
        // much tighter curve and slows the car (26 m segments of a 500 m
        // radius read as 77 m).
        let n = ((std::f64::consts::FRAC_PI_2 * radius / 2.0).ceil() as u32).max(30);
        for i in 1..=n {
            let a = std::f64::consts::FRAC_PI_2 * f64::from(i) / f64::from(n);
            pts.push([radius * a.sin(), sign * radius * (1.0 - a.cos())]);
        }
        pts.push([radius, sign * (radius + 200.0)]);
        let path = Polyline::new(pts);
        let mut body = EgoBody::new(CarParams::default(), [-60.0, 0.0], 0.0, v);
        let ctl = Controller::default();
        let mut max_err: f64 = 0.0;
        for _ in 0..1250 {
            let st = body.state();
            max_err = max_err.max(path.project(st.xy).lateral_m.abs());
            let r = Reference { path: &path, offset: &no_offset, target_speed_ms: v };
            body.step(ctl.command(&st, &body.params, &r));
        }
        let st = body.state();
        (max_err, wrap_angle(st.heading_rad - sign * std::f64::consts::FRAC_PI_2).abs() + st.yaw_rate.abs())
    }

    #[test]
    fn tight_turns_stay_on_the_lane() {
        for (radius, v) in [(6.0, 4.0), (8.0, 6.0), (12.0, 8.0), (20.0, 11.0), (60.0, 14.0), (500.0, 33.0)] {
            for left in [true, false] {
                let (err, settle) = turn(radius, v, left);
                assert!(err < 0.45, "R {radius} m at {v} m/s (left {left}): {err} m off the lane");
                assert!(settle < 0.02, "R {radius} m at {v} m/s (left {left}): still turning, {settle}");
            }
        }
    }

    /// Full braking and pulling away in a tight turn: no spin, no reversing.
    #[test]
    fn stop_and_go_in_a_turn_is_stable() {
        let mut pts = vec![[-50.0, 0.0], [0.0, 0.0]];
        for i in 1..=30 {
            let a = std::f64::consts::FRAC_PI_2 * f64::from(i) / 30.0;
            pts.push([7.0 * a.sin(), 7.0 * (1.0 - a.cos())]);
        }
        pts.push([7.0, 300.0]);
        let path = Polyline::new(pts);
        let mut body = EgoBody::new(CarParams::default(), [-10.0, 0.0], 0.0, 6.0);
        let ctl = Controller::default();
        for k in 0..1000 {
            let target = if (100..200).contains(&k) { 0.0 } else { 6.0 };
            let st = body.state();
            assert!(path.project(st.xy).lateral_m.abs() < 0.5, "frame {k}: {st:?}");
            assert!(st.yaw_rate.abs() < 1.5 && st.speed_ms > -0.1, "frame {k}: {st:?}");
            let r = Reference { path: &path, offset: &no_offset, target_speed_ms: target };
            body.step(ctl.command(&st, &body.params, &r));
        }
    }
}
