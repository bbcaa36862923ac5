//! The frame loop: per 0.04 s frame, the stages `observe`, `sumo_read`,
//! `driver`, `physics`, `couple` and `sumo_step`, each a function taking
//! the state it needs and returning what it makes.
//!
//! The body runs one frame ahead of SUMO: `physics` hands the body's step
//! on to t + 2 dt to its thread ([`crate::ego::stepper`]), which runs while
//! SUMO steps, and the next frame collects it.

use anticipator::OutsideFrame;

use super::observer::{Observer, Sighting};
use super::stage::{Stage, Timers};
use super::{removed, EGO_ID, EGO_MATCH_THRESHOLD_M, MAKE_ROOM_MS};
use crate::ego::body::{CarParams, EgoBody, EgoState};
use crate::ego::controller::{Controller, Reference};
use crate::ego::cruise::{sumo_allows, Cruise};
use crate::ego::beside::{Beside, Seen, Side};
use crate::ego::driver::Driver;
use crate::ego::following::{LeaderSighting, LeaderWatch, SafeFollowing};
use crate::ego::stepper::{Stepper, StepperStopped};
use crate::ego::signals::SignalStop;
use crate::ego::speed_sensor::{SpeedSensor, SpeedSensorSpec};
use crate::ego::turn_approach::TurnApproachSpec;
use crate::ego::driver::PATH_AHEAD_M;
use crate::ego::yielding::JunctionYield;
use crate::error::SimError;
use crate::record::{EgoFrame, EgoTrack, Neighbour, TrackWriter};
use crate::road::network::RoadNet;
use crate::scenario::STEP_S;
use crate::sumo::{Advice, Sumo, SumoError, XY};

/// What stays fixed through a drive, read by the frame stages.
pub(super) struct Fixed<'a> {
    pub net: &'a RoadNet,
    pub params: CarParams,
    pub controller: Controller,
    pub following: SafeFollowing,
    pub junction_yield: JunctionYield,
    pub signal_stop: SignalStop,
    /// The network has a geo projection of its own.
    pub geo: bool,
    /// The receiver of the stream's speed and the drive's seed.
    pub speed_sensor: Option<(SpeedSensorSpec, u64)>,
    /// How the driver slows for a turn ahead, and the drive's seed.
    pub turn_approach: Option<(TurnApproachSpec, u64)>,
}

/// What the frame loop made: one recorded frame and one outside frame per
/// frame, and its tallies.
pub(super) struct Drove {
    pub track: EgoTrack,
    pub outside: Vec<OutsideFrame>,
    pub tally: Tally,
}

/// What the frame loop holds while it runs.
struct Driving {
    track: TrackWriter,
    outside: Vec<OutsideFrame>,
    tally: Tally,
}

/// What a drive counts as it goes.
#[derive(Debug, Clone, Default)]
pub(super) struct Tally {
    /// Vehicles that departed.
    pub departed: i64,
    /// Steps in which SUMO saw the ego collide.
    pub collisions: usize,
    /// What SUMO said of each of them, to find the cause.
    pub collision_log: Vec<EgoCollision>,
    pub max_coupling_error_m: f64,
}

/// One collision of the ego: when, with whom, which of the two ran into
/// the other, and how SUMO classed it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EgoCollision {
    pub t_s: f64,
    pub other: String,
    /// `collider` when the ego ran into `other`, else `victim`.
    pub ego_was: &'static str,
    pub kind: String,
    pub lane: String,
    pub pos_m: f64,
    pub ego_speed_ms: f64,
    pub other_speed_ms: f64,
}

impl Driving {
    fn push(&mut self, frame: EgoFrame, out: OutsideFrame) -> Result<(), SimError> {
        self.tally.max_coupling_error_m = self.tally.max_coupling_error_m.max(frame.coupling_error_m);
        self.track.push(frame)?;
        self.outside.push(out);
        Ok(())
    }
}

