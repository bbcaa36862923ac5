//! Regression suites: scenario runs with metric bounds (`b4c suite`).
//! `spec` parses suite files, `exec` runs and checks them, `junit` and
//! `table` report, `bless` rewrites bounds from measured runs.

pub mod bless;
pub mod exec;
pub mod junit;
pub mod metrics;
pub mod spec;
pub mod table;
