//! The ego's driver: the route ahead, the lane path the body follows, and
//! maneuvers decided before they are executed (an intention, then the
//! start after the lead time).
//!
//! Turns come from the route: the next junction's choice becomes an
//! intention when the ego is `lead_time_s` away from it. Lane changes come
//! from SUMO's lane-change wishes (the ego's own changes are off; b4c reads
//! the wish, records the intention and starts the change after the lead
//! time) or from the script.

use anticipator::rng::SplitMix64 as Rng;
use anticipator::Maneuver;
use serde::Serialize;

use super::beside::{Beside, Room};
use crate::road::network::{Polyline, RoadNet};
use crate::road::turn::{heading_change_rad, turn_of};
use crate::scenario::{EgoSpec, Policy, ScriptAction};

/// Bits of SUMO's lane-change state.
pub mod lca {
    pub const LEFT: i32 = 2;
    pub const RIGHT: i32 = 4;
    pub const STRATEGIC: i32 = 8;
    pub const SPEEDGAIN: i32 = 32;
    pub const KEEPRIGHT: i32 = 64;
    pub const BLOCKED: i32 = 512 | 1024 | 2048 | 4096;
}

/// Why a maneuver was intended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    Route,
    Script,
    SumoStrategic,
    SumoSpeedGain,
    SumoKeepRight,
}

/// What became of an intention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Fate {
    /// Decided, not yet due or under way when the drive ended.
    Pending,
    /// Carried out, and the maneuver is labelled.
    Executed,
    /// Begun, but the detector saw no such maneuver (the run says so).
    NotSeen,
    /// Begun, and the drive ended before it could be finished.
    Unfinished,
    /// The road has no lane that way (a left change from the leftmost lane).
    NoLane,
    /// The target lane never had room within 10 s of falling due.
    Blocked,
    /// A scripted turn with no junction turning that way on the route ahead.
    NoJunction,
    /// The car was past the junction before the turn began.
    Missed,
    /// The route changed before the junction (the car's lane did not lead
    /// where the turn went), or a wish of SUMO's gave way to the change the
    /// route needs: another way, another intention.
    Rerouted,
}

impl Fate {
    pub const ALL: [Fate; 9] = [
        Fate::Pending,
        Fate::Executed,
        Fate::NotSeen,
        Fate::Unfinished,
        Fate::NoLane,
        Fate::Blocked,
        Fate::NoJunction,
        Fate::Missed,
        Fate::Rerouted,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Fate::Pending => "pending",
            Fate::Executed => "executed",
            Fate::NotSeen => "not_seen",
            Fate::Unfinished => "unfinished",
            Fate::NoLane => "no_lane",
            Fate::Blocked => "blocked",
            Fate::NoJunction => "no_junction",
            Fate::Missed => "missed",
            Fate::Rerouted => "rerouted",
        }
    }
}

/// A maneuver the driver decided on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Intention {
    pub id: u32,
    pub maneuver: Maneuver,
    pub time_s: f64,
    pub cause: Cause,
    /// When b4c began executing it (lane change: the lateral move; turn:
    /// the front axle entering the junction), if it did.
    pub executed_s: Option<f64>,
    /// Given up (see `fate` for why).
    pub abandoned: bool,
    pub fate: Fate,
}

/// Slowest speed (m/s) at which a lane change may start, and SUMO's target
/// speed too: no driver edges over in a standing or crawling queue.
pub const MIN_LANE_CHANGE_SPEED_MS: f64 = 2.5;

/// Within this distance (m) of the lane's end the driver keeps to a lane
/// that leads on along the route.
const ROUTE_LANE_NEAR_M: f64 = 300.0;

/// A target this far below the speed (m/s) is braking: a change begun then
/// may stall half-way in the queue the car is stopping for, and its
/// lateral move resume only when the queue does (default seed 13 of the
/// soak: a change stood 13 s at 0.7 m across, and the detector saw its
/// second half as a change of its own).
const BRAKING_MARGIN_MS: f64 = 1.0;

/// Seconds on a normal lane after a junction before a lane change starts.
pub const SETTLE_AFTER_JUNCTION_S: f64 = 2.0;

/// Seconds in the new lane after one lane change before the next starts.
/// Back to back, two changes the same way were one lateral move to the
/// detector, begun between the two intentions' executions and explained
/// by neither (town drive 1389841272: a route change, then a scripted
/// one at 5 m/s, across two lanes in 8 s).
const SETTLE_AFTER_CHANGE_S: f64 = 2.0;
/// A speed (m/s) at which a car takes a turn through a junction, and a
/// braking rate (m/s^2) a driver slows at for one: with the two, how far
/// ahead a turn forced on the car must be known.
const TURN_SPEED_MS: f64 = 8.0;
const COMFORT_DECEL_MS2: f64 = 2.5;
/// How far past a junction (m) cars behind that are still in it have come
/// out into SUMO's view of the lanes beside.
const FOLLOWERS_SEEN_AFTER_M: f64 = 30.0;

