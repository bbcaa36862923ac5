//! Synthetic data sets at scale: N episodes cut from many short simulated
//! drives, in fixed-size shards, so that the work splits over processes
//! (one libsumo per process) or a cluster and survives being killed.
//!
//! Determinism: shard `k` always holds episodes `k*S .. (k+1)*S` (S the
//! shard size) and is made by drives whose seeds derive from the base seed
//! and `k` alone ([`Plan::drive_seed`]), so episode `i` has the same bytes
//! whatever the number of workers, their order, or interruptions.
//!
//! Cheap episodes: a shard is one short drive (about two simulated minutes
//! on a small grid for 10 episodes) rather than a slice of a long one, and
//! with [`Mix::Brain4cars`] the drive is scripted: the generator writes the
//! ego's lane changes and turns in the Brain4Cars class shares, spaced so
//! each has its 6 s of history and straight stretches lie between them.
//! The labels still come from the ego's motion (`truth::labels`), so a
//! scripted maneuver that SUMO's traffic prevented is simply not there; a
//! shard drives again (next derived seed) until every class quota is met.
//!
//! On disk the layout and durability rules are `anticipator::dataset`'s.

use std::collections::BTreeMap;
use std::path::Path;

use anticipator::dataset::{self, DatasetInfo, ManifestEntry};
use anticipator::rng::SplitMix64;
use anticipator::{Episode, Maneuver};
use serde::{Deserialize, Serialize};

use crate::truth::detect::Check;
use crate::driver::{DriverPopulation, DriverProfile};
use crate::scenario::knobs::{self, KnobSetting};
use crate::sumo::python_env::PythonEnv;
use super::{self as run, RunOptions};
use crate::scenario::{NetworkKind, Policy, Scenario, ScriptAction, ScriptStep};
use crate::SimError;

/// Bumped when the same plan would make different episodes.
pub const GENERATOR_VERSION: u32 = 14;
/// `scenarios/generate.toml`, the scenario when none is given.
pub const GENERATE_SCENARIO: &str = include_str!("../../../scenarios/generate.toml");
pub const DEFAULT_SHARD_SIZE: usize = 10;
/// Drives one shard may take to fill its quotas before giving up (the
/// scenario cannot give some class).
pub const MAX_DRIVES_PER_SHARD: u64 = 8;

/// Brain4Cars' class shares ([`anticipator::class_mix::BRAIN4CARS_EVENTS`]:
/// 594 events), rounded to 40/20/20/10/10 % for the shards' quotas.
pub const BRAIN4CARS_SHARES: [(Maneuver, f64); 5] = [
    (Maneuver::EndAction, 0.4),
    (Maneuver::LChange, 0.2),
    (Maneuver::RChange, 0.2),
    (Maneuver::LTurn, 0.1),
    (Maneuver::RTurn, 0.1),
];

// Script timing. A lane change is intended `lead_time_s` before it starts
// and takes `lane_change_s`; the gap after it lets the body settle. A turn
// is decided when scripted and taken at the next junction, up to a block
// away. A straight slot leaves the 8 s a straight sample needs (6 s of
// history, 2 s after) plus the sampler's 1 s grid.
const GAP_AFTER_CHANGE_S: f64 = 2.0;
const TURN_SLOT_S: f64 = 24.0;
const STRAIGHT_SLOT_S: f64 = 10.0;
/// Up to this much random extra per slot, so drives differ in rhythm.
const JITTER_S: f64 = 2.0;
const TAIL_S: f64 = 4.0;