/// Drives `n_frames` frames (fewer if the driver's route ends), starting
/// from `body` with SUMO's ego at `front`, recording into `track`.
/// `threaded`: the body steps on a thread of its own.
#[allow(clippy::too_many_arguments)]
pub(super) fn drive_frames(
    fixed: &Fixed<'_>,
    sumo: &mut Sumo,
    driver: &mut Driver,
    body: EgoBody,
    front: XY,
    n_frames: usize,
    track: TrackWriter,
    threaded: bool,
    mut cruise: Option<Cruise>,
    timers: &mut Timers,
) -> Result<Drove, SimError> {
    let mut drove = Driving { track, outside: Vec::with_capacity(n_frames + 1), tally: Tally::default() };
    let mut observer = Observer::new(fixed.speed_sensor.map(|(spec, seed)| SpeedSensor::new(spec, seed)));
    let mut leader_watch = Watches::default();
    let mut st = body.state();
    let mut target_speed = sumo.vehicle_speed(EGO_ID)?;
    let mut commanded_front = front;
    std::thread::scope(|scope| -> Result<(), SimError> {
        let mut stepper = if threaded { Stepper::spawn(scope, body) } else { Stepper::inline(body) };
        // The body's state at t + dt once known (stepped while SUMO stepped).
        let mut ahead: Option<EgoState> = None;
        for k in 0..=n_frames {
            let t = k as f64 * STEP_S;
            // Observe the state at t (after the previous frame's SUMO step).
            let seen = Sighting { driver, state: &st, t_s: t, target_speed_ms: target_speed, commanded_front, geo: fixed.geo };
            let (frame, out) = timers.time(Stage::Observe, || observer.observe(fixed.net, sumo, &seen));
            drove.push(frame.map_err(|e| removed(t, e))?, out)?;
            if k == n_frames || driver.route_ended {
                break;
            }
            if let Some(c) = cruise.as_mut() {
                timers.time(Stage::SumoRead, || wander(sumo, c, fixed.net, driver)).map_err(|e| removed(t, e))?;
            }
            let advice = timers.time(Stage::SumoRead, || sumo_read(sumo, driver, &st, &fixed.params)).map_err(|e| removed(t, e))?;
            target_speed = timers.time(Stage::Driver, || decide(fixed, driver, &mut leader_watch, &drove.track, &st, t, advice, cruise.as_ref()));
            send_route(sumo, driver, fixed.net).map_err(|e| removed(t, e))?;
            let next = timers.time(Stage::Physics, || physics(fixed, &mut stepper, ahead.take(), driver, &st, t, target_speed))?;
            commanded_front = timers.time(Stage::Couple, || couple(sumo, fixed, driver, &next)).map_err(|e| removed(t, e))?;
            timers.time(Stage::SumoStep, || sumo_step(sumo, &mut drove, t + STEP_S))?;
            ahead = Some(timers.time(Stage::Physics, || stepper.collect())?);
            st = next;
        }
        stepper.finish().map_err(SimError::from)
    })?;
    let Driving { track, outside, tally } = drove;
    Ok(Drove { track: track.finish()?, outside, tally })
}

/// The driver's desired speed drifts a frame on (see [`Cruise`]), on the
/// limit of the lane the driver is on or last left.
fn wander(sumo: &mut Sumo, cruise: &mut Cruise, net: &RoadNet, driver: &Driver) -> Result<(), SumoError> {
    cruise.step(STEP_S);
    sumo.set_speed_factor(EGO_ID, cruise.speed_factor(net.lanes[driver.lane].speed_ms))
}

/// `sumo_read`: SUMO's target speed for its ego and, on a lane (not in a
/// junction), its lane-change wishes.
fn sumo_read(sumo: &mut Sumo, driver: &Driver, st: &EgoState, params: &CarParams) -> Result<Advice, SumoError> {
    let on_lane = driver.segment_at(driver.path.project(st.front_xy(params)).s).dir.is_none();
    sumo.advice(EGO_ID, on_lane)
}

