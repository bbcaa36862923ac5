//! The Brain4Cars raw tracks: `params/<maneuver>/<event>/new_param_<event>.mat`
//! (one `param_new` struct per event) read into [`Episode`]s.

use std::path::{Path, PathBuf};

use matrw::MatVariable;

use super::mat_access as mat;
use super::ImportError;
use crate::episode::{
    Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, Source, LANDMARK_COUNT,
};

/// The cabin and road cameras of Brain4Cars ran at 25 fps.
pub const BRAIN4CARS_FRAME_RATE_HZ: f64 = 25.0;

/// One event file found under a `params/` tree.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    pub path: PathBuf,
    pub maneuver: Maneuver,
    pub event_id: String,
}

/// Lists every `new_param_*.mat` under `params_dir/<maneuver>/<event>/`,
/// sorted by class then event so imports are reproducible. Folders whose name
/// is not a maneuver are reported as errors rather than silently skipped.
pub fn list_params_files(params_dir: &Path) -> Result<(Vec<ParamsFile>, Vec<ImportError>), ImportError> {
    let mut files = Vec::new();
    let mut problems = Vec::new();
    for class_dir in sorted_entries(params_dir)? {
        if !class_dir.is_dir() {
            continue;
        }
        let class_name = file_name(&class_dir);
        let Some(maneuver) = Maneuver::from_name(&class_name) else {
            problems.push(ImportError::new(
                &class_dir,
                format!("`{class_name}` is not a maneuver folder (expected one of end_action, lchange, rchange, lturn, rturn)"),
            ));
            continue;
        };
        for event_dir in sorted_entries(&class_dir)? {
            let event_id = file_name(&event_dir);
            let path = event_dir.join(format!("new_param_{event_id}.mat"));
            if path.is_file() {
                files.push(ParamsFile { path, maneuver, event_id });
            } else if event_dir.is_dir() {
                problems.push(ImportError::new(&path, "the event folder holds no such file"));
            }
        }
    }
    if files.is_empty() && problems.is_empty() {
        return Err(ImportError::new(
            params_dir,
            "no events found (expected <maneuver>/<event>/new_param_<event>.mat below it)",
        ));
    }
    Ok((files, problems))
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, ImportError> {
    let read = std::fs::read_dir(dir).map_err(|e| ImportError::new(dir, format!("cannot list: {e}")))?;
    let mut entries: Vec<PathBuf> = read.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    Ok(entries)
}

fn file_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// Reads one event file into an episode.
pub fn read_params_file(file: &ParamsFile) -> Result<Episode, ImportError> {
    let bytes = std::fs::read(&file.path).map_err(|e| ImportError::new(&file.path, format!("cannot read: {e}")))?;
    parse_params(&bytes, file).map_err(|what| ImportError::new(&file.path, what))
}

/// Parses an event from the bytes of its MAT-file.
pub fn parse_params(bytes: &[u8], file: &ParamsFile) -> Result<Episode, String> {
    let matfile = mat::parse(bytes)?;
    let param = mat::variable(&matfile, "param_new")?;
    let frame_start = frame_index(mat::field(param, "frame_start")?, "frame_start")?;
    let frame_end = frame_index(mat::field(param, "frame_end")?, "frame_end")?;
    let lane_info = mat::string(mat::field(param, "laneInfo")?, "laneInfo")?;
    let (lane, intersection) = parse_lane_info(&lane_info)?;
    let frames = mat::elements(mat::field(param, "frame_data")?, "frame_data")?;
    if frames.is_empty() {
        return Err("`frame_data` holds no frames".into());
    }
    if frame_end > frames.len() {
        return Err(format!("`frame_end` is {frame_end} but `frame_data` holds {} frames", frames.len()));
    }
    if frame_start > frame_end {
        return Err(format!("`frame_start` {frame_start} is after `frame_end` {frame_end}"));
    }
    let mut inside = Vec::with_capacity(frames.len());
    let mut outside = Vec::with_capacity(frames.len());
    for (i, frame) in frames.iter().enumerate() {
        let (ins, out) = parse_frame(frame, lane, intersection).map_err(|e| format!("frame {}: {e}", i + 1))?;
        inside.push(ins);
        outside.push(out);
    }
    let episode = Episode {
        id: file.event_id.clone(),
        source: Source::Brain4Cars { path: file.path.to_string_lossy().into_owned() },
        maneuver: file.maneuver,
        frame_rate_hz: BRAIN4CARS_FRAME_RATE_HZ,
        first_tracked_frame: frame_start - 1,
        maneuver_start_frame: frame_end - 1,
        inside,
        outside,
    };
    episode.validate()?;
    Ok(episode)
}

/// A 1-based MATLAB frame index.
fn frame_index(v: &MatVariable, what: &str) -> Result<usize, String> {
    let x = mat::scalar(v, what)?;
    if x.fract() != 0.0 || x < 1.0 || x > 1e7 {
        return Err(format!("`{what}`: expected a 1-based frame number, found {x}"));
    }
    Ok(x as usize)
}

/// `laneInfo` is `"lane_no,total_lanes,intersection"`, or `''`/`'-1'` when
/// unknown. Unknown gives no lane and no intersection flag; the extractor
/// then uses the reference's defaults.
pub fn parse_lane_info(text: &str) -> Result<(Option<LanePosition>, Option<bool>), String> {
    let t = text.trim();
    if t.is_empty() || t == "-1" {
        return Ok((None, None));
    }
    let parts: Vec<&str> = t.split(',').map(str::trim).collect();
    let [lane_no, total, inter] = parts.as_slice() else {
        return Err(format!("`laneInfo` {text:?}: expected \"lane_no,total_lanes,intersection\""));
    };
    let number = |s: &str, name: &str| -> Result<u32, String> {
        s.parse::<u32>().map_err(|_| format!("`laneInfo` {text:?}: {name} {s:?} is not a whole number"))
    };
    let lane_no = number(lane_no, "lane_no")?;
    let total_lanes = number(total, "total_lanes")?;
    let intersection = match number(inter, "intersection")? {
        0 => false,
        1 => true,
        other => return Err(format!("`laneInfo` {text:?}: intersection flag {other} is not 0 or 1")),
    };
    if lane_no == 0 || lane_no > total_lanes {
        return Err(format!("`laneInfo` {text:?}: lane {lane_no} is not within 1..={total_lanes}"));
    }
    Ok((Some(LanePosition { lane_no, total_lanes }), Some(intersection)))
}

/// Frames where the tracker had not found the face yet lack some fields
/// (`Euler` first of all): a missing per-frame field is track loss, not a
/// malformed file.
fn parse_frame(
    frame: &MatVariable,
    lane: Option<LanePosition>,
    intersection: Option<bool>,
) -> Result<(InsideFrame, OutsideFrame), String> {
    if !matches!(frame, MatVariable::Structure(_)) {
        return Err(format!("expected a struct, found {}", mat::kind(frame)));
    }
    let landmarks = optional_points(frame, "klt_points")?;
    if !landmarks.is_empty() && landmarks.len() != LANDMARK_COUNT {
        return Err(format!("`klt_points`: expected {LANDMARK_COUNT} landmarks, found {}", landmarks.len()));
    }
    let inside = InsideFrame {
        face_box_px: optional_fixed::<4>(frame, "box")?,
        landmarks_px: landmarks,
        match_prev_px: optional_points(frame, "match_prev")?,
        match_next_px: optional_points(frame, "match_next")?,
        head_euler_rad: optional_fixed::<3>(frame, "Euler")?,
        likelihood: optional_scalar(frame, "lkhood")?,
    };
    let outside = OutsideFrame {
        // The data writes -1 for an unknown speed; a negative speed is never real.
        speed_kmh: optional_scalar(frame, "speed")?.filter(|s| *s >= 0.0),
        lane,
        intersection,
        junction_distance_m: None,
    };
    Ok((inside, outside))
}

fn present<'a>(frame: &'a MatVariable, name: &str) -> Option<&'a MatVariable> {
    mat::field(frame, name).ok()
}

