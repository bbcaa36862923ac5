//! The `record` stage: the run file written from what the drive made.

use std::path::Path;

use super::Made;
use crate::ego::body::CarParams;
use crate::error::SimError;
use crate::driver::DriverProfile;
use crate::record::{self, InsideSource, RunRecord};
use crate::road::network::RoadNet;
use crate::scenario::Scenario;

/// Writes the run file to `out`: the scenario and profile as run, SUMO's
/// version, every frame and event, and the roads (every lane's centre line
/// outside junctions).
#[allow(clippy::too_many_arguments)]
pub(super) fn write_recording(
    out: &Path,
    sc: &Scenario,
    profile: &DriverProfile,
    sumo_version: &str,
    net: &RoadNet,
    params: &CarParams,
    made: &Made,
    inside: &InsideSource<'_>,
) -> Result<(), SimError> {
    let toml = sc.to_toml();
    let profile_toml = profile.to_toml().map_err(|e| SimError::Profile(e.to_string()))?;
    let roads = net
        .lanes
        .iter()
        .filter(|l| !net.edges[l.edge].internal)
        .map(|l| (l.id.clone(), l.shape.points.clone()))
        .collect();
    let rec = RunRecord {
        scenario_name: &sc.name,
        seed: sc.seed,
        scenario_toml: &toml,
        profile_toml: &profile_toml,
        sumo_version,
        frames: &made.track,
        drive: &made.drive,
        inside,
        intentions: &made.intentions,
        ground_truth: &made.events.ground_truth,
        episode_refs: &made.episode_refs,
        roads,
        car_length_m: params.length_m,
        car_width_m: params.width_m,
    };
    record::write_run(out, &rec)
}
