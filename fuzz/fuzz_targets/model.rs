//! A model card and its safetensors weights (see `harness::split_model`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| b4c_fuzz::harness::model(data));
