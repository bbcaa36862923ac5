//! The ego's recorded track: every frame's [`EgoFrame`], kept for the run
//! file and the detector at the drive's end.
//!
//! An hour's frames (90,000 of about 380 bytes) are most of what a long
//! drive's memory grows by, so a drive that does not hand its frames to
//! the caller spills them to an unnamed file as it goes and reads them
//! back once, for the writer. What the drive itself looks back at (the
//! last few frames) and what the detector reads (time, position, heading,
//! speed: 40 bytes a frame) stay in memory.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

use super::EgoFrame;
use crate::error::SimError;
use crate::truth::detect::TrackPoint;

/// Where the frames go while the drive runs.
enum Store {
    Held(Vec<EgoFrame>),
    /// Length-prefixed postcard records, in frame order.
    Spilled(BufWriter<File>),
}

/// The track while the drive appends to it.
pub struct TrackWriter {
    store: Store,
    /// The last `recent_cap` frames, newest last.
    recent: VecDeque<EgoFrame>,
    recent_cap: usize,
    points: Vec<TrackPoint>,
    len: usize,
    scratch: Vec<u8>,
}

/// The finished track: read it frame by frame, or take it whole if held.
pub struct EgoTrack {
    frames: Frames,
    points: Vec<TrackPoint>,
    len: usize,
}

enum Frames {
    Held(Vec<EgoFrame>),
    Spilled(File),
}

fn io(what: &str, e: impl std::fmt::Display) -> SimError {
    SimError::Io { what: format!("the drive's spilled track ({what})"), message: e.to_string() }
}

impl TrackWriter {
    /// A track held in memory, for callers that want the frames.
    pub fn held(capacity: usize, look_back: usize) -> TrackWriter {
        TrackWriter::with(Store::Held(Vec::with_capacity(capacity)), capacity, look_back)
    }

    /// A track spilled to an unnamed file in `dir` (gone when dropped).
    pub fn spilled(dir: &Path, capacity: usize, look_back: usize) -> Result<TrackWriter, SimError> {
        let file = tempfile::tempfile_in(dir).map_err(|e| io(&format!("creating it in {}", dir.display()), e))?;
        Ok(TrackWriter::with(Store::Spilled(BufWriter::new(file)), capacity, look_back))
    }

    fn with(store: Store, capacity: usize, look_back: usize) -> TrackWriter {
        TrackWriter {
            store,
            recent: VecDeque::with_capacity(look_back + 1),
            recent_cap: look_back + 1,
            points: Vec::with_capacity(capacity),
            len: 0,
            scratch: Vec::new(),
        }
    }

    pub fn push(&mut self, frame: EgoFrame) -> Result<(), SimError> {
        self.points.push(TrackPoint::from(&frame));
        self.len += 1;
        if self.recent.len() == self.recent_cap {
            self.recent.pop_front();
        }
        match &mut self.store {
            Store::Held(v) => {
                self.recent.push_back(frame.clone());
                v.push(frame);
            }
            Store::Spilled(w) => {
                self.scratch.clear();
                self.scratch = postcard::to_extend(&frame, std::mem::take(&mut self.scratch)).map_err(|e| io("encoding a frame", e))?;
                let n = u32::try_from(self.scratch.len()).map_err(|e| io("a frame's size", e))?;
                w.write_all(&n.to_le_bytes()).and_then(|()| w.write_all(&self.scratch)).map_err(|e| io("writing", e))?;
                self.recent.push_back(frame);
            }
        }
        Ok(())
    }

