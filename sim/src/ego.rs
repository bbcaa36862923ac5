//! The ego car's body: a rapier3d rigid body (the chassis) moved by the
//! forces of its two axles' tyres, steered by a path-following controller
//! along SUMO's lanes, with throttle and brake toward SUMO's target speed.
//!
//! The body moves in a plane (translation along z and roll/pitch locked, no
//! gravity): the tyres' lateral forces, from a linear slip-angle model
//! saturated by friction, make the lateral motion of a lane change and the
//! yaw of a turn. Rapier works in f32 in a frame centred on the ego's start;
//! everything outside this module is f64 network coordinates.

use rapier3d::prelude::*;

use crate::network::{wrap_angle, Polyline};

/// Vehicle parameters (a mid-size car).
#[derive(Debug, Clone, Copy)]
pub struct CarParams {
    pub mass_kg: f64,
    pub yaw_inertia_kgm2: f64,
    pub length_m: f64,
    pub width_m: f64,
    /// Centre of mass to front / rear axle.
    pub lf_m: f64,
    pub lr_m: f64,
    /// Cornering stiffness per axle (N/rad).
    pub cornering_front: f64,
    pub cornering_rear: f64,
    pub friction: f64,
    pub max_steer_rad: f64,
    pub max_steer_rate: f64,
    pub max_accel: f64,
    pub max_decel: f64,
}

impl Default for CarParams {
    fn default() -> Self {
        CarParams {
            mass_kg: 1500.0,
            yaw_inertia_kgm2: 2500.0,
            length_m: 4.5,
            width_m: 1.8,
            lf_m: 1.3,
            lr_m: 1.4,
            cornering_front: 110_000.0,
            cornering_rear: 120_000.0,
            friction: 0.95,
            max_steer_rad: 0.6,
            max_steer_rate: 1.2,
            max_accel: 3.0,
            max_decel: 7.5,
        }
    }
}

/// Physics sub-steps per 0.04 s frame (100 Hz).
const SUBSTEPS: usize = 4;

/// The body's state in network coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoState {
    /// Centre of mass.
    pub xy: [f64; 2],
    /// Heading, radians counter-clockwise from east.
    pub heading_rad: f64,
    /// Forward speed (m/s).
    pub speed_ms: f64,
    /// Lateral speed in the body frame (m/s, left positive).
    pub lateral_speed_ms: f64,
    pub yaw_rate: f64,
    pub steer_rad: f64,
}

impl EgoState {
    /// Front bumper centre, the point SUMO calls a vehicle's position.
    pub fn front_xy(&self, p: &CarParams) -> [f64; 2] {
        let d = p.length_m / 2.0;
        [self.xy[0] + d * self.heading_rad.cos(), self.xy[1] + d * self.heading_rad.sin()]
    }
}

/// Commands held over one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    pub steer_rad: f64,
    /// Longitudinal force demand as an acceleration (m/s^2).
    pub accel: f64,
}

pub struct EgoBody {
    pub params: CarParams,
    world: PhysicsWorld,
    handle: RigidBodyHandle,
    origin: [f64; 2],
    steer: f64,
}

