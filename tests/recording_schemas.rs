//! Issue 20, must-show 2: a run file's messages are valid for their
//! schemas. A short real simulation (SUMO from the project's `.venv`,
//! through the CLI as a user runs it) writes `run.mcap`; then every message
//! of every channel is validated
//!
//! * against the JSON Schema the file itself carries for the channel (its
//!   MCAP schema record), for every channel, `b4c.*` and `foxglove.*`;
//! * and, on a `foxglove.*` channel, against the official Foxglove schema
//!   of that name (`tests/fixtures/foxglove-schemas`, from
//!   `@foxglove/schemas` 2.x), which is what Foxglove's viewer expects.
//!
//! The validator is Python's `jsonschema` (pinned in requirements.txt, in
//! `.venv`): wheels that install in seconds, where the Rust crate would add
//! its build to every cold CI run. A validator that passes everything
//! proves nothing, so a negative control goes with each channel: its first
//! message with a required field taken out must be rejected (and a schema
//! that requires nothing fails the test, since nothing could fail it).
//!
//! Without `.venv` (or without jsonschema in it) the test skips, under
//! `tests/common/require.rs`'s rule (`B4C_REQUIRE_SUMO=1` makes it fail).

mod common;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{b4c, require, stderr, stdout, GRID_SCENARIO};

/// Every channel a run file has; each must be present with messages, so a
/// channel that stops being written (or one whose messages a short drive
/// never produces) is noticed rather than passing with nothing checked.
const TOPICS: [&str; 13] = [
    "/episode",
    "/inside",
    "/outside",
    "/ego/state",
    "/ego/pose",
    "/tf",
    "/ego/location",
    "/scene/traffic",
    "/scene/roads",
    "/intentions",
    "/ground_truth",
    "/episodes",
    "/head/true",
];

/// Validates each channel of a manifest (argv[1]) and prints one JSON
/// object: per topic, the message count, the number of errors and the first
/// few, and whether the negative control was rejected.
const VALIDATOR: &str = r#"
import json, pathlib, sys
from jsonschema import Draft202012Validator, validators

manifest = json.loads(pathlib.Path(sys.argv[1]).read_text())
official_dir = pathlib.Path(sys.argv[2])

def validator(schema):
    # Foxglove's schemas name no draft; b4c's name 2020-12.
    cls = validators.validator_for(schema, default=Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)

out = {}
for ch in manifest:
    name = ch["schema_name"]
    res = {"schema_name": name, "messages": 0, "error_count": 0, "errors": [], "control": None}
    out[ch["topic"]] = res
    carried = json.loads(ch["schema"])
    against = [("carried", carried, validator(carried))]
    if name.startswith("foxglove."):
        path = official_dir / (name[len("foxglove."):] + ".json")
        if not path.exists():
            res["error_count"] += 1
            res["errors"].append(f"no official schema {path} for {name}")
            continue
        official = json.loads(path.read_text())
        against.append(("official", official, validator(official)))
    first = None
    with open(ch["messages"]) as f:
        for n, line in enumerate(f):
            msg = json.loads(line)
            if first is None:
                first = msg
            res["messages"] += 1
            for label, _, v in against:
                for e in v.iter_errors(msg):
                    res["error_count"] += 1
                    if len(res["errors"]) < 5:
                        res["errors"].append(f"{label} schema, message {n}, at {e.json_path}: {e.message[:300]}")
    # The control runs against the schema that is the contract: the
    # official one for foxglove.*, the carried one for b4c.*.
    label, schema, v = against[-1]
    required = schema.get("required", [])
    if first is None:
        res["control"] = "no message to alter"
    elif not required:
        res["control"] = f"the {label} schema requires no field: no message could fail it"
    else:
        bad = dict(first)
        bad.pop(required[0], None)
        res["control"] = "rejected" if not v.is_valid(bad) else f"a message without {required[0]!r} passed the {label} schema"
print(json.dumps(out))
"#;

/// One channel of the file: its schema record and its message bodies.
struct Channel {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    message_encoding: String,
    schema: String,
    bodies: Vec<Vec<u8>>,
}

