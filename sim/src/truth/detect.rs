//! The maneuvers the ego physically made, from its trajectory and the lane
//! geometry alone: no intention, no driver state, no SUMO. Ground truth
//! (`labels.rs`) takes its times from here, and the run's check
//! ([`check`]) counts what the driver never intended and the straight
//! samples that overlap a maneuver.
//!
//! - **Lane change**: the car's centre crosses the marking between two
//!   lanes of one road: its matched lane changes on the same edge, or it
//!   leaves a junction on another lane than the ones its lane leads to
//!   (a change across an edge boundary, or a lane that ended). It starts
//!   where the lateral motion toward the new lane starts: back from the
//!   crossing while the lateral speed toward it stays above a tenth of its
//!   peak, then on back while it keeps falling and stays above 0.03 m/s,
//!   so the onset counts but a slow drift before it (the car settling
//!   after a turn) does not. A stop half-way (for the lane it enters)
//!   does not end the walk back: a change stalled in a queue is one change.
//! - **Turn**: a heading change of 45 degrees or more from the lane the
//!   car enters a junction on to the lane it leaves it on, whether the
//!   junction offered a choice or not. A bend of a road, or a curved ramp,
//!   is no turn: it happens on one edge, not through a junction. A turn
//!   starts where the car's yaw rate departs from its approach lane's:
//!   back from the peak in the junction while the excess stays above
//!   0.03 rad/s.

use anticipator::Maneuver;
use serde::Serialize;

use crate::road::network::{wrap_angle, RoadNet};
use crate::road::turn::{heading_change_rad, turn_of};

/// Lateral speed toward the new lane (m/s) above which a lane change is
/// under way, at least; and the share of the change's peak lateral speed
/// (a 4 s move of a lane starts it 0.13 s after the motion begins).
pub const LATERAL_SPEED_THRESHOLD_MS: f64 = 0.03;
pub const LATERAL_SPEED_SHARE_OF_PEAK: f64 = 0.1;
/// Yaw rate beyond the approach lane's (rad/s) above which a turn is under
/// way.
pub const YAW_RATE_THRESHOLD_RADS: f64 = 0.03;

/// Below this speed (m/s) the car stands or barely creeps, and its lateral
/// speed says nothing of a lane change under way.
const STALL_SPEED_MS: f64 = 0.5;
/// How far past the half width a lane still holds the car: a match does
/// not flicker on a marking.
const HYSTERESIS_M: f64 = 0.3;
/// A car farther than this beyond a lane's half width is not on it.
const ON_LANE_SLACK_M: f64 = 0.8;
/// A lane whose direction differs more than this from the car's is not
/// the one it drives on (crossing streets in a junction's box).
const MAX_HEADING_OFF_RAD: f64 = 1.0;
/// A crossing the car undoes within this long is a match flicker, no
/// lane change.
const FLICKER_S: f64 = 1.0;
/// Dips of the yaw rate under the threshold shorter than this (s) within
/// a turn do not end it (looking back from its peak): at a crawl the body
/// steers each corner of a coarse junction polyline in turn, and the yaw
/// rate comes in pulses (a town junction at 9 km/h: 0.1-0.2 rad/s every
/// 2.5 s, under 0.02 for 1.8 s between them). The turn's start was the
/// last pulse's, 9 s after the car began to turn.
const TURN_DIP_S: f64 = 2.0;
/// A lane crossed in a turn's junction and undone within this long after
/// the turn is the turn swinging wide or cutting in, no lane change.
const TURN_SWING_S: f64 = 4.0;

/// One frame of the ego's motion, as `/ego/state` records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub time_s: f64,
    /// Centre of the car, network coordinates.
    pub xy_m: [f64; 2],
    pub heading_rad: f64,
    pub speed_ms: f64,
}

/// A maneuver the car made, in frames of its track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detected {
    pub maneuver: Maneuver,
    pub start_frame: usize,
    pub start_s: f64,
    /// Where the lane change moved over fastest (its crossing), or the car
    /// left the turn's junction.
    pub key_frame: usize,
    pub end_frame: usize,
}

/// Where a frame put the car.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Place {
    lane: usize,
    internal: bool,
    lateral_m: f64,
    lane_heading_rad: f64,
    /// Yaw rate the lane's own curvature gives at the car's speed.
    lane_yaw_rate_rads: f64,
}

/// Lanes with their bounding boxes, widened by the slack: a frame is
/// projected only onto the few lanes whose box holds it.
struct LaneBoxes {
    boxes: Vec<[f64; 4]>,
}

