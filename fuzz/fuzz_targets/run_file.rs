//! The run-file reader (`b4c run` output read back): episode, JSON channels
//! and the cut episodes it names.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| b4c_fuzz::harness::run_file(data));
