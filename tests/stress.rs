//! `b4c stress`: a tiny sweep (one knob, two values, one shard of ten
//! episodes per point) runs end to end through `b4c generate`, writes stress.json,
//! stress.md and the PNG with the documented structure, and the same seed
//! gives the same stress.json byte for byte from scratch.

mod common;
use common::*;

use std::path::Path;

fn sweep(out: &Path) -> std::process::Output {
    run(&[
        "stress",
        "--sweep",
        "distraction-rate-per-min=0,6",
        // The scenario's own policy: straight drives with end_action
        // episodes only, the cheapest data set on which a knob (fpp under
        // distraction) still has a stated expectation.
        "--mix",
        "scenario",
        "--episodes",
        "10",
        "--jobs",
        "2",
        "--seed",
        "7",
        "--bootstrap",
        "200",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn tiny_sweep_end_to_end_and_deterministic() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let o = sweep(&a);
    assert!(o.status.success(), "stress failed:\n{}\n{}", stdout(&o), stderr(&o));

    let text = std::fs::read_to_string(a.join("stress.json")).unwrap();
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(r["mode"], "one-at-a-time");
    assert_eq!(r["episodes_per_point"], 10);
    let sweeps = r["sweeps"].as_array().unwrap();
    assert_eq!(sweeps.len(), 1);
    let s = &sweeps[0];
    assert_eq!((s["knob"].as_str(), s["unit"].as_str(), s["plot"].as_str()), (Some("distraction-rate-per-min"), Some("per min"), Some("distraction-rate-per-min.png")));
    // The knob reached the episodes: the two points' data differ (the
    // report computes this from the data digests, not from the flag).
    assert_eq!(s["knob_changed_data"], true, "{s}");
    let digests: Vec<&str> = s["points"].as_array().unwrap().iter().map(|p| p["data_digest"].as_str().unwrap()).collect();
    assert_ne!(digests[0], digests[1], "{s}");
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.iter().map(|p| p["value"].as_f64().unwrap()).collect::<Vec<_>>(), vec![0.0, 6.0]);
    for p in points {
        assert!(p["events"].as_u64().unwrap() > 0, "{p}");
        assert_eq!(p["data_digest"].as_str().map(str::len), Some(16), "{p}");
        for m in ["pr", "re", "f1", "ttm_s", "fpp"] {
            let (v, lo, hi) = (p[m]["value"].as_f64().unwrap(), p[m]["lo"].as_f64().unwrap(), p[m]["hi"].as_f64().unwrap());
            assert!(lo <= hi && v.is_finite(), "{m}: {p}");
        }
    }
    let expected: Vec<&str> = s["expectations"].as_array().unwrap().iter().map(|e| e["metric"].as_str().unwrap()).collect();
    assert_eq!(expected, vec!["fpp"]);
    // The verdict, worked out here from the two points' fpp and intervals
    // (an increasing expectation): a rise is monotone, a fall inside the
    // intervals monotone within them, a fall beyond them not monotone.
    let fpp: Vec<(f64, f64, f64)> =
        points.iter().map(|p| (p["fpp"]["value"].as_f64().unwrap(), p["fpp"]["lo"].as_f64().unwrap(), p["fpp"]["hi"].as_f64().unwrap())).collect();
    let ((v0, lo0, hi0), (v1, lo1, hi1)) = (fpp[0], fpp[1]);
    let (verdict, reversals) = if v1 >= v0 {
        ("monotone", 0)
    } else if hi1 < lo0 {
        ("not_monotone", 1)
    } else {
        ("monotone_within_ci", 1)
    };
    let e = &s["expectations"][0];
    assert_eq!(e["direction"], "increasing");
    assert_eq!(e["verdict"], verdict, "fpp {fpp:?}: {e}");
    assert_eq!(e["reversals"].as_array().map(Vec::len), Some(reversals), "{e}");
    assert_eq!(e["clear_trend"], lo1 > hi0, "fpp {fpp:?}: {e}");

    let md = std::fs::read_to_string(a.join("stress.md")).unwrap();
    assert!(md.contains("## Expected monotone curves") && md.contains("## distraction-rate-per-min (per min)") && md.contains("![distraction-rate-per-min](distraction-rate-per-min.png)"), "{md}");
    let png = std::fs::read(a.join("distraction-rate-per-min.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000, "not a PNG with content ({} bytes)", png.len());

    // From scratch in another folder: the same bytes.
    let b = tmp.path().join("b");
    let o = sweep(&b);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(b.join("stress.json")).unwrap(), text, "same seed, different stress.json");
}

#[test]
fn bad_sweeps_are_usage_errors() {
    for (args, what) in [
        (vec!["stress", "--sweep", "cue-lead-s=1:0:1", "--episodes", "2", "--out", "/tmp/x"], "below LO"),
        (vec!["stress", "--sweep", "wobble=1", "--episodes", "2", "--out", "/tmp/x"], "unknown knob"),
        (vec!["stress", "--sweep", "cue-omit-p=0:2:1", "--episodes", "2", "--out", "/tmp/x"], "outside"),
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains(what), "{args:?}: {}", stderr(&o));
    }
    let o = run(&["stress", "--sweep", "cue-lead-s=1", "--sweep", "cue-lead=2", "--episodes", "2", "--out", "/tmp/b4c-stress-never"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("given twice"), "{}", stderr(&o));
    assert!(run(&["stress", "--help"]).status.success());
}

#[test]
fn a_baseline_by_name_runs_in_stress_and_eval_on_a_run() {
    // The baseline is fitted on the real fold first.
    let (Some(_), Some(_)) = (require::real_data(), require::sumo()) else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("hmm");
    let o = run(&[
        "stress", "--model", "hmm-e", "--sweep", "distraction-rate-per-min=0,6", "--mix", "scenario", "--episodes", "10",
        "--jobs", "2", "--seed", "7", "--bootstrap", "50", "--out", out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "stress --model hmm-e failed:\n{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("stress.json")).unwrap()).unwrap();
    assert_eq!((r["model"].as_str(), r["model_name"].as_str()), (Some("hmm-e"), Some("hmm-e")), "{r}");
    assert_eq!((r["fit"]["setting"].as_str(), r["fit"]["fold"].as_u64(), r["fit"]["seed"].as_u64()), (Some("all_new_features"), Some(1), Some(1)), "{r}");
    assert!(r["fit"].get("fit_s").is_none(), "a wall time in stress.json: {r}");
    let threshold = r["threshold"].as_f64().unwrap();
    assert!((0.15..=0.95).contains(&threshold), "{threshold}");
    for p in r["sweeps"][0]["points"].as_array().unwrap() {
        assert!(p["events"].as_u64().unwrap() > 0, "{p}");
    }
    assert!(std::fs::read_to_string(out.join("stress.md")).unwrap().contains("The baseline was fitted on the training part of published fold 1"));

    let scenario = tmp.path().join("grid.toml");
    std::fs::write(&scenario, GRID_SCENARIO).unwrap();
    let rec = tmp.path().join("run.mcap");
    let o = run(&["run", scenario.to_str().unwrap(), "--out", rec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["eval", "--model", "hmm-e", "--run", rec.to_str().unwrap()]);
    assert!(o.status.success(), "eval --model hmm-e --run failed:\n{}", stderr(&o));
    let j = json_line(&o);
    assert_eq!((j["model"].as_str(), j["name"].as_str(), j["fit"]["candidate"].as_str().is_some()), (Some("hmm-e"), Some("hmm-e"), true), "{j}");
    assert!(j["events"].as_u64().unwrap() > 0 && j["fit"]["fit_s"].as_f64().is_some(), "{j}");
    // The same fit seed, the same baseline: the same scores.
    let again = json_line(&run(&["eval", "--model", "hmm-e", "--run", rec.to_str().unwrap()]));
    assert_eq!((&again["f1"], &again["threshold"], &again["per_class"]), (&j["f1"], &j["threshold"], &j["per_class"]));
}
