//! The `observe` stage: the outside stream (speed as its receiver reports
//! it, lane, intersection) and the recorded ego frame, from the network,
//! the driver's path and SUMO's neighbours. It changes nothing but its own
//! memory of past frames (the receiver's among them).

use anticipator::{LanePosition, OutsideFrame};

use super::{EGO_ID, INTERSECTION_RADIUS_M, LEADER_RANGE_M};
use crate::ego::body::EgoState;
use crate::ego::driver::Driver;
use crate::ego::speed_sensor::SpeedSensor;
use crate::record::{EgoFrame, Neighbour, SumoId};
use crate::road::netgen;
use crate::road::network::{Edge, RoadNet};
use crate::sumo::{Nearby, Sumo, SumoError, XY};

/// How far (m) a lane's centre must beat the matched lane's before the
/// match moves: it does not flicker on a marking.
const MATCH_HYSTERESIS_M: f64 = 0.3;

/// What the outside stream remembers from frame to frame.
#[derive(Default)]
pub(super) struct Observer {
    ids: Ids,
    last_matched: Option<usize>,
    last_lane_pos: Option<(u32, u32)>,
    since_junction_m: f64,
    last_t: f64,
    /// The receiver the stream's speed comes through; none: the exact speed.
    speed_sensor: Option<SpeedSensor>,
}

/// The SUMO ids seen so far, each held once (see [`SumoId`]).
#[derive(Default)]
struct Ids(std::collections::HashMap<String, SumoId>);

impl Ids {
    fn get(&mut self, id: &str) -> SumoId {
        if let Some(a) = self.0.get(id) {
            return a.clone();
        }
        let a: SumoId = id.into();
        self.0.insert(id.to_string(), a.clone());
        a
    }
}

/// The lane the ego is matched to, and where it is on it.
struct Matched {
    lane: usize,
    lateral_m: f64,
    /// 1-based lane number from the right, and the road's lane count.
    lane_no: u32,
    total_lanes: u32,
}

/// The next intersection, as the outside stream reports it.
struct Junction {
    distance_m: Option<f64>,
    intersection: bool,
}

/// What one frame's observation is made from besides the network and SUMO.
pub(super) struct Sighting<'a> {
    pub driver: &'a Driver,
    pub state: &'a EgoState,
    pub t_s: f64,
    pub target_speed_ms: f64,
    /// Where the couple stage last put SUMO's ego.
    pub commanded_front: XY,
    /// The network has a geo projection of its own.
    pub geo: bool,
}

impl Observer {
    pub(super) fn new(speed_sensor: Option<SpeedSensor>) -> Observer {
        Observer { speed_sensor, ..Observer::default() }
    }

    /// The outside frame at `s.t_s`, and the recorded ego frame (SUMO's
    /// neighbours read, which fails if SUMO dropped the ego).
    pub(super) fn observe(&mut self, net: &RoadNet, sumo: &mut Sumo, s: &Sighting<'_>) -> (Result<EgoFrame, SumoError>, OutsideFrame) {
        let st = s.state;
        let dt = s.t_s - self.last_t;
        self.last_t = s.t_s;
        let proj = s.driver.path.project(st.xy);
        let seg = s.driver.segment_at(proj.s);
        let edge = &net.edges[net.lanes[seg.lane].edge];
        let speed = st.speed_ms.max(0.0);
        let matched = self.match_lane(net, edge, seg.lane, proj.lateral_m, st.xy);
        let junction = self.junction(net, s.driver, edge, proj.s, speed * dt);
        let speed_kmh = match self.speed_sensor.as_mut() {
            Some(sensor) => sensor.read(s.t_s, speed * 3.6, speed * dt.max(0.0)),
            None => speed * 3.6,
        };
        let out = OutsideFrame {
            speed_kmh: Some(speed_kmh),
            lane: Some(LanePosition { lane_no: matched.lane_no, total_lanes: matched.total_lanes }),
            intersection: Some(junction.intersection),
            junction_distance_m: junction.distance_m,
        };
        let frame = ego_frame(net, sumo, &mut self.ids, s, speed, &matched, &junction);
        (frame, out)
    }

    /// Map matching: the lane of the edge whose centre is nearest, with
    /// hysteresis; inside a junction, the driver's own lane and the lane
    /// numbers of the road before it.
    fn match_lane(&mut self, net: &RoadNet, edge: &Edge, path_lane: usize, path_lateral_m: f64, xy: [f64; 2]) -> Matched {
        let lane = &net.lanes[path_lane];
        let (matched, lateral) = if edge.internal {
            (path_lane, lane.shape.project(xy).lateral_m)
        } else {
            let lat = |l: usize| net.lanes[l].shape.project(xy).lateral_m;
            let best = edge
                .lanes
                .iter()
                .map(|&l| (l, lat(l)))
                .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .unwrap_or((path_lane, path_lateral_m));
            match self.last_matched.filter(|l| edge.lanes.contains(l)) {
                Some(prev) if prev != best.0 && lat(prev).abs() < best.1.abs() + MATCH_HYSTERESIS_M => (prev, lat(prev)),
                _ => best,
            }
        };
        self.last_matched = Some(matched);
        let (lane_no, total_lanes) = if edge.internal {
            self.last_lane_pos.unwrap_or((1, 1))
        } else {
            let p = (net.lanes[matched].index + 1, edge.lanes.len() as u32);
            self.last_lane_pos = Some(p);
            p
        };
        Matched { lane: matched, lateral_m: lateral, lane_no, total_lanes }
    }

