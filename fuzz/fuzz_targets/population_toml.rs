//! Driver-population files, parsed, validated and drawn from: a draw
//! applies the file's spreads to the profile, so a hostile file reaches
//! the profile's override and validation code too.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(p) = sim::driver::DriverPopulation::from_toml_str(text, "fuzz.population.toml") {
            let _ = p.to_toml();
            let _ = p.draw(&sim::driver::DriverProfile::default(), 7);
        }
    }
});
