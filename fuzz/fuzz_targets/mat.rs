//! A MAT-file as a raw event (`params/`) and as a reference feature file.
#![no_main]
use anticipator::import::params_mat::{parse_params, ParamsFile};
use anticipator::Maneuver;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let file = ParamsFile { path: "fuzz.mat".into(), maneuver: Maneuver::LChange, event_id: "fuzz".into() };
    let _ = parse_params(data, &file);
    let _ = anticipator::import::features_mat::parse_feature_sequences(data);
});
