//! Scenario files, parsed and validated.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(sc) = sim::scenario::Scenario::parse(text, "fuzz.toml") {
            // What `b4c run` does next with a valid scenario.
            let _ = sc.driver_overrides();
            let _ = sc.to_toml();
        }
    }
});
