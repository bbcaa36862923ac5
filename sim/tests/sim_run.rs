//! Runs against real SUMO (the project's `.venv`): scripted maneuvers are
//! labelled where they were executed, the ego stays on the road and within
//! 0.5 m of SUMO's ego, the outside stream matches the lane geometry, two
//! runs give the same bytes, and bad inputs fail cleanly without output.
//!
//! libsumo is one simulation per process: everything is one test in
//! phases. Without `.venv` it skips, under `tests/common/require.rs`'s rule
//! (`B4C_REQUIRE_SUMO=1` makes it fail).


use anticipator::Maneuver;
use sim::run::{self, RunOptions};
use sim::sumo::python_env::PythonEnv;
use sim::Scenario;

#[path = "../../tests/common/require.rs"]
mod require;

/// The environment sim finds itself, under the one skip-or-require rule.
fn sumo_env() -> Option<PythonEnv> {
    require::or_skip(require::Need::Sumo, sim::sumo::python_env::find(&sim::sumo::python_env::Lookup::new(std::env::var_os("B4C_PYTHON_ENV"), std::env::var_os("VIRTUAL_ENV"), sim::sumo::python_env::Lookup::process_dirs())).map_err(|e| e.to_string()))
}

/// A single-lane-per-direction grid at 50 km/h: a scripted lane change is
/// impossible there, so lane changes run on a two-lane grid.
const SCRIPTED: &str = r#"
name = "scripted"
seed = 7
duration_s = 70
[network]
kind = "grid"
grid_size = 3
grid_block_m = 400
grid_lanes = 2
grid_traffic_lights = false
[traffic]
random_trips_per_hour = 0
[ego]
route = ["A0A1", "A1A2"]
start_lane = 0
start_pos_m = 20
start_speed_kmh = 40
policy = "script"
lead_time_s = 3.0
script = [
  { at_s = 8.0, action = "change_left" },
  { at_s = 20.0, action = "change_right" },
  { at_s = 22.0, action = "turn_right" },
]
"#;

static SUMO_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Must-show 4's timing: each scripted maneuver is labelled once, within
/// 0.2 s of when b4c began executing it, with nothing labelled besides.
#[test]
fn scripted_maneuvers_are_labelled_within_0_2_s() {
    let Some(env) = sumo_env() else { return };
    let _lock = SUMO_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let work = tempfile::tempdir().expect("tempdir");
    let sc = Scenario::parse(SCRIPTED, "scripted.toml").expect("scenario");
    let r = run::run(&env, &sc, &RunOptions::new(work.path())).expect("run");
    for m in [Maneuver::LChange, Maneuver::RChange, Maneuver::RTurn] {
        let want: Vec<f64> = r.intentions.iter().filter(|i| i.maneuver == m).filter_map(|i| i.executed_s).collect();
        let got: Vec<f64> = r.maneuvers.iter().filter(|g| g.maneuver == m).map(|g| g.start_s).collect();
        assert_eq!((want.len(), got.len()), (1, 1), "{m}: {:?}", r.maneuvers);
        assert!((got[0] - want[0]).abs() <= 0.2, "{m}: labelled at {} s, executed at {} s", got[0], want[0]);
    }
    assert_eq!(r.maneuvers.len(), 3, "{:?}", r.maneuvers);
    // On the road, close to the lane through the turn and after it, and
    // SUMO's ego where the body is.
    let turn = r.maneuvers.iter().find(|g| g.maneuver == Maneuver::RTurn).expect("turn");
    for (k, f) in r.frames.iter().enumerate() {
        assert!(f.lateral_m.abs() < 2.0, "off the lane at {} s: {f:?}", f.time_s);
        if k >= turn.start_frame {
            assert!(f.lateral_m.abs() < 0.6, "wide of the lane at {} s: {f:?}", f.time_s);
        }
        assert!(f.coupling_error_m <= 0.5, "SUMO {} m away at {} s", f.coupling_error_m, f.time_s);
    }
}

