//! `b4c suite`: the smoke suite passes, a deliberately tight bound fails
//! with its metric, value and bound named (table, stderr and JUnit XML),
//! and bless makes the tight suite pass. One simulated run serves all of
//! it (`--reuse`), since CI is cold on two cores.

mod common;
use common::*;

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn smoke_passes_tight_bound_fails_and_bless_fixes_it() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out_s = out.to_str().unwrap();
    let smoke = root().join("scenarios/suites/smoke.toml");
    let junit = tmp.path().join("smoke.xml");
    let o = run(&["suite", "run", smoke.to_str().unwrap(), "--jobs", "2", "--out", out_s, "--junit", junit.to_str().unwrap()]);
    assert!(o.status.success(), "smoke suite failed:\n{}\n{}", stdout(&o), stderr(&o));
    assert!(stdout(&o).contains("suite smoke:"), "{}", stdout(&o));
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("failures=\"0\"") && xml.contains("errors=\"0\"") && !xml.contains("<failure"), "{xml}");
    assert!(xml.contains("classname=\"smoke.default-a-s1\""), "{xml}");

    // The tight fixture reuses the smoke run of `default-a`.
    let tight = root().join("tests/fixtures/suite_tight.toml");
    let junit = tmp.path().join("tight.xml");
    let o = run(&["suite", "run", tight.to_str().unwrap(), "--out", out_s, "--reuse", "--junit", junit.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}\n{}", stdout(&o), stderr(&o));
    let err = stderr(&o);
    let line = err.lines().find(|l| l.starts_with("FAIL default-a-s1: vehicles = ")).unwrap_or_else(|| panic!("no failure line: {err}"));
    assert!(line.ends_with("violates <= 1"), "{line}");
    assert!(!err.contains("simulated_s"), "a met bound is reported as failed: {err}");
    assert!(err.contains("1 of 2 checks failed"), "{err}");
    assert!(stdout(&o).lines().any(|l| l.contains("vehicles") && l.ends_with("FAIL")), "{}", stdout(&o));
    let results: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results[0]["reused"], true, "the run was made again");
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(xml.contains("failures=\"1\""), "{xml}");
    assert_eq!(xml.matches("<failure").count(), 1, "{xml}");
    assert!(xml.contains("name=\"vehicles &lt;= 1\"") && xml.contains("message=\"default-a-s1: vehicles = "), "{xml}");

    // Bless rewrites the bounds from those results, keeping the comments;
    // the blessed suite passes on the same run.
    let copy = tmp.path().join("tight.toml");
    std::fs::copy(&tight, &copy).unwrap();
    let o = run(&["suite", "bless", copy.to_str().unwrap(), "--from", out_s]);
    assert!(o.status.success(), "{}", stderr(&o));
    let blessed = std::fs::read_to_string(&copy).unwrap();
    assert!(blessed.contains("# Impossible: the default scenario has traffic besides the ego."), "{blessed}");
    assert!(!blessed.contains("vehicles = \"<= 1\""), "{blessed}");
    let o = run(&["suite", "run", copy.to_str().unwrap(), "--out", out_s, "--reuse"]);
    assert!(o.status.success(), "blessed suite fails:\n{}\n{}", stdout(&o), stderr(&o));
}

#[test]
fn malformed_suites_are_located_errors() {
    let bad = root().join("tests/fixtures/suite_bad.toml");
    let o = run(&["suite", "run", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("suite_bad.toml:6:1: unknown metric `vehicels`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let o = run(&["suite", "run", "/nonexistent/suite.toml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cannot read"), "{}", stderr(&o));
    for args in [vec!["suite", "--help"], vec!["suite", "run", "--help"], vec!["suite", "bless", "--help"]] {
        let o = run(&args);
        assert!(o.status.success() && stdout(&o).contains("Usage:"), "{args:?}");
    }
}

#[test]
fn drives_that_once_collided_stay_clear() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let suite = root().join("scenarios/suites/traffic.toml");
    let junit = tmp.path().join("traffic.xml");
    let o = run(&["suite", "run", suite.to_str().unwrap(), "--jobs", "2", "--junit", junit.to_str().unwrap()]);
    assert!(o.status.success(), "traffic suite failed:\n{}\n{}", stdout(&o), stderr(&o));
    let xml = std::fs::read_to_string(&junit).unwrap();
    let seeds = [4, 41, 1, 5, 10, 13, 15, 21, 27, 34, 1001];
    for seed in seeds {
        assert!(xml.contains(&format!("classname=\"traffic.default-s{seed}\"")), "{xml}");
    }
    assert!(xml.contains("name=\"ego_collisions &lt;= 0\"") && !xml.contains("<failure"), "{xml}");
    assert_eq!(xml.matches("name=\"unlabelled_maneuvers &lt;= 0\"").count(), seeds.len(), "{xml}");
}

#[test]
fn ground_truth_holds_on_every_network_kind() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let suite = root().join("scenarios/suites/ground_truth.toml");
    let junit = tmp.path().join("gt.xml");
    let out = tmp.path().join("runs");
    let o = run(&["suite", "run", suite.to_str().unwrap(), "--jobs", "2", "--out", out.to_str().unwrap(), "--junit", junit.to_str().unwrap()]);
    assert!(o.status.success(), "ground-truth suite failed:\n{}\n{}", stdout(&o), stderr(&o));
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(xml.matches("name=\"unlabelled_maneuvers &lt;= 0\"").count(), 40, "{xml}");
    assert!(!xml.contains("<failure"), "{xml}");
}