// Roads of a Brain4Cars-mix drive on a grid. The real events' lane
// annotation (`left_lane_exists`, `right_lane_exists` at the event's end,
// 594 events) and known speeds show three kinds of road:
// - single-lane streets (neither change possible): 28 % of straight
//   events, half of the turns; straight speeds 15-77 km/h (10th-90th
//   percentile), turns slower;
// - multi-lane streets, where the other half of the turns are (known turn
//   speeds mostly under 40 km/h: no turn is scripted where the limit is
//   over 70 km/h, though the grid's forced corner turns happen there too);
// - fast multi-lane roads: straight events on multi-lane roads have a
//   median speed of about 106 km/h, lane changes 75-94 km/h, and both
//   changes are possible (a middle lane) in 36 % of straight events and
//   about half of the lane changes.
// A drive is on one kind; the kinds without turns or without changes leave
// those to the shard's next drive (see `draw_road`).
#[derive(Debug, Clone, Copy, PartialEq)]
enum RoadKind {
    City,
    Street,
    Fast,
}
const ROAD_KIND_WEIGHTS: [(RoadKind, f64); 3] = [(RoadKind::City, 0.35), (RoadKind::Street, 0.35), (RoadKind::Fast, 0.30)];
impl RoadKind {
    /// Weights of 1 to 5 lanes, the real events' lane counts (`laneInfo`)
    /// on each kind of road: above 75 km/h the straight events and lane
    /// changes are on 2, 3, 4, 5 lanes in 23, 21, 41, 13 % (of 288; 1 lane
    /// in 4); the lane changes slower on 2, 3, 4, 5 in 30, 47, 19, 4 % (of
    /// 72). With 3 or 4 lanes only (weights 0.1, 0.4, 0.5) on the fast
    /// roads, 60 % of the generated left changes there started from the
    /// rightmost lane (real 38 %), and a quarter of the straight events
    /// drove in it (real 17 %).
    fn lane_weights(self) -> [f64; 5] {
        match self {
            RoadKind::City => [1.0, 0.0, 0.0, 0.0, 0.0],
            RoadKind::Street => [0.0, 0.3, 0.47, 0.19, 0.04],
            RoadKind::Fast => [0.0, 0.23, 0.21, 0.42, 0.14],
        }
    }
    fn speed_kmh(self) -> (f64, f64) {
        match self {
            RoadKind::City => (30.0, 60.0),
            RoadKind::Street => (50.0, 70.0),
            RoadKind::Fast => (95.0, 120.0),
        }
    }
    /// Junction spacing at the limit `speed_kmh`: [`BLOCK_DRIVE_S`] of
    /// driving where a lane change must fit in a block, [`CITY_BLOCK_DRIVE_S`]
    /// on the single-lane streets, which have none.
    fn block_m(self, speed_kmh: f64) -> f64 {
        let (drive_s, (lo, hi), step_m) = match self {
            RoadKind::City => (CITY_BLOCK_DRIVE_S, CITY_BLOCK_M, 25.0),
            _ => (BLOCK_DRIVE_S, BLOCK_M, 50.0),
        };
        // Whole steps: few distinct networks to build and cache.
        ((speed_kmh / 3.6 * drive_s).clamp(lo, hi) / step_m).round() * step_m
    }
    /// Junctions per side: a fast drive covers several kilometres; the
    /// short city blocks keep about a kilometre of streets, so that a
    /// drive meets the grid's edge (a forced turn) no sooner than on the
    /// other streets.
    fn grid_size(self, block_m: f64) -> u32 {
        match self {
            RoadKind::Fast => 8,
            RoadKind::Street => 5,
            RoadKind::City => ((CITY_GRID_SIDE_M / block_m).round() as u32 + 1).clamp(5, 12),
        }
    }
    fn allows(self, m: Maneuver) -> bool {
        match m {
            Maneuver::LChange | Maneuver::RChange => self != RoadKind::City,
            Maneuver::LTurn | Maneuver::RTurn => self != RoadKind::Fast,
            Maneuver::EndAction => true,
        }
    }
}
/// Blocks are this many seconds of driving at the limit (clamped to
/// [`BLOCK_M`]), so a lane change (6 s of intention, 4 s of move) mostly
/// fits in a block and a scripted turn comes within its slot.
const BLOCK_DRIVE_S: f64 = 22.0;
const BLOCK_M: (f64, f64) = (250.0, 800.0);
/// The single-lane streets' blocks: 11 s of driving at the limit, 75-175
/// m (100-175 m at the 30-60 km/h drawn). Of the real straight events on
/// single-lane roads 38 % are at an intersection (24 of 63; on multi-lane
/// roads 7 of 163), at a median 30 km/h: town blocks, where the flag's 15
/// m either side of a junction cover about a third of the street. On 250
/// m blocks 2 of 59 generated ones were, and the model trained on them
/// read every real one as a turn; on 11 s blocks 20 of 59 (seed 1), at a
/// median 40 km/h. On 9 s blocks 45 of 58 were, half of them waiting.
const CITY_BLOCK_DRIVE_S: f64 = 11.0;
const CITY_BLOCK_M: (f64, f64) = (75.0, 175.0);
const CITY_GRID_SIDE_M: f64 = 1000.0;
/// Share of street drives (not the fast roads) whose junctions are
/// signalised: real turns often wait. Of the known-speed turn windows a
/// quarter are under 5 km/h (29 % of left turns, 24 % of right turns), and
/// half the left-turn events average under 12 km/h over their 6 s; through
/// priority junctions alone no generated turn fell below 22 km/h.
const SIGNALISED_SHARE: f64 = 0.7;
/// Share of a shard's straight events kept from fast-road drives. Half the
/// real straight events with a known speed average over 97 km/h (10th-90th
/// percentile 25-118 km/h); kept from whichever drive came first, a
/// generated set had its median at 60 km/h, and its straight driving
/// waited at red lights three times as often as the real (10 % of the
/// known-speed windows under 5 km/h against 3 %).
const FAST_STRAIGHT_SHARE: f64 = 0.5;
/// Fastest street a drive scripts turns on: the real turns are on streets.
const TURN_MAX_SPEED_KMH: f64 = 70.0;
/// Share of real events whose speed is unknown over the whole event (the
/// reference then uses 30 km/h): 27 % of straight, 18 % of left-change,
/// 21 % of right-change, 33 % of left-turn and 26 % of right-turn events,
/// about a quarter overall; partial gaps are rare (window share 0.28 vs
/// event share 0.27 for end_action). The speed sensor of a generated
/// episode is missing with its class's share: at one share for all, a
/// missing speed told the real-trained model nothing it had learnt.
fn speed_unknown_share(m: Maneuver) -> f64 {
    match m {
        Maneuver::EndAction => 0.27,
        Maneuver::LChange => 0.18,
        Maneuver::RChange => 0.21,
        Maneuver::LTurn => 0.33,
        Maneuver::RTurn => 0.26,
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error(transparent)]
    Episode(#[from] anticipator::episode_mcap::EpisodeFileError),
    #[error(transparent)]
    Knob(#[from] knobs::KnobError),
    #[error("driver profile: {0}")]
    Profile(String),
    #[error("{0}")]
    Plan(String),
    #[error("{drives} drives gave {got}, short of {want}; the scenario cannot give these maneuvers often enough (try --mix scenario, or a network with two-lane streets and junctions)")]
    Shortfall { shard: usize, drives: u64, got: String, want: String },
}

/// Which maneuvers the drives make.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mix {
    /// The generator scripts each drive and keeps episodes in the
    /// Brain4Cars class shares per shard.
    Brain4cars,
    /// The scenario's own policy and script, only the seed derived per
    /// drive; a shard keeps its drives' first episodes in time order.
    Scenario,
}

/// Everything that decides a data set's episodes (with the shard size).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub scenario: Scenario,
    pub base_seed: u64,
    pub shard_size: usize,
    pub mix: Mix,
    pub knobs: Vec<KnobSetting>,
}

