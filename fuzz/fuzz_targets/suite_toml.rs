//! Suite files, parsed and validated (scenario paths resolve against the
//! fuzz directory, so `default` is the one case that can be valid).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = b4c_fuzz::spec::Suite::parse(text, std::path::Path::new("fuzz/suite.toml"));
    }
});
