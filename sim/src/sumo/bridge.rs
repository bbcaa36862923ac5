//! A running SUMO simulation in this process, through libsumo.
//!
//! libsumo is one global simulation per process and not thread-safe, so
//! [`Sumo`] is a guard: at most one exists at a time (a second
//! [`Sumo::start`] returns [`SumoError::AlreadyRunning`]), its calls take
//! `&mut self`, and dropping it closes SUMO. Parallel runs are separate
//! processes. Once closed, a new one can be started in the same process.

use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::prelude::*;

use super::error::SumoError;
use super::interpreter::{self, Libsumo};
use super::preflight;
use super::tools::SumoTools;
use crate::sumo::python_env::PythonEnv;

/// A point in SUMO's network coordinates (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XY {
    pub x: f64,
    pub y: f64,
}

impl From<(f64, f64)> for XY {
    fn from((x, y): (f64, f64)) -> Self {
        XY { x, y }
    }
}

/// Geographic position (degrees), from the network's projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LonLat {
    pub lon: f64,
    pub lat: f64,
}

/// Whether to check the arguments in a child `sumo` first (see
/// [`preflight`](super::preflight) for why that is the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preflight {
    /// Dry-run the arguments in a subprocess; a SUMO crash there is an error
    /// here instead of the end of this process.
    Subprocess,
    /// Start in-process straight away: saves one network load, but a network
    /// that crashes SUMO crashes b4c.
    Skip,
}

/// A vehicle for [`Sumo::add_vehicle`]; the strings are SUMO's
/// (`depart="now"`, `departLane="best"`, `departSpeed="max"`, ...).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VehicleSpec {
    pub id: String,
    pub route: String,
    pub type_id: String,
    pub depart: String,
    pub depart_lane: String,
    pub depart_pos: String,
    pub depart_speed: String,
}

impl VehicleSpec {
    /// libsumo's defaults: default type, depart now on the first lane at
    /// the route's start, standing.
    pub fn new(id: impl Into<String>, route: impl Into<String>) -> Self {
        VehicleSpec {
            id: id.into(),
            route: route.into(),
            type_id: "DEFAULT_VEHTYPE".into(),
            depart: "now".into(),
            depart_lane: "first".into(),
            depart_pos: "base".into(),
            depart_speed: "0".into(),
        }
    }
}

/// One collision SUMO detected: who ran into whom, how (`collision`,
/// `frontal`, `side`, `junction`, ...) and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pub collider: String,
    pub victim: String,
    pub kind: String,
    pub lane: String,
    pub pos_m: f64,
    pub collider_speed_ms: f64,
    pub victim_speed_ms: f64,
}

/// A vehicle near another: its id, the gap along the lane (m) and its
/// position (front bumper).
#[derive(Debug, Clone, PartialEq)]
pub struct Nearby {
    pub id: String,
    pub gap_m: f64,
    pub position: XY,
}

/// What [`Sumo::neighbourhood`] reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbourhood {
    pub position: XY,
    pub leader: Option<Nearby>,
    pub left_leader: Option<Nearby>,
    pub left_follower: Option<Nearby>,
    pub right_leader: Option<Nearby>,
    pub right_follower: Option<Nearby>,
}

/// What one [`Sumo::step_counted`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepCounts {
    pub departed: i64,
    pub colliding: i64,
}

/// What [`Sumo::advice`] reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Advice {
    pub speed_ms: f64,
    /// The ego's speed as SUMO has it (from where `moveToXY` put it).
    pub ego_speed_ms: f64,
    /// The next signal on the route: distance to its stop line (m) and the
    /// state of the ego's link there.
    pub next_signal: Option<SignalAhead>,
    /// Lane-change state bits toward the left and the right.
    pub lane_change: Option<(i32, i32)>,
    /// The vehicles whose paths cross or merge with the ego's in the
    /// junctions ahead (within [`JUNCTION_FOES_WITHIN_M`]), with SUMO's
    /// right of way between them.
    pub junction_foes: Vec<JunctionFoe>,
}

