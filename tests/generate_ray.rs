//! Distributed generation through Ray: a local Ray head on loopback, the
//! project's driver (scripts/ray_generate.py, one Ray task per shard), and
//! the result compared with a local `b4c generate` of the same options,
//! manifest and episode files byte for byte.
//!
//! Needs `.venv-ray` (`make setup-ray`; `make test` makes it) and SUMO's
//! `.venv`. Without them it skips, under `tests/common/require.rs`'s rule
//! (`B4C_REQUIRE_RAY=1` / `B4C_REQUIRE_SUMO=1` make it fail).

mod common;
mod common_generate;

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use std::os::unix::process::CommandExt;

use common::require;
use common_generate::{b4c, generate_cmd, tree};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Ray head started by this test (`ray start --head --block`, in its own
/// process group), stopped with its whole group when dropped; nothing else
/// on the machine is touched.
struct RayHead {
    child: Child,
    temp: PathBuf,
}

impl Drop for RayHead {
    fn drop(&mut self) {
        let group = format!("-{}", self.child.id());
        // `--`: without it `kill` reads the negative process group id as an
        // option and signals nothing.
        let _ = Command::new("kill").args(["-s", "TERM", "--", &group]).status();
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline {
            if self.child.try_wait().ok().flatten().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        // Raylet and GCS are in the group too; whatever still runs goes now.
        let _ = Command::new("kill").args(["-s", "KILL", "--", &group]).status();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.temp);
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

fn start_head(venv: &Path) -> (RayHead, String) {
    let port = free_port();
    // Ray's unix sockets live under the temp dir, whose path must stay short.
    let temp = PathBuf::from(format!("/tmp/b4c-ray-{}", std::process::id()));
    let child = Command::new(venv.join("bin/ray"))
        .args(["start", "--head", "--block", "--node-ip-address=127.0.0.1", "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats"])
        .arg(format!("--port={port}"))
        .arg(format!("--temp-dir={}", temp.display()))
        .env("RAY_USAGE_STATS_ENABLED", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .expect("start ray");
    let head = RayHead { child, temp: temp.clone() };
    // The head writes its GCS address here once it is up (Ray may bind the
    // machine's address rather than 127.0.0.1; this is the one to use).
    let marker = temp.join("ray_current_cluster");
    let deadline = Instant::now() + Duration::from_secs(120);
    let addr = loop {
        if let Some(a) = std::fs::read_to_string(&marker).ok().map(|t| t.trim().to_string()).filter(|t| !t.is_empty()) {
            if TcpStream::connect(&a).is_ok() {
                break a;
            }
        }
        assert!(Instant::now() < deadline, "the Ray head did not come up (port {port})");
        std::thread::sleep(Duration::from_millis(200));
    };
    (head, addr)
}

#[test]
fn ray_generation_matches_the_local_run() {
    let Some(venv) = require::ray() else { return };
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let n = 10;

    let local = tmp.path().join("local");
    let o = generate_cmd(&local, &work, n, 2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let (head, addr) = start_head(&venv);
    let ray_out = tmp.path().join("ray");
    let o = Command::new(venv.join("bin/python"))
        .arg(repo().join("scripts/ray_generate.py"))
        .arg("--b4c")
        .arg(b4c())
        .arg("--address")
        .arg(&addr)
        .arg("--out")
        .arg(&ray_out)
        .args(["--episodes", &n.to_string(), "--shard-size", "5", "--seed", "11"])
        .arg("--work-dir")
        .arg(&work)
        .env("RAY_USAGE_STATS_ENABLED", "0")
        .output()
        .unwrap();
    drop(head);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "ray_generate.py failed: {err}");
    let summary: serde_json::Value = serde_json::from_slice(o.stdout.trim_ascii()).unwrap_or_else(|e| panic!("{e}: {err}"));
    assert_eq!(summary["shards_scheduled"], 2, "{summary}");
    assert_eq!(summary["written"], n, "{summary}");

    let (a, b) = (tree(&local), tree(&ray_out));
    assert_eq!(a.get("manifest.jsonl"), b.get("manifest.jsonl"), "manifests differ");
    assert!(a == b, "the Ray data set differs from the local one");
    let o = Command::new(b4c()).args(["dataset", "verify"]).arg(&ray_out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
