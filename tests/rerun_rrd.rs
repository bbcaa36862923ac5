//! `b4c run --rerun`: a short real simulation (SUMO from the project's
//! `.venv`) written as a Rerun recording, opened with Rerun's own reader
//! (the pinned `rerun-sdk` in `.venv`), which must find every entity path
//! the README lists, each with its archetype, and nothing unlisted; all on
//! the one `sim_time` timeline, with as many rows as the drive has frames
//! and windows. `--spawn` starts the viewer it finds, and says so plainly
//! when there is none.
//!
//! Without `.venv` (or without rerun-sdk 0.36 in it) the test skips, under
//! `tests/common/require.rs`'s rule (`B4C_REQUIRE_SUMO=1` makes it fail).

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use common::{b4c, require, stderr, stdout, GRID_SCENARIO as SCENARIO};


/// Reads an .rrd with rerun-sdk and prints, per entity: archetypes, rows,
/// static or not, timelines, and the scalar values (first per row).
const READER: &str = r#"
import json, sys
from rerun.experimental import RrdReader
out = {}
for c in RrdReader(sys.argv[1]).stream().to_chunks():
    rb = c.to_record_batch()
    e = out.setdefault(c.entity_path, {"archetypes": [], "rows": 0, "static": False, "timelines": [], "scalars": []})
    e["rows"] += c.num_rows
    e["static"] = e["static"] or c.is_static
    e["timelines"] = sorted(set(e["timelines"]) | set(c.timeline_names))
    for name in rb.schema.names:
        if ":" in name:
            arch = name.split(":")[0]
            if arch not in e["archetypes"]:
                e["archetypes"].append(arch)
        if name == "Scalars:scalars":
            e["scalars"] += [v[0] if v else None for v in rb.column(name).to_pylist()]
print(json.dumps(out))
"#;

/// The README's entity-path table: `path -> archetype`.
fn readme_entities() -> BTreeMap<String, String> {
    let readme = include_str!("../README.md");
    let start = readme.find("#### Rerun entity paths").expect("README has a `#### Rerun entity paths` section");
    let mut out = BTreeMap::new();
    for line in readme[start..].lines().skip(1) {
        if line.starts_with('#') {
            break;
        }
        let Some(rest) = line.strip_prefix("| `") else { continue };
        let mut cells = rest.split('|');
        let path = cells.next().unwrap_or("").trim().trim_end_matches('`').to_string();
        let arch = cells.next().unwrap_or("").trim().trim_matches('`').to_string();
        out.insert(path, arch);
    }
    assert!(out.len() >= 20, "the README lists only {} entity paths: {out:?}", out.len());
    out
}