/// The stored form of a [`Plan`] (`dataset.json`'s `generator`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PlanRecord {
    generator: String,
    version: u32,
    base_seed: u64,
    mix: Mix,
    knobs: Vec<String>,
    /// The scenario as canonical TOML.
    scenario: String,
}

impl Plan {
    pub fn new(scenario: Scenario, base_seed: u64, shard_size: usize, mix: Mix, knobs: Vec<KnobSetting>) -> Result<Plan, GenerateError> {
        if shard_size == 0 || shard_size > 10_000 {
            return Err(GenerateError::Plan(format!("the shard size must be between 1 and 10000, got {shard_size}")));
        }
        let plan = Plan { scenario, base_seed, shard_size, mix, knobs };
        // Knobs that make an invalid profile fail here, before any work.
        plan.check_knobs()?;
        plan.drive(0, 0)?;
        Ok(plan)
    }

    /// The embedded generation scenario.
    pub fn default_scenario() -> Scenario {
        // Tested below; a failure is a build defect.
        Scenario::parse(GENERATE_SCENARIO, "scenarios/generate.toml").unwrap_or_else(|e| panic!("embedded generate scenario: {e}"))
    }

    pub fn to_json(&self) -> serde_json::Value {
        let record = PlanRecord {
            generator: "b4c sim::generate".into(),
            version: GENERATOR_VERSION,
            base_seed: self.base_seed,
            mix: self.mix,
            knobs: self.knobs.iter().map(KnobSetting::to_string).collect(),
            scenario: self.scenario.to_toml(),
        };
        serde_json::to_value(record).unwrap_or(serde_json::Value::Null)
    }

    /// The plan of a data set directory's description.
    pub fn from_info(info: &DatasetInfo) -> Result<Plan, GenerateError> {
        let record: PlanRecord = serde_json::from_value(info.generator.clone())
            .map_err(|e| GenerateError::Plan(format!("dataset.json: not made by b4c generate: {e}")))?;
        if record.version != GENERATOR_VERSION {
            return Err(GenerateError::Plan(format!(
                "dataset.json: made by generator version {}, this b4c is version {GENERATOR_VERSION}",
                record.version
            )));
        }
        let scenario = Scenario::parse(&record.scenario, "dataset.json scenario").map_err(SimError::from)?;
        let knobs = record.knobs.iter().map(|k| k.parse()).collect::<Result<Vec<KnobSetting>, _>>()?;
        Plan::new(scenario, record.base_seed, info.shard_size, record.mix, knobs)
    }

    /// The seed of drive `attempt` of shard `shard`: distinct for every
    /// (shard, attempt) pair (an odd stride is a bijection modulo 2^31), and
    /// below 2^31 because SUMO's `--seed` is a 32-bit int.
    pub fn drive_seed(&self, shard: usize, attempt: u64) -> u64 {
        const STRIDE: u64 = 0x2545_F491; // odd
        let offset = SplitMix64::new(self.base_seed).next_u64();
        let drive = (shard as u64).wrapping_mul(MAX_DRIVES_PER_SHARD).wrapping_add(attempt);
        offset.wrapping_add(drive.wrapping_mul(STRIDE)) & 0x7FFF_FFFF
    }

    /// Episodes per class a full shard keeps (largest remainder of the
    /// shares), for [`Mix::Brain4cars`].
    pub fn quotas(&self) -> BTreeMap<Maneuver, usize> {
        let s = self.shard_size as f64;
        let mut q: Vec<(Maneuver, usize, f64)> =
            BRAIN4CARS_SHARES.iter().map(|&(m, p)| (m, (p * s).floor() as usize, p * s - (p * s).floor())).collect();
        let mut left = self.shard_size - q.iter().map(|x| x.1).sum::<usize>();
        // Ties go to the earlier (more frequent) class.
        let mut order: Vec<usize> = (0..q.len()).collect();
        order.sort_by(|&a, &b| q[b].2.total_cmp(&q[a].2).then(a.cmp(&b)));
        for i in order {
            if left == 0 {
                break;
            }
            q[i].1 += 1;
            left -= 1;
        }
        q.into_iter().map(|(m, n, _)| (m, n)).collect()
    }

