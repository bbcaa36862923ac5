//! Generated data sets on disk: a directory of MCAP episodes with a JSON
//! Lines manifest, written so that a writer killed at any moment leaves
//! only complete episodes behind, and read back as a stream.
//!
//! Layout of a data set directory:
//!
//! | path | what |
//! |---|---|
//! | `dataset.json` | [`DatasetInfo`]: size, shard size, and what made it (opaque here) |
//! | `manifest.jsonl` | one [`ManifestEntry`] per episode; canonical (sorted by index) once complete |
//! | `episodes/NNNNNN.mcap` | episode `NNNNNN` (the global index, zero-padded) |
//!
//! Durability: an episode is written to a temporary file, synced, renamed to
//! its final name and its directory synced; only then is its manifest line
//! appended (under a lock, one `write` per line, synced). A file under its
//! final name is therefore always complete; a manifest line always names a
//! durable file. [`repair`] rebuilds the manifest from what is on disk.
//!
//! This module knows nothing of how episodes are made (SUMO lives in the
//! `sim` crate): the generator's description is an opaque JSON value.

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomic_file::{write_atomically, TEMP_MARK};
use crate::episode::Episode;
use crate::episode_mcap::{read_episode_from_bytes, write_episode_to, EpisodeFileError};
use crate::model::io::sha256_hex;

/// Version of the directory layout and manifest schema.
pub const FORMAT_VERSION: u32 = 1;
pub const INFO_FILE: &str = "dataset.json";
pub const MANIFEST_FILE: &str = "manifest.jsonl";
pub const EPISODES_DIR: &str = "episodes";
/// Held exclusively by the one process that prepares or finalises a data
/// set (a generation's coordinator), so two never repair one directory.
pub const COORDINATOR_LOCK: &str = ".coordinator.lock";
/// Held shared by every process writing episodes, exclusively by a repair:
/// a repair waits until the writers of a killed run have exited.
pub const WRITERS_LOCK: &str = ".writers.lock";

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io { path: String, source: io::Error },
    #[error("{path}: {message}")]
    Format { path: String, message: String },
    #[error("{0}")]
    Episode(#[from] EpisodeFileError),
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.display().to_string(), source }
}

/// `dataset.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    pub format_version: u32,
    /// Episodes the data set holds when complete.
    pub episodes: usize,
    /// Episodes per shard (a shard is the unit of work; episode `i` belongs
    /// to shard `i / shard_size`).
    pub shard_size: usize,
    /// What made the episodes; compared on resume, never interpreted here.
    pub generator: serde_json::Value,
}

impl DatasetInfo {
    pub fn shard_count(&self) -> usize {
        self.episodes.div_ceil(self.shard_size.max(1))
    }

    /// The global indices of shard `k`'s episodes.
    pub fn shard_indices(&self, k: usize) -> std::ops::Range<usize> {
        let s = self.shard_size.max(1);
        (k * s).min(self.episodes)..((k + 1) * s).min(self.episodes)
    }
}

/// One line of `manifest.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Global index: position in the data set, whatever made it.
    pub index: usize,
    /// The episode's own id (inside the file).
    pub id: String,
    /// Relative to the data set directory.
    pub file: String,
    /// Scenario name and the seed of the drive it was cut from (synthetic
    /// episodes); empty and 0 for others.
    pub scenario: String,
    pub seed: u64,
    pub shard: usize,
    /// The maneuver (`end_action`, `lchange`, ...).
    pub label: String,
    pub frames: usize,
    /// Frames with a tracked face (landmarks).
    pub tracked_frames: usize,
    pub maneuver_start_frame: usize,
    pub bytes: u64,
    pub sha256: String,
}

/// `episodes/NNNNNN.mcap`, relative to the data set directory.
pub fn episode_file(index: usize) -> String {
    format!("{EPISODES_DIR}/{index:06}.mcap")
}

/// The index of a final episode file name (`000123.mcap` -> 123).
pub fn index_of_file_name(name: &str) -> Option<usize> {
    let stem = name.strip_suffix(".mcap")?;
    if stem.len() < 6 || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    stem.parse().ok()
}

/// An episode's MCAP bytes (deterministic for an episode).
pub fn encode_episode(ep: &Episode) -> Result<Vec<u8>, EpisodeFileError> {
    let mut cursor = io::Cursor::new(Vec::new());
    write_episode_to(&mut cursor, ep)?;
    Ok(cursor.into_inner())
}

