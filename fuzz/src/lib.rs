//! Shared pieces of the fuzz targets: the suite parser, which lives in the
//! `b4c` binary crate, and the harnesses that need more than one call.

/// `src/suite/spec.rs` and the metric table it checks names against,
/// compiled here as they are in the binary: the root crate has no library
/// to link, and making one only for fuzzing would move the CLI's modules.
/// Both sit at the crate root, so spec's `super::metrics` finds its sibling.
#[allow(dead_code)]
#[path = "../../src/suite/metrics.rs"]
mod metrics;
#[allow(dead_code)]
#[path = "../../src/suite/spec.rs"]
pub mod spec;

pub mod harness;
