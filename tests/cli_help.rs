//! Every command explains itself, and bad flags are errors, not panics.

mod common;
use common::*;

/// Every command and subcommand, with the flags its README section and help
/// promise. The commands are also discovered from the help itself (below),
/// so one added without a line here fails the test.
const COMMANDS: &[(&str, &[&str])] = &[
    ("", &[]),
    ("import", &[]),
    ("import brain4cars", &["--params", "--out"]),
    ("features", &[]),
    ("features check", &["--params", "--episodes", "--reference", "--min-matched", "--max-diff"]),
    ("features extract", &["--params", "--episodes", "--layout", "--out"]),
    ("split", &["--params", "--episodes", "--folds", "--out"]),
    (
        "run",
        &["--out", "--seed", "--duration-s", "--work-dir", "--driver", "--set", "--keep-inputs", "--threads", "--bench", "--repeat", "--rerun", "--spawn"],
    ),
    ("train", &["--setting", "--fold", "--model", "--out", "--folds", "--epochs", "--seed", "--threads", "--data", "--validation-fraction"]),
    ("eval", &["--model", "--fold", "--folds", "--episodes", "--params", "--run", "--threshold"]),
    (
        "paper",
        &[
            "--data", "--out", "--plots-from", "--models", "--settings", "--protocols", "--epochs", "--max-folds", "--no-grouped",
            "--no-published", "--split", "--baselines", "--no-baselines", "--no-deep", "--from", "--pretrain-synthetic", "--pretrain-epochs",
            "--patience", "--random-settings", "--random-models", "--no-random", "--max-fpp", "--min-ttm", "--grouped-models",
            "--no-grouped-models",
        ],
    ),
    ("bench", &[]),
    ("bench train", &["--folds", "--epochs", "--threads"]),
    ("bench infer", &["--model", "--updates"]),
    ("bench baselines", &["--folds", "--baselines"]),
    ("bench generate", &["--episodes", "--full-episodes", "--jobs", "--work-dir", "--seed"]),
    ("bench memory", &["--drive-s", "--episodes", "--jobs", "--scratch"]),
    ("calibrate", &["--params", "--episodes", "--base", "--out", "--report", "--population-out", "--holdout-fold"]),
    ("realism", &["--params", "--synthetic", "--run", "--out", "--model", "--epochs", "--folds", "--trees", "--real-fold", "--real-folds", "--seed", "--no-tstr"]),
    ("suite", &[]),
    ("suite run", &["--jobs", "--out", "--model", "--reuse", "--junit"]),
    ("suite bless", &["--from", "--margin", "--dry-run"]),
    ("stress", &["--model", "--sweep", "--episodes", "--jobs", "--out", "--scenario", "--seed", "--bootstrap", "--threshold", "--mix"]),
    ("generate", &["--scenario", "--episodes", "--jobs", "--out", "--seed", "--set", "--mix", "--shard-size", "--work-dir", "--plan-only"]),
    ("dataset", &[]),
    ("dataset verify", &[]),
    ("dataset finalize", &[]),
];

fn help_of(command: &str) -> String {
    let mut args: Vec<&str> = command.split_whitespace().collect();
    args.push("--help");
    let o = run(&args);
    assert!(o.status.success(), "b4c {command} --help: {}", stderr(&o));
    stdout(&o)
}

/// The subcommands a help text lists under `Commands:` (its own `help`
/// left out).
fn subcommands(help: &str) -> Vec<String> {
    let Some((_, rest)) = help.split_once("Commands:\n") else { return Vec::new() };
    rest.lines()
        .take_while(|l| !l.trim().is_empty())
        // Names sit two spaces in; wrapped descriptions further.
        .filter_map(|l| l.strip_prefix("  ").filter(|n| !n.starts_with(' ')))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != "help")
        .map(str::to_string)
        .collect()
}

#[test]
fn every_command_has_help_naming_its_flags() {
    let mut found = Vec::new();
    let mut queue = vec![String::new()];
    while let Some(command) = queue.pop() {
        let text = help_of(&command);
        assert!(text.contains("Usage:"), "b4c {command} --help: {text}");
        let expected = COMMANDS.iter().find(|(c, _)| *c == command).unwrap_or_else(|| panic!("`b4c {command}` has no line in COMMANDS"));
        for flag in expected.1 {
            // As clap lists an option: the flag then a space or a value name.
            let listed = text.lines().any(|l| l.trim_start().split([' ', ',']).any(|w| w == *flag));
            assert!(listed, "b4c {command} --help does not list {flag}:\n{text}");
        }
        for sub in subcommands(&text) {
            queue.push(if command.is_empty() { sub } else { format!("{command} {sub}") });
        }
        found.push(command);
    }
    found.sort();
    let mut listed: Vec<String> = COMMANDS.iter().map(|(c, _)| c.to_string()).collect();
    listed.sort();
    assert_eq!(found, listed, "COMMANDS and the help's command tree differ");
}

#[test]
fn a_command_without_its_subcommand_is_a_usage_error_listing_them() {
    for (command, sub) in [("import", "brain4cars"), ("features", "extract"), ("bench", "infer"), ("suite", "run"), ("dataset", "verify")] {
        let o = run(&[command]);
        assert_eq!(o.status.code(), Some(2), "b4c {command}: {}", stderr(&o));
        assert!(stderr(&o).contains(sub), "b4c {command}: {}", stderr(&o));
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

    let o = run(&["eval", "--no-such-flag"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--no-such-flag"), "{}", stderr(&o));
}