/// The manifest line of an episode stored at `index` with these bytes.
pub fn entry_for(index: usize, shard: usize, bytes: &[u8], ep: &Episode) -> ManifestEntry {
    let (scenario, seed) = match &ep.source {
        crate::Source::Synthetic { scenario, seed } => (scenario.clone(), *seed),
        _ => (String::new(), 0),
    };
    ManifestEntry {
        index,
        id: ep.id.clone(),
        file: episode_file(index),
        scenario,
        seed,
        shard,
        label: ep.maneuver.name().to_string(),
        frames: ep.frame_count(),
        tracked_frames: ep.inside.iter().filter(|f| !f.landmarks_px.is_empty()).count(),
        maneuver_start_frame: ep.maneuver_start_frame,
        bytes: bytes.len() as u64,
        sha256: sha256_hex(bytes),
    }
}

/// Writes `bytes` to `dir/rel` durably ([`crate::atomic_file`]): a
/// reader never sees a partial file under `rel`, and a killed writer's
/// temporary file carries [`TEMP_MARK`] for [`repair`] to remove.
pub fn write_durable(dir: &Path, rel: &str, bytes: &[u8]) -> Result<(), DatasetError> {
    let target = dir.join(rel);
    let parent = target.parent().unwrap_or(dir).to_path_buf();
    fs::create_dir_all(&parent).map_err(io_at(&parent))?;
    write_atomically(&target, bytes).map_err(|e| io_at(&e.path)(e.source))
}

/// Appends one manifest line: under an exclusive lock of the manifest (so
/// lines of concurrent writers never interleave), one `write`, synced.
pub fn append_manifest(dir: &Path, entry: &ManifestEntry) -> Result<(), DatasetError> {
    let path = dir.join(MANIFEST_FILE);
    let mut line = serde_json::to_string(entry).map_err(|e| DatasetError::Format { path: path.display().to_string(), message: e.to_string() })?;
    line.push('\n');
    let mut f = OpenOptions::new().append(true).create(true).open(&path).map_err(io_at(&path))?;
    f.lock().map_err(io_at(&path))?;
    let result = f.write_all(line.as_bytes()).and_then(|()| f.sync_data());
    let _ = f.unlock();
    result.map_err(io_at(&path))
}

/// Opens (creating) one of the lock files of a data set directory.
pub fn lock_file(dir: &Path, name: &str) -> Result<File, DatasetError> {
    let path = dir.join(name);
    OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(io_at(&path))
}

pub fn read_info(dir: &Path) -> Result<DatasetInfo, DatasetError> {
    let path = dir.join(INFO_FILE);
    let text = fs::read_to_string(&path).map_err(io_at(&path))?;
    let info: DatasetInfo = serde_json::from_str(&text)
        .map_err(|e| DatasetError::Format { path: path.display().to_string(), message: format!("not a data set description: {e}") })?;
    if info.format_version != FORMAT_VERSION {
        return Err(DatasetError::Format {
            path: path.display().to_string(),
            message: format!("format version {} (this b4c reads {FORMAT_VERSION})", info.format_version),
        });
    }
    if info.shard_size == 0 {
        return Err(DatasetError::Format { path: path.display().to_string(), message: "shard_size is 0".into() });
    }
    Ok(info)
}

pub fn write_info(dir: &Path, info: &DatasetInfo) -> Result<(), DatasetError> {
    let mut text = serde_json::to_string_pretty(info)
        .map_err(|e| DatasetError::Format { path: INFO_FILE.into(), message: e.to_string() })?;
    text.push('\n');
    write_durable(dir, INFO_FILE, text.as_bytes())
}

/// The manifest's parsable lines, and how many lines were not (a line cut
/// short by a kill, or damage).
pub fn read_manifest(dir: &Path) -> Result<(Vec<ManifestEntry>, usize), DatasetError> {
    let path = dir.join(MANIFEST_FILE);
    let f = match File::open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok((Vec::new(), 0)),
        Err(e) => return Err(io_at(&path)(e)),
    };
    let mut entries = Vec::new();
    let mut bad = 0;
    for line in BufReader::new(f).split(b'\n') {
        let line = line.map_err(io_at(&path))?;
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        match serde_json::from_slice::<ManifestEntry>(&line) {
            Ok(e) => entries.push(e),
            Err(_) => bad += 1,
        }
    }
    Ok((entries, bad))
}

/// Writes the manifest canonically: one line per entry, sorted by index
/// (atomically, replacing the file).
pub fn write_manifest(dir: &Path, entries: &[ManifestEntry]) -> Result<(), DatasetError> {
    let mut sorted: Vec<&ManifestEntry> = entries.iter().collect();
    sorted.sort_by_key(|e| e.index);
    let mut text = String::new();
    for e in sorted {
        text += &serde_json::to_string(e).map_err(|e| DatasetError::Format { path: MANIFEST_FILE.into(), message: e.to_string() })?;
        text.push('\n');
    }
    write_durable(dir, MANIFEST_FILE, text.as_bytes())
}

