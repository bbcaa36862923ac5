//! Helpers of the generation tests (tests/generate.rs, tests/generate_ray.rs).

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

pub fn b4c() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_b4c"))
}

/// `Some` when the project's SUMO environment is there; else a note (or a
/// failure under `B4C_REQUIRE_SUMO=1`).
pub fn sumo_or_skip() -> Option<()> {
    match sim::sumo::python_env::find(&sim::sumo::python_env::Lookup::new(std::env::var_os("B4C_PYTHON_ENV"), std::env::var_os("VIRTUAL_ENV"), sim::sumo::python_env::Lookup::process_dirs())) {
        Ok(_) => Some(()),
        Err(err) => {
            if std::env::var("B4C_REQUIRE_SUMO").is_ok_and(|v| v == "1") {
                panic!("{err}");
            }
            eprintln!("note: skipping: {err}");
            None
        }
    }
}

/// The small data set every generation test makes: 5-episode shards (so a
/// few shards), the embedded scenario, seed 11.
pub fn generate_cmd(out: &Path, work: &Path, episodes: usize, jobs: usize) -> Command {
    let mut c = Command::new(b4c());
    c.arg("generate")
        .args(["--episodes", &episodes.to_string(), "--jobs", &jobs.to_string(), "--shard-size", "5", "--seed", "11"])
        .arg("--out")
        .arg(out)
        .arg("--work-dir")
        .arg(work)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// Every file of a data set directory by relative path, lock files left
/// out (they hold nothing).
pub fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
            if rel.ends_with(".lock") {
                continue;
            }
            out.insert(rel, std::fs::read(&p).unwrap());
        }
    }
    out
}