fn read_rrd(py: &Path, file: &Path) -> serde_json::Value {
    let o = Command::new(py).arg("-c").arg(READER).arg(file).output().expect("python runs");
    assert!(o.status.success(), "rerun-sdk could not read {}: {}", file.display(), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("reader prints JSON")
}

fn summary_json(o: &std::process::Output) -> serde_json::Value {
    let out = stdout(o);
    let start = out.find('{').unwrap_or_else(|| panic!("no JSON in {out:?}"));
    serde_json::from_str(&out[start..]).expect("the summary is JSON")
}

#[test]
fn run_writes_a_rerun_recording_the_sdk_reads() {
    let Some(py) = require::sumo_python_with("rerun-sdk", "0.36.") else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = dir.path().join("rerun-test.toml");
    std::fs::write(&scenario, SCENARIO).expect("write scenario");
    let work = dir.path().join("work");
    let rrd = dir.path().join("out").join("run.rrd");
    // A stand-in viewer that records how it was called.
    let called = dir.path().join("viewer-args.txt");
    let viewer = dir.path().join("fake-rerun");
    std::fs::write(&viewer, format!("#!/bin/sh\necho \"$@\" > {}\n", called.display())).expect("viewer");
    Command::new("chmod").arg("+x").arg(&viewer).status().expect("chmod");

    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .arg("--work-dir")
        .arg(&work)
        .arg("--rerun")
        .arg(&rrd)
        .arg("--spawn")
        .env("B4C_RERUN_VIEWER", &viewer)
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "b4c run failed: {}", stderr(&o));
    let summary = summary_json(&o);
    let rr = &summary["rerun"];
    let frames = rr["frames"].as_u64().expect("frames");
    let windows = rr["anticipator_windows"].as_u64().expect("windows");
    assert_eq!(frames, 751, "30 s at 25 Hz, both ends: {rr}");
    assert_eq!(windows, (frames - 1) / 20, "one window per 0.8 s: {rr}");
    assert!(rrd.is_file(), "no {}", rrd.display());
    let leftovers: Vec<_> = std::fs::read_dir(rrd.parent().expect("dir")).expect("ls").flatten().filter(|e| e.path() != rrd).collect();
    assert!(leftovers.is_empty(), "temporary files left beside the recording: {leftovers:?}");

    // --spawn ran the viewer on the file, after it was complete.
    let mut waited = 0;
    while !called.exists() && waited < 50 {
        std::thread::sleep(std::time::Duration::from_millis(100));
        waited += 1;
    }
    let args = std::fs::read_to_string(&called).expect("the viewer was spawned");
    assert_eq!(args.trim(), rrd.display().to_string());
    assert!(stderr(&o).contains("spawned"), "{}", stderr(&o));

    let got = read_rrd(&py, &rrd);
    let got = got.as_object().expect("entities");
    let want = readme_entities();
    for (path, arch) in &want {
        let e = got.get(&format!("/{path}")).unwrap_or_else(|| panic!("{path} (README) is not in the recording; it has {:?}", got.keys()));
        let archs: Vec<&str> = e["archetypes"].as_array().expect("list").iter().filter_map(|a| a.as_str()).collect();
        assert!(archs.contains(&arch.as_str()), "{path}: README says {arch}, the file has {archs:?}");
    }
    for path in got.keys() {
        let p = path.trim_start_matches('/');
        assert!(p == "__properties" || want.contains_key(p), "{path} is in the recording but not in the README");
    }
    // One timeline: simulated time, nothing from the wall clock.
    for (path, e) in got {
        if e["static"] == false {
            assert_eq!(e["timelines"], serde_json::json!(["sim_time"]), "{path}");
        }
    }
    let rows = |p: &str| got[p]["rows"].as_u64().unwrap_or(0);
    assert_eq!(rows("/world/ego"), frames);
    assert_eq!(rows("/series/outside/speed_kmh"), frames);
    assert_eq!(rows("/cabin/camera_px/landmarks"), frames);
    assert_eq!(rows("/series/anticipator/threshold"), windows);
    // The model's class probabilities: one per window each, in [0, 1],
    // and with the padding output left out they add up to at most 1.
    let classes = ["end_action", "lchange", "rchange", "lturn", "rturn"];
    let series: Vec<Vec<f64>> = classes
        .iter()
        .map(|c| {
            let v = &got[&format!("/series/anticipator/p_{c}")]["scalars"];
            v.as_array().expect("scalars").iter().map(|x| x.as_f64().expect("a number")).collect()
        })
        .collect();
    for (c, s) in classes.iter().zip(&series) {
        assert_eq!(s.len() as u64, windows, "{c}");
        assert!(s.iter().all(|p| (0.0..=1.0).contains(p)), "{c}: {s:?}");
    }
    for w in 0..windows as usize {
        let total: f64 = series.iter().map(|s| s[w]).sum();
        assert!(total <= 1.0 + 1e-4, "window {w}: class probabilities add up to {total}");
    }
    // Speeds as the outside stream has them (km/h, a car in a city grid).
    let speeds = got["/series/outside/speed_kmh"]["scalars"].as_array().expect("speeds");
    assert!(speeds.iter().filter_map(|v| v.as_f64()).all(|v| (0.0..80.0).contains(&v)));
    // Every ground-truth maneuver and sampled straight event is marked.
    let m = &summary["maneuvers"];
    let events: u64 = ["lchange", "rchange", "lturn", "rturn", "end_action"].iter().map(|k| m[k].as_u64().unwrap_or(0)).sum();
    assert!(m["lchange"].as_u64().unwrap_or(0) >= 1, "the scripted change left is labelled: {m}");
    assert_eq!(rows("/events/ground_truth"), events);
    assert_eq!(rows("/world/markers/ground_truth_m"), events);
    assert_eq!(rows("/events/intentions"), summary["intentions"].as_u64().expect("intentions"));
}

#[test]
fn spawn_without_a_viewer_and_bad_paths_fail_cleanly() {
    if require::sumo_python_with("rerun-sdk", "0.36.").is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = dir.path().join("rerun-test.toml");
    std::fs::write(&scenario, SCENARIO).expect("write scenario");
    let work = dir.path().join("work");
    let rrd = dir.path().join("run.rrd");
    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .args(["--duration-s", "3", "--spawn", "--rerun"])
        .arg(&rrd)
        .arg("--work-dir")
        .arg(&work)
        .env("B4C_RERUN_VIEWER", dir.path().join("no-such-viewer"))
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "a missing viewer is not a failure: {}", stderr(&o));
    assert!(stderr(&o).contains("no Rerun viewer found"), "{}", stderr(&o));
    assert!(rrd.is_file());

    // --spawn needs --rerun.
    let o = b4c().args(["run", "--spawn"]).output().expect("b4c runs");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--rerun"), "{}", stderr(&o));

    // A recording path under a regular file: an error naming it, no panic.
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "x").expect("write");
    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .args(["--duration-s", "2", "--rerun"])
        .arg(blocker.join("run.rrd"))
        .arg("--work-dir")
        .arg(&work)
        .output()
        .expect("b4c runs");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("a-file"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}