    /// The frame `back` frames before the newest (0: the newest), if the
    /// track reaches that far and the writer keeps it.
    pub fn back(&self, back: usize) -> Option<&EgoFrame> {
        self.recent.len().checked_sub(1 + back).and_then(|k| self.recent.get(k))
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn finish(self) -> Result<EgoTrack, SimError> {
        let frames = match self.store {
            Store::Held(v) => Frames::Held(v),
            Store::Spilled(w) => Frames::Spilled(w.into_inner().map_err(|e| io("flushing", e.error()))?),
        };
        Ok(EgoTrack { frames, points: self.points, len: self.len })
    }
}

impl EgoTrack {
    /// A track of frames already in memory.
    pub fn from_frames(frames: Vec<EgoFrame>) -> EgoTrack {
        let points = frames.iter().map(TrackPoint::from).collect();
        EgoTrack { len: frames.len(), frames: Frames::Held(frames), points }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Every frame's point of the track, for the detector.
    pub fn points(&self) -> &[TrackPoint] {
        &self.points
    }

    /// Calls `each` with every frame's index and frame, in order; stops at
    /// the first error.
    pub fn try_for_each(&self, mut each: impl FnMut(usize, &EgoFrame) -> Result<(), SimError>) -> Result<(), SimError> {
        match &self.frames {
            Frames::Held(v) => v.iter().enumerate().try_for_each(|(i, f)| each(i, f)),
            Frames::Spilled(file) => {
                let mut file = file;
                file.seek(SeekFrom::Start(0)).map_err(|e| io("rewinding", e))?;
                let mut r = BufReader::new(file);
                let mut buf = Vec::new();
                for i in 0..self.len {
                    let mut n = [0u8; 4];
                    r.read_exact(&mut n).map_err(|e| io(&format!("reading frame {i}"), e))?;
                    buf.resize(u32::from_le_bytes(n) as usize, 0);
                    r.read_exact(&mut buf).map_err(|e| io(&format!("reading frame {i}"), e))?;
                    let f: EgoFrame = postcard::from_bytes(&buf).map_err(|e| io(&format!("decoding frame {i}"), e))?;
                    each(i, &f)?;
                }
                Ok(())
            }
        }
    }

    /// The frames, if the drive held them (else none: they were spilled,
    /// and the run file has them).
    pub fn into_held(self) -> Vec<EgoFrame> {
        match self.frames {
            Frames::Held(v) => v,
            Frames::Spilled(_) => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: usize) -> EgoFrame {
        let mut f = super::super::tests::ego(i);
        f.lateral_m = (i as f64 * 0.37).sin();
        f.latitude = Some(48.1 + i as f64 * 1e-7);
        f.leader = (i % 3 != 0).then(|| super::super::Neighbour { id: format!("car{}", i / 7).into(), gap_m: 12.5 - i as f64 * 1e-3, x_m: i as f64, y_m: -3.2 });
        f
    }

    fn read_all(t: &EgoTrack) -> Vec<EgoFrame> {
        let mut out = Vec::new();
        t.try_for_each(|i, f| {
            assert_eq!(i, out.len());
            out.push(f.clone());
            Ok(())
        })
        .expect("read back");
        out
    }

    #[test]
    fn a_spilled_track_reads_back_the_frames_a_held_one_keeps() {
        let dir = tempfile::tempdir().expect("dir");
        let mut held = TrackWriter::held(4, 5);
        let mut spilled = TrackWriter::spilled(dir.path(), 4, 5).expect("spill");
        for i in 0..300 {
            held.push(frame(i)).expect("push");
            spilled.push(frame(i)).expect("push");
            assert_eq!(held.back(0), spilled.back(0));
            assert_eq!(held.back(5), spilled.back(5));
        }
        assert_eq!(spilled.back(5).map(|f| f.time_s), Some(frame(294).time_s));
        assert!(spilled.back(6).is_none(), "only the look-back is kept");
        let (held, spilled) = (held.finish().expect("finish"), spilled.finish().expect("finish"));
        assert_eq!(held.points().len(), 300);
        assert_eq!(held.points().iter().map(|p| p.xy_m).collect::<Vec<_>>(), spilled.points().iter().map(|p| p.xy_m).collect::<Vec<_>>());
        let back = read_all(&spilled);
        assert_eq!(back, read_all(&held));
        // Twice: the writer may read it again (a retry) and must start over.
        assert_eq!(read_all(&spilled), back);
        assert!(spilled.into_held().is_empty());
        assert_eq!(held.into_held().len(), 300);
    }

    #[test]
    fn a_spill_dir_that_is_missing_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("dir");
        let gone = dir.path().join("gone");
        let err = TrackWriter::spilled(&gone, 4, 5).err().expect("no dir");
        assert!(err.to_string().contains("gone"), "{err}");
    }
}
