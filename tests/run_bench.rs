//! `b4c run --bench`: a short real simulation timed in rounds of SUMO
//! alone, the full run and SUMO alone again. Checks the JSON's shape and
//! that its figures are the ones its rounds make (medians, ratios), not how
//! fast anything is: the speed targets are `make bench`'s to check.
//!
//! Without `.venv` it skips, under `tests/common/require.rs`'s rule
//! (`B4C_REQUIRE_SUMO=1` makes it fail).

mod common;

use common::{b4c, require, stderr, stdout, GRID_SCENARIO};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn bench_reports_each_round_and_their_medians() {
    let Some(_) = require::sumo() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = dir.path().join("bench-test.toml");
    std::fs::write(&scenario, GRID_SCENARIO).expect("write scenario");
    let out = dir.path().join("run.mcap");
    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .args(["--bench", "--repeat", "3", "--out"])
        .arg(&out)
        .arg("--work-dir")
        .arg(dir.path().join("work"))
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "b4c run --bench failed: {}", stderr(&o));
    let text = stdout(&o);
    let v: serde_json::Value = serde_json::from_str(&text[text.find('{').expect("JSON")..]).expect("the bench prints JSON");
    assert!(out.is_file(), "the recording is written as in a plain run");

    let rounds = v["each_round"].as_array().expect("each_round");
    assert_eq!(rounds.len(), 3);
    assert_eq!(v["rounds"], 3);
    let field = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} in {r}"));
    for r in rounds {
        let (wall, alone, after) = (field(r, "wall_s"), field(r, "sumo_alone_wall_s"), field(r, "sumo_alone_after_run_wall_s"));
        assert!(wall > 0.0 && alone > 0.0 && after > 0.0, "{r}");
        assert!((field(r, "full_over_sumo_alone") - wall / alone).abs() < 1e-9, "a round's ratio is its run over the SUMO alone before it: {r}");
        assert!(r["stages_s"]["sumo_step"].as_f64().is_some_and(|s| s > 0.0 && s < wall), "{r}");
    }
    let all = |k: &str| rounds.iter().map(|r| field(r, k)).collect::<Vec<f64>>();
    assert_eq!(field(&v, "wall_s"), median(all("wall_s")));
    assert_eq!(field(&v, "sumo_alone_wall_s"), median(all("sumo_alone_wall_s")));
    assert_eq!(field(&v, "full_over_sumo_alone"), median(all("full_over_sumo_alone")));
    assert!((field(&v, "real_time_factor") - 30.0 / field(&v, "wall_s")).abs() < 1e-6);
    assert_eq!(field(&v, "simulated_s"), 30.0);
}

#[test]
fn repeat_needs_bench_and_at_least_one_round() {
    for args in [&["run", "--repeat", "2"][..], &["run", "--bench", "--repeat", "0"][..]] {
        let o = b4c().args(args).output().expect("b4c runs");
        assert_eq!(o.status.code(), Some(2), "{args:?} is a usage error: {}", stderr(&o));
        assert!(stderr(&o).contains("--repeat"), "{args:?}: {}", stderr(&o));
    }
}
