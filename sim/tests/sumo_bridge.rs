//! The SUMO bridge against real SUMO (libsumo and the `sumo`/`netgenerate`
//! programs from the project's `.venv`); no mocks.
//!
//! libsumo is one simulation per process, so everything that starts SUMO is
//! one test function run in phases, and the phases hold `SUMO_LOCK` so that
//! a test added later cannot overlap it. (This file is its own test binary,
//! hence its own process; the crate's unit tests never start SUMO.)
//!
//! Without `.venv` the SUMO tests skip, under `tests/common/require.rs`'s
//! rule (`B4C_REQUIRE_SUMO=1` makes them fail).

use std::fs;
use std::path::Path;
use std::sync::Mutex;

use sim::sumo::python_env::{self, Lookup, PythonEnv};
use sim::sumo::{LonLat, Preflight, Sumo, SumoError, SumoTools, VehicleSpec, LIBSUMO_VERSION, XY};

static SUMO_LOCK: Mutex<()> = Mutex::new(());

#[path = "../../tests/common/require.rs"]
mod require;

/// The environment sim finds itself, under the one skip-or-require rule.
fn sumo_env() -> Option<PythonEnv> {
    require::or_skip(require::Need::Sumo, python_env::find(&Lookup::new(std::env::var_os("B4C_PYTHON_ENV"), std::env::var_os("VIRTUAL_ENV"), Lookup::process_dirs())).map_err(|e| e.to_string()))
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// A 3x3 grid of 100 m, two lanes each way, and two vehicles on A0→A1→A2.
fn make_scenario(tools: &SumoTools, dir: &Path) -> (String, String) {
    let net = dir.join("grid.net.xml");
    let out = tools
        .command(tools.netgenerate())
        .args([
            "--grid",
            "--grid.number=3",
            "--default.lanenumber",
            "2",
            "-o",
        ])
        .arg(&net)
        .output()
        .expect("run netgenerate");
    assert!(
        out.status.success(),
        "netgenerate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let routes = dir.join("cars.rou.xml");
    fs::write(
        &routes,
        r#"<routes>
    <route id="north" edges="A0A1 A1A2"/>
    <vehicle id="car0" route="north" depart="0" departSpeed="max"/>
    <vehicle id="car1" route="north" depart="0.4" departLane="1"/>
</routes>
"#,
    )
    .expect("write routes");
    (net.display().to_string(), routes.display().to_string())
}

#[test]
fn requirements_pin_the_libsumo_the_bridge_checks() {
    let req = Path::new(env!("CARGO_MANIFEST_DIR")).join("../requirements.txt");
    let text = fs::read_to_string(&req).expect("read requirements.txt");
    for pkg in ["libsumo", "eclipse-sumo"] {
        let line = format!("{pkg}=={LIBSUMO_VERSION}");
        assert!(
            text.lines().any(|l| l.trim() == line),
            "{} must pin {line}",
            req.display()
        );
    }
}

#[test]
fn start_without_tools_is_an_error_not_a_panic() {
    let env = PythonEnv {
        root: "/nonexistent/venv".into(),
        site_packages: "/nonexistent/venv/lib/python3.11/site-packages".into(),
        python_version: Some((3, 11)),
        include_system_site_packages: false,
        source: python_env::EnvSource::B4cPythonEnv,
    };
    let _lock = SUMO_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let err = Sumo::start(&env, &["-n", "x.net.xml"]).expect_err("must fail");
    assert!(matches!(err, SumoError::ToolMissing { .. }), "{err}");
    assert!(err.to_string().contains("run `make setup`"), "{err}");
}

#[test]
fn sumo_runs_in_process() {
    let Some(env) = sumo_env() else { return };
    let _lock = SUMO_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let tools = SumoTools::locate(&env).expect("eclipse-sumo in the venv");
    for tool in [tools.netconvert(), tools.duarouter(), tools.random_trips()] {
        assert!(tool.is_file(), "{} missing", tool.display());
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let (net, routes) = make_scenario(&tools, dir.path());

    bad_inputs_are_errors_and_the_process_survives(&env, dir.path(), &net);
    let args = run_args(&net, &routes);
    let mut sumo = Sumo::start(&env, &args).expect("start SUMO");
    a_real_run_moves_and_sees_neighbours(&env, &args, &mut sumo);
    network_and_control_calls(&mut sumo);
    sumo.close().expect("close");
    restarts_in_the_same_process(&env, &args);
}

fn bad_inputs_are_errors_and_the_process_survives(env: &PythonEnv, dir: &Path, net: &str) {
    // Phase 1: bad inputs are errors with SUMO's message, and the process
    // survives them.
    let missing = dir.join("missing.net.xml").display().to_string();
    let err = Sumo::start(env, &["-n", missing.as_str()]).expect_err("missing net");
    assert!(matches!(err, SumoError::Rejected { .. }), "{err}");
    assert!(err.to_string().contains("is not accessible"), "{err}");
    assert!(!err.to_string().contains('\n'));

    // In-process, libsumo only says "Process Error" for the same mistake:
    // why the dry run exists. It is an Err, not an abort.
    let err = Sumo::start_with(env, &["-n", missing.as_str()], Preflight::Skip)
        .expect_err("missing net in-process");
    assert!(matches!(err, SumoError::TraCI { .. }), "{err}");

    // An empty network makes SUMO 1.28 segfault; in the child, not here.
    let empty = dir.join("empty.net.xml");
    fs::write(&empty, "<net></net>\n").expect("write");
    let empty = empty.display().to_string();
    let err = Sumo::start(env, &["-n", empty.as_str()]).expect_err("empty net");
    assert!(err.to_string().contains("crashed"), "{err}");

    let bad_routes = dir.join("bad.rou.xml");
    fs::write(
        &bad_routes,
        r#"<routes><route id="r" edges="nope"/><vehicle id="v" route="r" depart="0"/></routes>"#,
    )
    .expect("write");
    let bad_routes = bad_routes.display().to_string();
    let err = Sumo::start(env, &["-n", net, "-r", bad_routes.as_str()])
        .expect_err("bad routes");
    assert!(
        err.to_string()
            .contains("The edge 'nope' within the route 'r' is not known"),
        "{err}"
    );

}

/// A real run at 0.04 s steps.
fn run_args(net: &str, routes: &str) -> Vec<String> {
    strings(&[
        "-n",
        &net,
        "-r",
        &routes,
        "--step-length",
        "0.04",
        "--no-step-log",
        "--seed",
        "1",
    ])
}

fn a_real_run_moves_and_sees_neighbours(env: &PythonEnv, args: &[String], sumo: &mut Sumo) {
    assert_eq!(sumo.version_label(), format!("SUMO {LIBSUMO_VERSION}"));
    assert!(
        matches!(Sumo::start(env, args), Err(SumoError::AlreadyRunning)),
        "a second instance must be refused"
    );
    assert_eq!(sumo.time().unwrap(), 0.0);
    assert!((sumo.delta_t().unwrap() - 0.04).abs() < 1e-12);

    sumo.step().unwrap();
    let start = sumo.vehicle_position("car0").expect("car0 departed at 0");
    for _ in 1..100 {
        sumo.step().unwrap();
    }
    assert!((sumo.time().unwrap() - 4.0).abs() < 1e-9);
    let mut ids = sumo.vehicle_ids().unwrap();
    ids.sort();
    assert_eq!(ids, ["car0", "car1"]);
    let now = sumo.vehicle_position("car0").unwrap();
    let moved = ((now.x - start.x).powi(2) + (now.y - start.y).powi(2)).sqrt();
    assert!(moved > 10.0, "car0 moved only {moved} m");
    assert!(sumo.vehicle_speed("car0").unwrap() > 1.0);
    assert!(sumo.vehicle_position("car1").unwrap().y > 0.0);
    // North on the grid's x = 0 column: heading 0 degrees.
    assert!(sumo.vehicle_angle("car0").unwrap().abs() < 1.0);
    assert_eq!(sumo.vehicle_road_id("car0").unwrap(), "A0A1");
    assert_eq!(sumo.vehicle_lane_index("car1").unwrap(), 1);
    assert_eq!(sumo.vehicle_lane_id("car1").unwrap(), "A0A1_1");
    // Sides as the driver sees them: car1, on lane 1 behind car0 on lane
    // 0 (SUMO numbers lanes from the right), is car0's left follower, and
    // car0 is car1's right leader.
    assert_eq!(sumo.vehicle_lane_index("car0").unwrap(), 0);
    let around0 = sumo.neighbourhood("car0", 150.0).unwrap();
    assert_eq!(around0.left_follower.as_ref().map(|n| n.id.as_str()), Some("car1"), "{around0:?}");
    assert!(around0.right_follower.is_none() && around0.right_leader.is_none() && around0.left_leader.is_none(), "{around0:?}");
    let around1 = sumo.neighbourhood("car1", 150.0).unwrap();
    assert_eq!(around1.right_leader.as_ref().map(|n| n.id.as_str()), Some("car0"), "{around1:?}");
    assert!(around1.left_follower.is_none() && around1.left_leader.is_none(), "{around1:?}");

}

fn network_and_control_calls(sumo: &mut Sumo) {
    // Phase 3: the network and the control calls.
    assert_eq!(sumo.edge_lane_count("A0A1").unwrap(), 2);
    let shape = sumo.lane_shape("A0A1_0").unwrap();
    assert!(shape.len() >= 2, "{shape:?}");
    assert!(sumo.lane_length("A0A1_0").unwrap() > 50.0);
    let (lo, hi) = sumo.net_boundary().unwrap();
    assert!(
        hi.x - lo.x >= 200.0 && hi.y - lo.y >= 200.0,
        "{lo:?} {hi:?}"
    );
    // No projection in a generated grid: geo conversion is the identity.
    let geo = sumo.xy_to_lon_lat(XY { x: 10.0, y: 20.0 }).unwrap();
    assert_eq!(
        geo,
        LonLat {
            lon: 10.0,
            lat: 20.0
        }
    );
    assert_eq!(sumo.lon_lat_to_xy(geo).unwrap(), XY { x: 10.0, y: 20.0 });

    sumo.add_route("east", &["A0B0", "B0C0"]).unwrap();
    let mut ego = VehicleSpec::new("ego", "east");
    ego.depart_speed = "max".into();
    sumo.add_vehicle(&ego).unwrap();
    sumo.step().unwrap();
    assert!(sumo.vehicle_ids().unwrap().contains(&"ego".to_string()));
    sumo.set_lane_change_mode("ego", 0).unwrap();
    sumo.change_lane("ego", 1, 2.0).unwrap();
    // setSpeed brakes within the car's deceleration: give it 3 s.
    sumo.set_speed("ego", 5.0).unwrap();
    for _ in 0..75 {
        sumo.step().unwrap();
    }
    assert!((sumo.vehicle_speed("ego").unwrap() - 5.0).abs() < 0.01);
    // moveToXY teleports (SUMO then reports the implied speed, and warns).
    sumo.move_to_xy("ego", "A0B0", 0, XY { x: 60.0, y: -4.8 }, Some(90.0), 1, 100.0)
        .unwrap();
    sumo.step().unwrap();
    let ego_at = sumo.vehicle_position("ego").unwrap();
    assert!((ego_at.x - 60.0).abs() < 1.0, "{ego_at:?}");

    // SUMO's command errors come back with its message; the run goes on.
    let err = sumo.vehicle_speed("nobody").expect_err("unknown vehicle");
    assert_eq!(
        err,
        SumoError::TraCI {
            message: "Vehicle 'nobody' is not known.".into()
        }
    );
    let err = sumo.edge_lane_count("nowhere").expect_err("unknown edge");
    assert!(matches!(err, SumoError::TraCI { .. }), "{err}");
    sumo.step().unwrap();

}

fn restarts_in_the_same_process(env: &PythonEnv, args: &[String]) {
    // Phase 4: after close, one more start in the same process works.
    let mut again = Sumo::start(env, args).expect("restart after close");
    again.step().unwrap();
    assert!((again.time().unwrap() - 0.04).abs() < 1e-9);
    drop(again); // closes
    let again = Sumo::start_with(env, args, Preflight::Skip).expect("start after drop");
    again.close().expect("close");
}
