//! The pickle virtual machine, and the numpy array adapter on what it builds.
#![no_main]
use anticipator::import::fold_pickle::NdArray;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(v) = anticipator::import::pickle::parse(data) {
        let _ = NdArray::from_value(&v);
    }
});