    /// The scenario of drive `attempt` of `shard`, scripted for `needs`
    /// (maneuver counts still wanted; `fast_straights` of its straight
    /// events wanted from a fast road, see [`FAST_STRAIGHT_SHARE`]) with
    /// the Brain4Cars mix. The knobs are
    /// not applied here: the run applies them ([`RunOptions::knobs`]); they
    /// are checked once, on a copy, so a bad value fails before any work.
    fn drive_with(&self, shard: usize, attempt: u64, needs: &BTreeMap<Maneuver, usize>, fast_straights: usize) -> Result<Scenario, GenerateError> {
        let mut sc = self.scenario.clone();
        sc.seed = self.drive_seed(shard, attempt);
        if self.mix == Mix::Brain4cars {
            let mut rng = SplitMix64::new(sc.seed ^ 0x5C21_7000);
            let mut needs = needs.clone();
            if sc.network.kind == NetworkKind::Grid {
                draw_road(&mut rng, &needs, fast_straights, &mut sc);
                // Straight slots only for the straight events this road may give.
                if let Some(n) = needs.get_mut(&Maneuver::EndAction) {
                    *n = if is_fast(&sc) { fast_straights.min(*n) } else { n.saturating_sub(fast_straights) };
                }
            }
            let (script, duration_s) = draw_script(&mut rng, &needs, &sc);
            sc.ego.policy = Policy::Script;
            sc.ego.script = script;
            sc.duration_s = duration_s;
        }
        Ok(sc)
    }

    fn check_knobs(&self) -> Result<(), GenerateError> {
        let base = DriverProfile::fitted_default().map_err(|e| GenerateError::Profile(e.to_string()))?;
        knobs::apply(&self.knobs, &mut self.scenario.clone(), &base)?;
        Ok(())
    }

    fn drive(&self, shard: usize, attempt: u64) -> Result<Scenario, GenerateError> {
        self.drive_with(shard, attempt, &self.quotas(), self.fast_straight_quota())
    }

    /// Straight events a full shard keeps from fast-road drives: a share
    /// of its straight quota on a drawn grid road, none on other networks.
    fn fast_straight_quota(&self) -> usize {
        if self.mix != Mix::Brain4cars || self.scenario.network.kind != NetworkKind::Grid {
            return 0;
        }
        let q = self.quotas().get(&Maneuver::EndAction).copied().unwrap_or(0);
        (q as f64 * FAST_STRAIGHT_SHARE).round() as usize
    }
}

/// The road of one grid drive (see [`RoadKind`]): lane count, speed
/// limit, block length and grid size, and the ego's start lane and speed
/// on it. A kind that can make none of the maneuvers still wanted in
/// `needs` is not drawn.
fn draw_road(rng: &mut SplitMix64, needs: &BTreeMap<Maneuver, usize>, fast_straights: usize, sc: &mut Scenario) {
    let straights = needs.get(&Maneuver::EndAction).copied().unwrap_or(0);
    let fast_straights = fast_straights.min(straights);
    let useful = |k: RoadKind| {
        let own_straights = if k == RoadKind::Fast { fast_straights } else { straights - fast_straights };
        own_straights > 0 || needs.iter().any(|(&m, &n)| n > 0 && m != Maneuver::EndAction && k.allows(m))
    };
    let mut weights: Vec<f64> = ROAD_KIND_WEIGHTS.iter().map(|&(k, w)| if useful(k) { w } else { 0.0 }).collect();
    // Nothing wanted (the plan's first check): any kind.
    if weights.iter().all(|&w| w == 0.0) {
        weights = ROAD_KIND_WEIGHTS.iter().map(|&(_, w)| w).collect();
    }
    let kind = ROAD_KIND_WEIGHTS[rng.categorical(&weights)].0;
    let lanes = rng.categorical(&kind.lane_weights()) as u32 + 1;
    let (lo, hi) = kind.speed_kmh();
    // Whole km/h: few distinct networks to build and cache.
    let speed_kmh = (lo + (hi - lo) * rng.uniform()).round();
    let block_m = kind.block_m(speed_kmh);
    sc.network.grid_lanes = lanes;
    sc.network.grid_speed_kmh = speed_kmh;
    sc.network.grid_block_m = block_m;
    sc.network.grid_size = kind.grid_size(block_m);
    sc.ego.start_lane = draw_start_lane(rng, lanes, kind);
    sc.ego.start_speed_kmh = (0.9 * speed_kmh).round();
    sc.network.grid_traffic_lights = kind != RoadKind::Fast && rng.uniform() < SIGNALISED_SHARE;
}

/// A middle lane's weight against an edge lane's as the start lane on a
/// fast road: drivers there keep to the middle lanes, and the real events
/// show it (above 75 km/h, 58 % of the straight events and 62 % of the
/// lane changes have a lane on both sides; a uniform start lane gave 35
/// %). Slower, 18 % of the straight events have both: a uniform start.
const FAST_MIDDLE_LANE_WEIGHT: f64 = 2.0;

fn draw_start_lane(rng: &mut SplitMix64, lanes: u32, kind: RoadKind) -> u32 {
    let middle = if kind == RoadKind::Fast { FAST_MIDDLE_LANE_WEIGHT } else { 1.0 };
    let weights: Vec<f64> = (0..lanes).map(|k| if k > 0 && k + 1 < lanes { middle } else { 1.0 }).collect();
    rng.categorical(&weights) as u32
}

/// A lane's weight as a place to be on a fast road, against a middle
/// lane's 1: the real drivers above 75 km/h keep off the edges of the wider
/// roads. Their straight events on 3 lanes are in the rightmost lane in 2
/// of 22 (middle 12, leftmost 8), on 4 lanes in 1 of 36 and the leftmost in
/// 1 (the second from the left in 25), on 5 lanes never on an edge; a left
/// change on 4 lanes starts from the second lane in 15 of 28, from the
/// rightmost in 8. Drawn in order without it, a quarter of the generated
/// straight events on fast roads drove in the rightmost lane (real 17 %,
/// most of those on 2 lanes), where the real-trained model reads half of
/// them as a left change about to start.
const FAST_EDGE_LANE_WEIGHT: f64 = 0.1;

