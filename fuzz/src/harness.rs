//! Input decoding for targets whose parser takes more than one byte string.
//! The replay tests (`anticipator/tests/fuzz_corpus.rs`, ...) decode the
//! committed corpus the same way; keep them in step.

use std::path::PathBuf;

/// A model input is the card's JSON, one NUL byte, then the safetensors
/// bytes (JSON text never holds a raw NUL). Without a NUL it is all card.
pub fn split_model(data: &[u8]) -> (&[u8], &[u8]) {
    match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[]),
    }
}

/// The card text with `weights_sha256` set to the hash of `weights`, when
/// the card is a JSON object. The loader refuses weights whose hash the card
/// does not name; without this the fuzzer would never get past that check
/// to the safetensors reader and the tensor checks behind it.
pub fn card_naming(card: &str, weights: &[u8]) -> Option<String> {
    let mut v: serde_json::Value = serde_json::from_str(card).ok()?;
    v.as_object_mut()?
        .insert("weights_sha256".into(), anticipator::model::io::sha256_hex(weights).into());
    Some(v.to_string())
}

/// Loads a model input both as given and with the card naming its weights.
pub fn model(data: &[u8]) {
    let (card, weights) = split_model(data);
    let Ok(card) = std::str::from_utf8(card) else { return };
    let _ = anticipator::model::io::from_parts("fuzz.safetensors", "fuzz.json", card, weights);
    if let Some(named) = card_naming(card, weights) {
        let _ = anticipator::model::io::from_parts("fuzz.safetensors", "fuzz.json", &named, weights);
    }
}

/// The run-file reader takes a path; each fuzz process writes its input to
/// one file of its own (tmpfs when there is one) and reads it back.
pub fn run_file(data: &[u8]) {
    thread_local! {
        static PATH: PathBuf = {
            let dir = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
            dir.join(format!("b4c-fuzz-run-{}.mcap", std::process::id()))
        };
    }
    PATH.with(|path| {
        if std::fs::write(path, data).is_ok() {
            let _ = sim::record::read_run(path);
        }
    });
}
