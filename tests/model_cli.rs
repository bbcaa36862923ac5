//! `b4c train`, `b4c eval` and `b4c bench` end to end on the real folds
//! (few epochs: these check the plumbing, `b4c paper` measures accuracy).

mod common;

use common::{data_root, json_line, run, stderr};

#[test]
fn train_then_eval_writes_a_model_that_loads_and_scores() {
    let Some(data) = data_root() else { return };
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
    assert_eq!(j["events"], 76);
    assert!(j["f1"].as_f64().unwrap() >= 0.0);
}

#[test]
fn eval_refuses_a_model_without_its_card() {
    let Some(_) = data_root() else { return };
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
    let Some(data) = data_root() else { return };
    let o = run(&["eval", "--folds", data.join("folds").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!(j["setting"], "all_new_features");
    // Picked on validation events, scored once on the test fold.
    assert!(j["f1"].as_f64().unwrap() >= 0.80, "{j}");
}

#[test]
fn bench_infer_prints_microseconds_per_update() {
    let o = run(&["bench", "infer", "--updates", "2000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json_line(&o);
    assert!(j["update_us_median"].as_f64().unwrap() > 0.0);
}