/// The next signal on the ego's route, as SUMO reports it (`getNextTLS`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalAhead {
    /// From the ego's front to the stop line (m).
    pub distance_m: f64,
    /// SUMO's link state letter: `G`/`g` green (major, minor), `y`/`Y`
    /// amber, `u` red-amber, `r`/`R` red, `s` stop then go, `o`/`O` off.
    pub state: char,
}

/// How far ahead along its route the ego looks for junction foes (m).
pub const JUNCTION_FOES_WITHIN_M: f64 = 60.0;

/// A vehicle whose path meets the ego's in a junction ahead
/// (`vehicle.getJunctionFoes`): the distances of both to the conflict's
/// start and end along their lanes, and who must yield to whom.
#[derive(Debug, Clone, PartialEq)]
pub struct JunctionFoe {
    pub id: String,
    pub ego_dist_m: f64,
    pub foe_dist_m: f64,
    pub ego_exit_dist_m: f64,
    pub foe_exit_dist_m: f64,
    /// The ego must yield to the foe (SUMO's `egoResponse`).
    pub ego_yields: bool,
    /// The foe must yield to the ego (`foeResponse`).
    pub foe_yields: bool,
    pub foe_speed_ms: f64,
}

/// `getNeighbors` mode bits: bit 0 is the side (0 left, 1 right), bit 1
/// the direction (0 followers, 1 leaders).
const NEIGHBOURS_RIGHT: i32 = 1;
const NEIGHBOURS_LEADERS: i32 = 2;

/// The leader within `distance` m, if any: `_libsumo` says none with an
/// empty id.
fn leader(py: Python<'_>, lib: &Libsumo, id: &str, distance: f64) -> PyResult<Option<(String, f64)>> {
    let r = lib.direct.vehicle_get_leader.bind(py).call1((id, distance))?;
    if r.is_none() {
        return Ok(None);
    }
    let (who, gap): (String, f64) = r.extract()?;
    Ok((!who.is_empty()).then_some((who, gap)))
}

/// Set while a [`Sumo`] exists.
static RUNNING: AtomicBool = AtomicBool::new(false);

/// Holds the one-instance slot; releasing it on drop covers every early
/// return of a failed start.
struct Slot;

impl Slot {
    fn claim() -> Result<Slot, SumoError> {
        RUNNING
            .compare_exchange(false, true, Ordering::AcqRel, Ordering::Acquire)
            .map(|_| Slot)
            .map_err(|_| SumoError::AlreadyRunning)
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        RUNNING.store(false, Ordering::Release);
    }
}

/// The running simulation.
pub struct Sumo {
    lib: &'static Libsumo,
    tools: SumoTools,
    closed: bool,
    // Declared last so it is released after `Drop::drop` closed SUMO.
    _slot: Slot,
}

impl Sumo {
    /// Start SUMO in-process with `args` (everything after the program name,
    /// e.g. `["-n", "net.xml", "--step-length", "0.04"]`), after a dry run in
    /// a subprocess.
    pub fn start(env: &PythonEnv, args: &[impl AsRef<str>]) -> Result<Sumo, SumoError> {
        Sumo::start_with(env, args, Preflight::Subprocess)
    }

    pub fn start_with(
        env: &PythonEnv,
        args: &[impl AsRef<str>],
        preflight: Preflight,
    ) -> Result<Sumo, SumoError> {
        let slot = Slot::claim()?;
        let tools = SumoTools::locate(env)?;
        let args: Vec<String> = args.iter().map(|a| a.as_ref().to_string()).collect();
        if preflight == Preflight::Subprocess {
            preflight::check(&tools, &args)?;
        }
        let lib = interpreter::load(env)?;
        let mut cmd = vec![tools.sumo().to_string_lossy().into_owned()];
        cmd.extend(args);
        Python::attach(|py| {
            let module = lib.module.bind(py);
            match module.call_method1("start", (cmd,)) {
                Ok(_) => Ok(()),
                Err(err) => {
                    let error = lib.error(py, &err);
                    // Leave libsumo clean for a later start; a close after a
                    // failed start is a no-op or raises, either is fine.
                    let _ = module.call_method0("close");
                    Err(error)
                }
            }
        })?;
        Ok(Sumo {
            lib,
            tools,
            closed: false,
            _slot: slot,
        })
    }

