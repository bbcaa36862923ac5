//! `b4c paper` end to end on a small budget: two folds, a few epochs; the
//! shape of paper.json and paper.md, not the figures.

mod common;

use common::{require, run, stderr};

#[test]
fn paper_writes_rows_under_both_protocols() {
    let Some(data) = require::real_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "paper", "--data", data.to_str().unwrap(), "--out", dir.path().to_str().unwrap(),
        "--models", "f-rnn-el", "--settings", "turns", "--epochs", "3", "--max-folds", "2", "--no-grouped", "--no-baselines", "--no-random",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("paper.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for (row, protocol) in rows.iter().zip(["reference", "validation"]) {
        for key in ["setting", "model", "protocol", "pr", "re", "f1", "ttm_s", "fpp", "folds"] {
            assert!(row.get(key).is_some(), "row lacks {key}: {row}");
        }
        assert_eq!(row["protocol"], protocol);
        assert_eq!(row["setting"], "turns");
        assert_eq!(row["folds"], 2);
        assert_eq!(row["per_fold"].as_array().map(Vec::len), Some(2), "one entry per fold: {row}");
        for metric in ["pr", "re", "f1", "fpp"] {
            let (mean, se) = (row[metric]["mean"].as_f64(), row[metric]["se"].as_f64());
            assert!(mean.is_some_and(|m| (0.0..=1.0).contains(&m)) && se.is_some_and(|s| s >= 0.0), "{metric}: {row}");
        }
    }
    let md = std::fs::read_to_string(dir.path().join("paper.md")).unwrap();
    assert!(md.contains("| turns | f-rnn-el |"), "{md}");
    assert!(md.contains("`reference`") && md.contains("`validation`"));
}

#[test]
fn paper_merges_earlier_reports_without_training() {
    let Some(data) = require::real_data() else { return };
    let (a, b, merged) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for (dir, setting) in [(&a, "turns"), (&b, "lane")] {
        let o = run(&[
            "paper", "--data", data.to_str().unwrap(), "--out", dir.path().to_str().unwrap(), "--models", "f-rnn-el",
            "--settings", setting, "--protocols", "reference", "--epochs", "2", "--max-folds", "1", "--no-grouped", "--no-baselines", "--no-random",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = run(&["paper", "--from", a.path().to_str().unwrap(), "--from", b.path().to_str().unwrap(), "--out", merged.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.path().join("paper.json")).unwrap()).unwrap();
    let settings: Vec<&str> = json["rows"].as_array().unwrap().iter().map(|r| r["setting"].as_str().unwrap()).collect();
    assert_eq!(settings, ["turns", "lane"]);
    assert_eq!(json["meta"]["merged_from"].as_array().unwrap().len(), 2);
    // A folder without a report is an error naming the file.
    let o = run(&["paper", "--from", merged.path().join("nothing").to_str().unwrap(), "--out", merged.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("paper.json"), "{}", stderr(&o));
}

/// `--pretrain-synthetic`: a small generated set, two epochs each way, one
/// fold. The fine-tuned row sits beside the real-only one on the same test
/// fold, the paired difference is theirs, and the pre-training is on
/// record. (That fine-tuning starts from the pre-trained weights is
/// `anticipator/tests/model_files_and_streaming.rs`'s to check.)
#[test]
fn paper_adds_a_synthetic_pretrained_row_and_its_paired_difference() {
    let Some(data) = require::real_data() else { return };
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let (syn, work, out) = (tmp.path().join("syn"), tmp.path().join("work"), tmp.path().join("out"));
    let o = common::b4c()
        .args(["generate", "--episodes", "30", "--jobs", "2", "--shard-size", "5", "--seed", "11", "--out"])
        .arg(&syn)
        .arg("--work-dir")
        .arg(&work)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let paper = |out: &std::path::Path, synthetic: &std::path::Path| {
        run(&[
            "paper", "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--models", "f-rnn-el", "--settings", "all",
            "--epochs", "2", "--pretrain-epochs", "2", "--max-folds", "1", "--no-published", "--no-baselines", "--no-random",
            "--no-grouped-models", "--pretrain-synthetic", synthetic.to_str().unwrap(),
        ])
    };
    let o = paper(&out, &syn);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("paper.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    let models: Vec<&str> = rows.iter().map(|r| r["model"].as_str().unwrap()).collect();
    assert_eq!(models, ["f-rnn-el", "f-rnn-el (synthetic pre-trained)"]);
    let (real, tuned) = (&rows[0]["per_fold"][0], &rows[1]["per_fold"][0]);
    assert_eq!((&real["fold"], &real["test_events"]), (&tuned["fold"], &tuned["test_events"]), "not the same test fold");
    assert_ne!(real["test_curve"], tuned["test_curve"], "the pre-training changed nothing");
    let d = &json["paired"][0];
    assert_eq!((d["baseline"].as_str(), d["model"].as_str(), d["folds"].as_u64()), (Some("f-rnn-el"), Some(models[1]), Some(1)));
    let f1_diff = tuned["f1"].as_f64().unwrap() - real["f1"].as_f64().unwrap();
    assert!((d["f1"]["mean"].as_f64().unwrap() - f1_diff).abs() < 1e-12, "{d}");
    let run0 = &json["meta"]["pretrain"]["runs"][0];
    assert_eq!((run0["setting"].as_str(), run0["epochs"].as_u64()), (Some("all"), Some(2)), "{run0}");
    assert!(run0["validation_events"].as_u64().is_some_and(|n| n > 0) && run0["events"].as_u64().is_some_and(|n| n <= 30), "{run0}");
    let md = std::fs::read_to_string(out.join("paper.md")).unwrap();
    assert!(md.contains("## Does synthetic pre-training help?") && md.contains("| all | f-rnn-el (synthetic pre-trained) − f-rnn-el |"), "{md}");
    // A folder without episodes is an error naming it.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = paper(&tmp.path().join("out2"), &empty);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no .mcap episodes") && stderr(&o).contains("empty"), "{}", stderr(&o));
}

#[test]
fn paper_blends_on_the_grouped_table_under_an_fpp_bound() {
    let Some(data) = require::real_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "paper", "--data", data.to_str().unwrap(), "--out", dir.path().to_str().unwrap(),
        "--models", "blend", "--settings", "lane", "--epochs", "25", "--max-folds", "1", "--max-fpp", "0.2",
        "--no-published", "--no-baselines", "--no-random",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("paper.json")).unwrap()).unwrap();
    assert_eq!(json["meta"]["max_fpp"], 0.2);
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["table"], "grouped");
    assert_eq!(rows[0]["model"], "blend (val fpp <= 0.20)");
    let candidate = rows[0]["per_fold"][0]["candidate"].as_str().unwrap();
    assert!(["f-rnn-el epoch", "tcn+ hidden", "blend "].iter().any(|p| candidate.starts_with(p)), "{candidate}");
    // Every member checkpoint and the three blends were candidates.
    let curve = json["meta"]["timing"][0]["curves"][0].as_array().unwrap();
    let labels: Vec<&str> = curve.iter().map(|c| c["candidate"].as_str().unwrap()).collect();
    assert_eq!(labels.iter().filter(|l| l.starts_with("blend ")).count(), 3, "{labels:?}");
    assert!(labels.iter().any(|l| l.starts_with("f-rnn-el epoch")) && labels.iter().any(|l| l.starts_with("tcn+ hidden")), "{labels:?}");

    let bad = run(&["paper", "--data", data.to_str().unwrap(), "--out", dir.path().to_str().unwrap(), "--max-fpp", "1.5"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("false-positive rate in [0, 1]"), "{}", stderr(&bad));
}
