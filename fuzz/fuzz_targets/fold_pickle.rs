//! A fold pickle (train or test layout) through the fold adapter.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(split) = anticipator::import::fold_pickle::parse_fold_split(data) {
        // The accessors the trainer uses on every split.
        for s in &split.sequences {
            let _ = s.unpadded();
        }
        let _ = split.feature_dim();
    }
});
