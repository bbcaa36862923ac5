//! `b4c train`, `b4c eval` and `b4c bench` end to end on the real folds
//! (few epochs: these check the plumbing, `b4c paper` measures accuracy).

mod common;

use common::{json_line, require, run, stderr};

#[test]
fn train_then_eval_writes_a_model_that_loads_and_scores() {
    let Some(data) = require::real_data() else { return };
    let folds = data.join("folds");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lane.safetensors");
    let args = [
        "train", "--setting", "lane", "--fold", "2", "--model", "f-rnn-el", "--epochs", "4",
        "--folds", folds.to_str().unwrap(), "--out", out.to_str().unwrap(),
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["setting"], "lane");
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap()).unwrap();
    assert_eq!(card["feature_layout"], "face13");
    assert_eq!(card["seed"], 1);
    assert!(card["provenance"]["command"].as_str().unwrap().contains("--setting lane"));
    assert_eq!(card["provenance"]["files"].as_object().unwrap().len(), 2);
    // Same seed, same weights.
    let again = dir.path().join("again.safetensors");
    let mut args2 = args.to_vec();
    let last = args2.len() - 1;
    args2[last] = again.to_str().unwrap();
    assert!(run(&args2).status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());

    let o = run(&["eval", "--model", out.to_str().unwrap(), "--fold", "2", "--folds", folds.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!((j["events"].as_u64(), j["fold"].as_u64(), j["setting"].as_str()), (Some(76), Some(2), Some("lane")), "{j}");
    let num = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    let (pr, re) = (num(&j, "pr"), num(&j, "re"));
    assert!((num(&j, "f1") - 2.0 * pr * re / (pr + re)).abs() < 1e-12, "f1 is the macro figures' harmonic mean: {j}");
    // Four epochs of seed 1 pick the threshold 0.3 on validation, where it
    // is also the best of the test fold's grid; the score is the weights'.
    assert_eq!(num(&j, "threshold"), f64::from(0.3f32), "{j}");
    assert_eq!(j["best_on_test"]["f1"], j["f1"], "{j}");
    assert!((num(&j, "f1") - 0.49812617114303565).abs() < 1e-9, "{j}");
}

#[test]
fn eval_refuses_a_model_without_its_card() {
    let Some(_) = require::real_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let weights = dir.path().join("lonely.safetensors");
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/anticipator/models/f-rnn-el.safetensors"),
        &weights,
    )
    .unwrap();
    let o = run(&["eval", "--model", weights.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("card"), "{}", stderr(&o));
}

#[test]
fn the_shipped_anticipator_meets_the_paper_on_its_test_fold() {
    let Some(data) = require::real_data() else { return };
    let o = run(&["eval", "--folds", data.join("folds").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["setting"], "all_new_features");
    assert_eq!((j["events"].as_u64(), j["fold"].as_u64()), (Some(94), Some(1)), "{j}");
    // Picked on validation events, scored once on the test fold.
    assert!(j["f1"].as_f64().unwrap() >= 0.80, "{j}");
}

#[test]
fn bench_infer_prints_microseconds_per_update() {
    let o = run(&["bench", "infer", "--updates", "2000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["bench"], "infer");
    assert_eq!((j["updates"].as_u64(), j["members"].as_u64()), (Some(2000), Some(1)), "{j}");
    assert!(j["model"].as_str().is_some_and(|m| m.ends_with("anticipator/models/f-rnn-el.safetensors")), "{j}");
    let num = |k: &str| j[k].as_f64().unwrap_or_else(|| panic!("{k} in {j}"));
    assert!(num("update_us_median") > 0.0 && num("update_us_median") <= num("update_us_p90"), "{j}");
    assert!(num("update_us_mean") > 0.0 && j.get("load_average_1m").is_some(), "{j}");
    // The timed updates are real ones: the sum of their class-1
    // probabilities over the bench's fixed inputs is the shipped model's.
    assert!((num("checksum") - 1020.9859008789062).abs() < 1e-3, "{j}");
}

#[test]
fn eval_writes_each_events_prediction_and_they_add_up_to_its_confusion() {
    let Some(data) = require::real_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let events = dir.path().join("events.jsonl");
    let params = data.join("params");
    let o = run(&["eval", "--params", params.to_str().unwrap(), "--events-out", events.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(&events).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(Some(lines.len() as u64), j["events"].as_u64(), "one line per scored event");
    let mut counted = std::collections::BTreeMap::<(String, String), u64>::new();
    for l in &lines {
        let (a, p) = (l["actual"].as_str().unwrap().to_string(), l["predicted"].as_str().unwrap().to_string());
        assert_eq!(l["ttm_s"].is_null(), p == "end_action", "a maneuver prediction has a TTM: {l}");
        assert!(l["step_probs"].as_array().is_some_and(|s| !s.is_empty()), "{l}");
        *counted.entry((a, p)).or_default() += 1;
    }
    let confusion = j["confusion"].as_object().unwrap();
    for (actual, row) in confusion {
        for (predicted, n) in row.as_object().unwrap() {
            let got = counted.get(&(actual.clone(), predicted.clone())).copied().unwrap_or(0);
            assert_eq!(Some(got), n.as_u64(), "{actual} predicted {predicted}");
        }
    }
    // The real events are (but for the too short) at the real mix: there
    // the reweighted scores are the plain ones; recall and fpp never move.
    let m = &j["at_real_mix"];
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    assert_eq!((f(&m["re"]), f(&m["fpp"]), m["classes_scored"].as_u64()), (f(&j["re"]), f(&j["fpp"]), Some(4)), "{m}");
    assert!((f(&m["f1"]) - f(&j["f1"])).abs() < 0.02, "{m} against {}", j["f1"]);
    // A published fold is scored as a whole: no events to write.
    let o = run(&["eval", "--events-out", events.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("--events-out needs"), "{}", stderr(&o));
}