    /// Distance to the next intersection along the path (0 inside one),
    /// and whether the ego is within [`INTERSECTION_RADIUS_M`] of one, ahead
    /// or behind; `moved_m` is how far it came since the last frame.
    fn junction(&mut self, net: &RoadNet, driver: &Driver, edge: &Edge, s_m: f64, moved_m: f64) -> Junction {
        let mut distance_m = None;
        let mut inside_junction = false;
        if edge.internal {
            let j = net.junction(&junction_of_internal(&edge.id));
            if j.is_some_and(|j| j.is_intersection()) {
                distance_m = Some(0.0);
                inside_junction = true;
                self.since_junction_m = 0.0;
            }
        }
        if distance_m.is_none() {
            distance_m = next_intersection_m(net, driver, s_m);
        }
        if !inside_junction {
            self.since_junction_m += moved_m;
        }
        let intersection = inside_junction
            || distance_m.is_some_and(|d| d <= INTERSECTION_RADIUS_M)
            || self.since_junction_m <= INTERSECTION_RADIUS_M;
        Junction { distance_m, intersection }
    }
}

/// Distance from path arc length `s_m` to the end of the first road on the
/// driver's path that ends at an intersection, if one does.
fn next_intersection_m(net: &RoadNet, driver: &Driver, s_m: f64) -> Option<f64> {
    let i0 = driver.segments.iter().position(|g| g.s0 > s_m).unwrap_or(driver.segments.len());
    let mut seg_i = i0.saturating_sub(1);
    loop {
        let g = driver.segments[seg_i];
        let l = &net.lanes[g.lane];
        let e = &net.edges[l.edge];
        let end = g.s0 + l.shape.length();
        if !e.internal && net.junction(&e.to).is_some_and(|j| j.is_intersection()) {
            return Some((end - s_m).max(0.0));
        }
        seg_i += 1;
        if seg_i >= driver.segments.len() {
            return None;
        }
    }
}

/// The recorded frame: the body's state, the match, and what SUMO sees
/// around its ego.
fn ego_frame(net: &RoadNet, sumo: &mut Sumo, ids: &mut Ids, s: &Sighting<'_>, speed_ms: f64, m: &Matched, j: &Junction) -> Result<EgoFrame, SumoError> {
    let st = s.state;
    let around = sumo.neighbourhood(EGO_ID, LEADER_RANGE_M)?;
    let sp = around.position;
    // The network's own projection where it has one, else the tangent plane
    // of generated networks.
    let (lat, lon) = if s.geo {
        let g = sumo.xy_to_lon_lat(XY { x: st.xy[0], y: st.xy[1] })?;
        (g.lat, g.lon)
    } else {
        netgen::local_lat_lon(st.xy)
    };
    let lane_id = ids.get(&net.lanes[m.lane].id);
    let mut neighbour = |v: Option<Nearby>| v.map(|n| Neighbour { id: ids.get(&n.id), gap_m: n.gap_m, x_m: n.position.x, y_m: n.position.y });
    let cmd = s.commanded_front;
    Ok(EgoFrame {
        time_s: s.t_s,
        x_m: st.xy[0],
        y_m: st.xy[1],
        heading_rad: st.heading_rad,
        speed_ms,
        yaw_rate: st.yaw_rate,
        steer_rad: st.steer_rad,
        latitude: Some(lat),
        longitude: Some(lon),
        lane_id,
        lane_no: m.lane_no,
        total_lanes: m.total_lanes,
        left_lane: m.lane_no < m.total_lanes,
        right_lane: m.lane_no > 1,
        lateral_m: m.lateral_m,
        junction_distance_m: j.distance_m,
        intersection: j.intersection,
        target_speed_ms: s.target_speed_ms,
        sumo_x_m: sp.x,
        sumo_y_m: sp.y,
        coupling_error_m: ((sp.x - cmd.x).powi(2) + (sp.y - cmd.y).powi(2)).sqrt(),
        leader: neighbour(around.leader),
        left_leader: neighbour(around.left_leader),
        left_follower: neighbour(around.left_follower),
        right_leader: neighbour(around.right_leader),
        right_follower: neighbour(around.right_follower),
    })
}

/// `:J3_0` (an internal edge id) -> `J3`.
fn junction_of_internal(edge_id: &str) -> String {
    let s = edge_id.strip_prefix(':').unwrap_or(edge_id);
    match s.rfind('_') {
        Some(i) => s[..i].to_string(),
        None => s.to_string(),
    }
}
