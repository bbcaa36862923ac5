//! Replays the committed fuzz corpus and every crasher of sim's fuzz targets
//! (run files, scenario and driver-profile TOML) through the same entry
//! points, so a fixed crash that comes back fails CI on stable. See
//! anticipator/tests/fuzz_corpus.rs for the anticipator's parsers.

use std::path::{Path, PathBuf};

use sim::driver::{DriverPopulation, DriverProfile};
use sim::scenario::Scenario;

fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for dir in [fuzz.join("corpus").join(target), fuzz.join("artifacts").join(target)] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries {
            let path = e.expect("corpus entry").path();
            if path.is_file() {
                let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                out.push((path, bytes));
            }
        }
    }
    out.sort();
    out
}

fn replay(target: &str, min_seeds: usize, f: impl Fn(&[u8])) {
    let inputs = inputs(target);
    assert!(inputs.len() >= min_seeds, "fuzz/corpus/{target} holds {} inputs, expected at least {min_seeds}", inputs.len());
    for (path, bytes) in &inputs {
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(bytes)));
        assert!(outcome.is_ok(), "{} panicked", path.display());
    }
}

#[test]
fn run_file_corpus_never_panics_and_the_seed_reads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("run.mcap");
    replay("run_file", 1, |data| {
        std::fs::write(&path, data).expect("write input");
        let _ = sim::record::read_run(&path);
    });
    let (seed, bytes) = inputs("run_file").into_iter().find(|(p, _)| p.to_string_lossy().contains("/corpus/")).expect("a seed");
    std::fs::write(&path, bytes).expect("write seed");
    let run = sim::record::read_run(&path).unwrap_or_else(|e| panic!("{}: {e}", seed.display()));
    assert_eq!(run.episodes.len(), 1);
}

/// The committed seeds of `target` (not its crashers), as text.
fn seeds(target: &str) -> Vec<(PathBuf, String)> {
    inputs(target)
        .into_iter()
        .filter(|(p, _)| p.to_string_lossy().contains("/corpus/"))
        .map(|(p, b)| {
            let text = String::from_utf8(b).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, text)
        })
        .collect()
}

#[test]
fn scenario_corpus_never_panics_and_the_seeds_parse() {
    replay("scenario_toml", 2, |data| {
        if let Ok(text) = std::str::from_utf8(data) {
            if let Ok(sc) = Scenario::parse(text, "fuzz.toml") {
                let _ = sc.driver_overrides();
                let _ = sc.to_toml();
            }
        }
    });
    // Valid seeds, so the fuzzer starts from inputs that reach past parsing.
    for (path, text) in seeds("scenario_toml") {
        Scenario::parse(&text, "seed.toml").unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

#[test]
fn population_corpus_never_panics_and_the_seed_parses() {
    replay("population_toml", 1, |data| {
        if let Ok(text) = std::str::from_utf8(data) {
            if let Ok(p) = DriverPopulation::from_toml_str(text, "fuzz.population.toml") {
                let _ = p.to_toml();
                let _ = p.draw(&DriverProfile::default(), 7);
            }
        }
    });
    for (path, text) in seeds("population_toml") {
        let p = DriverPopulation::from_toml_str(&text, "seed.population.toml").unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        p.draw(&DriverProfile::default(), 7).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

#[test]
fn profile_corpus_never_panics_and_the_seed_parses() {
    replay("profile_toml", 1, |data| {
        if let Ok(text) = std::str::from_utf8(data) {
            if let Ok(p) = DriverProfile::from_toml_str(text, "fuzz.toml") {
                let _ = p.to_toml();
            }
        }
    });
    for (path, text) in seeds("profile_toml") {
        DriverProfile::from_toml_str(&text, "seed.toml").unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}
