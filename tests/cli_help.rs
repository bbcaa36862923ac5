//! Every command explains itself, and bad flags are errors, not panics.

mod common;
use common::*;

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["import", "--help"],
        vec!["import", "brain4cars", "--help"],
        vec!["features", "--help"],
        vec!["features", "check", "--help"],
        vec!["features", "extract", "--help"],
        vec!["split", "--help"],
        vec!["run", "--help"],
        vec!["train", "--help"],
        vec!["eval", "--help"],
        vec!["paper", "--help"],
        vec!["bench", "--help"],
        vec!["calibrate", "--help"],
    ] {
        let o = run(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let text = stdout(&o);
        assert!(text.contains("Usage:"), "{args:?}: {text}");
        assert!(text.lines().count() > 3, "{args:?} says too little: {text}");
    }
}

#[test]
fn bad_flags_and_paths_are_clear_errors() {
    let o = run(&["import", "brain4cars"]);
    assert_eq!(o.status.code(), Some(2), "a missing --out is a usage error");
    assert!(stderr(&o).contains("--out"));

    let o = run(&["split", "--folds", "1", "--out", "x.json"]);
    assert_eq!(o.status.code(), Some(2));

    let o = run(&["features", "check", "--params", "/nonexistent/params", "--reference", "/nonexistent/folds"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("/nonexistent/folds") && err.contains("not a directory"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