fn fast_lane_weight(lane: u32, lanes: u32) -> f64 {
    let right_edge = lane == 0 && lanes >= 3;
    let left_edge = lane + 1 == lanes && lanes >= 4;
    if right_edge || left_edge { FAST_EDGE_LANE_WEIGHT } else { 1.0 }
}

/// A drawn fast road (see [`RoadKind::speed_kmh`]): no street is above
/// [`TURN_MAX_SPEED_KMH`].
fn is_fast(sc: &Scenario) -> bool {
    sc.network.kind == NetworkKind::Grid && sc.network.grid_speed_kmh > TURN_MAX_SPEED_KMH
}

/// A script making `needs` of each maneuver (plus straight stretches for
/// the end_action count), in a seeded order that the road's lanes allow:
/// a change left from any lane but the leftmost, a left turn from the
/// leftmost lane, and so on; a change the order needs but `needs` lacks is
/// inserted (its episode is surplus). On a single-lane road the changes
/// are left out, on a road too fast for turns the turns (another drive of
/// the shard makes them). Returns the script and the drive's duration.
fn draw_script(rng: &mut SplitMix64, needs: &BTreeMap<Maneuver, usize>, sc: &Scenario) -> (Vec<ScriptStep>, f64) {
    let mut bag: BTreeMap<Maneuver, usize> = needs.clone();
    let lanes = match sc.network.kind {
        NetworkKind::Grid => sc.network.grid_lanes.max(1),
        // Other layouts: the two-lane assumption of the grid streets.
        _ => 2,
    };
    if lanes == 1 {
        bag.remove(&Maneuver::LChange);
        bag.remove(&Maneuver::RChange);
    }
    // No turns scripted on fast roads (see `TURN_MAX_SPEED_KMH`).
    if sc.network.kind == NetworkKind::Grid && sc.network.grid_speed_kmh > TURN_MAX_SPEED_KMH {
        bag.remove(&Maneuver::LTurn);
        bag.remove(&Maneuver::RTurn);
    }
    let fast = is_fast(sc);
    // Lane index from the right, 0-based, as SUMO counts them.
    let mut lane = sc.ego.start_lane.min(lanes - 1);
    let lead = sc.ego.lead_time_s;
    let change = sc.ego.lane_change_s;
    // An episode is the 6 s before its maneuver: nothing starts earlier.
    let mut t = crate::truth::labels::EPISODE_FRAMES_BEFORE as f64 * crate::scenario::STEP_S;
    let mut script = Vec::new();
    let fits = |m: Maneuver, lane: u32| match m {
        Maneuver::LChange => lane + 1 < lanes,
        Maneuver::RChange => lane > 0,
        Maneuver::LTurn => lane + 1 == lanes,
        Maneuver::RTurn => lane == 0,
        Maneuver::EndAction => true,
    };
    while bag.values().any(|&n| n > 0) {
        let open: Vec<(Maneuver, f64)> = bag.iter().filter(|&(&m, &n)| n > 0 && fits(m, lane)).map(|(&m, &n)| (m, n as f64)).collect();
        let m = if open.is_empty() {
            // Only maneuvers of other lanes are left: move over, toward
            // the left turn's lane if one is wanted from a middle lane.
            let wants_left = bag.get(&Maneuver::LTurn).is_some_and(|&n| n > 0);
            if lane == 0 || (lane + 1 < lanes && wants_left) { Maneuver::LChange } else { Maneuver::RChange }
        } else {
            // On a fast road each step is also weighted by the lane it
            // leaves the car in (a straight stretch: the lane it is in).
            let after = |m: Maneuver| match m {
                Maneuver::LChange => lane + 1,
                Maneuver::RChange => lane.saturating_sub(1),
                _ => lane,
            };
            let weights: Vec<f64> = open.iter().map(|&(m, n)| if fast { n * fast_lane_weight(after(m), lanes) } else { n }).collect();
            let m = open[rng.categorical(&weights)].0;
            if let Some(n) = bag.get_mut(&m) {
                *n -= 1;
            }
            m
        };
        let jitter = rng.uniform() * JITTER_S;
        match m {
            Maneuver::EndAction => t += STRAIGHT_SLOT_S + jitter,
            Maneuver::LChange | Maneuver::RChange => {
                let at_s = t + lead + jitter;
                let action = if m == Maneuver::LChange { ScriptAction::ChangeLeft } else { ScriptAction::ChangeRight };
                script.push(ScriptStep { at_s, action });
                lane = if m == Maneuver::LChange { lane + 1 } else { lane - 1 };
                t = at_s + change + GAP_AFTER_CHANGE_S;
            }
            Maneuver::LTurn | Maneuver::RTurn => {
                let at_s = t + jitter;
                let action = if m == Maneuver::LTurn { ScriptAction::TurnLeft } else { ScriptAction::TurnRight };
                script.push(ScriptStep { at_s, action });
                t = at_s + TURN_SLOT_S;
            }
        }
    }
    // The scenario's checks want a lane change's intention after 0 s.
    for s in &mut script {
        s.at_s = (s.at_s * 100.0).round() / 100.0;
    }
    // A scripted turn waits at each red light before its junction, up to
    // a cycle each; on the short city blocks the last one passed two
    // (about 28 s each) and the drive ended before it turned.
    let waits_s = if sc.network.grid_traffic_lights { f64::from(crate::road::netgen::TLS_CYCLE_S) } else { 0.0 };
    (script, (t + TAIL_S + waits_s).ceil())
}

