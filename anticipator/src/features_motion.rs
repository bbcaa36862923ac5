//! Eight features of one 0.8 s window beyond the 16 published ones, from
//! what the importer keeps of the raw tracks (head pose per frame, the 68
//! landmarks, the face box): how fast the head turns, how the face moves,
//! where the nose points. The published features average the head pose
//! over the window and histogram the matched points' motion; a glance is a
//! change, so these measure change.
//!
//! Causal: a window's values come from its own frames only, like the
//! published ones.

use crate::episode::{InsideFrame, LANDMARK_COUNT};

/// How many dimensions [`motion_features`] gives.
pub const MOTION_DIMS: usize = 8;

/// Their names, in order (the realism report and `b4c features` use them).
pub const MOTION_NAMES: [&str; MOTION_DIMS] = [
    "euler_x_change_rad",
    "euler_y_change_rad",
    "euler_z_change_rad",
    "face_dx_per_width",
    "face_dy_per_width",
    "nose_offset_per_width",
    "nose_offset_change_per_width",
    "tracked_fraction",
];

/// Landmarks of the 68-point scheme used: the jaw's ends (the face's
/// width) and the nose tip.
const JAW_LEFT: usize = 0;
const JAW_RIGHT: usize = 16;
const NOSE_TIP: usize = 30;

/// Centre, width and nose offset of one frame's landmarks; `None` when the
/// face was lost or the landmarks are degenerate.
fn face_geometry(f: &InsideFrame) -> Option<([f64; 2], f64, f64)> {
    if f.landmarks_px.len() != LANDMARK_COUNT {
        return None;
    }
    let (l, r, nose) = (f.landmarks_px[JAW_LEFT], f.landmarks_px[JAW_RIGHT], f.landmarks_px[NOSE_TIP]);
    let width = ((r[0] - l[0]).powi(2) + (r[1] - l[1]).powi(2)).sqrt();
    if !(width > 1.0 && width.is_finite()) {
        return None;
    }
    let n = LANDMARK_COUNT as f64;
    let centre = f.landmarks_px.iter().fold([0.0, 0.0], |c, p| [c[0] + p[0] / n, c[1] + p[1] / n]);
    let offset = (nose[0] - (l[0] + r[0]) / 2.0) / width;
    Some((centre, width, offset))
}

/// The eight values for a window's frames (the 21 frames `k-20 ..= k`):
/// head-pose change first to last tracked frame, face-centre displacement
/// over the window in face widths, the nose's offset from the jaw's middle
/// (a yaw cue from the landmarks) at the last tracked frame and its change,
/// and the share of frames with landmarks. Zero where too little was
/// tracked to say.
pub fn motion_features(inside: &[InsideFrame]) -> [f64; MOTION_DIMS] {
    let mut out = [0.0; MOTION_DIMS];
    let poses: Vec<[f64; 3]> = inside.iter().filter_map(|f| f.head_euler_rad).filter(|e| e.iter().all(|v| v.is_finite())).collect();
    if let (Some(first), Some(last)) = (poses.first(), poses.last()) {
        for k in 0..3 {
            out[k] = last[k] - first[k];
        }
    }
    let faces: Vec<([f64; 2], f64, f64)> = inside.iter().filter_map(face_geometry).collect();
    if let (Some(first), Some(last)) = (faces.first(), faces.last()) {
        let width = (first.1 + last.1) / 2.0;
        out[3] = (last.0[0] - first.0[0]) / width;
        out[4] = (last.0[1] - first.0[1]) / width;
        out[5] = last.2;
        out[6] = last.2 - first.2;
    }
    out[7] = if inside.is_empty() { 0.0 } else { faces.len() as f64 / inside.len() as f64 };
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame whose landmarks sit on a line from x0 with the nose at
    /// `nose_x`, head yaw `yaw_rad`.
    fn frame(x0: f64, nose_x: f64, yaw_rad: f64) -> InsideFrame {
        let mut landmarks: Vec<[f64; 2]> = (0..LANDMARK_COUNT).map(|k| [x0 + k as f64, 50.0]).collect();
        landmarks[JAW_LEFT] = [x0, 50.0];
        landmarks[JAW_RIGHT] = [x0 + 100.0, 50.0];
        landmarks[NOSE_TIP] = [nose_x, 50.0];
        InsideFrame { landmarks_px: landmarks, head_euler_rad: Some([0.0, yaw_rad, 0.0]), ..InsideFrame::default() }
    }

    #[test]
    fn a_turning_head_gives_its_change_and_nose_offset() {
        let mut frames: Vec<InsideFrame> = (0..21).map(|i| frame(10.0 + i as f64, 60.0 + 2.0 * i as f64, 0.01 * i as f64)).collect();
        frames[5] = InsideFrame::default(); // a lost frame
        let f = motion_features(&frames);
        assert!((f[1] - 0.2).abs() < 1e-12, "yaw change {}", f[1]);
        assert_eq!(f[0], 0.0);
        // Every landmark moved 20 px, the nose 20 px more: the centre moved
        // 20 + 20/68 px of a 100 px width.
        assert!((f[3] - (20.0 + 20.0 / 68.0) / 100.0).abs() < 1e-12, "face dx {}", f[3]);
        assert_eq!(f[4], 0.0);
        // Last frame: jaw 30..130, middle 80, nose 100: +0.2 widths.
        assert!((f[5] - 0.2).abs() < 1e-12);
        // First frame: jaw 10..110, middle 60, nose 60: 0.
        assert!((f[6] - 0.2).abs() < 1e-12);
        assert!((f[7] - 20.0 / 21.0).abs() < 1e-12);
    }

    #[test]
    fn nothing_tracked_gives_zeros() {
        assert_eq!(motion_features(&vec![InsideFrame::default(); 21]), [0.0; MOTION_DIMS]);
        assert_eq!(motion_features(&[]), [0.0; MOTION_DIMS]);
    }

    #[test]
    fn a_window_reads_no_frame_after_its_end() {
        use crate::features::{window_features, FeatureLayout, Window};
        let inside: Vec<InsideFrame> = (0..60).map(|i| frame(i as f64, 50.0 + 3.0 * (i as f64).sin(), 0.02 * i as f64)).collect();
        let outside = vec![crate::episode::OutsideFrame::default(); 60];
        let w = Window { end_frame: 40 };
        let all = window_features(&inside, &outside, w, FeatureLayout::Motion24).expect("covered");
        let cut = window_features(&inside[..41], &outside[..41], w, FeatureLayout::Motion24).expect("covered");
        assert_eq!(all, cut);
        assert_eq!(all.len(), 24);
        let published = window_features(&inside, &outside, w, FeatureLayout::HeadPose16).expect("covered");
        assert_eq!(all[MOTION_DIMS..], published[..], "the extras come first, then the 16 published ones");
    }
}
