//! The episode MCAP reader.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = anticipator::episode_mcap::read_episode_from_bytes(data);
});
