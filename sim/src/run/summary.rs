//! A run's summary: what `b4c run` prints, counted from what the drive
//! made.

use std::collections::BTreeMap;

use anticipator::Maneuver;
use serde::Serialize;

use super::frame::{EgoCollision, Tally};
use super::Made;
use crate::scenario::{Scenario, STEP_S};
use crate::truth::detect::{self, Check, Detected};

#[derive(Debug, Clone, Serialize)]
pub struct ManeuverCounts {
    pub lchange: usize,
    pub rchange: usize,
    pub lturn: usize,
    pub rturn: usize,
    pub end_action: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub seed: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    pub real_time_factor: f64,
    /// Vehicles that drove in the run, the ego included.
    pub vehicles: i64,
    /// Ground-truth maneuvers by kind (end_action: sampled straight events).
    pub maneuvers: ManeuverCounts,
    pub intentions: usize,
    /// Intentions by what became of them (`ego::driver::Fate`): a script's
    /// maneuver the road cannot give shows here as `no_lane` or
    /// `no_junction`.
    pub intention_fates: BTreeMap<String, usize>,
    /// The detector's check of the labels (`truth::detect`).
    #[serde(flatten)]
    pub check: Check,
    /// The detected maneuvers no label covers, to look at.
    pub unlabelled: Vec<Detected>,
    pub episodes: usize,
    pub max_coupling_error_m: f64,
    pub ego_collisions: usize,
    /// Each of them, as SUMO reported it.
    pub collisions: Vec<EgoCollision>,
    /// Seconds of wall time by stage.
    pub stages_s: BTreeMap<String, f64>,
    pub out: Option<String>,
}

/// What the summary counts beyond the drive itself.
pub(super) struct Clock {
    pub wall_s: f64,
    pub stages_s: BTreeMap<String, f64>,
}

/// Counts the drive: maneuvers by kind, intentions by fate, the detector's
/// check of the labels.
pub(super) fn summarize(sc: &Scenario, made: &Made, tally: Tally, clock: Clock, out: Option<String>) -> Summary {
    let simulated_s = (made.track.len() - 1) as f64 * STEP_S;
    let gt = &made.events.ground_truth;
    let count = |m: Maneuver| gt.iter().filter(|g| g.maneuver == m).count();
    let label_starts: Vec<(Maneuver, f64)> = made.maneuvers.iter().map(|g| (g.maneuver, g.start_s)).collect();
    let straight_ends: Vec<usize> = made.events.straight.iter().map(|g| g.start_frame).collect();
    let check = detect::check(&made.detected, &label_starts, &straight_ends);
    let unlabelled: Vec<Detected> = made.detected.iter().filter(|d| !detect::is_labelled(d, &label_starts)).copied().collect();
    let mut intention_fates = BTreeMap::new();
    for i in &made.intentions {
        *intention_fates.entry(i.fate.name().to_string()).or_insert(0) += 1;
    }
    Summary {
        scenario: sc.name.clone(),
        seed: sc.seed,
        simulated_s,
        wall_s: clock.wall_s,
        real_time_factor: simulated_s / clock.wall_s.max(1e-9),
        vehicles: tally.departed,
        maneuvers: ManeuverCounts {
            lchange: count(Maneuver::LChange),
            rchange: count(Maneuver::RChange),
            lturn: count(Maneuver::LTurn),
            rturn: count(Maneuver::RTurn),
            end_action: count(Maneuver::EndAction),
        },
        intentions: made.intentions.len(),
        intention_fates,
        check,
        unlabelled,
        episodes: made.episode_refs.len(),
        max_coupling_error_m: tally.max_coupling_error_m,
        ego_collisions: tally.collisions,
        collisions: tally.collision_log,
        stages_s: clock.stages_s,
        out,
    }
}
