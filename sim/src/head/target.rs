//! What the driver can look at.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GazeTarget {
    Road,
    LeftMirror,
    RightMirror,
    RearMirror,
    LeftShoulder,
    RightShoulder,
    /// Cross traffic at a junction, to the left and to the right.
    CrossLeft,
    CrossRight,
    Passenger,
    Infotainment,
    Phone,
    SceneryLeft,
    SceneryRight,
}

impl GazeTarget {
    pub const ALL: [GazeTarget; 13] = [
        GazeTarget::Road,
        GazeTarget::LeftMirror,
        GazeTarget::RightMirror,
        GazeTarget::RearMirror,
        GazeTarget::LeftShoulder,
        GazeTarget::RightShoulder,
        GazeTarget::CrossLeft,
        GazeTarget::CrossRight,
        GazeTarget::Passenger,
        GazeTarget::Infotainment,
        GazeTarget::Phone,
        GazeTarget::SceneryLeft,
        GazeTarget::SceneryRight,
    ];

    /// The profile key (`targets.<name>`).
    pub fn name(self) -> &'static str {
        match self {
            GazeTarget::Road => "road",
            GazeTarget::LeftMirror => "left_mirror",
            GazeTarget::RightMirror => "right_mirror",
            GazeTarget::RearMirror => "rear_mirror",
            GazeTarget::LeftShoulder => "left_shoulder",
            GazeTarget::RightShoulder => "right_shoulder",
            GazeTarget::CrossLeft => "cross_left",
            GazeTarget::CrossRight => "cross_right",
            GazeTarget::Passenger => "passenger",
            GazeTarget::Infotainment => "infotainment",
            GazeTarget::Phone => "phone",
            GazeTarget::SceneryLeft => "scenery_left",
            GazeTarget::SceneryRight => "scenery_right",
        }
    }
}