impl LaneBoxes {
    fn new(net: &RoadNet) -> LaneBoxes {
        let boxes = net
            .lanes
            .iter()
            .map(|l| {
                let pad = l.width_m / 2.0 + ON_LANE_SLACK_M;
                let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
                for p in &l.shape.points {
                    b = [b[0].min(p[0] - pad), b[1].min(p[1] - pad), b[2].max(p[0] + pad), b[3].max(p[1] + pad)];
                }
                b
            })
            .collect();
        LaneBoxes { boxes }
    }
    fn holding(&self, p: [f64; 2]) -> impl Iterator<Item = usize> + '_ {
        self.boxes.iter().enumerate().filter(move |(_, b)| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3]).map(|(i, _)| i)
    }
}

/// The lane under the car: the nearest centre line running the car's way
/// that the car is within (normal lanes before a junction's internal ones),
/// keeping the previous lane while it is within the hysteresis.
fn place(net: &RoadNet, boxes: &LaneBoxes, p: &TrackPoint, prev: Option<Place>) -> Option<Place> {
    let mut best: Option<(Place, f64)> = None;
    for l in boxes.holding(p.xy_m) {
        let lane = &net.lanes[l];
        let proj = lane.shape.project(p.xy_m);
        let len = lane.shape.length();
        // A foot point clamped to an end is beyond the lane, not on it.
        if proj.s <= 1e-6 || proj.s >= len - 1e-6 {
            continue;
        }
        if wrap_angle(p.heading_rad - proj.heading_rad).abs() > MAX_HEADING_OFF_RAD {
            continue;
        }
        let half = lane.width_m / 2.0;
        if proj.lateral_m.abs() > half + ON_LANE_SLACK_M {
            continue;
        }
        let internal = net.edges[lane.edge].internal;
        let kept = prev.is_some_and(|q| q.lane == l) && proj.lateral_m.abs() < half + HYSTERESIS_M;
        // Rank: normal lanes first, the held lane within its hysteresis,
        // then the nearest centre.
        let rank = f64::from(u8::from(internal)) * 100.0 + if kept { -50.0 } else { 0.0 } + proj.lateral_m.abs();
        let here = Place {
            lane: l,
            internal,
            lateral_m: proj.lateral_m,
            lane_heading_rad: proj.heading_rad,
            lane_yaw_rate_rads: lane.shape.curvature(proj.s, 2.0) * p.speed_ms.max(0.0),
        };
        if best.is_none_or(|(_, r)| rank < r) {
            best = Some((here, rank));
        }
    }
    best.map(|(pl, _)| pl)
}

/// Every lane change and turn of the track, in time order.
pub fn detect(net: &RoadNet, track: &[TrackPoint]) -> Vec<Detected> {
    let boxes = LaneBoxes::new(net);
    // A frame on no lane (on the seam of a lane and its junction, or off
    // the road for a moment) keeps the place before it: its lateral speed
    // is then read against that lane, not taken as zero.
    let mut places: Vec<Option<Place>> = Vec::with_capacity(track.len());
    let mut prev = None;
    for p in track {
        prev = place(net, &boxes, p, prev).or(prev);
        places.push(prev);
    }
    let mut out = Vec::new();
    // The last frame on a normal lane, and the frames since on none.
    let mut last_normal: Option<(usize, usize)> = None;
    for (k, pl) in places.iter().enumerate() {
        let Some(pl) = pl.filter(|p| !p.internal) else { continue };
        if let Some((i, a)) = last_normal {
            if a != pl.lane {
                // A lane change's motion begins after the maneuver before
                // it: a turn's overshoot on the exit lane is the turn's.
                let floor = out.last().map_or(0, |d: &Detected| d.key_frame);
                out.extend(transition(net, track, &places, (i, a), (k, pl.lane), floor));
            }
        }
        last_normal = Some((k, pl.lane));
    }
    drop_flickers(&mut out, track);
    drop_turn_swings(&mut out, track);
    out.sort_by_key(|d| d.start_frame);
    out
}

