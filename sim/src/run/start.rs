//! The `start` stage: SUMO started on the prepared inputs, the ego
//! inserted on the driver's route, and the body placed where SUMO put it.

use super::options::{preflight_for, vetted, RunOptions};
use super::prepare::Prepared;
use super::EGO_ID;
use crate::ego::body::{CarParams, EgoBody};
use crate::ego::driver::Driver;
use crate::error::SimError;
use crate::road::demand::EGO_TYPE;
use crate::road::network::RoadNet;
use crate::scenario::Scenario;
use crate::sumo::python_env::PythonEnv;
use crate::sumo::{Sumo, VehicleSpec, XY};

/// How many steps SUMO may take to let the ego in (10 s).
const INSERT_STEPS: usize = 250;

/// SUMO running with the ego in it, and the body that leads it.
pub(super) struct Started {
    pub sumo: Sumo,
    pub body: EgoBody,
    /// SUMO's ego position (its front bumper) when the drive begins.
    pub front: XY,
    /// Vehicles that departed while the ego waited to enter.
    pub departed: i64,
}

/// Starts SUMO (dry-running its arguments first as `opts` say).
pub(super) fn start_sumo(env: &PythonEnv, opts: &RunOptions, prep: &Prepared) -> Result<Sumo, SimError> {
    let sumo = Sumo::start_with(env, &prep.args, preflight_for(opts.preflight, &prep.net_file))?;
    vetted(opts.preflight, &prep.net_file);
    Ok(sumo)
}

/// The ego enters as a SUMO vehicle on the driver's route; the body takes
/// SUMO's position, heading and speed for it.
pub(super) fn insert_ego(mut sumo: Sumo, sc: &Scenario, net: &RoadNet, driver: &Driver, params: CarParams) -> Result<Started, SimError> {
    let route_ids = driver.sumo_route(net);
    sumo.add_route("ego_route", &route_ids)?;
    let mut spec = VehicleSpec::new(EGO_ID, "ego_route");
    spec.type_id = EGO_TYPE.into();
    spec.depart_lane = sc.ego.start_lane.to_string();
    spec.depart_pos = format!("{}", sc.ego.start_pos_m + params.length_m);
    spec.depart_speed = format!("{}", sc.ego.start_speed_kmh / 3.6);
    sumo.add_vehicle(&spec)?;
    let mut departed = 0i64;
    let mut inserted = false;
    for _ in 0..INSERT_STEPS {
        sumo.step()?;
        departed += sumo.departed_number()?;
        if sumo.vehicle_road_id(EGO_ID).is_ok() {
            inserted = true;
            break;
        }
    }
    if !inserted {
        return Err(SimError::EgoRemoved { time_s: 0.0, reason: "SUMO could not insert the ego within 10 s (its start is blocked)".into() });
    }
    sumo.set_lane_change_mode(EGO_ID, 0)?;
    let front = sumo.vehicle_position(EGO_ID)?;
    let heading = (90.0 - sumo.vehicle_angle(EGO_ID)?).to_radians();
    let half = params.length_m / 2.0;
    let centre = [front.x - half * heading.cos(), front.y - half * heading.sin()];
    let body = EgoBody::new(params, centre, heading, sumo.vehicle_speed(EGO_ID)?);
    Ok(Started { sumo, body, front, departed })
}