/// `driver`: SUMO's target speed (or, for a driver keeping a speed of
/// their own, their free acceleration where SUMO's target is free) capped
/// by the safe speed for the leader the last frame saw, then the driver's
/// decisions; returns the target speed the body follows (lowered while
/// the driver makes room).
#[allow(clippy::too_many_arguments)]
fn decide(
    fixed: &Fixed<'_>,
    driver: &mut Driver,
    leader_watch: &mut Watches,
    track: &TrackWriter,
    st: &EgoState,
    t: f64,
    advice: Advice,
    cruise: Option<&Cruise>,
) -> f64 {
    let last = track.back(0);
    let before = track.back(LOOK_BACK_FRAMES);
    let beside = last.map_or(Beside::CLEAR, |f| {
        let seen = |now: &Option<Neighbour>, then: Option<&Option<Neighbour>>| seen_over(now, then.and_then(Option::as_ref));
        let left = Side {
            leader: seen(&f.left_leader, before.map(|b| &b.left_leader)),
            follower: seen(&f.left_follower, before.map(|b| &b.left_follower)),
        };
        let right = Side {
            leader: seen(&f.right_leader, before.map(|b| &b.right_leader)),
            follower: seen(&f.right_follower, before.map(|b| &b.right_follower)),
        };
        Beside::judge(left, right, st.speed_ms, driver.lane_change_s())
    });
    fn sighting(n: Option<&Neighbour>) -> Option<LeaderSighting<'_>> {
        n.map(|n| LeaderSighting { id: &n.id, gap_m: n.gap_m, xy_m: [n.x_m, n.y_m] })
    }
    let cap = leader_watch.own.cap_ms(&fixed.following, sighting(last.and_then(|f| f.leader.as_ref())), STEP_S);
    // Changing lanes, the driver also follows the car ahead in the lane
    // being entered: SUMO makes it the ego's leader only half-way across,
    // too late to brake for it when it slows for a junction (default
    // seed 10 of the soak).
    let entering = driver.changing_toward().and_then(|dir| {
        let f = last?;
        if dir > 0 { f.left_leader.as_ref() } else { f.right_leader.as_ref() }
    });
    let entering_cap = leader_watch.entering.cap_ms(&fixed.following, sighting(entering), STEP_S);
    let yield_cap = fixed.junction_yield.cap_ms(&advice.junction_foes, st.speed_ms, &fixed.following);
    let signal_cap = fixed.signal_stop.cap_ms(advice.next_signal, st.speed_ms);
    let p = &fixed.params;
    let front_axle = [st.xy[0] + p.lf_m * st.heading_rad.cos(), st.xy[1] + p.lf_m * st.heading_rad.sin()];
    let s_front = driver.path.project(front_axle).s;
    let turn_cap = fixed.turn_approach.and_then(|(spec, seed)| {
        let (turn, route_index, to_junction_m) = driver.next_turn(fixed.net, s_front, PATH_AHEAD_M)?;
        spec.draw(seed, route_index, turn).cap_ms(to_junction_m)
    });
    let cap = [cap, entering_cap, yield_cap, signal_cap, turn_cap].into_iter().flatten().min_by(f64::total_cmp);
    let wanted = match cruise {
        Some(c) => {
            let desired_ms = c.desired_ms(fixed.net.lanes[driver.lane].speed_ms);
            let own_ms2 = c.free_accel_ms2(st.speed_ms, desired_ms);
            if sumo_allows(advice.speed_ms, advice.ego_speed_ms, own_ms2, STEP_S) {
                // The controller's speed gain turns this back into the acceleration.
                st.speed_ms + own_ms2 / fixed.controller.gain_speed
            } else {
                advice.speed_ms
            }
        }
        None => advice.speed_ms,
    };
    let mut target_speed = cap.map_or(wanted, |c| wanted.min(c));
    let s_steer = driver.path.project(st.xy).s + fixed.controller.steering_reach_m(st.speed_ms);
    driver.step(fixed.net, t, s_front, s_steer, st.speed_ms, target_speed, advice.lane_change, beside);
    if driver.make_room {
        target_speed = target_speed.min((st.speed_ms - MAKE_ROOM_MS).max(0.0));
    }
    target_speed
}

/// The leaders the driver follows: its lane's, and during a lane change
/// the one in the lane it enters.
#[derive(Default)]
struct Watches {
    own: LeaderWatch,
    entering: LeaderWatch,
}

/// Frames between the two looks that give a neighbour's closing speed
/// (0.2 s: long enough that the coupling's jitter in the gaps averages out).
pub(super) const LOOK_BACK_FRAMES: usize = 5;