    /// The SUMO programs of the environment this simulation runs from.
    pub fn tools(&self) -> &SumoTools {
        &self.tools
    }

    /// libsumo's own version label, e.g. "SUMO 1.28.0".
    pub fn version_label(&self) -> &str {
        &self.lib.version_label
    }

    /// Close the simulation, reporting SUMO's error if closing fails
    /// (dropping closes too, silently).
    pub fn close(mut self) -> Result<(), SumoError> {
        self.closed = true;
        let lib = self.lib;
        Python::attach(|py| {
            lib.module
                .bind(py)
                .call_method0("close")
                .map(drop)
                .map_err(|e| lib.error(py, &e))
        })
    }

    /// Run `f` attached to Python, mapping its exception to [`SumoError`].
    fn with<R>(
        &mut self,
        f: impl for<'py> FnOnce(Python<'py>, &'static Libsumo) -> PyResult<R>,
    ) -> Result<R, SumoError> {
        let lib = self.lib;
        Python::attach(|py| f(py, lib).map_err(|e| lib.error(py, &e)))
    }

    // --- simulation -----------------------------------------------------

    /// Advance one step (`--step-length`).
    pub fn step(&mut self) -> Result<(), SumoError> {
        self.with(|py, lib| lib.module.bind(py).call_method0("simulationStep").map(drop))
    }

    /// Advance one step, as [`Sumo::step`], and count what it did: the
    /// vehicles that departed in it and the vehicles in a collision. One
    /// hold of the interpreter for the three calls of every frame.
    pub fn step_counted(&mut self) -> Result<StepCounts, SumoError> {
        self.with(|py, lib| {
            lib.module.bind(py).call_method0("simulationStep")?;
            Ok(StepCounts {
                departed: lib.direct.simulation_get_departed_number.bind(py).call0()?.extract()?,
                colliding: lib.direct.simulation_get_colliding_vehicles_number.bind(py).call0()?.extract()?,
            })
        })
    }

    /// SUMO's advice to a vehicle it does not drive: the speed its car
    /// following wants (`getSpeedWithoutTraCI`), and with `wishes` its
    /// lane-change model's state toward the left and the right (the first
    /// of `getLaneChangeState`'s pair: SUMO's bit sets before TraCI,
    /// LCA_LEFT = 2, LCA_RIGHT = 4, LCA_STRATEGIC = 8, ...), under one hold
    /// of the interpreter.
    pub fn advice(&mut self, id: &str, wishes: bool) -> Result<Advice, SumoError> {
        self.with(|py, lib| {
            let d = &lib.direct;
            let state = |dir: i32| -> PyResult<i32> {
                let s: (i32, i32) = d.vehicle_get_lane_change_state.bind(py).call1((id, dir))?.extract()?;
                Ok(s.0)
            };
            type Foe = (String, f64, f64, f64, f64, String, String, bool, bool);
            let foes: Vec<Foe> = lib.vehicle.bind(py).call_method1("getJunctionFoes", (id, JUNCTION_FOES_WITHIN_M))?.extract()?;
            let junction_foes = foes
                .into_iter()
                .map(|(foe, ego_dist_m, foe_dist_m, ego_exit_dist_m, foe_exit_dist_m, _, _, ego_yields, foe_yields)| {
                    let foe_speed_ms: f64 = d.vehicle_get_speed.bind(py).call1((foe.as_str(),))?.extract()?;
                    Ok(JunctionFoe { id: foe, ego_dist_m, foe_dist_m, ego_exit_dist_m, foe_exit_dist_m, ego_yields, foe_yields, foe_speed_ms })
                })
                .collect::<PyResult<Vec<_>>>()?;
            let signals: Vec<(String, i32, f64, String)> = d.vehicle_get_next_tls.bind(py).call1((id,))?.extract()?;
            let next_signal = signals
                .into_iter()
                .next()
                .and_then(|(_, _, distance_m, state)| state.chars().next().map(|state| SignalAhead { distance_m, state }));
            Ok(Advice {
                speed_ms: d.vehicle_get_speed_without_traci.bind(py).call1((id,))?.extract()?,
                ego_speed_ms: d.vehicle_get_speed.bind(py).call1((id,))?.extract()?,
                next_signal,
                lane_change: if wishes { Some((state(1)?, state(-1)?)) } else { None },
                junction_foes,
            })
        })
    }

