//! Driver-profile files, parsed and validated.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(p) = sim::driver::DriverProfile::from_toml_str(text, "fuzz.toml") {
            let _ = p.to_toml();
        }
    }
});