/// A neighbour as seen now, with its closing speed from the gap a look
/// earlier when it was the same car.
fn seen_over(now: &Option<Neighbour>, then: Option<&Neighbour>) -> Option<Seen> {
    let n = now.as_ref()?;
    let closing_ms = then
        .filter(|b| b.id == n.id)
        .map(|b| (b.gap_m - n.gap_m) / (LOOK_BACK_FRAMES as f64 * STEP_S));
    Some(Seen { gap_m: n.gap_m, closing_ms })
}

/// Sends the driver's changed route to SUMO once SUMO's ego is on the
/// driver's current edge. SUMO refuses a route it cannot take from where
/// its ego is (mid-junction); the route stays dirty and is sent again on
/// the next frame.
fn send_route(sumo: &mut Sumo, driver: &mut Driver, net: &RoadNet) -> Result<(), SumoError> {
    if driver.route_dirty {
        let road = sumo.vehicle_road_id(EGO_ID)?;
        if net.edge_id(&road) == Some(driver.route[driver.cur]) {
            let ids = driver.sumo_route(net);
            if sumo.set_route(EGO_ID, &ids).is_ok() {
                driver.route_dirty = false;
            }
        }
    }
    Ok(())
}

/// `physics`: the body's state at t + dt (stepped now on the first frame,
/// else `ahead`), and the command for its step on to t + 2 dt handed to
/// the stepper, which runs it while SUMO steps.
fn physics(
    fixed: &Fixed<'_>,
    stepper: &mut Stepper<'_>,
    ahead: Option<EgoState>,
    driver: &Driver,
    st: &EgoState,
    t: f64,
    target_speed_ms: f64,
) -> Result<EgoState, StepperStopped> {
    let command_at = |from: &EgoState, t_s: f64| {
        let plan = |dt_s: f64| driver.offset(t_s + dt_s);
        let reference = Reference { path: &driver.path, offset: &plan, target_speed_ms };
        fixed.controller.command(from, &fixed.params, &reference)
    };
    let next = match ahead {
        Some(next) => next,
        None => {
            stepper.submit(command_at(st, t))?;
            stepper.collect()?
        }
    };
    stepper.submit(command_at(&next, t + STEP_S))?;
    Ok(next)
}

/// `couple`: SUMO's ego goes where the body's front bumper is, on the
/// driver's lane; returns where it was put.
fn couple(sumo: &mut Sumo, fixed: &Fixed<'_>, driver: &Driver, next: &EgoState) -> Result<XY, SumoError> {
    let f = next.front_xy(&fixed.params);
    let lane = &fixed.net.lanes[driver.lane];
    let edge = &fixed.net.edges[lane.edge].id;
    let front = XY { x: f[0], y: f[1] };
    sumo.move_to_xy(EGO_ID, edge, lane.index as i32, front, Some(sumo_angle(next.heading_rad)), 2, EGO_MATCH_THRESHOLD_M)?;
    Ok(front)
}

/// `sumo_step`: one SUMO step (to `t_s`), its departures and any collision
/// of the ego counted.
fn sumo_step(sumo: &mut Sumo, drove: &mut Driving, t_s: f64) -> Result<(), SumoError> {
    let counts = sumo.step_counted()?;
    drove.tally.departed += counts.departed;
    // The list only in the rare step with a collision.
    if counts.colliding > 0 {
        let ego: Vec<EgoCollision> = sumo
            .collisions()?
            .into_iter()
            .filter_map(|c| {
                let (ego_was, other, ego_speed_ms, other_speed_ms) = if c.collider == EGO_ID {
                    ("collider", c.victim, c.collider_speed_ms, c.victim_speed_ms)
                } else if c.victim == EGO_ID {
                    ("victim", c.collider, c.victim_speed_ms, c.collider_speed_ms)
                } else {
                    return None;
                };
                Some(EgoCollision { t_s, other, ego_was, kind: c.kind, lane: c.lane, pos_m: c.pos_m, ego_speed_ms, other_speed_ms })
            })
            .collect();
        if !ego.is_empty() {
            drove.tally.collisions += 1;
            drove.tally.collision_log.extend(ego);
        }
    }
    Ok(())
}

/// SUMO's angle: degrees clockwise from north.
fn sumo_angle(heading_rad: f64) -> f64 {
    (90.0 - heading_rad.to_degrees()).rem_euclid(360.0)
}