/// The speed sensor of a recorded event: missing over the whole event for
/// [`speed_unknown_share`] of its class, as in the real data. With a
/// population that has recording setups the draw is the drive's
/// ([`DriverPopulation::setup_draw`]): the real drives are recorded with
/// the sensor or without it (all but 9 of 354), and those without it were
/// filmed with smaller faces and half the face motion (straight events'
/// frame-to-frame motion, robust sd, 1.0 px against 2.1), which a draw
/// per episode left unrelated to the face. Without one, per episode from
/// the drive's seed and the episode's place in the drive.
fn drop_speed(ep: &mut Episode, drive_seed: u64, population: Option<&DriverPopulation>) {
    let u = match population.filter(|p| p.speed_missing_share > 0.0) {
        Some(p) => p.setup_draw(drive_seed),
        None => {
            let key = ep.maneuver_start_frame_in_drive() as u64;
            SplitMix64::new(drive_seed ^ 0x5BEE_D000 ^ key.wrapping_mul(0x9E37_79B9_7F4A_7C15)).uniform()
        }
    };
    if u < speed_unknown_share(ep.maneuver) {
        for o in &mut ep.outside {
            o.speed_kmh = None;
        }
    }
}

/// How many of each class a list of episodes holds.
fn counts(eps: &[Episode]) -> BTreeMap<Maneuver, usize> {
    let mut c = BTreeMap::new();
    for e in eps {
        *c.entry(e.maneuver).or_default() += 1;
    }
    c
}

fn show(c: &BTreeMap<Maneuver, usize>) -> String {
    Maneuver::ALL.iter().map(|m| format!("{} {}", c.get(m).copied().unwrap_or(0), m.name())).collect::<Vec<_>>().join(", ")
}

/// Options of one drive: the work dir (network cache, SUMO inputs), the
/// knobs (the run applies them to the scenario and the driver profile), no
/// recording.
fn run_options(work_dir: &Path, plan: &Plan) -> RunOptions {
    // Its workers fill the cores already: the body steps inline.
    RunOptions {
        knobs: plan.knobs.clone(),
        preflight: run::PreflightPolicy::OncePerNetwork,
        body_thread: false,
        // Only the episodes are kept.
        keep_streams: false,
        ..RunOptions::new(work_dir)
    }
}

/// The `shard_size` episodes of shard `shard`, in order (the last shard of
/// a data set uses a prefix), and the ground-truth check summed over its
/// drives. Runs SUMO: one drive, or more while a class quota is unmet.
pub fn shard_episodes(env: &PythonEnv, plan: &Plan, shard: usize, work_dir: &Path) -> Result<(Vec<Episode>, Check), GenerateError> {
    let quotas = plan.quotas();
    let fast_quota = plan.fast_straight_quota();
    let mut fast_kept = 0;
    // The population's track starts make the real mix of sequence lengths.
    let population = run::resolve_population(&plan.scenario)?;
    let mut kept: Vec<Episode> = Vec::new();
    let mut check = Check::default();
    for attempt in 0..MAX_DRIVES_PER_SHARD {
        let have = counts(&kept);
        let needs: BTreeMap<Maneuver, usize> = quotas.iter().map(|(&m, &q)| (m, q.saturating_sub(have.get(&m).copied().unwrap_or(0)))).collect();
        let sc = plan.drive_with(shard, attempt, &needs, fast_quota - fast_kept)?;
        let fast = is_fast(&sc);
        let out = run::run(env, &sc, &run_options(work_dir, plan))?;
        check += out.summary.check;
        report_failed_check(work_dir, shard, &sc, &out.summary.check);
        let mut eps = out.episodes;
        eps.sort_by_key(|e| e.maneuver_start_frame_in_drive());
        for ep in eps {
            let take = match plan.mix {
                Mix::Brain4cars => {
                    let c = counts(&kept).get(&ep.maneuver).copied().unwrap_or(0);
                    let q = quotas.get(&ep.maneuver).copied().unwrap_or(0);
                    if ep.maneuver != Maneuver::EndAction {
                        c < q
                    } else if fast {
                        fast_kept < fast_quota
                    } else {
                        c - fast_kept < q - fast_quota
                    }
                }
                Mix::Scenario => kept.len() < plan.shard_size,
            };
            if take {
                if fast && ep.maneuver == Maneuver::EndAction {
                    fast_kept += 1;
                }
                let mut ep = ep;
                if plan.mix == Mix::Brain4cars {
                    drop_speed(&mut ep, sc.seed, population.as_ref());
                }
                if let Some(p) = &population {
                    p.start_track_late(&mut ep, sc.seed);
                }
                kept.push(ep);
            }
        }
        if kept.len() >= plan.shard_size {
            kept.truncate(plan.shard_size);
            return Ok((kept, check));
        }
    }
    let want = match plan.mix {
        Mix::Brain4cars => show(&quotas),
        Mix::Scenario => format!("{} episodes", plan.shard_size),
    };
    Err(GenerateError::Shortfall { shard, drives: MAX_DRIVES_PER_SHARD, got: show(&counts(&kept)), want })
}