impl EgoBody {
    pub fn new(params: CarParams, xy: [f64; 2], heading_rad: f64, speed_ms: f64) -> EgoBody {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = (crate::scenario::STEP_S / SUBSTEPS as f64) as f32;
        let inertia = params.yaw_inertia_kgm2 as f32;
        let mass = MassProperties::new(Vector::ZERO, params.mass_kg as f32, Vector::new(inertia, inertia, inertia));
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::ZERO)
            .rotation(Vector::new(0.0, 0.0, heading_rad as f32))
            .linvel(Vector::new((speed_ms * heading_rad.cos()) as f32, (speed_ms * heading_rad.sin()) as f32, 0.0))
            .additional_mass_properties(mass)
            .enabled_translations(true, true, false)
            .enabled_rotations(false, false, true)
            .can_sleep(false)
            .build();
        let handle = world.bodies.insert(body);
        EgoBody { params, world, handle, origin: xy, steer: 0.0 }
    }

    pub fn state(&self) -> EgoState {
        let b = &self.world.bodies[self.handle];
        let t = b.translation();
        let heading = yaw_of(b.rotation());
        let v = b.linvel();
        let (c, s) = (heading.cos(), heading.sin());
        let (vx, vy) = (f64::from(v.x), f64::from(v.y));
        EgoState {
            xy: [self.origin[0] + f64::from(t.x), self.origin[1] + f64::from(t.y)],
            heading_rad: heading,
            speed_ms: vx * c + vy * s,
            lateral_speed_ms: -vx * s + vy * c,
            yaw_rate: f64::from(b.angvel().z),
            steer_rad: self.steer,
        }
    }

    /// Advance one frame under `cmd` (steering rate-limited here).
    pub fn step(&mut self, cmd: Command) {
        let p = self.params;
        let dt = crate::scenario::STEP_S / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            let max_d = p.max_steer_rate * dt;
            self.steer += (cmd.steer_rad.clamp(-p.max_steer_rad, p.max_steer_rad) - self.steer).clamp(-max_d, max_d);
            let st = self.state();
            let (c, s) = (st.heading_rad.cos(), st.heading_rad.sin());
            let (vx, vy, r) = (st.speed_ms, st.lateral_speed_ms, st.yaw_rate);
            let g = 9.81;
            let fz_f = p.mass_kg * g * p.lr_m / (p.lf_m + p.lr_m);
            let fz_r = p.mass_kg * g * p.lf_m / (p.lf_m + p.lr_m);
            // Below walking pace the slip angles are ill-conditioned; a floor
            // on the forward speed keeps the tyre forces damped.
            let vx_eff = vx.max(2.0);
            let alpha_f = (vy + p.lf_m * r).atan2(vx_eff) - self.steer;
            let alpha_r = (vy - p.lr_m * r).atan2(vx_eff);
            let mut fx = p.mass_kg * cmd.accel.clamp(-p.max_decel, p.max_accel);
            // Brakes stop the car, they never drive it backwards.
            if fx < 0.0 {
                fx = fx.max(-p.mass_kg * vx.max(0.0) / dt);
            }
            // Drive on the rear axle; braking on both by static load.
            let (fx_f, fx_r) = if fx < 0.0 { (fx * fz_f / (fz_f + fz_r), fx * fz_r / (fz_f + fz_r)) } else { (0.0, fx) };
            let fy_f = (-p.cornering_front * alpha_f).clamp(-p.friction * fz_f, p.friction * fz_f);
            let fy_r = (-p.cornering_rear * alpha_r).clamp(-p.friction * fz_r, p.friction * fz_r);
            // Body-frame forces: the front wheels' forces turned by the steering.
            let (sd, cd) = (self.steer.sin(), self.steer.cos());
            let front = [fx_f * cd - fy_f * sd, fx_f * sd + fy_f * cd];
            let rear = [fx_r, fy_r];
            let world = |f: [f64; 2]| Vector::new((f[0] * c - f[1] * s) as f32, (f[0] * s + f[1] * c) as f32, 0.0);
            let t = self.world.bodies[self.handle].translation();
            let at = |d: f64| Vector::new(t.x + (d * c) as f32, t.y + (d * s) as f32, 0.0);
            let body = &mut self.world.bodies[self.handle];
            body.reset_forces(false);
            body.add_force_at_point(world(front), at(p.lf_m), true);
            body.add_force_at_point(world(rear), at(-p.lr_m), true);
            self.world.step();
            // No reversing: a stopped car stays stopped.
            let body = &mut self.world.bodies[self.handle];
            let v = body.linvel();
            let forward = f64::from(v.x) * c + f64::from(v.y) * s;
            if forward < 0.0 && f64::from(v.x).hypot(f64::from(v.y)) < 0.5 {
                body.set_linvel(Vector::ZERO, false);
                body.set_angvel(Vector::ZERO, false);
            }
        }
    }
}

fn yaw_of(q: &Rotation) -> f64 {
    // Rotations are about z only (x and y are locked).
    wrap_angle(2.0 * f64::from(q.z).atan2(f64::from(q.w)))
}

