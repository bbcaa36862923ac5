//! The real Brain4Cars data through the CLI: the extractor reproduces the
//! published folds, and importing to MCAP loses nothing the features use.

mod common;
use common::*;

#[test]
fn features_check_matches_the_published_folds_from_params_and_from_mcap() {
    let Some(data) = require::real_data() else { return };
    let params = data.join("params");
    let reference = data.join("folds/all_new_features");
    let p = params.to_str().unwrap();
    let r = reference.to_str().unwrap();

    let o = run(&["features", "check", "--params", p, "--reference", r]);
    assert!(o.status.success(), "{}", stderr(&o));
    let from_params = json_line(&o);
    assert_eq!(from_params["events"], 561, "{from_params}");
    // 350 of the 561 events are found among the published sequences, each
    // equal to six digits.
    assert_eq!(from_params["matched"], 350, "{from_params}");
    assert!(from_params["max_abs_diff"].as_f64().unwrap() <= 1e-4, "{from_params}");
    assert_eq!(from_params["exact_at_6_digits"], 350, "{from_params}");

    let out = tempfile::tempdir().unwrap();
    let episodes = out.path().join("episodes");
    let o = run(&["import", "brain4cars", "--params", p, "--out", episodes.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("imported 594 episodes"), "{text}");
    for (class, n) in [("end_action", 234), ("lchange", 124), ("rchange", 123), ("lturn", 58), ("rturn", 55)] {
        assert!(text.lines().any(|l| l.split_whitespace().collect::<Vec<_>>() == [class, &n.to_string()]), "{class} {n}: {text}");
        let files = std::fs::read_dir(episodes.join(class)).unwrap().count();
        assert_eq!(files, n, "{class}: one MCAP file per event");
    }

    let o = run(&["features", "check", "--episodes", episodes.to_str().unwrap(), "--reference", r]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json_line(&o), from_params, "features from the MCAP episodes differ from those from params/");
}

#[test]
fn corrupt_files_are_listed_and_the_rest_imported() {
    let Some(data) = require::real_data() else { return };
    let src = data.join("params/lchange/20141019_132535_1229_1379/new_param_20141019_132535_1229_1379.mat");
    let bytes = std::fs::read(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let params = tmp.path().join("params");
    let put = |class: &str, event: &str, content: &[u8]| {
        let dir = params.join(class).join(event);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("new_param_{event}.mat")), content).unwrap();
    };
    put("lchange", "20141019_132535_1229_1379", &bytes);
    put("lchange", "20141019_132535_1_2", &bytes[..bytes.len() / 2]);
    put("rturn", "20141019_132535_3_4", b"not a MAT-file at all");
    put("rturn", "20141019_132535_5_6", &[]);

    let out = tmp.path().join("episodes");
    let o = run(&["import", "brain4cars", "--params", params.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "failures make the exit code non-zero");
    let text = stdout(&o);
    assert!(text.contains("imported 1 episodes"), "{text}");
    let err = stderr(&o);
    assert!(err.contains("3 file(s) failed"), "{err}");
    for name in ["new_param_20141019_132535_1_2.mat", "new_param_20141019_132535_3_4.mat", "new_param_20141019_132535_5_6.mat"] {
        assert!(err.contains(name), "{name} not named in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.join("lchange/20141019_132535_1229_1379.mcap").is_file());
    assert!(!out.join("rturn").exists() || std::fs::read_dir(out.join("rturn")).unwrap().count() == 0);
}

#[test]
fn split_of_the_real_events_keeps_drives_apart_and_every_class_in_every_fold() {
    let Some(data) = require::real_data() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("split.json");
    let params = data.join("params");
    let o = run(&["split", "--params", params.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("561 events split (33 too short for a window)"), "{text}");
    let split: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let assignments = split["assignments"].as_array().unwrap();
    assert_eq!(assignments.len(), 561);
    let mut fold_of_drive = std::collections::BTreeMap::new();
    let mut counts = [[0usize; 5]; 5];
    let classes = ["end_action", "lchange", "rchange", "lturn", "rturn"];
    for a in assignments {
        let fold = a["fold"].as_u64().unwrap() as usize;
        let drive = a["drive"].as_str().unwrap().to_string();
        assert_eq!(*fold_of_drive.entry(drive.clone()).or_insert(fold), fold, "drive {drive} in two folds");
        let c = classes.iter().position(|c| *c == a["maneuver"].as_str().unwrap()).unwrap();
        counts[fold][c] += 1;
    }
    for (c, name) in classes.iter().enumerate() {
        let per_fold: Vec<usize> = counts.iter().map(|r| r[c]).collect();
        let (min, max) = (*per_fold.iter().min().unwrap(), *per_fold.iter().max().unwrap());
        assert!(min > 0 && max - min <= 2, "{name} spread badly over folds: {per_fold:?}");
    }
    // The same data gives the same split, byte for byte.
    let again = tmp.path().join("again.json");
    let o = run(&["split", "--params", params.to_str().unwrap(), "--out", again.to_str().unwrap()]);
    assert!(o.status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}