/// The names in `episodes/`: final episode files by index, and the rest.
fn scan_episodes(dir: &Path) -> Result<(BTreeMap<usize, String>, Vec<String>), DatasetError> {
    let ep_dir = dir.join(EPISODES_DIR);
    let mut finals = BTreeMap::new();
    let mut others = Vec::new();
    let rd = match fs::read_dir(&ep_dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok((finals, others)),
        Err(e) => return Err(io_at(&ep_dir)(e)),
    };
    for entry in rd {
        let entry = entry.map_err(io_at(&ep_dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        match index_of_file_name(&name) {
            Some(i) => {
                finals.insert(i, format!("{EPISODES_DIR}/{name}"));
            }
            None => others.push(format!("{EPISODES_DIR}/{name}")),
        }
    }
    others.sort();
    Ok((finals, others))
}

/// What [`repair`] found and did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RepairReport {
    /// Episodes on disk whose manifest line checked out.
    pub kept: usize,
    /// Complete files without a manifest line (killed between the rename
    /// and the append): read, checked and given their line.
    pub adopted: usize,
    /// Unreadable or mismatching files removed (to be made again).
    pub removed_corrupt: usize,
    /// Temporary files of killed writers removed.
    pub removed_temporary: usize,
    /// Manifest lines dropped: cut short, duplicated, or naming a missing
    /// or different file.
    pub dropped_lines: usize,
}

/// Rebuilds the manifest from what is on disk and verified, so that a run
/// killed at any moment can continue: temporary files go; every final file
/// is checked against its manifest line (or read whole and given one);
/// the manifest is rewritten canonically. Returns the verified entries by
/// index. Episodes at or past `info.episodes` are left alone (and left out).
pub fn repair(dir: &Path, info: &DatasetInfo) -> Result<(BTreeMap<usize, ManifestEntry>, RepairReport), DatasetError> {
    let mut report = RepairReport::default();
    let (finals, others) = scan_episodes(dir)?;
    for name in others.iter().filter(|n| n.contains(TEMP_MARK)) {
        let p = dir.join(name);
        fs::remove_file(&p).map_err(io_at(&p))?;
        report.removed_temporary += 1;
    }
    let (lines, bad) = read_manifest(dir)?;
    report.dropped_lines += bad;
    let mut listed: BTreeMap<usize, ManifestEntry> = BTreeMap::new();
    for e in lines {
        if listed.contains_key(&e.index) || e.file != episode_file(e.index) {
            report.dropped_lines += 1;
        } else {
            listed.insert(e.index, e);
        }
    }
    let mut good = BTreeMap::new();
    for (&index, rel) in &finals {
        if index >= info.episodes {
            continue;
        }
        let path = dir.join(rel);
        let bytes = fs::read(&path).map_err(io_at(&path))?;
        let sha = sha256_hex(&bytes);
        match listed.remove(&index) {
            Some(e) if e.sha256 == sha && e.bytes == bytes.len() as u64 => {
                report.kept += 1;
                good.insert(index, e);
                continue;
            }
            Some(_) => report.dropped_lines += 1,
            None => {}
        }
        // No (matching) line: adopt the file if it is a whole episode.
        match read_episode_from_bytes(&bytes) {
            Ok(ep) => {
                report.adopted += 1;
                good.insert(index, entry_for(index, index / info.shard_size.max(1), &bytes, &ep));
            }
            Err(_) => {
                fs::remove_file(&path).map_err(io_at(&path))?;
                report.removed_corrupt += 1;
            }
        }
    }
    // Lines whose file is gone.
    report.dropped_lines += listed.keys().filter(|&&i| i < info.episodes).count();
    let entries: Vec<ManifestEntry> = good.values().cloned().collect();
    write_manifest(dir, &entries)?;
    Ok((good, report))
}

/// What `b4c dataset verify` reports.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct VerifyReport {
    pub dir: String,
    pub expected: usize,
    pub verified: usize,
    /// Indices with no manifest line, or whose file is gone.
    pub missing: Vec<usize>,
    /// Files whose bytes do not match their line (or cannot be read as an
    /// episode): `(file, why)`.
    pub corrupt: Vec<(String, String)>,
    /// Files in `episodes/` no manifest line names (temporary files too).
    pub extra: Vec<String>,
    /// Manifest lines that are unparsable, duplicated, out of range or
    /// point elsewhere than their index's file.
    pub bad_lines: usize,
    /// Episodes by label.
    pub labels: BTreeMap<String, usize>,
}

