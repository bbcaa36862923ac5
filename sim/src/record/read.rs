//! Reading a run file back: the drive, the sparse messages, and the cut
//! episodes cut again from the drive.

use std::path::Path;

use anticipator::episode_mcap;
use anticipator::{Episode, Source};
use serde_json::Value;

use crate::error::SimError;

/// A run file read back.
#[derive(Debug, Clone)]
pub struct RunFile {
    /// The continuous drive.
    pub drive: Episode,
    /// The cut episodes, in the order written.
    pub episodes: Vec<Episode>,
    pub intentions: Vec<Value>,
    pub ground_truth: Vec<Value>,
    pub ego: Vec<Value>,
}

pub fn read_run(path: &Path) -> Result<RunFile, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(format!("cannot read {}", path.display()), e))?;
    let drive = episode_mcap::read_episode_from_bytes(&bytes).map_err(|e| SimError::Record(format!("{}: {e}", path.display())))?;
    let rec = |e: mcap::McapError| SimError::Record(format!("{}: {e}", path.display()));
    let bad = |what: String| SimError::Record(format!("{}: {what}", path.display()));
    let mut intentions = Vec::new();
    let mut ground_truth = Vec::new();
    let mut ego = Vec::new();
    let mut refs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).map_err(rec)? {
        let m = m.map_err(rec)?;
        match m.channel.topic.as_str() {
            "/intentions" => intentions.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/intentions: {e}")))?),
            "/ground_truth" => ground_truth.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/ground_truth: {e}")))?),
            "/ego/state" => ego.push(serde_json::from_slice(&m.data).map_err(|e| bad(format!("/ego/state: {e}")))?),
            "/episodes" => refs.push(serde_json::from_slice::<EpisodeRef>(&m.data).map_err(|e| bad(format!("/episodes: {e}")))?),
            _ => {}
        }
    }
    let Source::Synthetic { scenario, seed } = &drive.source else {
        return Err(bad("the drive is not a simulated one".into()));
    };
    let episodes = refs
        .iter()
        .map(|r| {
            let ep = crate::truth::labels::cut_episode(scenario, *seed, &drive.inside, &drive.outside, r.last_frame, r.maneuver)
                .ok_or_else(|| bad(format!("episode {} ends at frame {}, outside the drive's {} frames or under 6 s into it", r.id, r.last_frame, drive.frame_count())))?;
            if ep.id != r.id {
                return Err(bad(format!("episode {} does not match its frames (they make {})", r.id, ep.id)));
            }
            Ok(ep)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(RunFile { drive, episodes, intentions, ground_truth, ego })
}

/// A `/episodes` message as read back.
#[derive(serde::Deserialize)]
struct EpisodeRef {
    id: String,
    maneuver: anticipator::Maneuver,
    last_frame: usize,
}

