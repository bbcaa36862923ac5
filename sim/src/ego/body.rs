//! The ego car's body: a rapier3d rigid body (the chassis) moved by the
//! forces of its two axles' tyres; [`super::controller`] steers it along
//! SUMO's lanes, with throttle and brake toward SUMO's target speed.
//!
//! The body moves in a plane (translation along z and roll/pitch locked, no
//! gravity): the tyres' lateral forces, linear in the slip angle and
//! saturating within the friction circle left by the drive or brake force,
//! make the lateral motion of a lane change and the yaw of a turn. The
//! net force and the yaw moment about the centre of mass are computed here
//! and handed to rapier, which integrates them. Rapier works in f32 in a frame centred on the ego's start;
//! everything outside this module is f64 network coordinates.

use rapier3d::prelude::*;

use crate::road::network::wrap_angle;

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
        // One solver pass per step: the body has no contacts or joints for
        // the solver's iterations to converge, and the forces are held over
        // each of our sub-steps anyway; rapier's default of 4 spent three
        // quarters of the physics stage integrating a free body in quarters.
        world.integration_parameters.num_solver_iterations = 1;
        // No continuous collision detection: the body has no collider to
        // sweep, and the CCD pass still cost 8 % of each step.
        world.integration_parameters.max_ccd_substeps = 0;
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
        let g = 9.81;
        let fz_f = p.mass_kg * g * p.lr_m / (p.lf_m + p.lr_m);
        let fz_r = p.mass_kg * g * p.lf_m / (p.lf_m + p.lr_m);
        for _ in 0..SUBSTEPS {
            let max_d = p.max_steer_rate * dt;
            self.steer += (cmd.steer_rad.clamp(-p.max_steer_rad, p.max_steer_rad) - self.steer).clamp(-max_d, max_d);
            let st = self.state();
            let (c, s) = (st.heading_rad.cos(), st.heading_rad.sin());
            let (vx, vy, r) = (st.speed_ms, st.lateral_speed_ms, st.yaw_rate);
            let mut fx = p.mass_kg * cmd.accel.clamp(-p.max_decel, p.max_accel);
            // Brakes stop the car, they never drive it backwards.
            if fx < 0.0 {
                fx = fx.max(-p.mass_kg * vx.max(0.0) / dt);
            }
            // Drive on the rear axle; braking on both by static load.
            let (fx_f, fx_r) = if fx < 0.0 { (fx * fz_f / (fz_f + fz_r), fx * fz_r / (fz_f + fz_r)) } else { (0.0, fx) };
            // Each axle's contact-point velocity, in its wheel frame.
            let (sd, cd) = (self.steer.sin(), self.steer.cos());
            let (vfx, vfy) = (vx * cd + (vy + p.lf_m * r) * sd, -vx * sd + (vy + p.lf_m * r) * cd);
            let (vrx, vry) = (vx, vy - p.lr_m * r);
            let fy_f = tyre_lateral(vfx, vfy, fx_f, fz_f, p.cornering_front, p.friction, p.mass_kg * p.lr_m / (p.lf_m + p.lr_m), dt);
            let fy_r = tyre_lateral(vrx, vry, fx_r, fz_r, p.cornering_rear, p.friction, p.mass_kg * p.lf_m / (p.lf_m + p.lr_m), dt);
            // Body-frame forces: the front wheels' forces turned by the steering.
            let front = [fx_f * cd - fy_f * sd, fx_f * sd + fy_f * cd];
            let rear = [fx_r, fy_r];
            // Net force and yaw moment about the centre of mass, computed
            // here: rapier's add_force_at_point takes the lever arm from its
            // cached world centre of mass, which lags a moving body and made
            // a spurious yaw moment that grew with speed.
            let fx_b = front[0] + rear[0];
            let fy_b = front[1] + rear[1];
            let yaw_moment = p.lf_m * front[1] - p.lr_m * rear[1];
            let body = &mut self.world.bodies[self.handle];
            body.reset_forces(false);
            body.reset_torques(false);
            body.add_force(Vector::new((fx_b * c - fy_b * s) as f32, (fx_b * s + fy_b * c) as f32, 0.0), true);
            body.add_torque(Vector::new(0.0, 0.0, yaw_moment as f32), true);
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

/// Lateral force (N, wheel frame, left positive) of one axle whose contact
/// point moves at (`vx`, `vy`) in the wheel's frame.
///
/// Linear in the slip angle with stiffness
/// `cornering` for small slip, saturating smoothly (tanh) at the friction
/// left over by the longitudinal force `fx` (friction circle, mu Fz). At
/// walking pace the slip angle is ill-conditioned and an explicit step would
/// overshoot; there the force is capped at what stops the axle's sideways
/// sliding within one sub-step (`axle_mass_kg` the mass it carries), the way
/// static friction holds a slow wheel.
#[allow(clippy::too_many_arguments)]
fn tyre_lateral(vx: f64, vy: f64, fx: f64, fz: f64, cornering: f64, mu: f64, axle_mass_kg: f64, dt: f64) -> f64 {
    let grip = ((mu * fz).powi(2) - fx * fx).max(0.0).sqrt().max(0.05 * mu * fz);
    let alpha = vy.atan2(vx.abs().max(0.5));
    let f = -grip * (cornering * alpha / grip).tanh();
    let stop = axle_mass_kg * vy.abs() / dt;
    f.clamp(-stop, stop)
}

fn yaw_of(q: &Rotation) -> f64 {
    // Rotations are about z only (x and y are locked).
    wrap_angle(2.0 * f64::from(q.z).atan2(f64::from(q.w)))
}