    /// Current simulation time (seconds).
    pub fn time(&mut self) -> Result<f64, SumoError> {
        self.with(|py, lib| lib.simulation.bind(py).call_method0("getTime")?.extract())
    }

    /// Step length (seconds).
    pub fn delta_t(&mut self) -> Result<f64, SumoError> {
        self.with(|py, lib| lib.simulation.bind(py).call_method0("getDeltaT")?.extract())
    }

    /// Lower-left and upper-right corners of the network.
    pub fn net_boundary(&mut self) -> Result<(XY, XY), SumoError> {
        self.with(|py, lib| {
            let (lo, hi): ((f64, f64), (f64, f64)) = lib
                .simulation
                .bind(py)
                .call_method0("getNetBoundary")?
                .extract()?;
            Ok((lo.into(), hi.into()))
        })
    }

    /// Network coordinates to longitude/latitude (the network's projection;
    /// a generated network without one maps x, y to themselves).
    pub fn xy_to_lon_lat(&mut self, p: XY) -> Result<LonLat, SumoError> {
        self.with(|py, lib| {
            let (lon, lat): (f64, f64) = lib
                .simulation
                .bind(py)
                .call_method1("convertGeo", (p.x, p.y, false))?
                .extract()?;
            Ok(LonLat { lon, lat })
        })
    }

    pub fn lon_lat_to_xy(&mut self, g: LonLat) -> Result<XY, SumoError> {
        self.with(|py, lib| {
            let xy: (f64, f64) = lib
                .simulation
                .bind(py)
                .call_method1("convertGeo", (g.lon, g.lat, true))?
                .extract()?;
            Ok(xy.into())
        })
    }

    // --- network --------------------------------------------------------

    pub fn edge_lane_count(&mut self, edge_id: &str) -> Result<usize, SumoError> {
        self.with(|py, lib| {
            lib.edge
                .bind(py)
                .call_method1("getLaneNumber", (edge_id,))?
                .extract()
        })
    }

    /// A lane's centre line, as network points.
    pub fn lane_shape(&mut self, lane_id: &str) -> Result<Vec<XY>, SumoError> {
        self.with(|py, lib| {
            let points: Vec<(f64, f64)> = lib
                .lane
                .bind(py)
                .call_method1("getShape", (lane_id,))?
                .extract()?;
            Ok(points.into_iter().map(XY::from).collect())
        })
    }

    pub fn lane_length(&mut self, lane_id: &str) -> Result<f64, SumoError> {
        self.with(|py, lib| {
            lib.lane
                .bind(py)
                .call_method1("getLength", (lane_id,))?
                .extract()
        })
    }

    // --- vehicles -------------------------------------------------------

    pub fn vehicle_ids(&mut self) -> Result<Vec<String>, SumoError> {
        self.with(|py, lib| lib.vehicle.bind(py).call_method0("getIDList")?.extract())
    }

    pub fn vehicle_position(&mut self, id: &str) -> Result<XY, SumoError> {
        self.with(|py, lib| {
            let xy: (f64, f64) = lib.direct.vehicle_get_position.bind(py).call1((id, false))?.extract()?;
            Ok(xy.into())
        })
    }

