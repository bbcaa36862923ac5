//! The cabin camera: a pinhole on the dashboard aimed at the driver's face
//! at rest. Camera frame: x image right, y image down, z along the optical
//! axis (toward the driver).

use super::face::Face3d;
use super::spec::CameraSpec;
use crate::head::HeadPose;

type Mat3 = [[f64; 3]; 3];

fn mul(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalise(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-12);
    a.map(|x| x / n)
}

/// Rotation driver_from_head for a head pose (yaw about z up, then pitch
/// up, then roll about the facing axis).
pub fn driver_from_head(pose: &HeadPose) -> Mat3 {
    let (cy, sy) = (pose.yaw_rad.cos(), pose.yaw_rad.sin());
    // Pitch up is a negative rotation about y (left): +x tilts toward +z.
    let (cp, sp) = ((-pose.pitch_rad).cos(), (-pose.pitch_rad).sin());
    let (cr, sr) = (pose.roll_rad.cos(), pose.roll_rad.sin());
    let rz = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    let ry = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
    matmul(&matmul(&rz, &ry), &rx)
}

fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

#[derive(Debug, Clone, PartialEq)]
pub struct CabinCamera {
    /// Rows are the camera axes in the driver frame.
    camera_from_driver: Mat3,
    camera_position_driver_m: [f64; 3],
    focal_px: f64,
    principal_px: [f64; 2],
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
}

impl CabinCamera {
    /// Placed `distance_m` from the face at rest in the spec's direction
    /// and aimed at it, so the face at rest lands on `face_centre_px`.
    pub fn new(spec: &CameraSpec, face: &Face3d) -> CabinCamera {
        let f0 = face.eyes_centre_m;
        let (ca, sa) = (spec.azimuth_rad.cos(), spec.azimuth_rad.sin());
        let (ce, se) = (spec.elevation_rad.cos(), spec.elevation_rad.sin());
        let dir = [ce * ca, ce * sa, se];
        let pos = [0, 1, 2].map(|i| f0[i] + spec.distance_m * dir[i]);
        let z_c = normalise([0, 1, 2].map(|i| f0[i] - pos[i]));
        let x_c = normalise(cross(z_c, [0.0, 0.0, 1.0]));
        let y_c = cross(z_c, x_c);
        CabinCamera {
            camera_from_driver: [x_c, y_c, z_c],
            camera_position_driver_m: pos,
            focal_px: spec.focal_px,
            principal_px: spec.face_centre_px,
            azimuth_rad: spec.azimuth_rad,
            elevation_rad: spec.elevation_rad,
        }
    }

    /// Pixel positions of the face's landmarks with the head in `pose`.
    /// A point behind the camera (impossible for sane profiles) is put at
    /// the principal point rather than dividing by a non-positive depth.
    pub fn project(&self, face: &Face3d, pose: &HeadPose) -> Vec<[f64; 2]> {
        let r = driver_from_head(pose);
        face.head_from_landmark_m
            .iter()
            .map(|&p| {
                let d = mul(&r, p);
                let rel = [0, 1, 2].map(|i| d[i] - self.camera_position_driver_m[i]);
                let c = mul(&self.camera_from_driver, rel);
                if c[2] <= 1e-3 {
                    return self.principal_px;
                }
                [self.principal_px[0] + self.focal_px * c[0] / c[2], self.principal_px[1] + self.focal_px * c[1] / c[2]]
            })
            .collect()
    }

    /// The head pose as the tracker reports it: `[pitch, yaw, roll]` of the
    /// head relative to facing the camera. Axis order and signs follow the
    /// real data: index 1 is yaw (the largest excursions before lane
    /// changes) and decreases when the driver looks left; index 0 grows
    /// when the driver looks down.
    pub fn head_euler_in_camera(&self, pose: &HeadPose) -> [f64; 3] {
        [-(pose.pitch_rad - self.elevation_rad), -(pose.yaw_rad - self.azimuth_rad), pose.roll_rad]
    }
}
