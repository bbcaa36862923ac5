//! Traffic demand as a SUMO route file: vehicle types, the scenario's flows
//! and seeded random trips between streets that reach each other.

use std::collections::VecDeque;
use std::fmt::Write as _;

use super::error::RoadError;
use crate::road::network::RoadNet;
use anticipator::rng::SplitMix64 as Rng;
use crate::scenario::Scenario;

/// The ego's SUMO type: the body's size, no dawdling.
pub const EGO_TYPE: &str = "ego";
/// The ego type's acceleration (m/s^2): SUMO's free target is the ego's
/// speed plus one step of it.
pub const EGO_ACCEL_MS2: f64 = 3.0;
/// The ego type's top speed (m/s).
pub const EGO_MAX_SPEED_MS: f64 = 50.0;

fn reachable(net: &RoadNet, from: usize) -> Vec<bool> {
    let mut seen = vec![false; net.edges.len()];
    let mut queue = VecDeque::from([from]);
    seen[from] = true;
    while let Some(e) = queue.pop_front() {
        for (n, _) in net.next_edges(e) {
            if !seen[n] {
                seen[n] = true;
                queue.push_back(n);
            }
        }
    }
    seen
}

/// Is `to` reachable from `from` (edge indices)?
pub fn connected(net: &RoadNet, from: usize, to: usize) -> bool {
    reachable(net, from)[to]
}

pub fn routes_xml(sc: &Scenario, net: &RoadNet, car_length_m: f64, car_width_m: f64) -> Result<String, RoadError> {
    let mut s = String::from("<routes>\n");
    let _ = writeln!(
        s,
        "  <vType id=\"{EGO_TYPE}\" length=\"{car_length_m}\" width=\"{car_width_m}\" accel=\"{EGO_ACCEL_MS2:.1}\" decel=\"6.0\" sigma=\"0\" actionStepLength=\"0.04\" maxSpeed=\"{EGO_MAX_SPEED_MS:.0}\" color=\"0,128,255\"/>"
    );
    let _ = writeln!(s, "  <vType id=\"car\" accel=\"2.6\" decel=\"4.5\" sigma=\"0.5\" speedDev=\"0.1\"/>");
    let edge = |id: &str| {
        net.edge_id(id)
            .filter(|&e| !net.edges[e].internal)
            .ok_or_else(|| RoadError::Route(format!("flow edge {id:?} is not in the network")))
    };
    let end = sc.duration_s + 1.0;
    for (i, f) in sc.traffic.flows.iter().enumerate() {
        let (a, b) = (edge(&f.from)?, edge(&f.to)?);
        if !connected(net, a, b) {
            return Err(RoadError::Route(format!("flow {} : no route from {} to {}", i + 1, f.from, f.to)));
        }
        if f.per_hour > 0.0 {
            let _ = writeln!(
                s,
                "  <flow id=\"flow{i}\" type=\"car\" from=\"{}\" to=\"{}\" begin=\"0\" end=\"{end}\" vehsPerHour=\"{}\" departLane=\"best\" departSpeed=\"max\"/>",
                f.from, f.to, f.per_hour
            );
        }
    }
    let count = (sc.traffic.random_trips_per_hour * sc.duration_s / 3600.0).round() as usize;
    if count > 0 {
        let mut rng = Rng::new(sc.seed ^ 0x7219_5EED);
        let edges: Vec<usize> = (0..net.edges.len())
            .filter(|&e| !net.edges[e].internal && net.edges[e].lanes.len() == net.edges[e].lanes.iter().filter(|&&l| net.lanes[l].shape.length() > 20.0).count())
            .collect();
        if edges.len() >= 2 {
            let reach: Vec<Vec<bool>> = edges.iter().map(|&e| reachable(net, e)).collect();
            let mut trips: Vec<(f64, usize, usize)> = Vec::with_capacity(count);
            let mut tries = 0;
            while trips.len() < count && tries < count * 20 {
                tries += 1;
                let a = rng.below(edges.len());
                let b = rng.below(edges.len());
                if a == b || !reach[a][edges[b]] {
                    continue;
                }
                let t = (rng.uniform() * sc.duration_s * 1000.0).round() / 1000.0;
                trips.push((t, edges[a], edges[b]));
            }
            trips.sort_by(|x, y| x.0.total_cmp(&y.0));
            for (i, (t, a, b)) in trips.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  <trip id=\"trip{i}\" type=\"car\" depart=\"{t:.3}\" from=\"{}\" to=\"{}\" departLane=\"best\" departSpeed=\"max\"/>",
                    net.edges[*a].id, net.edges[*b].id
                );
            }
        }
    }
    s.push_str("</routes>\n");
    Ok(s)
}