/// A one-lane signalised grid, no traffic: the ego drives north from A
/// stop on `C0C1` straight through `C1`, whose light is red for it from the
/// start until 27 s (then amber for the crossing street, and green for the
/// ego at 30 s: the plan netconvert writes for this layout, offset 30 s).
const RED_LIGHT: &str = r#"
name = "red-light"
seed = 1
duration_s = 45
[network]
kind = "grid"
grid_size = 5
grid_block_m = 300
grid_lanes = 1
grid_speed_kmh = 50
grid_traffic_lights = true
[traffic]
random_trips_per_hour = 0
[ego]
route = ["C0C1"]
start_lane = 0
start_pos_m = 10
start_speed_kmh = 45
policy = "script"
[ego.speed_wander]
sd_ms = 2.5
tau_s = 5.0
"#;

/// SUMO's target does not stop a `moveToXY` ego at a red light: b4c's
/// driver does. And a wandering driver's speed moves on a free road, and
/// picks up briskly, not by SUMO's one-step ramp (0.24 m/s^2).
#[test]
fn the_ego_waits_at_a_red_light_and_keeps_a_speed_of_its_own() {
    let Some(env) = sumo_env() else { return };
    let _lock = SUMO_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let work = tempfile::tempdir().expect("tempdir");
    let sc = Scenario::parse(RED_LIGHT, "red-light.toml").expect("scenario");
    let r = run::run(&env, &sc, &RunOptions::new(work.path())).expect("run");
    let entered_s = r.frames.iter().find(|f| f.lane_id.starts_with(":C1")).map(|f| f.time_s).expect("the ego crosses C1");
    assert!(entered_s >= 29.5, "entered C1 at {entered_s} s, on red");
    let stood = r.frames.iter().filter(|f| f.lane_id.starts_with("C0C1") && f.speed_ms < 0.2).count();
    assert!(stood >= 100, "stood {stood} frames before the light");
    assert!(r.summary.collisions.is_empty(), "{:?}", r.summary.collisions);
    // Before the light: the desired speed drifts.
    let free: Vec<f64> = r.frames.iter().filter(|f| f.time_s < 8.0).map(|f| f.speed_ms).collect();
    let mean = free.iter().sum::<f64>() / free.len() as f64;
    let sd = (free.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / free.len() as f64).sqrt();
    assert!(sd > 0.2, "speed sd {sd} m/s over the first 8 s");
    // After it: from a stop at a driver's pace.
    let after: Vec<&sim::record::EgoFrame> = r.frames.iter().filter(|f| f.time_s > entered_s && f.time_s < entered_s + 4.0).collect();
    let gained = after.last().map_or(0.0, |f| f.speed_ms) - after.first().map_or(0.0, |f| f.speed_ms);
    assert!(gained / 4.0 > 0.8, "{gained} m/s gained in 4 s from the light");
}

#[test]
fn simulated_runs() {
    let Some(env) = sumo_env() else { return };
    let _lock = SUMO_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let work = tempfile::tempdir().expect("tempdir");
    let sc = Scenario::parse(SCRIPTED, "scripted.toml").expect("scenario");
    let out1 = scripted_run_is_labelled_and_read_back(&env, work.path(), &sc);
    runs_are_the_same_bytes(&env, work.path(), &sc, &out1);
    bad_inputs_fail_cleanly(&env, work.path(), &sc);
}

fn opts(work: &std::path::Path, out: Option<std::path::PathBuf>) -> RunOptions {
    RunOptions { out, ..RunOptions::new(work) }
}