/// What moving from lane `a` (last seen at frame `i`) to lane `b` (at frame
/// `k`) was: lane changes, a turn, both, or neither. A lane change's start
/// is not looked for before frame `floor`.
fn transition(
    net: &RoadNet,
    track: &[TrackPoint],
    places: &[Option<Place>],
    (i, a): (usize, usize),
    (k, b): (usize, usize),
    floor: usize,
) -> Vec<Detected> {
    let (la, lb) = (&net.lanes[a], &net.lanes[b]);
    let mut out = Vec::new();
    // Lanes crossed: on one edge the index difference; through a junction,
    // the difference from the nearest lane that `a` leads to on `b`'s edge.
    let crossed: i64 = if la.edge == lb.edge {
        i64::from(lb.index) - i64::from(la.index)
    } else {
        let led_to: Vec<i64> =
            net.connections_from(a).filter(|c| net.lanes[c.to].edge == lb.edge).map(|c| i64::from(net.lanes[c.to].index)).collect();
        match led_to.iter().min_by_key(|&&x| (x - i64::from(lb.index)).abs()) {
            Some(&x) => i64::from(lb.index) - x,
            // `a` has no way to `b`'s edge: another lane of `a`'s edge
            // has, and the car crossed over to it in the junction.
            None => {
                let shift = net.edges[la.edge]
                    .lanes
                    .iter()
                    .flat_map(|&l| net.connections_from(l))
                    .find(|c| net.lanes[c.to].edge == lb.edge)
                    .map(|c| i64::from(net.lanes[c.to].index) - i64::from(net.lanes[c.from].index));
                match shift {
                    Some(s) => i64::from(lb.index) - (i64::from(la.index) + s),
                    None => 0,
                }
            }
        }
    };
    if la.edge != lb.edge {
        if let Some(m) = turn_of(heading_change_rad(net, a, b)) {
            out.push(turn(track, places, m, i, k));
        }
    }
    if crossed != 0 {
        let left = crossed > 0;
        let m = if left { Maneuver::LChange } else { Maneuver::RChange };
        let sign = if left { 1.0 } else { -1.0 };
        let toward = |j: usize| lateral_speed_ms(&track[j], places[j]) * sign;
        // Through a junction the car crossed somewhere between `i` and
        // `k`: where it moved over fastest.
        let key = (i..=k).max_by(|&x, &y| toward(x).total_cmp(&toward(y))).filter(|&j| toward(j) > LATERAL_SPEED_THRESHOLD_MS).unwrap_or(k);
        let threshold = (toward(key) * LATERAL_SPEED_SHARE_OF_PEAK).max(LATERAL_SPEED_THRESHOLD_MS);
        let mut start = key;
        loop {
            while start > floor && toward(start) > threshold {
                start -= 1;
            }
            // A change can stall half-way when the car stops for the lane
            // it enters; standing, it has no lateral speed. The motion
            // goes on before the stall if the car was moving over then.
            let mut before = start;
            while before > floor && track[before].speed_ms < STALL_SPEED_MS {
                before -= 1;
            }
            if before < start && toward(before) > threshold {
                start = before;
            } else {
                break;
            }
        }
        while start > floor && toward(start) > LATERAL_SPEED_THRESHOLD_MS && toward(start - 1) < toward(start) {
            start -= 1;
        }
        let mut end = key;
        while end + 1 < track.len() && toward(end + 1) > threshold {
            end += 1;
        }
        // One event per lane crossed: a double change is two maneuvers.
        for _ in 0..crossed.unsigned_abs() {
            out.push(Detected { maneuver: m, start_frame: start, start_s: track[start].time_s, key_frame: key, end_frame: end });
        }
    }
    out
}

/// The car's speed across its lane (m/s, left positive).
fn lateral_speed_ms(p: &TrackPoint, place: Option<Place>) -> f64 {
    place.map_or(0.0, |pl| p.speed_ms * wrap_angle(p.heading_rad - pl.lane_heading_rad).sin())
}

/// A turn through the junction between frames `i` (last on the approach
/// lane) and `k` (first on the exit lane).
fn turn(track: &[TrackPoint], places: &[Option<Place>], m: Maneuver, i: usize, k: usize) -> Detected {
    let sign = if m == Maneuver::LTurn { 1.0 } else { -1.0 };
    // The approach lane's own yaw rate holds through the junction.
    let mut lane_rate = vec![0.0; track.len()];
    let mut held = 0.0;
    for (j, pl) in places.iter().enumerate().take(k + 1) {
        if let Some(pl) = pl.filter(|p| !p.internal) {
            held = pl.lane_yaw_rate_rads;
        }
        lane_rate[j] = held;
    }
    let yaw_rate = |j: usize| {
        let (a, b) = (&track[j.saturating_sub(1)], &track[(j + 1).min(track.len() - 1)]);
        let dt = b.time_s - a.time_s;
        if dt > 0.0 {
            wrap_angle(b.heading_rad - a.heading_rad) / dt
        } else {
            0.0
        }
    };
    let excess = |j: usize| (yaw_rate(j) - lane_rate[j]) * sign;
    let peak = (i..=k).max_by(|&x, &y| excess(x).total_cmp(&excess(y))).unwrap_or(i);
    let turning = |j: usize| excess(j) > YAW_RATE_THRESHOLD_RADS;
    let dip_frames = track.get(1).map_or(0, |b| {
        let dt = b.time_s - track[0].time_s;
        if dt > 0.0 { (TURN_DIP_S / dt).round() as usize } else { 0 }
    });
    let mut start = peak;
    loop {
        while start > 0 && turning(start - 1) {
            start -= 1;
        }
        // A dip under the threshold with the turn's yaw again before it is
        // part of the turn, not its start.
        match (2..=dip_frames + 1).take_while(|&d| d <= start).find(|&d| turning(start - d)) {
            Some(d) => start -= d,
            None => break,
        }
    }
    Detected { maneuver: m, start_frame: start, start_s: track[start].time_s, key_frame: k, end_frame: k }
}