/// A drive whose ground truth fails its check: said on stderr, with its
/// scenario kept in `work_dir/check-failed/` so that `b4c run` can replay it.
fn report_failed_check(work_dir: &Path, shard: usize, sc: &Scenario, c: &Check) {
    if c.unlabelled_maneuvers == 0 && c.straight_overlaps == 0 {
        return;
    }
    let dir = work_dir.join("check-failed");
    let path = dir.join(format!("{}.toml", sc.seed));
    // The network file as loaded is relative to where generate ran; the
    // kept scenario is read from `dir`, so it names the file absolutely.
    let mut sc = sc.clone();
    if let Some(f) = &sc.network.file {
        sc.network.file = Some(std::fs::canonicalize(f).unwrap_or_else(|_| f.clone()));
    }
    let kept = std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&path, sc.to_toml()));
    let place = match kept {
        Ok(()) => format!("its scenario: {}", path.display()),
        Err(e) => format!("its scenario could not be kept: {e}"),
    };
    eprintln!(
        "warning: shard {shard}, drive seed {}: {} unlabelled maneuvers, {} straight overlaps; {place}",
        sc.seed, c.unlabelled_maneuvers, c.straight_overlaps
    );
}

/// Where an episode started in its drive, for ordering a drive's episodes
/// by time: the `<lo>` of its `..._<lo>_<f>` id (`truth::labels`).
trait DriveOrder {
    fn maneuver_start_frame_in_drive(&self) -> usize;
}

impl DriveOrder for Episode {
    fn maneuver_start_frame_in_drive(&self) -> usize {
        self.id.rsplit('_').next().and_then(|f| f.parse().ok()).unwrap_or(usize::MAX)
    }
}

