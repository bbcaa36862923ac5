//! Faults caused for real, end to end: a disk that fills during
//! `b4c generate`, a generate worker killed in the middle of a shard, a
//! network SUMO rejects, a network netconvert could not finish writing,
//! outputs that cannot be written. Each must give a
//! clear error naming what failed and a non-zero exit, leave no half
//! file, and (for generate) resume to the bytes of an uninterrupted run.
//!
//! Without the project's `.venv` the SUMO cases skip, under
//! `tests/common/require.rs`'s rule (`B4C_REQUIRE_SUMO=1` makes them fail).

mod common;
mod common_generate;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::require;
use common_generate::{b4c, generate_cmd, tree};

/// The data set the generate cases make: 12 episodes in shards of 5
/// (`generate_cmd`'s seed and shard size).
fn generate_12(out: &Path, work: &Path, jobs: usize) -> Command {
    generate_cmd(out, work, 12, jobs)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Files a killed or failed writer could leave half-written: anything in
/// the data set but the lock files, the manifest, dataset.json and
/// complete `episodes/NNNNNN.mcap`.
fn stray_files(dir: &Path) -> Vec<String> {
    tree(dir)
        .into_keys()
        .filter(|k| {
            let episode = k.strip_prefix("episodes/").and_then(|f| f.strip_suffix(".mcap")).is_some_and(|n| n.len() == 6 && n.bytes().all(|b| b.is_ascii_digit()));
            !(episode || k == "manifest.jsonl" || k == "dataset.json")
        })
        .collect()
}

/// A small tmpfs mounted for the test, unmounted when dropped; `None` where
/// this process may not mount (then the write limit stands in for it).
struct SmallDisk {
    dir: PathBuf,
}

impl SmallDisk {
    fn mount(dir: &Path, size: &str) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).ok()?;
        let ok = Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"]).arg(dir).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
        ok.then(|| SmallDisk { dir: dir.to_path_buf() })
    }

    /// "Frees space": the same files, a larger disk.
    fn grow(&self, size: &str) {
        let s = Command::new("mount").args(["-o", &format!("remount,size={size}")]).arg(&self.dir).status().expect("mount");
        assert!(s.success(), "remount {} failed", self.dir.display());
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

#[test]
fn a_disk_that_fills_during_generate_is_named_and_the_run_resumes_to_the_same_bytes() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let reference = tmp.path().join("reference");
    let o = generate_12(&reference, &work, 1).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let want = tree(&reference);

    // An episode file is about 100 kB: 700 kB holds shard 0 and part of
    // shard 1, so the disk fills inside a shard.
    let mount_at = tmp.path().join("disk");
    let disk = SmallDisk::mount(&mount_at, "700k");
    let out = mount_at.join("ds");
    let o = match &disk {
        Some(_) => generate_12(&out, &work, 1).output().unwrap(),
        None => {
            // No mount here: a per-file write limit (bash's `ulimit -f`, in
            // kB, with SIGXFSZ ignored so the write fails with EFBIG) makes
            // the first episode's write fail instead.
            std::fs::create_dir_all(&mount_at).unwrap();
            let mut c = generate_12(&out, &work, 1);
            let line = format!("trap '' XFSZ; ulimit -f 50; exec {}", shell_words(&c));
            c = Command::new("bash");
            c.args(["-c", &line]).stdout(Stdio::piped()).stderr(Stdio::piped());
            c.output().unwrap()
        }
    };
    let err = stderr(&o);
    eprintln!("{}: {err}", if disk.is_some() { "tmpfs" } else { "write limit" });
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device") || err.contains("File too large"), "{err}");
    assert!(err.contains("episodes/0000") && err.contains("run the same command again to resume"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(stray_files(&out), Vec::<String>::new(), "half-written files left");
    let kept = tree(&out).keys().filter(|k| k.starts_with("episodes/")).count();
    if disk.is_some() {
        assert!((6..10).contains(&kept), "{kept} episodes kept: the disk should fill inside shard 1");
    }

    // Space freed, the same command: the uninterrupted run's bytes.
    match &disk {
        Some(d) => d.grow("64m"),
        None => {}
    }
    let o = generate_12(&out, &work, 1).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(tree(&out) == want, "the resumed data set differs from the uninterrupted one");
}

/// The command line of `c`, quoted for bash.
fn shell_words(c: &Command) -> String {
    std::iter::once(c.get_program()).chain(c.get_args()).map(|a| format!("'{}'", a.to_string_lossy().replace('\'', "'\\''"))).collect::<Vec<_>>().join(" ")
}

/// The pids of `pid`'s children (Linux's /proc children list).
fn children(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

#[test]
fn a_generate_worker_killed_mid_shard_is_named_and_the_run_resumes_to_the_same_bytes() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let reference = tmp.path().join("reference");
    let o = generate_12(&reference, &work, 2).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let want = tree(&reference);

    let out = tmp.path().join("ds");
    let mut child = generate_12(&out, &work, 2).spawn().unwrap();
    // Wait for the first episode on disk: the workers are then inside
    // their shards. Kill one of them (SUMO runs inside it).
    let t0 = Instant::now();
    while !std::fs::read_dir(out.join("episodes")).is_ok_and(|mut d| d.next().is_some()) {
        assert!(t0.elapsed() < Duration::from_secs(300), "no episode written in 300 s");
        assert!(child.try_wait().unwrap().is_none(), "generate ended before the kill");
        std::thread::sleep(Duration::from_millis(20));
    }
    let workers = children(child.id());
    assert!(!workers.is_empty(), "no worker process found");
    let victim = workers[0];
    let s = Command::new("kill").args(["-9", &victim.to_string()]).status().unwrap();
    assert!(s.success());
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    eprintln!("{err}");
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("(pid {victim}) was killed by signal 9 (SIGKILL) in the middle of shard")), "{err}");
    assert!(err.contains("run the same command again to resume") && !err.contains("panicked"), "{err}");

    let o = generate_12(&out, &work, 2).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stray_files(&out), Vec::<String>::new());
    assert!(tree(&out) == want, "the resumed data set differs from the uninterrupted one");
}

