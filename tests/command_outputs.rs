//! The commands that print or write a report, end to end on small inputs:
//! `eval --params/--episodes/--run`, `features extract`, `calibrate`,
//! `realism` and every `bench` subcommand. Each output is valid JSON with
//! the keys its README section documents, and its figures agree with each
//! other and with what another command says about the same input (the
//! episodes' labels, the shipped model's own scores), so a wrong count or a
//! dropped field fails here. Kept cheap for CI: a 10-episode data set, a
//! 30 s drive, two epochs, two folds.

mod common;
use common::*;

use std::path::Path;

use serde_json::Value;

fn f64_of(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

fn u64_of(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} is not a count in {v}"))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

/// `b4c eval`'s online scoring report: the documented keys, and the macro
/// figures made from the per-class ones as the paper makes them.
fn check_episode_report(j: &Value) {
    for key in ["episodes", "events", "pr", "re", "f1", "ttm_s", "fpp", "pr_micro", "re_micro", "per_class", "too_short", "other_class", "threshold", "model", "source"] {
        assert!(j.get(key).is_some(), "no {key} in {j}");
    }
    assert_eq!(u64_of(j, "events") + u64_of(j, "too_short") + u64_of(j, "other_class"), u64_of(j, "episodes"), "{j}");
    let per_class = j["per_class"].as_array().expect("per_class");
    let classes: Vec<&str> = per_class.iter().map(|c| c["maneuver"].as_str().expect("maneuver")).collect();
    assert_eq!(classes, ["lchange", "rchange", "lturn", "rturn"], "{j}");
    for c in per_class {
        let (predicted, right) = (u64_of(c, "predicted"), u64_of(c, "true_predictions"));
        assert!(right <= predicted && right <= u64_of(c, "actual"), "{c}");
        if predicted > 0 {
            assert!(close(f64_of(c, "precision"), right as f64 / predicted as f64), "{c}");
        }
        if u64_of(c, "actual") > 0 {
            assert!(close(f64_of(c, "recall"), right as f64 / u64_of(c, "actual") as f64), "{c}");
        }
    }
    let mean = |key: &str| per_class.iter().map(|c| f64_of(c, key)).sum::<f64>() / per_class.len() as f64;
    assert!(close(f64_of(j, "pr"), mean("precision")), "macro precision: {j}");
    assert!(close(f64_of(j, "re"), mean("recall")), "macro recall: {j}");
    let (pr, re) = (f64_of(j, "pr"), f64_of(j, "re"));
    let f1 = if pr + re > 0.0 { 2.0 * pr * re / (pr + re) } else { 0.0 };
    assert!(close(f64_of(j, "f1"), f1), "f1 from the macro figures: {j}");
}

/// The maneuver counts of per_class, by name, with the straight events the
/// rest.
fn actual_counts(j: &Value) -> Vec<(String, u64)> {
    let mut out: Vec<(String, u64)> = j["per_class"]
        .as_array()
        .expect("per_class")
        .iter()
        .map(|c| (c["maneuver"].as_str().expect("maneuver").to_string(), u64_of(c, "actual")))
        .filter(|(_, n)| *n > 0)
        .collect();
    let maneuvers: u64 = out.iter().map(|(_, n)| n).sum();
    out.push(("end_action".into(), u64_of(j, "events") - maneuvers));
    out.sort();
    out
}

#[test]
fn eval_params_scores_every_real_event_online() {
    let Some(data) = require::real_data() else { return };
    let o = run(&["eval", "--params", data.join("params").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    check_episode_report(&j);
    // 594 events, 33 shorter than a window (as `b4c split` counts them).
    assert_eq!((u64_of(&j, "episodes"), u64_of(&j, "events"), u64_of(&j, "too_short")), (594, 561, 33), "{j}");
    let counts = actual_counts(&j);
    let want: Vec<(String, u64)> = [("end_action", 226), ("lchange", 118), ("lturn", 58), ("rchange", 112), ("rturn", 47)].map(|(c, n)| (c.to_string(), n)).into();
    assert_eq!(counts, want, "{j}");
    // The shipped model at its own threshold (f32 0.8).
    assert_eq!(f64_of(&j, "threshold"), f64::from(0.8f32), "{j}");
    assert!(j["model"].as_str().is_some_and(|m| m.ends_with("anticipator/models/f-rnn-el.safetensors")), "{j}");
    // Its figure on the real events through our extractor (what the README
    // reports); a change in the extractor or the online path moves it.
    assert!((f64_of(&j, "f1") - 0.7599754334813914).abs() < 1e-9, "{j}");
}

#[test]
fn features_extract_writes_one_line_per_event_in_each_layout() {
    let Some(data) = require::real_data() else { return };
    let params = data.join("params");
    let tmp = tempfile::tempdir().unwrap();
    // One layout to a file, the other to standard output (`--out -`, the
    // default): both ways of writing, for two extractions' cost.
    let file = tmp.path().join("head-pose16.jsonl");
    let o = run(&["features", "extract", "--params", params.to_str().unwrap(), "--out", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty(), "with --out FILE nothing goes to stdout");
    let head_pose16 = std::fs::read_to_string(&file).unwrap();
    let o = run(&["features", "extract", "--params", params.to_str().unwrap(), "--layout", "face13"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let face13 = stdout(&o);
    let mut events = Vec::new();
    for (text, name, dims) in [(&head_pose16, "head_pose16", 16), (&face13, "face13", 13)] {
        let lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"))).collect();
        assert_eq!(lines.len(), 594, "{name}: one line per event");
        let mut empty = 0;
        for l in &lines {
            for key in ["event", "maneuver", "layout", "features"] {
                assert!(l.get(key).is_some(), "{name}: no {key} in {l}");
            }
            assert_eq!(l["layout"], name);
            let windows = l["features"].as_array().unwrap();
            empty += usize::from(windows.is_empty());
            assert!(windows.iter().all(|w| w.as_array().is_some_and(|w| w.len() == dims)), "{name}: {}", l["event"]);
        }
        // The same 33 events as eval's too_short have no full window.
        assert_eq!(empty, 33, "{name}");
        assert_eq!(lines.iter().filter(|l| l["maneuver"] == "lchange").count(), 124, "{name}");
        events.push(lines.iter().map(|l| (l["event"].clone(), l["features"].as_array().unwrap().len())).collect::<Vec<_>>());
    }
    // The layouts differ in dimensions, not in events or windows.
    assert_eq!(events[0], events[1]);
}

#[test]
fn calibrate_reproduces_the_committed_profile_and_reports_its_numbers() {
    let Some(data) = require::real_data() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let (profile, report) = (tmp.path().join("profile.toml"), tmp.path().join("report.json"));
    let population = tmp.path().join("population.toml");
    let o = run(&[
        "calibrate", "--params", data.join("params").to_str().unwrap(), "--out", profile.to_str().unwrap(), "--report", report.to_str().unwrap(),
        "--population-out", population.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The committed default is this command's output: only the line naming
    // the command differs.
    let committed = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/drivers/default.toml")).unwrap();
    let written = std::fs::read_to_string(&profile).unwrap();
    let differing: Vec<(&str, &str)> = written.lines().zip(committed.lines()).filter(|(a, b)| a != b).collect();
    assert_eq!(written.lines().count(), committed.lines().count());
    assert_eq!(differing.len(), 1, "{differing:?}");
    let command = format!("--out {} --report {} --population-out {}", profile.display(), report.display(), population.display());
    assert!(differing[0].0.starts_with("#   b4c calibrate --params ") && differing[0].0.ends_with(&command), "{differing:?}");
    // So is the committed population.
    let committed = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/drivers/default.population.toml")).unwrap();
    let written = std::fs::read_to_string(&population).unwrap();
    let differing: Vec<(&str, &str)> = written.lines().zip(committed.lines()).filter(|(a, b)| a != b).collect();
    assert_eq!(written.lines().count(), committed.lines().count());
    assert_eq!(differing.len(), 1, "{differing:?}");
    assert!(differing[0].0.starts_with("#   b4c calibrate --params ") && differing[0].0.ends_with(&command), "{differing:?}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).expect("the report is JSON");
    assert_eq!((u64_of(&r, "episodes"), u64_of(&r, "tracked_frames")), (594, 77862), "{r}");
    for key in ["face_width_px", "rest_euler_rad", "pivot_behind_m", "lchange", "rchange", "lturn", "rturn", "distraction_per_min", "likelihood"] {
        assert!(r.get(key).is_some(), "no {key} in the report");
    }
    let width = &r["face_width_px"];
    assert_eq!(u64_of(width, "n"), 77862);
    assert!(f64_of(width, "p05") <= f64_of(width, "median") && f64_of(width, "median") <= f64_of(width, "p95"), "{width}");
    // The data's conventions, as the sim's head model assumes them: the
    // driver rests turned toward the camera, about 0.32 rad of yaw.
    let rest_yaw_rad = r["rest_euler_rad"][1].as_f64().expect("rest yaw");
    assert!((rest_yaw_rad - 0.32308986410949997).abs() < 1e-9, "{}", r["rest_euler_rad"]);
}

#[test]
fn bench_train_times_each_epoch_of_all_fold_1() {
    let Some(data) = require::real_data() else { return };
    let o = run(&["bench", "train", "--folds", data.join("folds").to_str().unwrap(), "--epochs", "2", "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["bench"], "train");
    assert_eq!((j["model"].as_str(), j["setting"].as_str()), (Some("f-rnn-el"), Some("all")), "{j}");
    assert_eq!((u64_of(&j, "fold"), u64_of(&j, "sequences"), u64_of(&j, "steps")), (1, 1888, 7), "{j}");
    assert_eq!((u64_of(&j, "epochs"), u64_of(&j, "threads")), (2, 1), "{j}");
    // Two epochs: the first timed apart, one steady one (its own median and
    // minimum), and both inside the total.
    assert_eq!(f64_of(&j, "epoch_ms_median"), f64_of(&j, "epoch_ms_min"), "{j}");
    let epochs_ms = f64_of(&j, "epoch_ms_first") + f64_of(&j, "epoch_ms_median");
    assert!(epochs_ms > 0.0 && epochs_ms <= f64_of(&j, "train_s_total") * 1e3 + 1e-6, "{j}");
    let rss = f64_of(&j, "peak_rss_mib");
    assert!(rss > 1.0 && rss < 4096.0, "{j}");
    assert!(j.get("load_average_1m").is_some() && j.get("cpu_ms_per_epoch").is_some(), "{j}");
}

#[test]
fn bench_baselines_prints_one_line_per_baseline_with_its_candidates() {
    let Some(data) = require::real_data() else { return };
    let o = run(&["bench", "baselines", "--folds", data.join("folds").to_str().unwrap(), "--baselines", "chance,hmm-e"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"))).collect();
    let models: Vec<&str> = lines.iter().map(|l| l["model"].as_str().expect("model")).collect();
    assert_eq!(models, ["chance", "hmm-e"]);
    let candidates: Vec<Vec<&str>> =
        lines.iter().map(|l| l["candidates"].as_array().expect("candidates").iter().map(|c| c["candidate"].as_str().expect("candidate")).collect()).collect();
    // hmm-e cross-validates over its hidden-state counts.
    assert_eq!(candidates, [vec!["-"], vec!["2 states", "3 states", "4 states"]]);
    for l in &lines {
        assert_eq!((l["bench"].as_str(), l["setting"].as_str(), l["fold"].as_u64(), l["train_sequences"].as_u64()), (Some("baseline_train"), Some("all"), Some(1), Some(1888)), "{l}");
        let sum: f64 = l["candidates"].as_array().unwrap().iter().map(|c| f64_of(c, "train_s")).sum();
        assert!(close(f64_of(l, "total_train_s"), sum), "the total is its candidates' sum: {l}");
    }
}

#[test]
fn eval_run_scores_the_episodes_cut_from_a_drive() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("grid-test.toml");
    std::fs::write(&scenario, GRID_SCENARIO).unwrap();
    let recording = tmp.path().join("run.mcap");
    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&recording)
        .arg("--work-dir")
        .arg(tmp.path().join("work"))
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["eval", "--run", recording.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    check_episode_report(&j);
    // The scenario scripts one change to each side, and both are episodes.
    let want: Vec<(String, u64)> = [("end_action", 0), ("lchange", 1), ("rchange", 1)].map(|(c, n)| (c.to_string(), n)).into();
    assert_eq!(actual_counts(&j), want, "{j}");
    assert_eq!(j["source"].as_str(), recording.to_str(), "{j}");
}

/// One 10-episode data set serves `eval --episodes`, `realism` and the
/// labels they are checked against (phases of one test: CI has two cores).
#[test]
fn synthetic_episodes_through_eval_and_realism() {
    let Some(data) = require::real_data() else { return };
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let o = b4c()
        .args(["generate", "--episodes", "10", "--jobs", "2", "--shard-size", "5", "--seed", "11", "--out"])
        .arg(&ds)
        .arg("--work-dir")
        .arg(tmp.path().join("work"))
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "{}", stderr(&o));
    let o = b4c().args(["dataset", "verify"]).arg(&ds).output().expect("b4c runs");
    assert!(o.status.success(), "{}", stderr(&o));
    let labels: Vec<(String, u64)> =
        json_line(&o)["labels"].as_object().expect("labels").iter().map(|(k, v)| (k.clone(), v.as_u64().expect("count"))).collect();

    // eval --episodes: every episode is an event, of the class its label says.
    let o = run(&["eval", "--episodes", ds.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scored = json_line(&o);
    check_episode_report(&scored);
    assert_eq!((u64_of(&scored, "episodes"), u64_of(&scored, "events")), (10, 10), "{scored}");
    assert_eq!(actual_counts(&scored), labels, "{scored}");

    // --threshold overrides the model's, and a higher one predicts no more.
    let o = run(&["eval", "--episodes", ds.to_str().unwrap(), "--threshold", "0.99"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let strict = json_line(&o);
    check_episode_report(&strict);
    assert_eq!(f64_of(&strict, "threshold"), f64::from(0.99f32), "{strict}");
    let predicted = |j: &Value| j["per_class"].as_array().unwrap().iter().map(|c| u64_of(c, "predicted")).sum::<u64>();
    assert!(predicted(&strict) <= predicted(&scored), "{strict} vs {scored}");

    // realism: the documented report, over the same episodes.
    let out = tmp.path().join("realism");
    let o = run(&[
        "realism", "--synthetic", ds.to_str().unwrap(), "--params", data.join("params").to_str().unwrap(), "--out", out.to_str().unwrap(),
        "--epochs", "2", "--folds", "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = json_line(&o);
    for key in ["auc_face13", "auc_head_pose16", "trts_f1", "tstr_f1", "out"] {
        assert!(line.get(key).is_some(), "no {key} in {line}");
    }
    let r: Value = serde_json::from_str(&std::fs::read_to_string(out.join("realism.json")).unwrap()).expect("realism.json is JSON");
    assert_eq!(r["setting"], "all");
    let counts = |v: &Value| -> Vec<(String, u64)> { v.as_object().expect("counts").iter().map(|(k, n)| (k.clone(), n.as_u64().expect("count"))).collect() };
    assert_eq!(counts(&r["synthetic_episodes"]), labels);
    let real: Vec<(String, u64)> = [("end_action", 234), ("lchange", 124), ("lturn", 58), ("rchange", 123), ("rturn", 55)].map(|(c, n)| (c.to_string(), n)).into();
    assert_eq!(counts(&r["real_episodes"]), real);
    // Per class present in both and per feature of head_pose16: W1/sd and KS.
    let distances = r["distances"].as_array().expect("distances");
    assert_eq!(distances.len(), labels.len() * 16);
    for d in distances {
        let ks = f64_of(d, "ks");
        assert!((0.0..=1.0).contains(&ks) && f64_of(d, "wasserstein_per_sd") >= 0.0, "{d}");
        assert!(u64_of(d, "real_windows") > 0 && u64_of(d, "synthetic_windows") > 0, "{d}");
    }
    // The calibration round trip: calibrate's reading of both sides, the
    // largest difference first, or why a set this small could not be read.
    let rt = &r["round_trip"];
    let rows_ok = rt.as_array().is_some_and(|rows| {
        !rows.is_empty()
            && rows.iter().all(|x| x["figure"].is_string() && x["real"].is_f64() && x["synthetic"].is_f64())
            && rows.windows(2).all(|w| f64_of(&w[0], "relative_difference").abs() >= f64_of(&w[1], "relative_difference").abs())
    });
    assert!(rows_ok || rt["not_measured"].is_string(), "{rt}");
    assert!(std::fs::read_to_string(out.join("realism.md")).unwrap().contains("## Calibration round trip"));
    for layout in ["face13", "head_pose16"] {
        let auc = &r["auc"][layout];
        let per_fold: Vec<f64> = auc["per_fold"].as_array().expect("per_fold").iter().map(|v| v.as_f64().expect("auc")).collect();
        assert_eq!(per_fold.len(), 2, "--folds 2: {auc}");
        assert!(close(f64_of(auc, "auc_mean"), per_fold.iter().sum::<f64>() / 2.0), "{auc}");
        assert!(per_fold.iter().all(|a| (0.0..=1.0).contains(a)), "{auc}");
        assert_eq!((u64_of(auc, "real_sequences"), u64_of(auc, "synthetic_sequences")), (561, 10), "{auc}");
        assert_eq!(f64_of(&line, &format!("auc_{layout}")), f64_of(auc, "auc_mean"));
    }
    // TRTS is the shipped model on the synthetic episodes at its own
    // threshold: what `eval --episodes` printed.
    assert_eq!(r["trts"]["per_class"], scored["per_class"]);
    assert_eq!(f64_of(&r["trts"], "f1"), f64_of(&scored, "f1"));
    assert_eq!(f64_of(&line, "trts_f1"), f64_of(&scored, "f1"));
    // TSTR: trained on the synthetic events, scored once on every real one.
    assert_eq!(u64_of(&r["tstr"], "test_events"), 561, "{}", r["tstr"]);
    assert_eq!(f64_of(&line, "tstr_f1"), f64_of(&r["tstr"], "f1"));
    let md = std::fs::read_to_string(out.join("realism.md")).unwrap();
    assert!(md.contains("## Summary") && md.contains("## Domain classifier") && md.contains("| end_action | euler_x |"), "{md}");
    check_realism_targets(&r, &line, &data.join("params"));
    check_real_fold(&data, &ds, tmp.path());
}

fn shipped_card() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("anticipator/models/f-rnn-el.json")
}

/// realism.json's stricter half: the forest beside the logistic model,
/// each summary feature alone, and the eight targets, each verdict the one
/// its figure and bound give.
fn check_realism_targets(r: &Value, line: &Value, params: &Path) {
    for layout in ["face13", "head_pose16"] {
        let rf = &r["forest_auc"][layout];
        assert_eq!(rf["per_fold"].as_array().expect("per_fold").len(), 2, "{rf}");
        assert!((0.0..=1.0).contains(&f64_of(rf, "auc_mean")), "{rf}");
        assert_eq!(f64_of(line, &format!("forest_auc_{layout}")), f64_of(rf, "auc_mean"));
        // One importance per summary entry: 3 per feature and the length.
        let dims = if layout == "face13" { 13 } else { 16 };
        assert_eq!(rf["permutation_importance"].as_array().expect("importances").len(), 3 * dims + 1, "{rf}");
    }
    let single = r["single_feature_auc"].as_array().expect("single_feature_auc");
    assert_eq!(single.len(), 3 * 16 + 1);
    assert_eq!(single.last().unwrap()["feature"], "windows");
    for s in single {
        let a = f64_of(s, "auc");
        assert!(close(f64_of(s, "separation"), a.max(1.0 - a)), "{s}");
    }
    let best = single.iter().map(|s| f64_of(s, "separation")).fold(0.0, f64::max);
    let top = r["top_separating"].as_array().expect("top_separating");
    assert_eq!(top.len(), 5);
    assert_eq!(f64_of(&top[0], "separation"), best);
    assert!(top.windows(2).all(|w| f64_of(&w[0], "separation") >= f64_of(&w[1], "separation")), "{top:?}");
    // The shipped model's real reference is `b4c eval`'s fold-1 figure, as
    // its card recorded it.
    let card: Value = serde_json::from_str(&std::fs::read_to_string(shipped_card()).unwrap()).unwrap();
    assert!(close(f64_of(&r["real_reference"], "f1"), f64_of(&card["metrics"], "test.f1")), "{}", r["real_reference"]);
    assert!(close(f64_of(&r["real_reference"], "fpp"), f64_of(&card["metrics"], "test.fpp")), "{}", r["real_reference"]);
    // The same model through our extractor on the real events is what
    // `eval --params` prints.
    let o = run(&["eval", "--params", params.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let on_real = json_line(&o);
    for key in ["f1", "fpp", "pr", "re"] {
        assert_eq!(f64_of(&r["real_extractor"], key), f64_of(&on_real, key), "{key}: {}", r["real_extractor"]);
    }
    // The model on real drives it never trained on: the published fold 1
    // training side opens with the first window of 293 of the real events,
    // of 226 drives; the other drives hold 158 events. The groups by
    // tracked span add up on both sides.
    let u = &r["real_unseen_drives"];
    assert_eq!((u64_of(&u["overlap"], "trained_events"), u64_of(&u["overlap"], "seen_drives")), (293, 226), "{u}");
    assert_eq!((u64_of(&u["overlap"], "unseen_events"), u64_of(&u["overlap"], "unseen_drives")), (158, 131), "{u}");
    let strata = u["strata"].as_array().expect("strata");
    assert_eq!(strata.len(), 3, "{u}");
    let n = |s: &Value| if s.is_null() { 0 } else { u64_of(s, "events") };
    for side in ["real", "synthetic"] {
        assert_eq!(n(&strata[0][side]), n(&strata[1][side]) + n(&strata[2][side]), "{side}: {u}");
    }
    assert_eq!(n(&strata[0]["real"]), 158);
    assert_eq!(n(&strata[0]["synthetic"]), u64_of(&r["trts"], "events"));
    assert_eq!(f64_of(&strata[0]["synthetic"], "f1"), f64_of(&r["trts"], "f1"));
    assert!(close(f64_of(&line["unseen_drives"], "re"), f64_of(&strata[0]["real"], "re")), "{line}");
    let t = &r["targets"];
    let keys: Vec<&str> = t.as_object().expect("targets").keys().map(String::as_str).collect();
    assert_eq!(keys.len(), 8, "{t}");
    let check = |key: &str, value: f64, at_most: Option<f64>, at_least: Option<f64>| {
        assert!(close(f64_of(&t[key], "value"), value), "{key}: {}", t[key]);
        let pass = at_most.is_none_or(|b| value <= b) && at_least.is_none_or(|b| value >= b);
        assert_eq!(t[key]["pass"].as_bool(), Some(pass), "{key}: {}", t[key]);
    };
    check("logistic_auc_face13", f64_of(&r["auc"]["face13"], "auc_mean"), Some(0.70), None);
    check("logistic_auc_head_pose16", f64_of(&r["auc"]["head_pose16"], "auc_mean"), Some(0.70), None);
    check("forest_auc_face13", f64_of(&r["forest_auc"]["face13"], "auc_mean"), Some(0.80), None);
    check("forest_auc_head_pose16", f64_of(&r["forest_auc"]["head_pose16"], "auc_mean"), Some(0.80), None);
    check("max_single_feature_auc", best, Some(0.65), None);
    check("tstr_f1", f64_of(&r["tstr"], "f1"), None, Some(0.70));
    check("trts_f1", f64_of(&r["trts"], "f1"), None, Some(0.78));
    check("trts_fpp_gap", (f64_of(&r["trts"], "fpp") - f64_of(&r["real_reference"], "fpp")).abs(), Some(0.05), None);
    assert_eq!(u64_of(line, "targets_passed"), t.as_object().unwrap().values().filter(|v| v["pass"] == true).count() as u64);
}

/// `--real-fold K` keeps exactly the events `b4c split` puts in its fold K
/// (printed 1-based), and the same command writes the same bytes twice.
fn check_real_fold(data: &Path, ds: &Path, tmp: &Path) {
    let params = data.join("params");
    let split_file = tmp.join("split.json");
    let o = run(&["split", "--params", params.to_str().unwrap(), "--folds", "3", "--out", split_file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let split: Value = serde_json::from_str(&std::fs::read_to_string(&split_file).unwrap()).unwrap();
    let mut want: std::collections::BTreeMap<String, u64> = Default::default();
    for a in split["assignments"].as_array().expect("assignments").iter().filter(|a| a["fold"] == 1) {
        *want.entry(a["maneuver"].as_str().expect("maneuver").to_string()).or_default() += 1;
    }
    let out = tmp.join("realism-fold");
    let args = [
        "realism", "--synthetic", ds.to_str().unwrap(), "--params", params.to_str().unwrap(), "--out", out.to_str().unwrap(),
        "--folds", "2", "--trees", "10", "--no-tstr", "--real-fold", "2", "--real-folds", "3",
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = std::fs::read(out.join("realism.json")).unwrap();
    let r: Value = serde_json::from_slice(&first).unwrap();
    let got: std::collections::BTreeMap<String, u64> =
        r["real_episodes"].as_object().expect("counts").iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap())).collect();
    assert_eq!(got, want, "fold 2 of 3 is the split's \"fold\": 1");
    assert_eq!((u64_of(&r["real_fold"], "fold"), u64_of(&r["real_fold"], "events")), (2, want.values().sum::<u64>()), "{}", r["real_fold"]);
    assert_eq!(r["targets"]["tstr_f1"]["pass"], Value::Null, "TSTR skipped: not measured");
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(first == std::fs::read(out.join("realism.json")).unwrap(), "a second run wrote other bytes");
    let bad = run(&["realism", "--synthetic", ds.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-tstr", "--real-fold", "4", "--real-folds", "3"]);
    assert!(!bad.status.success() && stderr(&bad).contains("folds are numbered 1 to 3"), "{}", stderr(&bad));
}

#[test]
fn bench_generate_reports_both_worker_counts_and_the_full_run() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let o = b4c()
        .args(["bench", "generate", "--episodes", "4", "--full-episodes", "4", "--jobs", "1", "--seed", "1", "--work-dir"])
        .arg(tmp.path())
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["bench"], "generate");
    assert_eq!(u64_of(&j, "episodes"), 4);
    for run in ["j1", "j2"] {
        let r = &j[run];
        assert!(close(f64_of(r, "episodes_per_s"), 4.0 / f64_of(r, "wall_s")), "{run}: {r}");
        assert!(f64_of(r, "worker_cpu_s") >= 0.0, "{run}: {r}");
    }
    assert!(close(f64_of(&j, "speedup_j2_over_j1"), f64_of(&j["j2"], "episodes_per_s") / f64_of(&j["j1"], "episodes_per_s")), "{j}");
    let (cpu1, cpu2) = (f64_of(&j["j1"], "worker_cpu_s"), f64_of(&j["j2"], "worker_cpu_s"));
    if cpu2 > 0.0 {
        assert!(close(f64_of(&j, "speedup_ceiling_from_cpu"), 2.0 * cpu1 / cpu2), "{j}");
    }
    let full = &j["full"];
    assert_eq!((u64_of(full, "episodes"), u64_of(full, "jobs")), (4, 1), "{full}");
    let labelled: u64 = full["labels"].as_object().expect("labels").values().map(|n| n.as_u64().expect("count")).sum();
    assert_eq!(labelled, 4, "every episode has one label: {full}");
    assert!(close(f64_of(full, "episodes_per_s"), 4.0 / f64_of(full, "wall_s")), "{full}");
    assert!(j["targets"].get("speedup_min").is_some() && j["targets"].get("full_700_wall_s_max").is_some(), "{j}");
}
