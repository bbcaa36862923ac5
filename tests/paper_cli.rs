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
        "--models", "f-rnn-el", "--settings", "turns", "--epochs", "3", "--max-folds", "2", "--no-grouped", "--no-baselines",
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
            "--settings", setting, "--protocols", "reference", "--epochs", "2", "--max-folds", "1", "--no-grouped", "--no-baselines",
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