/// A lane change undone within [`FLICKER_S`] is the match flickering on a
/// marking (a junction's exit, a lane's widening): neither is a maneuver.
fn drop_flickers(events: &mut Vec<Detected>, track: &[TrackPoint]) {
    let is_change = |m: Maneuver| matches!(m, Maneuver::LChange | Maneuver::RChange);
    let mut gone = vec![false; events.len()];
    for x in 0..events.len() {
        for y in x + 1..events.len() {
            let (a, b) = (&events[x], &events[y]);
            if gone[x] || gone[y] || !is_change(a.maneuver) || !is_change(b.maneuver) || a.maneuver == b.maneuver {
                continue;
            }
            let (first, second) = if a.key_frame <= b.key_frame { (a, b) } else { (b, a) };
            if track[second.key_frame].time_s - track[first.key_frame].time_s < FLICKER_S {
                gone[x] = true;
                gone[y] = true;
            }
        }
    }
    let mut k = 0;
    events.retain(|_| {
        k += 1;
        !gone[k - 1]
    });
}

/// A turn too tight for the car to hold its lane (the town network's
/// 7 m right turn onto `30`, at 3 m/s) leaves it on the next lane over at
/// the junction's exit, and it moves back within seconds: the crossing in
/// the junction and the move back are the turn's, not two lane changes
/// (town, dense traffic, seeds 41 and 44).
fn drop_turn_swings(events: &mut Vec<Detected>, track: &[TrackPoint]) {
    let is_change = |m: Maneuver| matches!(m, Maneuver::LChange | Maneuver::RChange);
    let mut gone = vec![false; events.len()];
    for t in events.iter().filter(|e| matches!(e.maneuver, Maneuver::LTurn | Maneuver::RTurn)) {
        let across = (0..events.len()).find(|&x| {
            let c = &events[x];
            !gone[x] && is_change(c.maneuver) && (t.start_frame..=t.key_frame).contains(&c.key_frame)
        });
        let Some(x) = across else { continue };
        let back = (0..events.len()).find(|&y| {
            let c = &events[y];
            !gone[y]
                && is_change(c.maneuver)
                && c.maneuver != events[x].maneuver
                && c.key_frame > t.key_frame
                && track[c.key_frame].time_s - track[t.key_frame].time_s < TURN_SWING_S
        });
        if let Some(y) = back {
            gone[x] = true;
            gone[y] = true;
        }
    }
    let mut k = 0;
    events.retain(|_| {
        k += 1;
        !gone[k - 1]
    });
}

/// The check of a run's ground truth against the detector.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Check {
    /// Maneuvers the detector found.
    pub physical_maneuvers: usize,
    /// Of those, the ones no label covers (no intention carried them out).
    pub unlabelled_maneuvers: usize,
    /// Straight episodes whose 6 s, or the 2 s before them, overlap a
    /// detected maneuver.
    pub straight_overlaps: usize,
}

impl std::ops::AddAssign for Check {
    fn add_assign(&mut self, o: Check) {
        self.physical_maneuvers += o.physical_maneuvers;
        self.unlabelled_maneuvers += o.unlabelled_maneuvers;
        self.straight_overlaps += o.straight_overlaps;
    }
}

/// How far a label's start may be from the detector's and still be the
/// same maneuver.
pub const SAME_START_S: f64 = 0.2;

/// Frames of a straight episode (6 s at 25 fps) and the plain driving
/// before it (2 s).
pub const STRAIGHT_WINDOW_FRAMES: usize = 150;
pub const STRAIGHT_CLEARANCE_FRAMES: usize = 50;

/// Whether a label of its kind starts within [`SAME_START_S`] of `d`.
pub fn is_labelled(d: &Detected, labels: &[(Maneuver, f64)]) -> bool {
    labels.iter().any(|&(m, s)| m == d.maneuver && (s - d.start_s).abs() <= SAME_START_S)
}

/// Counts of [`Check`]: `labels` are the labelled maneuvers (kind, start
/// time), `straight_ends` the end frames of the straight episodes.
pub fn check(detected: &[Detected], labels: &[(Maneuver, f64)], straight_ends: &[usize]) -> Check {
    let unlabelled = detected.iter().filter(|d| !is_labelled(d, labels)).count();
    let overlaps = straight_ends
        .iter()
        .filter(|&&e| {
            let lo = e.saturating_sub(STRAIGHT_WINDOW_FRAMES + STRAIGHT_CLEARANCE_FRAMES);
            detected.iter().any(|d| d.start_frame <= e && d.end_frame > lo)
        })
        .count();
    Check { physical_maneuvers: detected.len(), unlabelled_maneuvers: unlabelled, straight_overlaps: overlaps }
}

#[cfg(test)]
mod tests;
