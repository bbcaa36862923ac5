//! The road: SUMO networks read into b4c's geometry, generated from a
//! scenario's spec (netconvert), the turn a junction's connection makes,
//! and the traffic demand (routes) written for SUMO.

pub mod demand;
pub mod error;
pub mod netgen;
pub mod network;
pub mod turn;