/// Makes shard `shard` of the data set in `dir` and writes its episodes
/// that are not on disk yet (each durably, then its manifest line).
/// `on_written` sees each new entry. Without SUMO when nothing is missing.
/// Returns the episodes written and the check of the drives that made them.
pub fn write_shard(
    env: &PythonEnv,
    plan: &Plan,
    dir: &Path,
    info: &DatasetInfo,
    shard: usize,
    work_dir: &Path,
    on_written: &mut dyn FnMut(&ManifestEntry),
) -> Result<(usize, Check), GenerateError> {
    let indices = info.shard_indices(shard);
    let missing: Vec<usize> = indices.clone().filter(|&i| !dir.join(dataset::episode_file(i)).is_file()).collect();
    if missing.is_empty() {
        return Ok((0, Check::default()));
    }
    let (episodes, check) = shard_episodes(env, plan, shard, work_dir)?;
    for index in &missing {
        let ep = &episodes[index - indices.start];
        let bytes = dataset::encode_episode(ep)?;
        dataset::write_durable(dir, &dataset::episode_file(*index), &bytes)?;
        let entry = dataset::entry_for(*index, shard, &bytes, ep);
        dataset::append_manifest(dir, &entry)?;
        on_written(&entry);
    }
    Ok((missing.len(), check))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(size: usize) -> Plan {
        Plan::new(Plan::default_scenario(), 7, size, Mix::Brain4cars, Vec::new()).unwrap()
    }

    #[test]
    fn a_failed_drive_is_kept_as_a_scenario_that_loads_from_where_it_is_kept() {
        // Loaded by a relative path, as `b4c generate --scenario` from the
        // checkout loads it: the kept copy must find the network from its
        // own directory.
        let sc = Scenario::load(Path::new("../scenarios/ground-truth/town.toml")).unwrap();
        assert!(sc.network.file.as_ref().is_some_and(|f| f.is_relative()));
        let tmp = tempfile::tempdir().unwrap();
        report_failed_check(tmp.path(), 3, &sc, &Check { unlabelled_maneuvers: 1, ..Check::default() });
        let kept = tmp.path().join("check-failed").join(format!("{}.toml", sc.seed));
        let back = Scenario::load(&kept).unwrap();
        assert_eq!(back.seed, sc.seed);
        assert!(back.network.file.is_some_and(|f| f.is_file()));
        // A drive whose check holds keeps nothing.
        let clean = tempfile::tempdir().unwrap();
        report_failed_check(clean.path(), 3, &sc, &Check::default());
        assert!(!clean.path().join("check-failed").exists());
    }

    #[test]
    fn a_drive_without_the_speed_sensor_loses_it_in_every_class_it_lacks() {
        let pop = DriverPopulation::fitted_default().unwrap();
        let episode = |m: Maneuver, at: usize| Episode {
            id: format!("sim1_gen-grid_{}_{}", at - 150, at),
            source: anticipator::Source::Synthetic { scenario: "gen-grid".into(), seed: 1 },
            maneuver: m,
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: 150,
            inside: vec![anticipator::InsideFrame::default(); 151],
            outside: vec![anticipator::OutsideFrame { speed_kmh: Some(50.0), ..Default::default() }; 151],
        };
        let classes = [Maneuver::EndAction, Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn];
        let mut dropped = [0usize; 5];
        let drives = 2000;
        for seed in 0..drives {
            for (k, &m) in classes.iter().enumerate() {
                // Two episodes of the class in the drive: the same fate.
                let fates: Vec<bool> = [300, 900]
                    .iter()
                    .map(|&at| {
                        let mut ep = episode(m, at);
                        drop_speed(&mut ep, seed, Some(&pop));
                        ep.outside.iter().all(|o| o.speed_kmh.is_none())
                    })
                    .collect();
                assert_eq!(fates[0], fates[1], "seed {seed}: one drive, one sensor");
                dropped[k] += usize::from(fates[0]);
                // The class with the lowest share loses it only in drives without the sensor.
                if m == Maneuver::LChange && fates[0] {
                    assert!(pop.lacks_speed(seed));
                }
            }
        }
        for (k, &m) in classes.iter().enumerate() {
            let share = dropped[k] as f64 / drives as f64;
            assert!((share - speed_unknown_share(m)).abs() < 0.03, "{m:?}: {share}");
        }
        // Without a population: per episode, so two episodes of a drive differ somewhere.
        let differ = (0..200).any(|seed| {
            let (mut a, mut b) = (episode(Maneuver::EndAction, 300), episode(Maneuver::EndAction, 900));
            drop_speed(&mut a, seed, None);
            drop_speed(&mut b, seed, None);
            a.outside[0].speed_kmh != b.outside[0].speed_kmh
        });
        assert!(differ);
    }

    #[test]
    fn quotas_follow_the_brain4cars_shares() {
        let q = plan(10).quotas();
        assert_eq!(q.values().copied().collect::<Vec<_>>(), vec![4, 2, 2, 1, 1]);
        for s in [1, 3, 7, 13, 100] {
            assert_eq!(plan(s).quotas().values().sum::<usize>(), s);
        }
    }

    #[test]
    fn drive_seeds_are_distinct_and_small() {
        let p = plan(10);
        let mut seen = std::collections::BTreeSet::new();
        for shard in 0..2000 {
            for a in 0..MAX_DRIVES_PER_SHARD {
                let s = p.drive_seed(shard, a);
                assert!(s < 1 << 31);
                assert!(seen.insert(s), "seed {s} repeats");
            }
        }
    }

    #[test]
    fn roads_vary_and_scripts_fit_their_lanes() {
        let p = plan(10);
        let mut lanes_seen = std::collections::BTreeSet::new();
        let mut speeds = Vec::new();
        for shard in 0..200 {
            let sc = p.drive(shard, 0).unwrap();
            let n = sc.network.grid_lanes;
            lanes_seen.insert(n);
            speeds.push(sc.network.grid_speed_kmh);
            assert!(sc.ego.start_lane < n);
            // Walk the script's changes: they never leave the road.
            let mut lane = sc.ego.start_lane as i64;
            for step in &sc.ego.script {
                match step.action {
                    ScriptAction::ChangeLeft => lane += 1,
                    ScriptAction::ChangeRight => lane -= 1,
                    _ => {}
                }
                assert!((0..n as i64).contains(&lane), "lane {lane} of {n}: {:?}", sc.ego.script);
            }
            if n == 1 {
                assert!(sc.ego.script.iter().all(|s| matches!(s.action, ScriptAction::TurnLeft | ScriptAction::TurnRight)));
            }
            if sc.network.grid_speed_kmh > TURN_MAX_SPEED_KMH {
                assert!(sc.ego.script.iter().all(|s| matches!(s.action, ScriptAction::ChangeLeft | ScriptAction::ChangeRight)));
            }
        }
        assert_eq!(lanes_seen.into_iter().collect::<Vec<_>>(), vec![1, 2, 3, 4, 5]);
        let lo = speeds.iter().cloned().fold(f64::MAX, f64::min);
        let hi = speeds.iter().cloned().fold(f64::MIN, f64::max);
        assert!(lo < 40.0 && hi > 110.0, "{lo} {hi}");
        // A drive that only lacks lane changes gets lanes to change on.
        let needs: BTreeMap<Maneuver, usize> = [(Maneuver::LChange, 1), (Maneuver::RChange, 1)].into_iter().collect();
        for a in 0..50 {
            assert!(p.drive_with(3, a, &needs, 0).unwrap().network.grid_lanes >= 2);
        }
        // Straight events wanted from a fast road only: a fast road; from streets only: a street.
        let straight: BTreeMap<Maneuver, usize> = [(Maneuver::EndAction, 2)].into_iter().collect();
        for a in 0..50 {
            assert!(is_fast(&p.drive_with(3, a, &straight, 2).unwrap()));
            assert!(!is_fast(&p.drive_with(3, a, &straight, 0).unwrap()));
        }
    }

    #[test]
    fn scripts_are_valid_scenarios_and_round_trip() {
        let p = plan(10);
        for shard in 0..50 {
            let sc = p.drive(shard, 0).unwrap();
            // Straight stretches and turns only on a single-lane road.
            let n = sc.ego.script.len();
            let want = if sc.network.grid_lanes == 1 || sc.network.grid_speed_kmh > TURN_MAX_SPEED_KMH { 2 } else { 6 };
            assert!(n >= want, "{:?}", sc.ego.script);
            // The generated scenario passes the scenario checks.
            Scenario::parse(&sc.to_toml(), "gen").unwrap();
        }
        let info = DatasetInfo { format_version: 1, episodes: 20, shard_size: 10, generator: p.to_json() };
        assert_eq!(Plan::from_info(&info).unwrap(), p);
        let bad = Plan::new(Plan::default_scenario(), 7, 0, Mix::Brain4cars, Vec::new());
        assert!(bad.is_err());
    }
}