fn scripted_run_is_labelled_and_read_back(env: &PythonEnv, work: &std::path::Path, sc: &Scenario) -> std::path::PathBuf {
    // Phase 1: scripted maneuvers.
    let out1 = work.join("a.mcap");
    let r = run::run(env, sc, &opts(work, Some(out1.clone()))).expect("run");
    let executed = |m: Maneuver| -> Vec<f64> {
        r.intentions.iter().filter(|i| i.maneuver == m).filter_map(|i| i.executed_s).collect()
    };
    assert_eq!(executed(Maneuver::LChange), [8.0], "{:?}", r.intentions);
    assert_eq!(executed(Maneuver::RChange), [20.0], "{:?}", r.intentions);
    // Each scripted maneuver is labelled (timing: see the ignored test).
    for m in [Maneuver::LChange, Maneuver::RChange, Maneuver::RTurn] {
        assert!(r.maneuvers.iter().any(|g| g.maneuver == m && g.intention.is_some()), "{m}: {:?}", r.maneuvers);
    }
    // Intentions come first, by the lead time for the lane changes.
    for i in &r.intentions {
        if let Some(e) = i.executed_s {
            assert!(i.time_s < e, "{i:?}");
        }
    }
    // On the road, and SUMO's ego where the body is.
    for f in &r.frames {
        assert!(f.lateral_m.abs() < 2.0, "off the lane at {} s: {f:?}", f.time_s);
        assert!(f.coupling_error_m <= 0.5, "SUMO {} m away at {} s", f.coupling_error_m, f.time_s);
    }
    // The inside stream: one tracker frame per frame, mostly tracked, and
    // the cut episodes carry the same frames as the drive at their place.
    assert!(r.inside.frames.is_empty(), "the tracked frames are the drive's");
    assert_eq!(r.drive.inside.len(), r.frames.len());
    assert_eq!(r.inside.head_poses.len(), r.frames.len());
    let tracked = r.drive.inside.iter().filter(|f| f.landmarks_px.len() == 68).count();
    assert!(tracked * 10 > r.frames.len() * 8, "{tracked} of {} frames tracked", r.frames.len());
    // Every carried-out intention got a cue plan (the default profile omits
    // a cue rarely, never all of them for all three maneuvers).
    assert!(!r.inside.cue_onsets.is_empty(), "{:?}", r.inside.cue_onsets);
    for ep in &r.episodes {
        assert!(ep.inside.iter().any(|f| !f.landmarks_px.is_empty()), "{}: no face", ep.id);
    }
    // The outside stream against the network: on A0A1 (2 lanes), lane
    // numbers from the right; junction distances shrink toward A1.
    let f0 = &r.frames[50];
    assert_eq!((&*f0.lane_id, f0.lane_no, f0.total_lanes), ("A0A1_0", 1, 2), "{f0:?}");
    assert!(f0.left_lane && !f0.right_lane);
    let mid = r.frames.iter().find(|f| f.time_s > 12.5 && f.time_s < 13.0).expect("frame at 12.5 s");
    assert_eq!((mid.lane_no, mid.total_lanes), (2, 2), "{mid:?}");
    assert!(!mid.left_lane && mid.right_lane);
    let net = &r.net;
    let a1 = net.junction("A1").expect("A1").xy;
    for f in r.frames.iter().filter(|f| f.lane_id.starts_with("A0A1")).step_by(50) {
        let d = f.junction_distance_m.expect("distance to A1");
        let straight = (a1[1] - f.y_m).abs();
        assert!((d - straight).abs() < 15.0, "junction distance {d} vs {straight}: {f:?}");
        assert_eq!(f.intersection, d <= 15.0 || f.time_s < 1.0);
    }
    let read = sim::record::read_run(&out1).expect("read run");
    assert_eq!(read.drive.frame_count(), r.frames.len());
    assert_eq!(read.drive.inside, r.drive.inside);
    assert_eq!(read.episodes.len(), r.episodes.len());
    assert_eq!(read.episodes, r.episodes);
    // The ground truth in the file against the detector run afresh on the
    // file's own track (`/ego/state`): every detected maneuver labelled
    // within 0.2 s, every label a detected maneuver.
    let num = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    let track: Vec<sim::truth::detect::TrackPoint> = read
        .ego
        .iter()
        .map(|v| sim::truth::detect::TrackPoint {
            time_s: num(v, "time_s"),
            xy_m: [num(v, "x_m"), num(v, "y_m")],
            heading_rad: num(v, "heading_rad"),
            speed_ms: num(v, "speed_ms"),
        })
        .collect();
    let detected = sim::truth::detect::detect(&r.net, &track);
    let labels: Vec<(String, f64)> = read
        .ground_truth
        .iter()
        .filter(|g| g["maneuver"] != "end_action")
        .map(|g| (g["maneuver"].as_str().unwrap_or_default().to_string(), num(g, "start_s")))
        .collect();
    assert_eq!(detected.len(), 3, "{detected:?}");
    assert_eq!(labels.len(), detected.len(), "{labels:?} {detected:?}");
    for d in &detected {
        assert!(labels.iter().any(|(m, s)| m == d.maneuver.name() && (s - d.start_s).abs() <= 0.2), "{d:?} not in {labels:?}");
    }
    // The anticipator reads the file as the continuous drive.
    let drive = anticipator::episode_mcap::read_episode(&out1).expect("anticipator reads the run");
    assert_eq!(drive.outside, read.drive.outside);

    out1
}