fn channels(path: &Path) -> BTreeMap<u16, Channel> {
    let bytes = std::fs::read(path).expect("read the run file");
    let mut out: BTreeMap<u16, Channel> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a readable message");
        let ch = out.entry(m.channel.id).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap_or_else(|| panic!("{} has no schema", m.channel.topic));
            Channel {
                topic: m.channel.topic.clone(),
                schema_name: s.name.clone(),
                schema_encoding: s.encoding.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                schema: String::from_utf8(s.data.to_vec()).expect("a UTF-8 schema"),
                bodies: Vec::new(),
            }
        });
        ch.bodies.push(m.data.into_owned());
    }
    out
}

/// The channels as the validator reads them: a manifest, and one JSON
/// Lines file of bodies per channel.
fn write_manifest(dir: &Path, chans: &BTreeMap<u16, Channel>) -> PathBuf {
    let mut manifest = Vec::new();
    for (id, ch) in chans {
        let path = dir.join(format!("channel-{id}.jsonl"));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
        for body in &ch.bodies {
            // A raw line break can only be whitespace between JSON tokens
            // (strings escape theirs), so a space in its place keeps the
            // message's meaning and one message per line.
            let line: Vec<u8> = body.iter().map(|&b| if b == b'\n' || b == b'\r' { b' ' } else { b }).collect();
            f.write_all(&line).and_then(|_| f.write_all(b"\n")).expect("write");
        }
        f.flush().expect("flush");
        manifest.push(serde_json::json!({
            "topic": ch.topic,
            "schema_name": ch.schema_name,
            "schema": ch.schema,
            "messages": path,
        }));
    }
    let path = dir.join("manifest.json");
    std::fs::write(&path, serde_json::to_vec(&manifest).expect("json")).expect("write manifest");
    path
}

#[test]
fn every_run_file_message_is_valid_for_its_schema() {
    let Some(py) = require::sumo_python_with("jsonschema", "4.") else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = dir.path().join("grid-test.toml");
    std::fs::write(&scenario, GRID_SCENARIO).expect("write scenario");
    let run = dir.path().join("run.mcap");
    let o = b4c()
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&run)
        .arg("--work-dir")
        .arg(dir.path().join("work"))
        .output()
        .expect("b4c runs");
    assert!(o.status.success(), "b4c run failed:\n{}\n{}", stdout(&o), stderr(&o));

    let chans = channels(&run);
    let topics: Vec<&str> = chans.values().map(|c| c.topic.as_str()).collect();
    for t in TOPICS {
        assert!(topics.contains(&t), "the run file has no messages on {t} (it has {topics:?})");
    }
    for ch in chans.values() {
        assert_eq!(
            (ch.schema_encoding.as_str(), ch.message_encoding.as_str()),
            ("jsonschema", "json"),
            "{}: only JSON messages with JSON Schemas are checked here",
            ch.topic
        );
        assert!(
            ch.schema_name.starts_with("b4c.") || ch.schema_name.starts_with("foxglove."),
            "{}: schema {} is neither b4c's nor Foxglove's",
            ch.topic,
            ch.schema_name
        );
    }

    let manifest = write_manifest(dir.path(), &chans);
    let official = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/foxglove-schemas");
    let o = Command::new(&py).arg("-c").arg(VALIDATOR).arg(&manifest).arg(&official).output().expect("python runs");
    assert!(o.status.success(), "the validator failed:\n{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("the validator's JSON");

    let mut failures = Vec::new();
    for (topic, r) in report.as_object().expect("an object") {
        let (messages, errors) = (r["messages"].as_u64().unwrap_or(0), r["error_count"].as_u64().unwrap_or(0));
        eprintln!("{topic:16} {:24} {messages:6} messages, {errors} errors, control {}", r["schema_name"].as_str().unwrap_or(""), r["control"]);
        if errors > 0 {
            failures.push(format!("{topic} ({}): {errors} errors, first: {}", r["schema_name"], r["errors"]));
        }
        if r["control"] != "rejected" {
            failures.push(format!("{topic} ({}): negative control: {}", r["schema_name"], r["control"]));
        }
    }
    assert!(failures.is_empty(), "messages invalid for their schemas:\n{}", failures.join("\n"));

    // The file still reads back as a run (drive and cut episodes).
    let back = sim::record::read_run(&run).expect("the run file reads back");
    let inside = chans.values().find(|c| c.topic == "/inside").map_or(0, |c| c.bodies.len());
    assert_eq!(back.drive.frame_count(), inside);
    let refs = chans.values().find(|c| c.topic == "/episodes").map_or(0, |c| c.bodies.len());
    assert_eq!(back.episodes.len(), refs);
}
