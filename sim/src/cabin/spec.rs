//! What the cabin is: the camera's placement and optics, the 3D face it
//! sees, and the face tracker's errors. Each is a section of the driver
//! profile (`[camera]`, `[face]`, `[tracker]`), read with the rest of it.

use serde::{Deserialize, Serialize};

use crate::head::sample::DurationDist;

/// The cabin camera: a pinhole on the dashboard, looking at the driver's
/// face at rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    pub image_width_px: f64,
    pub image_height_px: f64,
    pub focal_px: f64,
    /// Distance from the face at rest to the camera.
    pub distance_m: f64,
    /// Direction of the camera seen from the face at rest (driver frame:
    /// azimuth positive to the left, elevation positive up).
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
    /// Where the face at rest appears in the image (the camera is aimed so).
    pub face_centre_px: [f64; 2],
    pub frame_rate_hz: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            image_width_px: 1920.0,
            image_height_px: 1080.0,
            focal_px: 1100.0,
            distance_m: 0.7,
            azimuth_rad: -0.35,
            elevation_rad: -0.1,
            face_centre_px: [900.0, 450.0],
            frame_rate_hz: 25.0,
        }
    }
}

/// The 3D face and the neck it turns about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaceSpec {
    /// Scale of the mean shape (1 = the mean adult face).
    pub scale: f64,
    /// How far the yaw axis lies behind the mean shape's origin (between
    /// the eyes): it sets how far the landmarks sweep per radian of yaw.
    pub pivot_behind_m: f64,
    pub pivot_below_m: f64,
}

impl Default for FaceSpec {
    fn default() -> Self {
        FaceSpec { scale: 1.0, pivot_behind_m: 0.10, pivot_below_m: 0.08 }
    }
}

/// The face tracker's errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerSpec {
    /// Independent per-point noise each frame.
    pub landmark_jitter_px: f64,
    /// Common shift of all points each frame (fit wobble), facing as at rest.
    pub shape_jitter_px: f64,
    /// Extra common shift per radian of yaw away from the rest pose: fits
    /// of a turned face, half of it hidden, wobble more.
    pub shape_jitter_per_rad_px: f64,
    /// With a value: the common horizontal shift moves with a velocity
    /// that is an AR(1) process of this frame-to-frame correlation (the
    /// real steady motion's is about 0.8: the face drifts, it does not
    /// shake), of sd sqrt(2) times the shape jitter, as the white shift's
    /// motion has, and the shift is pulled back to the face over
    /// `shift_return_s`. Without: a white shift
    /// per frame (its motion anti-correlated, -0.5). The vertical shift is
    /// white either way.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shift_velocity_corr: Option<f64>,
    /// With a drifting shift: the share of the frame-to-frame motion's
    /// variance that drifts; the rest is a white horizontal shift, so the
    /// frame motion keeps its spread while windows of 20 frames average
    /// the white part away. Real straight windows' mean motion varies less
    /// within an event than an all-drifting shift makes it. Without: 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shift_drift_share: Option<f64>,
    /// With a drifting shift: the time (s) over which it returns to the
    /// face. Without: [`crate::cabin::tracker::SHIFT_RETURN_S`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shift_return_s: Option<f64>,
    /// Track losses per minute with the face frontal.
    pub loss_rate_per_min: f64,
    /// Beyond this yaw away from the camera the tracker loses the face
    /// much more often (the far side of the face is hidden).
    pub loss_yaw_rad: f64,
    pub loss_rate_turned_per_min: f64,
    pub loss_duration: DurationDist,
    /// Noise of the tracker's head-pose estimate, per angle (pitch, yaw, roll).
    pub euler_sd_rad: [f64; 3],
    /// The estimate's scale against the true rotation (fits of a generic
    /// mesh under-report large angles).
    pub euler_gain: [f64; 3],
    pub euler_offset_rad: [f64; 3],
    /// Spread of a bias of the pose estimate that holds for a whole drive
    /// (a generic mesh fitted to one driver's face, seated their way):
    /// drawn once per inside stream, per angle (pitch, yaw, roll).
    pub euler_bias_sd_rad: [f64; 3],
    /// With values: the drive's bias is one of these (pitch, yaw, roll),
    /// drawn at random, plus a normal of `pool_smoothing` times
    /// `euler_bias_sd_rad` (a smoothed bootstrap), in place of independent
    /// normals. The real drives' rest poses go together and are skewed
    /// (pitch with yaw +0.23, roll's median 0.04 rad below its mean), which
    /// a random forest read from the events' mean pose.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub euler_bias_pool_rad: Vec<[f64; 3]>,
    /// Slow drift of the estimate's error (expression, lighting), an
    /// Ornstein-Uhlenbeck process per angle with this stationary spread.
    pub euler_drift_sd_rad: [f64; 3],
    pub euler_drift_time_constant_s: f64,
    pub likelihood_mean: f64,
    pub likelihood_sd: f64,
    /// Likelihood lost per radian of yaw away from the camera.
    pub likelihood_per_yaw: f64,
    /// Likelihood the tracker writes on frames where it lost the face.
    pub lost_likelihood_mean: f64,
    /// With a value: the fit goes wrong in pitch and roll now and then
    /// while the face is turned away (see [`TurnedFitError`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turned_fit_error: Option<TurnedFitError>,
}

/// Wrong fits of a face turned away from the camera. In the real events a
/// window's pitch and roll, less the event's at rest, are off by more than
/// 0.2 rad in 4 % of the windows at rest, 21 % of those 0.1-0.25 rad of
/// yaw away from it, 35 % at 0.25-0.5 and 40 % beyond, by up to a radian
/// (the 90th percentile of the deviation 0.45, 0.69 and 0.6-1.1 rad in
/// those bands): a mixture of good fits and far-off ones, not a spread
/// that grows with the turn. The tracker's fit is wrong with a share of
/// the frames that grows with the turn, `wrong_per_rad` per rad of yaw
/// away from rest up to `max_wrong_share`; a wrong fit holds its pitch
/// and roll offsets (normal, `offset_sd_rad`) for `duration_s` on average.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurnedFitError {
    pub wrong_per_rad: f64,
    pub max_wrong_share: f64,
    pub offset_sd_rad: f64,
    pub duration_s: f64,
}

impl Default for TrackerSpec {
    fn default() -> Self {
        TrackerSpec {
            landmark_jitter_px: 0.4,
            shape_jitter_px: 0.2,
            shape_jitter_per_rad_px: 0.0,
            shift_velocity_corr: None,
            shift_drift_share: None,
            shift_return_s: None,
            loss_rate_per_min: 0.5,
            loss_yaw_rad: 0.9,
            loss_rate_turned_per_min: 30.0,
            loss_duration: DurationDist { mean_s: 0.3, sd_s: 0.2, min_s: 0.04, max_s: 2.0 },
            euler_sd_rad: [0.02, 0.02, 0.01],
            euler_gain: [1.0, 1.0, 1.0],
            euler_offset_rad: [0.0, 0.0, 0.0],
            euler_bias_sd_rad: [0.0, 0.0, 0.0],
            euler_bias_pool_rad: Vec::new(),
            euler_drift_sd_rad: [0.0, 0.0, 0.0],
            euler_drift_time_constant_s: 1.5,
            likelihood_mean: 0.8,
            likelihood_sd: 0.05,
            likelihood_per_yaw: 0.2,
            lost_likelihood_mean: -1.0,
            turned_fit_error: None,
        }
    }
}