fn runs_are_the_same_bytes(env: &PythonEnv, work: &std::path::Path, sc: &Scenario, out1: &std::path::Path) {
    // Phase 2: determinism, same bytes; also with the body stepped on the
    // run's own thread instead of its physics thread.
    let out2 = work.join("b.mcap");
    run::run(env, sc, &opts(work, Some(out2.clone()))).expect("second run");
    assert!(std::fs::read(out1).unwrap() == std::fs::read(&out2).unwrap(), "two runs differ");
    let out3 = work.join("c.mcap");
    run::run(env, sc, &RunOptions { body_thread: false, ..opts(work, Some(out3.clone())) }).expect("inline run");
    assert!(std::fs::read(out1).unwrap() == std::fs::read(&out3).unwrap(), "the body's thread changes the run");

}

fn bad_inputs_fail_cleanly(env: &PythonEnv, work: &std::path::Path, sc: &Scenario) {
    // Phase 3: bad inputs fail with a clear error and leave no file.
    let bad = work.join("bad.mcap");
    let unreachable = SCRIPTED.replace("route = [\"A0A1\", \"A1A2\"]", "route = [\"A0A1\", \"C2C1\"]");
    let sc_bad = Scenario::parse(&unreachable, "u.toml").expect("parses");
    let e = run::run(env, &sc_bad, &opts(work, Some(bad.clone()))).err().expect("unreachable route");
    assert!(e.to_string().contains("unreachable"), "{e}");
    let missing = SCRIPTED.replace("route = [\"A0A1\", \"A1A2\"]", "route = [\"nowhere\"]");
    let e = run::run(env, &Scenario::parse(&missing, "m.toml").unwrap(), &opts(work, Some(bad.clone()))).err().expect("missing edge");
    assert!(e.to_string().contains("not in the network"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let netfile = dir.path().join("empty.net.xml");
    std::fs::write(&netfile, "<net></net>\n").unwrap();
    let toml_path = dir.path().join("s.toml");
    std::fs::write(&toml_path, "[network]\nkind = \"file\"\nfile = \"nope.net.xml\"\n").unwrap();
    let e = Scenario::load(&toml_path).err().expect("missing network");
    assert!(e.to_string().contains("does not exist") && e.line == 3, "{e}");
    std::fs::write(&toml_path, "[network]\nkind = \"file\"\nfile = \"empty.net.xml\"\n").unwrap();
    let sc_empty = Scenario::load(&toml_path).expect("parses");
    let e = run::run(env, &sc_empty, &opts(work, Some(bad.clone()))).err().expect("empty network");
    assert!(e.to_string().contains("network"), "{e}");
    // A bad driver override or knob fails before SUMO starts.
    let mut o = opts(work, Some(bad.clone()));
    o.driver_overrides = vec![("distraction.no_such_key".into(), "1".into())];
    let e = run::run(env, sc, &o).err().expect("bad override");
    assert!(e.to_string().contains("no_such_key"), "{e}");
    let e = Scenario::parse(&format!("{SCRIPTED}\n[driver]\ndistraction.rate_per_min = -3\n"), "d.toml").err().expect("bad [driver]");
    assert!(e.line > 20 && e.message.contains("rate_per_min"), "{e}");
    assert!(!bad.exists());
    let leftovers: Vec<_> = std::fs::read_dir(work).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).filter(|n| n.to_string_lossy().contains(".tmp")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