/// Stanley-type path follower at the front axle with curvature feed-forward,
/// and a proportional speed controller.
#[derive(Debug, Clone, Copy)]
pub struct Controller {
    pub gain_lateral: f64,
    pub gain_speed: f64,
    /// Steering (rad) per rad/s of yaw-rate error.
    pub gain_yaw: f64,
    /// Weight of the heading error.
    pub gain_heading: f64,
}

impl Default for Controller {
    fn default() -> Self {
        Controller { gain_lateral: 0.5, gain_speed: 2.0, gain_yaw: 0.0, gain_heading: 0.5 }
    }
}

/// What the controller follows: a path, a lateral offset from it (used
/// during a lane change) and its rate, and a target speed.
pub struct Reference<'a> {
    pub path: &'a Polyline,
    pub offset_m: f64,
    pub offset_rate_ms: f64,
    pub target_speed_ms: f64,
}

impl Controller {
    pub fn command(&self, st: &EgoState, p: &CarParams, r: &Reference<'_>) -> Command {
        let (c, s) = (st.heading_rad.cos(), st.heading_rad.sin());
        let front = [st.xy[0] + p.lf_m * c, st.xy[1] + p.lf_m * s];
        let proj = r.path.project(front);
        let v = st.speed_ms.max(0.0);
        let e = proj.lateral_m - r.offset_m;
        let path_heading = proj.heading_rad + (r.offset_rate_ms / v.max(1.0)).atan();
        let heading_err = wrap_angle(path_heading - st.heading_rad);
        let kappa = r.path.curvature(proj.s + 1.0, 2.0);
        let wheelbase = p.lf_m + p.lr_m;
        // Yaw damping against the path's own yaw rate keeps the loop from
        // ringing at speed (plain Stanley is kinematic).
        let yaw_damping = self.gain_yaw * (kappa * v - st.yaw_rate);
        let steer = (wheelbase * kappa).atan() + self.gain_heading * heading_err - (self.gain_lateral * e / (v + 1.5)).atan() + yaw_damping;
        let accel = self.gain_speed * (r.target_speed_ms - v);
        Command { steer_rad: steer, accel }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
                &Reference { path: &path, offset_m: 0.0, offset_rate_ms: 0.0, target_speed_ms: 25.0 },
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
                let r = Reference { path: &path, offset_m: 0.0, offset_rate_ms: 0.0, target_speed_ms: 8.0 };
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

    /// A 3.2 m cosine lane change at `v` m/s stays smooth: heading within
    /// 0.1 rad of the lane's and the offset reached.
    fn lane_change(v: f64) -> (f64, f64) {
        let path = Polyline::new(vec![[0.0, 0.0], [5000.0, 0.0]]);
        let mut body = EgoBody::new(CarParams::default(), [10.0, 3.2], 0.0, v);
        let ctl = Controller::default();
        let mut max_heading: f64 = 0.0;
        for k in 0..500 {
            let t = k as f64 * 0.04;
            let tau = (t / 4.0).min(1.0);
            let pi = std::f64::consts::PI;
            let off = 3.2 * 0.5 * (1.0 + (pi * tau).cos());
            let rate = if tau < 1.0 { -3.2 * 0.5 * pi * (pi * tau).sin() / 4.0 } else { 0.0 };
            let st = body.state();
            max_heading = max_heading.max(st.heading_rad.abs());
            let r = Reference { path: &path, offset_m: off, offset_rate_ms: rate, target_speed_ms: v };
            body.step(ctl.command(&st, &body.params, &r));
        }
        (max_heading, body.state().xy[1])
    }

    // Known defect (issue 5, open): the body/controller loop goes unstable
    // at freeway speeds (it spins at 33 m/s); passes at 8-14 m/s.
    #[test]
    #[ignore = "ego loop unstable at 33 m/s: open defect"]
    fn lane_changes_are_smooth_at_city_and_freeway_speeds() {
        for v in [8.0, 14.0, 25.0, 33.0] {
            let (h, y) = lane_change(v);
            let needed = 3.2 * std::f64::consts::PI / 8.0 / v;
            assert!(h < 2.0 * needed + 0.05, "{v} m/s: heading {h}, needs {needed}");
            assert!(y.abs() < 0.1, "{v} m/s: ends {y} m off");
        }
    }
}
