//! The ego car: its rapier body, the controller that steers it, the
//! stepper that runs the body on a thread of its own, the drift of the
//! driver's desired speed, the safe-following cap on SUMO's target speed,
//! the room beside it for a lane change, the slowing for a turn ahead, the receiver that reports its
//! speed to the outside stream, and the driver's decisions (route,
//! lane changes, turns) that the body carries out.

pub mod beside;
pub mod body;
pub mod controller;
pub mod cruise;
pub mod driver;
pub mod following;
pub mod signals;
pub mod speed_sensor;
pub mod stepper;
pub mod turn_approach;
pub mod yielding;
