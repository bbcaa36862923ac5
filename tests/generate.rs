//! `b4c generate` and `b4c dataset` end to end, with real SUMO: bad options
//! fail cleanly; J=1 and J=2 make identical data sets; a run killed with
//! SIGKILL midway and resumed ends identical to an uninterrupted one;
//! `dataset verify` catches a corrupted and a missing file.
//!
//! One test in phases: each phase is a few worker processes on two cores,
//! and running phases side by side would only slow each other. Without the
//! project's `.venv` it skips, under `tests/common/require.rs`'s rule
//! (`B4C_REQUIRE_SUMO=1` makes it fail).

mod common;
mod common_generate;

use std::process::Command;
use std::time::{Duration, Instant};

use common::require;
use common_generate::{b4c, generate_cmd, tree};

#[test]
fn bad_options_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let bad_scenario = dir.path().join("bad.toml");
    std::fs::write(&bad_scenario, "name = \"x\"\n[ego]\npolicy = \"wild\"\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--episodes".into(), "0".into()], "--episodes"),
        (vec!["--episodes".into(), "5".into(), "--jobs".into(), "0".into()], "--jobs"),
        (vec!["--episodes".into(), "5".into(), "--set".into(), "nope=1".into()], "unknown knob"),
        (vec!["--episodes".into(), "5".into(), "--set".into(), "cue-omit-p=3".into()], "outside"),
        (vec!["--episodes".into(), "5".into(), "--shard-size".into(), "0".into()], "shard size"),
        (vec!["--episodes".into(), "5".into(), "--scenario".into(), "/nonexistent.toml".into()], "cannot read"),
        (vec!["--episodes".into(), "5".into(), "--scenario".into(), bad_scenario.display().to_string()], "bad.toml:3:"),
    ];
    for (args, want) in cases {
        let o = Command::new(b4c()).arg("generate").args(&args).arg("--out").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // Not a data set: verify says so, generate refuses to write into it.
    std::fs::create_dir_all(dir.path().join("other")).unwrap();
    std::fs::write(dir.path().join("other/file.txt"), "x").unwrap();
    let o = Command::new(b4c()).args(["dataset", "verify"]).arg(dir.path().join("other")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a b4c data set"));
    let o = Command::new(b4c()).args(["generate", "--episodes", "5", "--out"]).arg(dir.path().join("other")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("refusing"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn generation_is_deterministic_resumable_and_verified() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let n = 20;

    // Reference: one worker, uninterrupted.
    let a = tmp.path().join("a");
    let t0 = Instant::now();
    let o = generate_cmd(&a, &work, n, 1).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["made"], n);
    // The detector's check over the drives that made them: every maneuver
    // labelled, no straight episode over one.
    let gt = &summary["ground_truth"];
    assert!(gt["physical_maneuvers"].as_u64().is_some_and(|p| p >= 8), "{summary}");
    assert_eq!((gt["unlabelled_maneuvers"].as_u64(), gt["straight_overlaps"].as_u64()), (Some(0), Some(0)), "{summary}");
    eprintln!("J=1: {n} episodes in {:.1} s", t0.elapsed().as_secs_f64());
    let reference = tree(&a);
    assert_eq!(reference.keys().filter(|k| k.starts_with("episodes/")).count(), n);

    // Two workers: the same bytes, manifest included.
    let b = tmp.path().join("b");
    let o = generate_cmd(&b, &work, n, 2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tree(&b) == reference, "J=2 differs from J=1");

    // Killed midway (SIGKILL), then resumed: the same bytes again.
    let c = tmp.path().join("c");
    let mut child = generate_cmd(&c, &work, n, 2).spawn().unwrap();
    let manifest = c.join("manifest.jsonl");
    let deadline = Instant::now() + Duration::from_secs(120);
    let lines = |p: &std::path::Path| std::fs::read_to_string(p).map(|t| t.lines().count()).unwrap_or(0);
    while lines(&manifest) < 4 {
        assert!(Instant::now() < deadline, "no progress before the kill");
        assert!(child.try_wait().unwrap().is_none(), "finished before it could be killed");
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let at_kill = lines(&manifest);
    assert!(at_kill < n, "the run had finished ({at_kill} lines) before the kill");
    let o = generate_cmd(&c, &work, n, 2).output().unwrap();
    assert!(o.status.success(), "resume: {}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let resumed = summary["resumed"].as_u64().unwrap() as usize;
    let made = summary["made"].as_u64().unwrap() as usize;
    // Nothing redone, nothing duplicated.
    assert!(resumed >= 4 && resumed + made == n, "{summary}");
    assert!(tree(&c) == reference, "killed and resumed differs from uninterrupted");
    // Resuming a complete data set makes nothing.
    let o = generate_cmd(&c, &work, n, 2).output().unwrap();
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((summary["made"].as_u64(), summary["resumed"].as_u64()), (Some(0), Some(n as u64)), "{summary}");
    // Other options into the same directory are refused.
    let o = generate_cmd(&c, &work, n, 2).args(["--set", "traffic-density=0.5"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("other options"), "{}", String::from_utf8_lossy(&o.stderr));

    // verify: fine as made; then one file corrupted, one removed.
    let o = Command::new(b4c()).args(["dataset", "verify"]).arg(&a).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["verified"], n);
    let labels = r["labels"].as_object().unwrap();
    assert!(labels.len() >= 4, "{labels:?}");
    let corrupt = b.join("episodes/000003.mcap");
    let mut bytes = std::fs::read(&corrupt).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x20;
    std::fs::write(&corrupt, bytes).unwrap();
    std::fs::remove_file(b.join("episodes/000011.mcap")).unwrap();
    let o = Command::new(b4c()).args(["dataset", "verify"]).arg(&b).output().unwrap();
    assert!(!o.status.success());
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["missing"], serde_json::json!([11]), "{r}");
    assert_eq!(r["corrupt"][0][0], "episodes/000003.mcap", "{r}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing: episodes/000011.mcap") && err.contains("corrupt: episodes/000003.mcap"), "{err}");
    // And resuming repairs it: the corrupt file and the missing one are made again.
    let o = generate_cmd(&b, &work, n, 2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tree(&b) == reference, "repaired data set differs");

    // Training reads the data set directly (a couple of epochs: this checks
    // the reading path, not the model).
    let model = tmp.path().join("m.safetensors");
    let o = Command::new(b4c())
        .args(["train", "--setting", "all_new_features", "--model", "f-rnn-el", "--epochs", "2", "--data"])
        .arg(&a)
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    // Every generated episode carries the simulated inside stream, so the
    // data set has windows to train on.
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Every episode is an event; the default validation share of the
    // drives is held out; each training event comes with its prefixes,
    // classes balanced by repetition (fewer prefixes where the drawn track
    // start left an event fewer than 7 windows). The figures are this
    // seed's drives: a shard takes its fast-road straight episodes from a
    // drive of their own, so the drives, and which events validation holds
    // out with them, follow the generator (and the driver: since lane
    // changes wait for the next edge rather than run through a junction,
    // 16 and 4; since fast roads start the ego in a middle lane more often,
    // 18 and 2; since the single-lane streets have town blocks and no
    // straight event stands still, 17 and 3). The training sequences
    // follow the drawn track starts of these drives: 98, then 92 since the
    // fast roads have up to 5 lanes and keep off their edge lanes (the
    // driver's early slowing for turns leaves it at 92).
    assert_eq!((s["events"].as_u64(), s["train_events"].as_u64(), s["validation_events"].as_u64()), (Some(20), Some(17), Some(3)), "{s}");
    assert_eq!((s["episodes_without_windows"].as_u64(), s["train_sequences"].as_u64()), (Some(0), Some(92)), "{s}");
    assert!(s["validation"]["f1"].as_f64().is_some_and(|f| (0.0..=1.0).contains(&f)), "{s}");
    assert!(model.is_file());
}