/// A lane change being executed. Its progress runs with the distance
/// driven, not the clock: a car that slows mid-change moves over more
/// slowly, as a driver steering a path does, instead of crabbing across
/// the marking at a crawl.
#[derive(Debug, Clone, Copy)]
struct LaneChange {
    /// Toward the left (+1) or the right (-1).
    dir: i32,
    /// Lateral offset of the start position from the target lane's centre.
    offset0_m: f64,
    /// Progress (0 to 1) at time `at_s`, and its rate (1/s) since.
    progress: f64,
    at_s: f64,
    rate_per_s: f64,
    /// The speed at which the change takes its nominal duration.
    ref_speed_ms: f64,
    duration_s: f64,
}

impl LaneChange {
    fn progress_at(&self, t: f64) -> f64 {
        (self.progress + (t - self.at_s) * self.rate_per_s).clamp(0.0, 1.0)
    }
    /// Advance to time `t`, then run on at the rate speed `speed_ms` gives.
    fn advance(&mut self, t: f64, speed_ms: f64) {
        self.progress = self.progress_at(t);
        self.at_s = t;
        self.rate_per_s = (speed_ms / self.ref_speed_ms).clamp(0.0, 1.5) / self.duration_s;
    }
}

/// One lane of the path and where it starts along the path.
#[derive(Debug, Clone, Copy)]
pub struct Segment {
    pub lane: usize,
    pub s0: f64,
    /// For the internal lanes of a connection: its direction.
    pub dir: Option<char>,
    /// The route index of the normal edge this segment is on or leads to.
    pub route_index: usize,
}

pub struct Driver {
    spec: EgoSpec,
    rng: Rng,
    live: Vec<bool>,
    pub route: Vec<usize>,
    /// Route index of the edge the ego is on (or leaving, inside a junction).
    pub cur: usize,
    /// The lane the body follows on the current edge.
    pub lane: usize,
    pub path: Polyline,
    pub segments: Vec<Segment>,
    pub intentions: Vec<Intention>,
    lane_change: Option<LaneChange>,
    /// Pending lane-change intention: (intention index, direction +1/-1, due).
    pending_change: Option<(usize, i32, f64)>,
    /// Pending turn: (intention index, route index of the edge after the junction).
    pending_turn: Option<(usize, usize)>,
    /// Route index of the junction exit the last turn intention was for:
    /// one intention per junction, also once it is being executed.
    last_turn_for: Option<usize>,
    /// Scripted turn waiting for a junction: (script time, left?).
    script_turn: Option<(f64, bool)>,
    script_done: Vec<bool>,
    wish_since: Option<(i32, f64)>,
    last_change_end: f64,
    /// When the car last left a junction onto a normal lane.
    last_junction_exit: f64,
    /// SUMO must be told the route again.
    pub route_dirty: bool,
    pub route_ended: bool,
    /// A lane change that must happen waits for a car alongside to pass:
    /// the driver drops back behind it (see `run::frame`).
    pub make_room: bool,
}

/// How far ahead (m) the path is laid out; also how far ahead the driver
/// sees a turn to slow for (with `[ego.turn_approach]`'s defaults, 1 m/s^2
/// and at most 40 m held, enough from up to about 98 km/h; faster, the
/// first sight of the turn brakes a little harder).
pub const PATH_AHEAD_M: f64 = 400.0;

/// What the driver sees at one decision step (see [`Driver::step`]).
struct Now {
    t: f64,
    s_front: f64,
    s_steer: f64,
    speed: f64,
    target_speed: f64,
    /// Distance (m) from the front axle to the current lane's end (0 in a
    /// junction).
    to_end: f64,
    on_lane: bool,
    wish: Option<(i32, i32)>,
    beside: Beside,
    /// The path's segment under the front axle.
    seg: Segment,
}

/// Edges shorter than this are stubs: a node where lanes are added or
/// dropped just before a junction, whose lanes each lead one way only
/// (the random town's `-11.230.22`, 0.2 m long: its right lane turns
/// right, its middle lanes go straight, its left lane turns left). The
/// lane chosen before the stub is the turn.
const STUB_EDGE_M: f64 = 5.0;

/// Whether `lane` leads onto `route[next]`, and through a stub there on
/// along the route's edge after it (when the route has one yet). A check
/// of the stub alone passed every lane of the edge before, and the car
/// found itself on the wrong one on the stub, at the junction (dense
/// town seed 44 of the ground-truth suite: a right turn forced at 10 m/s
/// into crossing traffic).
fn leads_along(net: &RoadNet, lane: usize, route: &[usize], next: usize) -> bool {
    let Some(&edge) = route.get(next) else { return true };
    net.connections_from(lane).filter(|c| net.lanes[c.to].edge == edge).any(|c| {
        let stub = net.lanes[c.to].shape.length() < STUB_EDGE_M;
        !stub || leads_along(net, c.to, route, next + 1)
    })
}

