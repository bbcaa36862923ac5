//! The `prepare` stage: b4c's side of SUMO's inputs, the network (made or
//! read), the ego's route checked on it, and the demand written.

use std::path::{Path, PathBuf};

use crate::ego::body::CarParams;
use crate::error::SimError;
use crate::road::demand;
use crate::road::error::RoadError;
use crate::road::netgen;
use crate::road::network::RoadNet;
use crate::scenario::{Scenario, STEP_S};
use crate::sumo::SumoTools;

/// The SUMO inputs of a scenario: network file, route file, arguments.
pub(super) struct Prepared {
    pub net_file: PathBuf,
    pub net: RoadNet,
    pub routes_file: PathBuf,
    pub args: Vec<String>,
    pub route: Vec<usize>,
    pub start_lane: usize,
}

impl Prepared {
    /// Deletes the per-run inputs (route file, SUMO log); the network
    /// stays, shared by later runs.
    pub(super) fn remove_inputs(&self) {
        let _ = std::fs::remove_file(&self.routes_file);
        let _ = std::fs::remove_file(self.routes_file.with_extension("log"));
    }
}

/// Generate (or reuse) the network, check the ego's route, write the demand.
pub(super) fn prepare(sc: &Scenario, tools: &SumoTools, work_dir: &Path, params: &CarParams) -> Result<Prepared, SimError> {
    let net_file = netgen::network_file(tools, &sc.network, work_dir)?;
    let net = RoadNet::load(&net_file)?;
    let route = ego_route(sc, &net)?;
    let start_lane = start_lane(sc, &net, route[0])?;
    let routes_file = write_demand(sc, &net, work_dir, params)?;
    let args = sumo_args(sc, &net_file, &routes_file);
    Ok(Prepared { net_file, net, routes_file, args, route, start_lane })
}

/// The scenario's route as edge indices, each reachable from the one
/// before; no route given: the first road a car can drive on.
fn ego_route(sc: &Scenario, net: &RoadNet) -> Result<Vec<usize>, RoadError> {
    let mut route = Vec::new();
    for id in &sc.ego.route {
        let e = net
            .edge_id(id)
            .filter(|&e| !net.edges[e].internal)
            .ok_or_else(|| RoadError::Route(format!("edge {id:?} is not in the network")))?;
        if let Some(&prev) = route.last() {
            if !net.next_edges(prev).iter().any(|&(n, _)| n == e) {
                return Err(RoadError::Route(format!(
                    "edge {id:?} cannot be reached from {:?}: the route is unreachable",
                    net.edges[prev].id
                )));
            }
        }
        route.push(e);
    }
    if route.is_empty() {
        let live = net.live_edges();
        let first = (0..net.edges.len())
            .find(|&e| live[e])
            .or_else(|| (0..net.edges.len()).find(|&e| !net.edges[e].internal))
            .ok_or_else(|| RoadError::Network("no road to start on".into()))?;
        route.push(first);
    }
    Ok(route)
}

/// The lane the ego starts on, on the route's first edge, with room for
/// the car past its start position.
fn start_lane(sc: &Scenario, net: &RoadNet, first_edge: usize) -> Result<usize, RoadError> {
    let first = &net.edges[first_edge];
    let start_lane = *first.lanes.get(sc.ego.start_lane as usize).ok_or_else(|| {
        RoadError::Route(format!("edge {} has {} lanes, no lane {}", first.id, first.lanes.len(), sc.ego.start_lane))
    })?;
    if sc.ego.start_pos_m + 10.0 > net.lanes[start_lane].shape.length() {
        return Err(RoadError::Route(format!("start_pos_m {} is past the end of edge {}", sc.ego.start_pos_m, first.id)));
    }
    Ok(start_lane)
}

/// Writes the traffic's routes to `work_dir/runs`, named for the scenario,
/// seed and process so parallel runs do not share one.
fn write_demand(sc: &Scenario, net: &RoadNet, work_dir: &Path, params: &CarParams) -> Result<PathBuf, SimError> {
    let dir = work_dir.join("runs");
    std::fs::create_dir_all(&dir).map_err(|e| SimError::io(format!("cannot create {}", dir.display()), e))?;
    let routes_file = dir.join(format!("{}-{}-{}.rou.xml", sc.name, sc.seed, std::process::id()));
    let xml = demand::routes_xml(sc, net, params.length_m, params.width_m)?;
    std::fs::write(&routes_file, xml).map_err(|e| SimError::io(format!("cannot write {}", routes_file.display()), e))?;
    Ok(routes_file)
}

/// SUMO's command line for the run.
fn sumo_args(sc: &Scenario, net_file: &Path, routes_file: &Path) -> Vec<String> {
    vec![
        "-n".into(),
        net_file.display().to_string(),
        "-r".into(),
        routes_file.display().to_string(),
        "--step-length".into(),
        format!("{STEP_S}"),
        "--seed".into(),
        sc.seed.to_string(),
        "--begin".into(),
        "0".into(),
        "--end".into(),
        format!("{}", sc.duration_s + 10.0),
        // Traffic decides every 0.2 s (a human reaction time) and moves
        // every step; the ego's type decides every step. A third of the
        // cost of deciding every 0.04 s.
        "--default.action-step-length".into(),
        "0.2".into(),
        "--time-to-teleport".into(),
        "-1".into(),
        "--collision.action".into(),
        "warn".into(),
        "--ignore-route-errors".into(),
        "true".into(),
        "--no-step-log".into(),
        "true".into(),
        "--no-warnings".into(),
        "true".into(),
        "--log".into(),
        routes_file.with_extension("log").display().to_string(),
    ]
}