#[test]
fn a_network_sumo_rejects_is_named_and_leaves_no_run_file() {
    let Some(_) = require::sumo() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/ground-truth");
    // The shipped town with its junctions taken out: well-formed XML that
    // b4c's own reader takes, but SUMO refuses (edges name unknown nodes).
    let net = std::fs::read_to_string(shipped.join("town.net.xml")).unwrap();
    let without: String = net.lines().filter(|l| !l.trim_start().starts_with("<junction ") && !l.trim_start().starts_with("<request ") && l.trim() != "</junction>").map(|l| format!("{l}\n")).collect();
    std::fs::write(tmp.path().join("town.net.xml"), without).unwrap();
    let scenario = std::fs::read_to_string(shipped.join("town.toml")).unwrap();
    std::fs::write(tmp.path().join("town.toml"), scenario).unwrap();
    let run = tmp.path().join("out/run.mcap");
    let o = Command::new(b4c()).arg("run").arg(tmp.path().join("town.toml")).arg("--out").arg(&run).args(["--duration-s", "10"]).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("SUMO cannot start") && err.contains("Unknown from-node"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!run.exists(), "a run file was written");
    let left: Vec<_> = std::fs::read_dir(tmp.path().join("out")).map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).collect()).unwrap_or_default();
    assert!(left.is_empty(), "files left in the output directory: {left:?}");
}

#[test]
fn outputs_that_cannot_be_written_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let under = |rel: &str| file.join(rel).display().to_string();
    let cases: Vec<Vec<String>> = vec![
        vec!["run".into(), "--out".into(), under("run.mcap"), "--duration-s".into(), "5".into()],
        vec!["generate".into(), "--episodes".into(), "4".into(), "--out".into(), under("ds")],
        vec!["train".into(), "--setting".into(), "lane".into(), "--model".into(), "f-rnn-el".into(), "--epochs".into(), "300".into(), "--out".into(), under("m.safetensors")],
        vec!["realism".into(), "--synthetic".into(), tmp.path().display().to_string(), "--out".into(), under("r")],
        vec!["stress".into(), "--sweep".into(), "cue-lead-s=1,2".into(), "--episodes".into(), "4".into(), "--out".into(), under("s")],
    ];
    for args in cases {
        let t0 = Instant::now();
        let o = Command::new(b4c()).args(&args).output().unwrap();
        let err = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(&format!("{} is a file, not a directory", file.display())) || err.contains("Not a directory"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        eprintln!("{args:?}: {:.1} s: {}", t0.elapsed().as_secs_f64(), err.trim());
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a directory");
}

#[test]
fn a_network_cut_by_a_write_limit_never_enters_the_cache() {
    let Some(_) = require::sumo() else { return };
    // netconvert exits 0 when its writes fail; under bash's `ulimit -f 50`
    // (kB, SIGXFSZ ignored) the grid's network is cut at 50 kB.
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("work");
    let c = generate_12(&tmp.path().join("ds"), &work, 1);
    let line = format!("trap '' XFSZ; ulimit -f 50; exec {}", shell_words(&c));
    let o = Command::new("bash").args(["-c", &line]).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("netconvert wrote an unreadable network"), "{err}");
    let cached: Vec<_> = std::fs::read_dir(work.join("networks")).map(|d| d.filter_map(Result::ok).map(|e| e.file_name()).collect()).unwrap_or_default();
    assert!(cached.is_empty(), "left in the network cache: {cached:?}");
    // Without the limit the same command makes the network and the data.
    let o = generate_12(&tmp.path().join("ds"), &work, 1).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}