impl Driver {
    pub fn new(spec: &EgoSpec, net: &RoadNet, route: Vec<usize>, start_lane: usize, seed: u64) -> Driver {
        let mut d = Driver {
            spec: spec.clone(),
            rng: Rng::new(seed ^ 0xD21E_u64),
            live: net.live_edges(),
            route,
            cur: 0,
            lane: start_lane,
            path: Polyline::new(Vec::new()),
            segments: Vec::new(),
            intentions: Vec::new(),
            lane_change: None,
            pending_change: None,
            pending_turn: None,
            last_turn_for: None,
            script_turn: None,
            script_done: vec![false; spec.script.len()],
            wish_since: None,
            last_change_end: f64::NEG_INFINITY,
            last_junction_exit: f64::NEG_INFINITY,
            route_dirty: false,
            route_ended: false,
            make_room: false,
        };
        d.extend_route(net);
        d.rebuild_path(net);
        d
    }

    /// The side of the lane change under way, if one is: +1 left, -1 right.
    pub fn changing_toward(&self) -> Option<i32> {
        self.lane_change.map(|lc| lc.dir)
    }

    /// How long the driver's lane change takes.
    pub fn lane_change_s(&self) -> f64 {
        self.spec.lane_change_s
    }

    /// Edges from the current one on, for SUMO's setRoute.
    pub fn sumo_route<'n>(&self, net: &'n RoadNet) -> Vec<&'n str> {
        self.route[self.cur..].iter().map(|&e| net.edges[e].id.as_str()).collect()
    }

    /// Keep at least three edges planned ahead.
    fn extend_route(&mut self, net: &RoadNet) {
        while self.route.len() < self.cur + 4 {
            let last = *self.route.last().unwrap_or(&0);
            let options: Vec<(usize, char)> = net
                .next_edges(last)
                .into_iter()
                .filter(|&(e, d)| d != 't' && self.live.get(e).copied().unwrap_or(false))
                .collect();
            let options = if options.is_empty() {
                net.next_edges(last).into_iter().filter(|&(_, d)| d != 't').collect()
            } else {
                options
            };
            if options.is_empty() {
                return;
            }
            let turning: Vec<usize> =
                options.iter().filter(|(_, d)| matches!(d, 'l' | 'r')).map(|&(e, _)| e).collect();
            let straight: Vec<usize> =
                options.iter().filter(|(_, d)| !matches!(d, 'l' | 'r')).map(|&(e, _)| e).collect();
            let pick = match self.spec.policy {
                Policy::Sumo if !turning.is_empty() && (straight.is_empty() || self.rng.uniform() < self.spec.turn_share) => {
                    turning[self.rng.below(turning.len())]
                }
                Policy::Sumo if !straight.is_empty() => straight[self.rng.below(straight.len())],
                _ => straight.first().or(turning.first()).copied().unwrap_or(options[0].0),
            };
            self.route.push(pick);
            self.route_dirty = true;
        }
    }

    /// The lane path from the current lane along the route.
    fn rebuild_path(&mut self, net: &RoadNet) {
        let mut points: Vec<[f64; 2]> = Vec::new();
        let mut segments = Vec::new();
        let mut lane = self.lane;
        let mut k = self.cur;
        let push = |points: &mut Vec<[f64; 2]>, segments: &mut Vec<Segment>, l: usize, dir, ri| {
            let s0 = Polyline::new(points.clone()).length();
            segments.push(Segment { lane: l, s0, dir, route_index: ri });
            for &p in &net.lanes[l].shape.points {
                if points.last().is_some_and(|q: &[f64; 2]| (q[0] - p[0]).abs() < 1e-6 && (q[1] - p[1]).abs() < 1e-6) {
                    continue;
                }
                points.push(p);
            }
        };
        push(&mut points, &mut segments, lane, None, k);
        while Polyline::new(points.clone()).length() < PATH_AHEAD_M + net.lanes[self.lane].shape.length() {
            let Some(&next) = self.route.get(k + 1) else { break };
            let Some(c) = net.connection_to_edge(lane, next) else { break };
            for &v in &c.via {
                push(&mut points, &mut segments, v, Some(c.dir), k + 1);
            }
            push(&mut points, &mut segments, c.to, None, k + 1);
            lane = c.to;
            k += 1;
        }
        self.path = Polyline::new(points);
        self.segments = segments;
    }

    /// The segment at path arc length `s`.
    pub fn segment_at(&self, s: f64) -> Segment {
        let i = self.segments.partition_point(|g| g.s0 <= s).saturating_sub(1);
        self.segments[i.min(self.segments.len() - 1)]
    }

    /// Lateral reference offset (m), its rate (m/s) and acceleration
    /// (m/s^2) at time `t`: a cosine from the old lane's centre to the new
    /// one's, so the lateral speed and the steering start from zero.
    pub fn offset(&self, t: f64) -> (f64, f64, f64) {
        match self.lane_change {
            Some(lc) => {
                let tau = lc.progress_at(t);
                let pi = std::f64::consts::PI;
                let moving = tau < 1.0;
                let r = lc.rate_per_s;
                let off = lc.offset0_m * 0.5 * (1.0 + (pi * tau).cos());
                let rate = if moving { -lc.offset0_m * 0.5 * pi * (pi * tau).sin() * r } else { 0.0 };
                let accel = if moving { -lc.offset0_m * 0.5 * pi * pi * (pi * tau).cos() * r * r } else { 0.0 };
                (off, rate, accel)
            }
            None => (0.0, 0.0, 0.0),
        }
    }

    fn intend(&mut self, maneuver: Maneuver, t: f64, cause: Cause) -> usize {
        let id = self.intentions.len() as u32;
        self.intentions.push(Intention { id, maneuver, time_s: t, cause, executed_s: None, abandoned: false, fate: Fate::Pending });
        self.intentions.len() - 1
    }

    fn execute(&mut self, i: usize, t: f64) {
        self.intentions[i].executed_s = Some(t);
        self.intentions[i].fate = Fate::Executed;
    }

    fn abandon(&mut self, i: usize, fate: Fate) {
        self.intentions[i].abandoned = true;
        self.intentions[i].fate = fate;
    }

    /// One decision step at time `t`, with the front axle at path arc length
    /// `s_front`; `s_steer` is how far along the path the controller's
    /// steering already looks (its curvature feed-forward); `wish` is SUMO's
    /// lane-change state (left, right) for the ego, if read.
    /// `beside`: whether the lane to the left and to the right has room
    /// beside the ego (see [`Beside`]); a driver pushes in only there.
    /// `target_speed`: SUMO's (capped) target speed for the ego.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        net: &RoadNet,
        t: f64,
        s_front: f64,
        s_steer: f64,
        speed: f64,
        target_speed: f64,
        wish: Option<(i32, i32)>,
        beside: Beside,
    ) {
        self.make_room = false;
        if let Some(lc) = &mut self.lane_change {
            lc.advance(t, speed);
        }
        // Advance along the path: the body is on the segment under its front axle.
        let seg = self.segment_at(s_front);
        if seg.dir.is_none() && seg.lane != self.lane {
            // Entered the next normal lane.
            self.lane = seg.lane;
            self.cur = seg.route_index;
            self.last_junction_exit = t;
            self.extend_route(net);
            self.rebuild_path(net);
            // Positions along the new path come with the next frame.
            return;
        }
        if let Some(lc) = self.lane_change {
            if lc.progress >= 1.0 {
                self.lane_change = None;
                self.last_change_end = t;
            }
        }
        let lane_len = net.lanes[self.lane].shape.length();
        let on_lane = seg.dir.is_none();
        let to_end = if on_lane { lane_len - (s_front - seg.s0) } else { 0.0 };
        let now = Now { t, s_front, s_steer, speed, target_speed, to_end, on_lane, wish, beside, seg };
        self.drop_rerouted_turn(net);
        self.intend_turn_ahead(net, &now);
        self.execute_turn(&now);
        self.run_script(net, &now);
        self.change_for_route(net, &now);
        self.take_sumo_wish(net, &now);
        self.start_lane_change(net, &now);
        self.keep_on_route(net, &now);
    }

    /// A turn intended for a junction the route now passes another way
    /// is given up; the way it takes now gets its own intention.
    fn drop_rerouted_turn(&mut self, net: &RoadNet) {
        if let Some((i, ri)) = self.pending_turn {
            if self.cur < ri && self.turn_onto(net, ri) != Some(self.intentions[i].maneuver) {
                self.abandon(i, Fate::Rerouted);
                self.pending_turn = None;
                self.last_turn_for = None;
            }
        }
    }

    /// Turn at a junction ahead: intention a lead time before it.
    fn intend_turn_ahead(&mut self, net: &RoadNet, now: &Now) {
        if self.pending_turn.is_none() {
            let reach_m = (now.speed * self.spec.lead_time_s).max(12.0);
            if let Some((m, ri)) = self.turn_ahead(net, now.s_front, reach_m) {
                if self.last_turn_for.is_none_or(|r| r < ri) {
                    let cause = if self.script_turn.is_some() { Cause::Script } else { Cause::Route };
                    self.script_turn = None;
                    let i = self.intend(m, now.t, cause);
                    self.pending_turn = Some((i, ri));
                    self.last_turn_for = Some(ri);
                }
            }
        }
    }

    /// b4c starts executing the turn when the controller's steering
    /// begins to look into the junction's lane (the body yaws from then
    /// on, a little before its front axle gets there).
    fn execute_turn(&mut self, now: &Now) {
        if let Some((i, ri)) = self.pending_turn {
            let steer_seg = self.segment_at(now.s_steer);
            let reached = |g: Segment| g.dir.is_some() && g.route_index == ri;
            if (reached(now.seg) || reached(steer_seg)) && now.t > self.intentions[i].time_s {
                self.execute(i, now.t);
                self.pending_turn = None;
            } else if self.cur >= ri {
                self.abandon(i, Fate::Missed);
                self.pending_turn = None;
            }
        }
    }

    /// Scripted steps that fall due.
    fn run_script(&mut self, net: &RoadNet, now: &Now) {
        for k in 0..self.spec.script.len() {
            if self.script_done[k] {
                continue;
            }
            let step = self.spec.script[k].clone();
            match step.action {
                ScriptAction::ChangeLeft | ScriptAction::ChangeRight => {
                    if now.t + 1e-9 >= step.at_s - self.spec.lead_time_s && self.pending_change.is_none() {
                        let dir = if step.action == ScriptAction::ChangeLeft { 1 } else { -1 };
                        let m = if dir > 0 { Maneuver::LChange } else { Maneuver::RChange };
                        let i = self.intend(m, now.t, Cause::Script);
                        self.pending_change = Some((i, dir, step.at_s));
                        self.script_done[k] = true;
                    }
                }
                ScriptAction::TurnLeft | ScriptAction::TurnRight => {
                    if now.t + 1e-9 >= step.at_s {
                        self.script_done[k] = true;
                        let left = step.action == ScriptAction::TurnLeft;
                        if self.plan_scripted_turn(net, left, now.s_front, now.speed) {
                            self.script_turn = Some((now.t, left));
                        } else {
                            let m = if left { Maneuver::LTurn } else { Maneuver::RTurn };
                            let i = self.intend(m, now.t, Cause::Script);
                            self.abandon(i, Fate::NoJunction);
                        }
                    }
                }
            }
        }
    }

    /// The route needs another lane for the next junction: the driver
    /// moves over (SUMO does not always wish it in time).
    fn change_for_route(&mut self, net: &RoadNet, now: &Now) {
        // A wish of SUMO's waiting for its gap does not hold the route's
        // change back: on default seed 1018 three blocked wishes to keep
        // right took turns for 50 s, the route's change came 85 m before
        // the exit, and the car missed it.
        let waiting_wish = self.pending_change.is_some_and(|(i, _, _)| {
            matches!(self.intentions[i].cause, Cause::SumoStrategic | Cause::SumoSpeedGain | Cause::SumoKeepRight)
        });
        if now.on_lane && (self.pending_change.is_none() || waiting_wish) && self.lane_change.is_none() && now.t - self.last_change_end >= 1.0 {
            if self.route.get(self.cur + 1).is_some() {
                if !leads_along(net, self.lane, &self.route, self.cur + 1) {
                    let edge = &net.edges[net.lanes[self.lane].edge];
                    let idx = net.lanes[self.lane].index as usize;
                    let reaches = |i: usize| edge.lanes.get(i).is_some_and(|&l| leads_along(net, l, &self.route, self.cur + 1));
                    let dir = if reaches(idx + 1) {
                        Some(1)
                    } else if idx > 0 && reaches(idx - 1) {
                        Some(-1)
                    } else {
                        None
                    };
                    if let Some(dir) = dir {
                        if let Some((w, _, _)) = self.pending_change.take() {
                            self.abandon(w, Fate::Rerouted);
                        }
                        let m = if dir > 0 { Maneuver::LChange } else { Maneuver::RChange };
                        let i = self.intend(m, now.t, Cause::Route);
                        self.pending_change = Some((i, dir, now.t + self.spec.lead_time_s));
                    }
                }
            }
        }
    }

    /// SUMO's wishes become intentions (sumo policy).
    fn take_sumo_wish(&mut self, net: &RoadNet, now: &Now) {
        if self.spec.policy == Policy::Sumo && now.on_lane && self.pending_change.is_none() && self.lane_change.is_none() {
            if let Some((left, right)) = now.wish {
                let want = if left & lca::LEFT != 0 && left & (lca::STRATEGIC | lca::SPEEDGAIN | lca::KEEPRIGHT) != 0 {
                    Some((1, left))
                } else if right & lca::RIGHT != 0 && right & (lca::STRATEGIC | lca::SPEEDGAIN | lca::KEEPRIGHT) != 0 {
                    Some((-1, right))
                } else {
                    None
                };
                let want = want.filter(|&(dir, state)| self.wish_keeps_route(net, now, dir, state & lca::STRATEGIC != 0));
                match (want, self.wish_since) {
                    (Some((dir, _)), Some((d, since))) if d == dir => {
                        let (_, state) = want.unwrap_or((0, 0));
                        let strategic = state & lca::STRATEGIC != 0;
                        let settled = now.t - since >= if strategic { 0.2 } else { 1.0 };
                        let rested = now.t - self.last_change_end >= if strategic { 1.0 } else { 6.0 };
                        if settled && rested {
                            let cause = if strategic {
                                Cause::SumoStrategic
                            } else if state & lca::SPEEDGAIN != 0 {
                                Cause::SumoSpeedGain
                            } else {
                                Cause::SumoKeepRight
                            };
                            let m = if dir > 0 { Maneuver::LChange } else { Maneuver::RChange };
                            let i = self.intend(m, now.t, cause);
                            self.pending_change = Some((i, dir, now.t + self.spec.lead_time_s));
                            self.wish_since = None;
                        }
                    }
                    (Some((dir, _)), _) => self.wish_since = Some((dir, now.t)),
                    (None, _) => self.wish_since = None,
                }
            }
        }
    }

    /// Whether a wish of SUMO's toward `dir` keeps the car able to take its
    /// route's next edge. SUMO plans strategic changes for the route it
    /// holds, which lags the driver's (it takes a new one only on the
    /// driver's edge): on default seed 1 of the soak it moved the car off
    /// the exit lane 200 m before the exit, the driver's move back came too
    /// late, and the car drove on to the freeway's dead end. A wish for
    /// speed or to keep right may leave the route's lane while the junction
    /// is far enough to come back.
    fn wish_keeps_route(&self, net: &RoadNet, now: &Now, dir: i32, strategic: bool) -> bool {
        if self.route.get(self.cur + 1).is_none() || !leads_along(net, self.lane, &self.route, self.cur + 1) {
            return true;
        }
        let edge = &net.edges[net.lanes[self.lane].edge];
        let idx = net.lanes[self.lane].index as i64 + i64::from(dir);
        let target = (idx >= 0).then(|| edge.lanes.get(idx as usize).copied()).flatten();
        let target_reaches = target.is_some_and(|l| leads_along(net, l, &self.route, self.cur + 1));
        target_reaches || (!strategic && now.to_end > ROUTE_LANE_NEAR_M)
    }

    /// A due lane change starts, if the lane is there, free and long enough.
    fn start_lane_change(&mut self, net: &RoadNet, now: &Now) {
        if let Some((i, dir, due)) = self.pending_change {
            if now.t + 1e-9 >= due && self.lane_change.is_none() && now.on_lane {
                let edge = &net.edges[net.lanes[self.lane].edge];
                let idx = net.lanes[self.lane].index as i64 + i64::from(dir);
                let target = (idx >= 0).then(|| edge.lanes.get(idx as usize).copied()).flatten();
                // Without SUMO's view this frame (just off a junction), as
                // blocked: a frame's wait.
                let blocked = match now.wish {
                    Some((l, r)) => (if dir > 0 { l } else { r }) & lca::BLOCKED != 0,
                    None => true,
                };
                // Room: the change ends before the junction; a due change
                // without it waits for the next edge. One let run on
                // through a junction where the target lane leads straight
                // on was seen only after it (generated drive 1595099711:
                // begun 40 m before a grid junction at 99 km/h, its start
                // found 2.3 s late, on the far side), so it went unlabelled.
                // A change the route needs may still run on: its lane ends
                // at the junction, and waiting leaves the car on a lane
                // that leads nowhere (town drive 56734303 drove on past the
                // end of its lane for 80 s).
                let cause = self.intentions[i].cause;
                let leads_on = |target: usize| {
                    self.route.get(self.cur + 1).is_some_and(|&n| net.connection_to_edge(target, n).is_some_and(|c| c.dir == 's'))
                };
                let room = now.to_end > now.speed * self.spec.lane_change_s + 5.0 || (cause == Cause::Route && target.is_some_and(leads_on));
                // A wish of SUMO's taken on the edge before may have turned
                // against the route on this one.
                let sumo_wish = matches!(cause, Cause::SumoStrategic | Cause::SumoSpeedGain | Cause::SumoKeepRight);
                if sumo_wish && !self.wish_keeps_route(net, now, dir, cause == Cause::SumoStrategic) {
                    self.abandon(i, Fate::Rerouted);
                    self.pending_change = None;
                    return;
                }
                // A driver who must leave goes on its own look at the gaps
                // (`Beside`), not SUMO's: SUMO may hold the lane blocked
                // until the exit is past (default seed 15 of the soak). A
                // strategic wish of SUMO's pushes in after waiting a while.
                let forced = matches!(cause, Cause::Script | Cause::Route) || (cause == Cause::SumoStrategic && now.t - due > 3.0);
                // Never into a car alongside, pushing in or not: SUMO moves
                // its ego over the marking onto whoever is there.
                let beside = now.beside.toward(dir);
                let room_beside = beside == Room::Clear;
                // Dropping back helps only against the car ahead; a car
                // coming from behind passes sooner at speed.
                self.make_room = forced && room && target.is_some() && beside == Room::Leader;
                let moving = now.speed >= MIN_LANE_CHANGE_SPEED_MS
                    && now.target_speed >= MIN_LANE_CHANGE_SPEED_MS
                    && now.target_speed >= now.speed - BRAKING_MARGIN_MS;
                // Out of a junction the car straightens up first: a change
                // begun in a turn's overshoot is one motion with it.
                // SUMO reports no follower still inside the junction behind:
                // the driver first gets clear of it (town seed 1171 of the
                // soak: 15 m past a junction the ego moved over in front of
                // a car just out of it at twice its speed).
                let into_lane_m = now.s_front - now.seg.s0;
                let settled = now.t - self.last_junction_exit >= SETTLE_AFTER_JUNCTION_S
                    && (into_lane_m >= FOLLOWERS_SEEN_AFTER_M || now.t - self.last_junction_exit >= 2.0 * SETTLE_AFTER_JUNCTION_S + 2.0)
                    && now.t - self.last_change_end >= SETTLE_AFTER_CHANGE_S;
                match target {
                    Some(target) if room && room_beside && moving && settled && (!blocked || forced) => {
                        let proj = net.lanes[target].shape.project(self.path.at(now.s_front).0);
                        self.lane_change = Some(LaneChange {
                            dir,
                            offset0_m: proj.lateral_m,
                            progress: 0.0,
                            at_s: now.t,
                            rate_per_s: 1.0 / self.spec.lane_change_s,
                            ref_speed_ms: now.speed.max(MIN_LANE_CHANGE_SPEED_MS),
                            duration_s: self.spec.lane_change_s,
                        });
                        self.lane = target;
                        self.execute(i, now.t);
                        self.pending_change = None;
                        self.rebuild_path(net);
                    }
                    None => {
                        self.abandon(i, Fate::NoLane);
                        self.pending_change = None;
                    }
                    _ if now.t - due > 10.0 => {
                        self.abandon(i, Fate::Blocked);
                        self.pending_change = None;
                    }
                    _ => {}
                }
            }
        }
    }

    /// The current lane must lead on along the route; near its end,
    /// re-plan to where it does lead.
    fn keep_on_route(&mut self, net: &RoadNet, now: &Now) {
        if now.on_lane {
            let next = self.route.get(self.cur + 1).copied();
            let connected = next.is_some() && leads_along(net, self.lane, &self.route, self.cur + 1);
            // A next edge that no lane beside this one reaches is out of
            // one change's reach (`change_for_route` makes one): the road
            // is taken another way now, not 25 m before the junction. On a
            // drive of the default generator (seed 389491410) the route,
            // extended from the left lane, turned left at a grid's edge;
            // two scripted changes later the car was on the right lane, was
            // rerouted right a second before the junction, took it at 25
            // m/s and swung across three lanes (four unlabelled changes).
            let one_change_short = next.is_some() && {
                let edge = &net.edges[net.lanes[self.lane].edge];
                let idx = net.lanes[self.lane].index as usize;
                let reaches = |i: usize| edge.lanes.get(i).is_some_and(|&l| leads_along(net, l, &self.route, self.cur + 1));
                reaches(idx + 1) || (idx > 0 && reaches(idx - 1))
            };
            // The way this lane leads is taken while the car can still
            // brake for a turn there: at speed that is long before the
            // last 25 m. On generated drive 1203868089 (seed 1, shard 47)
            // a scripted change had put the car on a right-turn lane 100 m
            // before a grid junction at 92 km/h; the route's change back
            // came due after the junction, the road was rerouted right 24
            // m before it, and the car took the turn at 15 m/s, swinging
            // out across the lane beside and back (two unlabelled changes).
            let braking_m = (now.speed.powi(2) - TURN_SPEED_MS.powi(2)).max(0.0) / (2.0 * COMFORT_DECEL_MS2);
            let reroute_within_m = (braking_m + 10.0).max(25.0);
            if next.is_some() && !connected && (now.to_end < reroute_within_m || !one_change_short) && self.lane_change.is_none() {
                let options: Vec<usize> = net
                    .connections_from(self.lane)
                    .filter(|c| c.dir != 't')
                    .map(|c| net.lanes[c.to].edge)
                    .collect();
                let mut live: Vec<usize> = options.iter().copied().filter(|&e| self.live[e]).collect();
                // Straight on first.
                live.sort_by_key(|&e| net.connection_to_edge(self.lane, e).map_or(1, |c| usize::from(c.dir != 's')));
                if let Some(&e) = live.first().or(options.first()) {
                    self.route.truncate(self.cur + 1);
                    self.route.push(e);
                    // Onto a stub, the way on is the one this lane's stub
                    // lane takes.
                    let via_stub = net
                        .connections_from(self.lane)
                        .filter(|c| net.lanes[c.to].edge == e && net.lanes[c.to].shape.length() < STUB_EDGE_M)
                        .flat_map(|c| net.connections_from(c.to))
                        .find(|c| c.dir != 't')
                        .map(|c| net.lanes[c.to].edge);
                    if let Some(after) = via_stub {
                        self.route.push(after);
                    }
                    self.extend_route(net);
                    self.route_dirty = true;
                    self.rebuild_path(net);
                    // The change the route wanted was for a way not taken
                    // now; on a lane that leads nowhere it still has to be
                    // made (gt-town-lane-end).
                    if let Some((i, _, _)) = self.pending_change {
                        if self.intentions[i].cause == Cause::Route && leads_along(net, self.lane, &self.route, self.cur + 1) {
                            self.abandon(i, Fate::Rerouted);
                            self.pending_change = None;
                        }
                    }
                }
            }
            if next.is_none() && now.to_end < 5.0 {
                self.route_ended = true;
            }
        }
    }

    /// The first turn on the path that the car has not left the junction
    /// of, if its junction begins within `reach_m` of `s_front`: the turn
    /// and the route index of the edge it turns onto. Every turn through a
    /// junction, chosen or forced (a grid's corner), is one, by the
    /// detector's definition; so is one past an edge too short to stand on
    /// (a turn lane's stub), which a look at the next junction only would
    /// miss.
    fn turn_ahead(&self, net: &RoadNet, s_front: f64, reach_m: f64) -> Option<(Maneuver, usize)> {
        self.next_turn(net, s_front, reach_m).map(|(m, ri, _)| (m, ri))
    }

    /// [`Self::turn_ahead`] with the distance (m) from `s_front` to its
    /// junction (negative once the front axle is in it).
    pub fn next_turn(&self, net: &RoadNet, s_front: f64, reach_m: f64) -> Option<(Maneuver, usize, f64)> {
        let normal: Vec<&Segment> = self.segments.iter().filter(|g| g.dir.is_none()).collect();
        for w in normal.windows(2) {
            let (g, h) = (w[0], w[1]);
            let junction_at = g.s0 + net.lanes[g.lane].shape.length();
            if h.s0 <= s_front {
                continue;
            }
            if junction_at - s_front > reach_m {
                return None;
            }
            if let Some(m) = turn_of(heading_change_rad(net, g.lane, h.lane)) {
                return Some((m, h.route_index, junction_at - s_front));
            }
        }
        None
    }

    /// The turn the path makes onto the edge of route index `ri`, if it
    /// makes one there (or the path does not reach it yet: `None` too).
    fn turn_onto(&self, net: &RoadNet, ri: usize) -> Option<Maneuver> {
        let normal: Vec<&Segment> = self.segments.iter().filter(|g| g.dir.is_none()).collect();
        normal.windows(2).find(|w| w[1].route_index == ri).and_then(|w| turn_of(heading_change_rad(net, w[0].lane, w[1].lane)))
    }

    /// Re-route so that the next junction where the turn is possible, and
    /// which is a lead time's drive ahead or more (the car at `s_front`,
    /// `speed`), turns that way; false when no junction on the route ahead
    /// does. A turn thrown at a junction the car is about to enter would
    /// be taken at full speed, wide across the lanes.
    fn plan_scripted_turn(&mut self, net: &RoadNet, left: bool, s_front: f64, speed: f64) -> bool {
        let want = if left { Maneuver::LTurn } else { Maneuver::RTurn };
        let near_m = (speed * self.spec.lead_time_s).max(12.0);
        for k in self.cur..self.route.len().saturating_sub(1) {
            let e = self.route[k];
            // Where edge k ends along the path; past the path, far enough.
            let ends_at = self.segments.iter().find(|g| g.dir.is_none() && g.route_index == k).map(|g| g.s0 + net.lanes[g.lane].shape.length());
            if ends_at.is_some_and(|end| end - s_front < near_m) {
                continue;
            }
            let turning = net.edges[e]
                .lanes
                .iter()
                .flat_map(|&l| net.connections_from(l))
                .find(|c| turn_of(heading_change_rad(net, c.from, c.to)) == Some(want) && self.live[net.lanes[c.to].edge]);
            if let Some(c) = turning {
                let target = net.lanes[c.to].edge;
                self.route.truncate(k + 1);
                self.route.push(target);
                self.extend_route(net);
                self.route_dirty = true;
                self.rebuild_path(net);
                return true;
            }
        }
        false
    }
}