    /// Speed (m/s).
    pub fn vehicle_speed(&mut self, id: &str) -> Result<f64, SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("getSpeed", (id,))?
                .extract()
        })
    }

    /// Heading in SUMO's convention: degrees clockwise from north.
    pub fn vehicle_angle(&mut self, id: &str) -> Result<f64, SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("getAngle", (id,))?
                .extract()
        })
    }

    pub fn vehicle_lane_id(&mut self, id: &str) -> Result<String, SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("getLaneID", (id,))?
                .extract()
        })
    }

    /// Lane index on its edge, 0 = rightmost.
    pub fn vehicle_lane_index(&mut self, id: &str) -> Result<i32, SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("getLaneIndex", (id,))?
                .extract()
        })
    }

    /// The edge the vehicle is on (an internal `:junction` edge inside
    /// intersections).
    pub fn vehicle_road_id(&mut self, id: &str) -> Result<String, SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("getRoadID", (id,))?
                .extract()
        })
    }

    /// Place a vehicle at `pos` (the ego car is driven this way).
    /// `angle`: heading in degrees from north, `None` to let SUMO derive it;
    /// `keep_route`: SUMO's bit set (1 = stay on the route, 2 = anywhere);
    /// `match_threshold_m`: how far from `pos` SUMO looks for lanes. SUMO's
    /// default of 100 m makes it project `pos` onto every lane within 100 m
    /// each call (half of the call's cost in a city grid); no lane that
    /// near is an error.
    #[allow(clippy::too_many_arguments)]
    pub fn move_to_xy(
        &mut self,
        id: &str,
        edge_id: &str,
        lane_index: i32,
        pos: XY,
        angle: Option<f64>,
        keep_route: i32,
        match_threshold_m: f64,
    ) -> Result<(), SumoError> {
        self.with(|py, lib| {
            let angle = angle.unwrap_or(lib.invalid_double);
            lib.direct
                .vehicle_move_to_xy
                .bind(py)
                .call1((id, edge_id, lane_index, pos.x, pos.y, angle, keep_route, match_threshold_m))
                .map(drop)
        })
    }

    /// The factor on lane speed limits that makes a vehicle's desired speed.
    pub fn vehicle_speed_factor(&mut self, id: &str) -> Result<f64, SumoError> {
        self.with(|py, lib| lib.vehicle.bind(py).call_method1("getSpeedFactor", (id,))?.extract())
    }

    /// Set that factor (called every frame by a wandering driver, hence
    /// the direct binding).
    pub fn set_speed_factor(&mut self, id: &str, factor: f64) -> Result<(), SumoError> {
        self.with(|py, lib| lib.direct.vehicle_set_speed_factor.bind(py).call1((id, factor)).map(drop))
    }

    /// The signals' ids, each with the durations (s) of its current
    /// program's phases.
    pub fn signal_programs(&mut self) -> Result<Vec<(String, Vec<f64>)>, SumoError> {
        self.with(|py, lib| {
            let tl = lib.module.bind(py).getattr("trafficlight")?;
            let ids: Vec<String> = tl.call_method0("getIDList")?.extract()?;
            ids.into_iter()
                .map(|id| {
                    let program: String = tl.call_method1("getProgram", (id.as_str(),))?.extract()?;
                    let logics = tl.call_method1("getAllProgramLogics", (id.as_str(),))?;
                    let mut durations = Vec::new();
                    for logic in logics.try_iter()? {
                        let logic = logic?;
                        let logic_id: String = logic.getattr("programID")?.extract()?;
                        if logic_id == program {
                            for phase in logic.getattr("phases")?.try_iter()? {
                                durations.push(phase?.getattr("duration")?.extract()?);
                            }
                        }
                    }
                    Ok((id, durations))
                })
                .collect()
        })
    }

    /// Put signal `id` in phase `index` with `remaining_s` of it left.
    pub fn set_signal_phase(&mut self, id: &str, index: usize, remaining_s: f64) -> Result<(), SumoError> {
        self.with(|py, lib| {
            let tl = lib.module.bind(py).getattr("trafficlight")?;
            tl.call_method1("setPhase", (id, index))?;
            tl.call_method1("setPhaseDuration", (id, remaining_s)).map(drop)
        })
    }

    /// Hold the speed (m/s); a negative value gives control back to SUMO.
    pub fn set_speed(&mut self, id: &str, speed: f64) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("setSpeed", (id, speed))
                .map(drop)
        })
    }

    /// Change to `lane_index` and stay there for `duration` seconds.
    pub fn change_lane(
        &mut self,
        id: &str,
        lane_index: i32,
        duration: f64,
    ) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("changeLane", (id, lane_index, duration))
                .map(drop)
        })
    }

    /// SUMO's lane-change mode bit set (0 = no autonomous changes).
    pub fn set_lane_change_mode(&mut self, id: &str, mode: i32) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("setLaneChangeMode", (id, mode))
                .map(drop)
        })
    }

    /// Replace the vehicle's route; the first edge must be the one it is on.
    pub fn set_route(&mut self, id: &str, edges: &[&str]) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1("setRoute", (id, edges.to_vec()))
                .map(drop)
        })
    }

    /// The vehicle's position and the vehicles around it, read under one
    /// hold of the interpreter: the leader within `leader_distance_m`, and
    /// the nearest vehicle of each adjacent lane ahead and behind, each
    /// with its position. The outside stream reads this every frame.
    pub fn neighbourhood(&mut self, id: &str, leader_distance_m: f64) -> Result<Neighbourhood, SumoError> {
        self.with(|py, lib| {
            let d = &lib.direct;
            let position = |v: &str| -> PyResult<XY> {
                let xy: (f64, f64) = d.vehicle_get_position.bind(py).call1((v, false))?.extract()?;
                Ok(xy.into())
            };
            let placed = |v: Option<(String, f64)>| -> PyResult<Option<Nearby>> {
                v.map(|(id, gap_m)| Ok(Nearby { position: position(&id)?, id, gap_m })).transpose()
            };
            let nearest = |mode: i32| -> PyResult<Option<Nearby>> {
                let all: Vec<(String, f64)> = d.vehicle_get_neighbors.bind(py).call1((id, mode))?.extract()?;
                placed(all.into_iter().min_by(|a, b| a.1.total_cmp(&b.1)))
            };
            Ok(Neighbourhood {
                position: position(id)?,
                leader: placed(leader(py, lib, id, leader_distance_m)?)?,
                left_leader: nearest(NEIGHBOURS_LEADERS)?,
                left_follower: nearest(0)?,
                right_leader: nearest(NEIGHBOURS_RIGHT | NEIGHBOURS_LEADERS)?,
                right_follower: nearest(NEIGHBOURS_RIGHT)?,
            })
        })
    }

    /// The collisions of the last step, as SUMO saw them
    /// (`simulation.getCollisions`).
    pub fn collisions(&mut self) -> Result<Vec<Collision>, SumoError> {
        self.with(|py, lib| {
            let list = lib.simulation.bind(py).call_method0("getCollisions")?;
            let mut out = Vec::new();
            for c in list.try_iter()? {
                let c = c?;
                out.push(Collision {
                    collider: c.getattr("collider")?.extract()?,
                    victim: c.getattr("victim")?.extract()?,
                    kind: c.getattr("type")?.extract()?,
                    lane: c.getattr("lane")?.extract()?,
                    pos_m: c.getattr("pos")?.extract()?,
                    collider_speed_ms: c.getattr("colliderSpeed")?.extract()?,
                    victim_speed_ms: c.getattr("victimSpeed")?.extract()?,
                });
            }
            Ok(out)
        })
    }

    /// Number of vehicles that have departed so far (all of them, not just
    /// the last step's), via `getDepartedNumber` summed by the caller.
    pub fn departed_number(&mut self) -> Result<i64, SumoError> {
        self.with(|py, lib| {
            lib.direct.simulation_get_departed_number.bind(py).call0()?.extract()
        })
    }

    pub fn add_route(&mut self, route_id: &str, edges: &[&str]) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.route
                .bind(py)
                .call_method1("add", (route_id, edges.to_vec()))
                .map(drop)
        })
    }

    pub fn add_vehicle(&mut self, v: &VehicleSpec) -> Result<(), SumoError> {
        self.with(|py, lib| {
            lib.vehicle
                .bind(py)
                .call_method1(
                    "add",
                    (
                        v.id.as_str(),
                        v.route.as_str(),
                        v.type_id.as_str(),
                        v.depart.as_str(),
                        v.depart_lane.as_str(),
                        v.depart_pos.as_str(),
                        v.depart_speed.as_str(),
                    ),
                )
                .map(drop)
        })
    }
}

// By hand: the Python handles have nothing useful to show.
impl std::fmt::Debug for Sumo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sumo")
            .field("version", &self.lib.version_label)
            .field("env", &self.lib.root)
            .field("closed", &self.closed)
            .finish()
    }
}

impl Drop for Sumo {
    fn drop(&mut self) {
        if self.closed {
            return;
        }
        let lib = self.lib;
        // try_attach: never panic in drop, even if the interpreter is going
        // away at process exit.
        let _ = Python::try_attach(|py| lib.module.bind(py).call_method0("close").map(drop));
    }
}
