//! Replays the committed suite-file fuzz corpus and crashers
//! (`fuzz/corpus/suite_toml/`, `fuzz/artifacts/suite_toml/`) through the
//! suite parser on stable. The parser lives in the binary crate, so it is
//! compiled into this test as the fuzz crate compiles it (fuzz/src/lib.rs);
//! their own few unit tests come along and run here a second time.

// At the crate root, so spec's `super::metrics` finds its sibling.
#[allow(dead_code)]
#[path = "../src/suite/metrics.rs"]
mod metrics;
#[allow(dead_code)]
#[path = "../src/suite/spec.rs"]
mod spec;

use std::path::Path;

#[test]
fn suite_corpus_never_panics() {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let mut seen = 0;
    for dir in [fuzz.join("corpus/suite_toml"), fuzz.join("artifacts/suite_toml")] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries {
            let path = e.expect("corpus entry").path();
            let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let Ok(text) = String::from_utf8(bytes) else { continue };
            let outcome = std::panic::catch_unwind(|| spec::Suite::parse(&text, Path::new("fuzz/suite.toml")));
            assert!(outcome.is_ok(), "{} panicked", path.display());
            seen += 1;
        }
    }
    assert!(seen >= 2, "fuzz/corpus/suite_toml holds {seen} inputs");
    // The seeds are the shipped suites, and they parse.
    for e in std::fs::read_dir(fuzz.join("corpus/suite_toml")).expect("the suite corpus") {
        let path = e.expect("corpus entry").path();
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if let Err(e) = spec::Suite::parse(&text, &path) {
            panic!("{}: {e}", path.display());
        }
    }
}
