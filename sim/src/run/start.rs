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
use anticipator::rng::SplitMix64;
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

/// With `signals_random_start`, every signal is moved to a point of its
/// cycle drawn from the drive's seed (see
/// [`crate::scenario::TrafficSpec::signals_random_start`]).
pub(super) fn start_signals(sumo: &mut Sumo, sc: &Scenario) -> Result<(), SimError> {
    if !sc.traffic.signals_random_start {
        return Ok(());
    }
    let mut rng = SplitMix64::new(sc.seed ^ 0x516_AA15);
    for (id, durations) in sumo.signal_programs()? {
        if let Some((index, remaining_s)) = phase_at(&durations, rng.uniform()) {
            sumo.set_signal_phase(&id, index, remaining_s)?;
        }
    }
    Ok(())
}

/// The phase, and the seconds left of it, at the share `u` (0 to 1) of
/// the way through a cycle of phases lasting `durations_s`; none for a
/// program without time.
fn phase_at(durations_s: &[f64], u: f64) -> Option<(usize, f64)> {
    let cycle_s: f64 = durations_s.iter().filter(|d| d.is_finite() && **d > 0.0).sum();
    if cycle_s <= 0.0 {
        return None;
    }
    let mut at_s = u.clamp(0.0, 1.0) * cycle_s;
    let mut last = None;
    for (i, &d) in durations_s.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            continue;
        }
        if at_s < d {
            return Some((i, d - at_s));
        }
        at_s -= d;
        last = Some(i);
    }
    // u = 1 (or rounding): the very end of the last phase.
    last.map(|i| (i, 1e-3))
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

#[cfg(test)]
mod tests {
    use super::phase_at;

    #[test]
    fn a_point_of_the_cycle_is_a_phase_and_what_is_left_of_it() {
        let plan = [30.0, 3.0, 25.0, 2.0];
        assert_eq!(phase_at(&plan, 0.0), Some((0, 30.0)));
        let (i, left) = phase_at(&plan, 0.5).unwrap();
        assert_eq!(i, 1);
        assert!((left - 3.0).abs() < 1e-9, "{left}");
        let (i, left) = phase_at(&plan, 0.75).unwrap();
        assert_eq!(i, 2);
        assert!((left - 13.0).abs() < 1e-9, "{left}");
        let (i, left) = phase_at(&plan, 1.0).unwrap();
        assert_eq!(i, 3);
        assert!(left > 0.0 && left <= 2.0);
    }

    #[test]
    fn a_program_without_time_is_left_alone() {
        assert_eq!(phase_at(&[], 0.3), None);
        assert_eq!(phase_at(&[0.0, f64::NAN], 0.3), None);
    }
}