fn optional_points(frame: &MatVariable, name: &str) -> Result<Vec<[f64; 2]>, String> {
    present(frame, name).map_or(Ok(Vec::new()), |v| mat::points(v, name))
}

fn optional_fixed<const N: usize>(frame: &MatVariable, what: &str) -> Result<Option<[f64; N]>, String> {
    let Some(v) = present(frame, what) else { return Ok(None) };
    let (_, values) = mat::numeric(v, what)?;
    if values.is_empty() {
        return Ok(None);
    }
    let arr = mat::fixed::<N>(v, what)?;
    if arr.iter().any(|x| !x.is_finite()) {
        return Ok(None);
    }
    Ok(Some(arr))
}

fn optional_scalar(frame: &MatVariable, what: &str) -> Result<Option<f64>, String> {
    let Some(v) = present(frame, what) else { return Ok(None) };
    let (_, values) = mat::numeric(v, what)?;
    match values.as_slice() {
        [] => Ok(None),
        [x] if x.is_finite() => Ok(Some(*x)),
        [_] => Ok(None),
        _ => Err(format!("`{what}`: expected a scalar, found {} values", values.len())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_info_known_and_unknown() {
        assert_eq!(
            parse_lane_info("2,3,0").unwrap(),
            (Some(LanePosition { lane_no: 2, total_lanes: 3 }), Some(false))
        );
        assert_eq!(parse_lane_info("1,1,1").unwrap().1, Some(true));
        assert_eq!(parse_lane_info("").unwrap(), (None, None));
        assert_eq!(parse_lane_info("-1").unwrap(), (None, None));
    }

    #[test]
    fn lane_info_malformed_is_an_error() {
        for bad in ["2,3", "a,3,0", "4,3,0", "0,3,0", "1,2,5", "1,2,0,1"] {
            assert!(parse_lane_info(bad).is_err(), "{bad} should be rejected");
        }
    }
}