impl VerifyReport {
    pub fn ok(&self) -> bool {
        self.missing.is_empty() && self.corrupt.is_empty() && self.extra.is_empty() && self.bad_lines == 0 && self.verified == self.expected
    }
}

/// Checks every checksum of a data set against its files, and parses every
/// file as an episode.
pub fn verify(dir: &Path) -> Result<VerifyReport, DatasetError> {
    let info = read_info(dir)?;
    let (lines, bad) = read_manifest(dir)?;
    let (finals, others) = scan_episodes(dir)?;
    let mut report = VerifyReport { dir: dir.display().to_string(), expected: info.episodes, bad_lines: bad, ..Default::default() };
    let mut listed: BTreeMap<usize, ManifestEntry> = BTreeMap::new();
    for e in lines {
        if e.index >= info.episodes || e.file != episode_file(e.index) || listed.contains_key(&e.index) {
            report.bad_lines += 1;
        } else {
            listed.insert(e.index, e);
        }
    }
    for index in 0..info.episodes {
        let Some(e) = listed.get(&index) else {
            report.missing.push(index);
            continue;
        };
        let path = dir.join(&e.file);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(err) if err.kind() == io::ErrorKind::NotFound => {
                report.missing.push(index);
                continue;
            }
            Err(err) => {
                report.corrupt.push((e.file.clone(), err.to_string()));
                continue;
            }
        };
        let sha = sha256_hex(&bytes);
        if sha != e.sha256 || bytes.len() as u64 != e.bytes {
            report.corrupt.push((e.file.clone(), format!("sha256 {sha} ({} bytes), manifest says {} ({} bytes)", bytes.len(), e.sha256, e.bytes)));
            continue;
        }
        match read_episode_from_bytes(&bytes) {
            Ok(ep) if ep.maneuver.name() == e.label && ep.id == e.id => {
                report.verified += 1;
                *report.labels.entry(e.label.clone()).or_default() += 1;
            }
            Ok(ep) => report.corrupt.push((e.file.clone(), format!("holds {} ({}), manifest says {} ({})", ep.id, ep.maneuver.name(), e.id, e.label))),
            Err(err) => report.corrupt.push((e.file.clone(), err.to_string())),
        }
    }
    // Files no line names (a file without a line is also missing above:
    // the manifest does not vouch for it).
    for (index, rel) in &finals {
        if !listed.contains_key(index) {
            report.extra.push(rel.clone());
        }
    }
    report.extra.extend(others);
    report.extra.sort();
    report.extra.dedup();
    Ok(report)
}

/// A data set opened for reading: its description and manifest.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub dir: PathBuf,
    pub info: DatasetInfo,
    /// Sorted by index.
    pub entries: Vec<ManifestEntry>,
}

impl Dataset {
    /// Opens a data set; its manifest must be complete (every index once).
    pub fn open(dir: &Path) -> Result<Dataset, DatasetError> {
        let info = read_info(dir)?;
        let (mut entries, bad) = read_manifest(dir)?;
        let path = dir.join(MANIFEST_FILE).display().to_string();
        if bad > 0 {
            return Err(DatasetError::Format { path, message: format!("{bad} unreadable lines (run `b4c dataset verify`)") });
        }
        entries.sort_by_key(|e| e.index);
        let complete = entries.len() == info.episodes && entries.iter().enumerate().all(|(i, e)| e.index == i);
        if !complete {
            return Err(DatasetError::Format {
                path,
                message: format!(
                    "{} of {} episodes listed: the data set is incomplete (resume its generation, or run `b4c dataset verify`)",
                    entries.len(),
                    info.episodes
                ),
            });
        }
        Ok(Dataset { dir: dir.to_path_buf(), info, entries })
    }

    /// The episodes one at a time, each checked against its checksum as it
    /// is read: memory holds one episode, whatever the data set's size.
    pub fn episodes(&self) -> impl Iterator<Item = Result<(ManifestEntry, Episode), DatasetError>> + '_ {
        self.entries.iter().map(move |e| {
            let path = self.dir.join(&e.file);
            let bytes = fs::read(&path).map_err(io_at(&path))?;
            if sha256_hex(&bytes) != e.sha256 {
                return Err(DatasetError::Format { path: path.display().to_string(), message: "checksum does not match the manifest".into() });
            }
            let ep = read_episode_from_bytes(&bytes)?;
            Ok((e.clone(), ep))
        })
    }
}

/// One data set episode as a training event: its windows' features.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureEvent {
    pub index: usize,
    /// The drive it was cut from (episodes of one drive stay on one side
    /// of a split).
    pub drive: String,
    pub maneuver: crate::Maneuver,
    pub features: Vec<Vec<f32>>,
}

