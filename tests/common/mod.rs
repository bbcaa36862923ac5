//! Shared by the end-to-end tests: the binary, its output, a short
//! scenario, and (in `require`) the one skip-or-require rule for the data,
//! SUMO and Ray.
#![allow(dead_code)]

pub mod require;

use std::process::{Command, Output};

pub fn b4c() -> Command {
    Command::new(env!("CARGO_BIN_EXE_b4c"))
}

pub fn run(args: &[&str]) -> Output {
    b4c().args(args).output().expect("the b4c binary runs")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The one JSON line a command printed.
pub fn json_line(o: &Output) -> serde_json::Value {
    let out = stdout(o);
    let line = out.lines().find(|l| l.starts_with('{')).unwrap_or_else(|| panic!("no JSON line in {out:?}"));
    serde_json::from_str(line).expect("valid JSON")
}

/// A 30 s drive on a two-lane grid with two scripted lane changes, so it
/// has ground truth and intentions: the end-to-end tests' short real run.
pub const GRID_SCENARIO: &str = r#"
name = "grid-test"
seed = 7
duration_s = 30
[network]
kind = "grid"
grid_size = 3
grid_block_m = 400
grid_lanes = 2
grid_traffic_lights = false
[traffic]
random_trips_per_hour = 600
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
]
"#;