/// The features (`crate::features::extract`) of every episode whose class
/// is in `classes`, reading one episode at a time: memory holds the
/// features (a few hundred floats per episode), never the episodes. Episodes
/// too short for a window are counted in the second value.
pub fn feature_events(
    ds: &Dataset,
    layout: crate::features::FeatureLayout,
    classes: &[crate::Maneuver],
    on_episode: &mut dyn FnMut(),
) -> Result<(Vec<FeatureEvent>, usize), DatasetError> {
    let mut events = Vec::new();
    let mut without_windows = 0;
    for item in ds.episodes() {
        let (entry, ep) = item?;
        on_episode();
        if !classes.contains(&ep.maneuver) {
            continue;
        }
        let features: Vec<Vec<f32>> =
            crate::features::extract(&ep, layout).into_iter().map(|w| w.into_iter().map(|v| v as f32).collect()).collect();
        if features.is_empty() {
            without_windows += 1;
            continue;
        }
        events.push(FeatureEvent { index: entry.index, drive: ep.drive_id().to_string(), maneuver: ep.maneuver, features });
    }
    Ok((events, without_windows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{InsideFrame, Maneuver, OutsideFrame, Source};

    fn episode(i: usize) -> Episode {
        Episode {
            id: format!("sim{i}_t_0_150"),
            source: Source::Synthetic { scenario: "t".into(), seed: i as u64 },
            maneuver: Maneuver::ALL[i % 5],
            frame_rate_hz: 25.0,
            first_tracked_frame: 150,
            maneuver_start_frame: 150,
            inside: vec![InsideFrame::default(); 151],
            outside: vec![OutsideFrame::default(); 151],
        }
    }

    fn write(dir: &Path, i: usize) -> ManifestEntry {
        let ep = episode(i);
        let bytes = encode_episode(&ep).unwrap();
        write_durable(dir, &episode_file(i), &bytes).unwrap();
        let e = entry_for(i, i / 2, &bytes, &ep);
        append_manifest(dir, &e).unwrap();
        e
    }

    #[test]
    fn repair_keeps_adopts_and_drops_and_verify_reports() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path();
        let info = DatasetInfo { format_version: FORMAT_VERSION, episodes: 4, shard_size: 2, generator: serde_json::json!({"x": 1}) };
        write_info(dir, &info).unwrap();
        for i in 0..3 {
            write(dir, i);
        }
        // A killed writer: a temp file, a cut line, and a file without a line.
        fs::write(dir.join("episodes/.000003.mcap.tmp-1"), b"half").unwrap();
        let mut m = OpenOptions::new().append(true).open(dir.join(MANIFEST_FILE)).unwrap();
        m.write_all(b"{\"index\":3,\"id\"").unwrap();
        let ep3 = episode(3);
        write_durable(dir, &episode_file(3), &encode_episode(&ep3).unwrap()).unwrap();
        let before = verify(dir).unwrap();
        assert!(!before.ok());
        assert_eq!(before.bad_lines, 1);
        let (good, report) = repair(dir, &info).unwrap();
        assert_eq!(good.len(), 4);
        assert_eq!((report.kept, report.adopted, report.removed_temporary, report.dropped_lines), (3, 1, 1, 1));
        let after = verify(dir).unwrap();
        assert!(after.ok(), "{after:?}");
        // Corrupt one file and remove another.
        fs::write(dir.join(episode_file(1)), b"garbage").unwrap();
        fs::remove_file(dir.join(episode_file(2))).unwrap();
        let bad = verify(dir).unwrap();
        assert_eq!(bad.missing, vec![2]);
        assert_eq!(bad.corrupt.len(), 1);
        assert!(!bad.ok());
        let ds = Dataset::open(dir).unwrap();
        assert!(ds.episodes().filter(|r| r.is_err()).count() == 2);
    }

    #[test]
    fn file_names_and_shards() {
        assert_eq!(episode_file(12), "episodes/000012.mcap");
        assert_eq!(index_of_file_name("000012.mcap"), Some(12));
        assert_eq!(index_of_file_name("1234567.mcap"), Some(1234567));
        assert_eq!(index_of_file_name(".000012.mcap.tmp-3"), None);
        assert_eq!(index_of_file_name("12.mcap"), None);
        let info = DatasetInfo { format_version: 1, episodes: 25, shard_size: 10, generator: serde_json::Value::Null };
        assert_eq!(info.shard_count(), 3);
        assert_eq!(info.shard_indices(2), 20..25);
    }
}
