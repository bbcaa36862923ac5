//! Replays the committed fuzz corpus and every crasher (`fuzz/corpus/<target>/`,
//! `fuzz/artifacts/<target>/`) through the entry points the anticipator's
//! fuzz targets call, so a parser change that brings back a fixed crash, or
//! panics on a seed, fails CI on stable without libFuzzer. Each input is
//! decoded as its target decodes it (fuzz/fuzz_targets/*.rs,
//! fuzz/src/harness.rs).

use std::path::{Path, PathBuf};

use anticipator::import::fold_pickle::{parse_fold_split, NdArray};
use anticipator::import::params_mat::{parse_params, ParamsFile};
use anticipator::import::{features_mat, pickle};
use anticipator::model::io::{from_parts, sha256_hex};
use anticipator::Maneuver;

#[path = "../../tests/common/require.rs"]
mod require;

/// Every committed input of `target`: its seeds and its crashers.
fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for dir in [fuzz.join("corpus").join(target), fuzz.join("artifacts").join(target)] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries {
            let path = e.expect("corpus entry").path();
            if path.is_file() {
                let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                out.push((path, bytes));
            }
        }
    }
    out.sort();
    out
}

/// Runs `f` on every input of `target`, naming the input that panicked.
fn replay(target: &str, min_seeds: usize, f: impl Fn(&[u8])) {
    let inputs = inputs(target);
    assert!(inputs.len() >= min_seeds, "fuzz/corpus/{target} holds {} inputs, expected at least {min_seeds}", inputs.len());
    for (path, bytes) in &inputs {
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(bytes)));
        assert!(outcome.is_ok(), "{} panicked", path.display());
    }
}

#[test]
fn pickle_corpus_never_panics_and_the_seeds_read() {
    replay("pickle", 5, |data| {
        if let Ok(v) = pickle::parse(data) {
            let _ = NdArray::from_value(&v);
        }
    });
    // The seeds reach where they were made to (fuzz/make_pickle_seeds.py):
    // the arrays read as numpy arrays; the mixed values hold 2**63 and
    // -(2**70), which every protocol's encoding must refuse as too wide.
    let seeds: Vec<(PathBuf, Vec<u8>)> = inputs("pickle").into_iter().filter(|(p, _)| p.to_string_lossy().contains("/corpus/")).collect();
    let named = |prefix: &'static str| seeds.iter().filter(move |(p, _)| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(prefix)));
    assert_eq!((named("arrays-").count(), named("values-").count()), (2, 5), "{seeds:?}");
    for (path, bytes) in named("arrays-") {
        let v = pickle::parse(bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let pickle::Value::List(items) = v else { panic!("{}: not a list", path.display()) };
        let shapes: Vec<Vec<usize>> = items.iter().map(|a| NdArray::from_value(a).expect("an array").shape().to_vec()).collect();
        assert_eq!(shapes, [vec![2, 3], vec![2], vec![2]], "{}", path.display());
    }
    for (path, bytes) in named("values-") {
        let e = pickle::parse(bytes).expect_err("2**63 does not fit");
        assert!(e.to_string().contains("does not fit in 64 bits"), "{}: {e}", path.display());
    }
}

#[test]
fn fold_pickle_corpus_never_panics_and_the_seeds_read() {
    replay("fold_pickle", 4, |data| {
        if let Ok(split) = parse_fold_split(data) {
            for s in &split.sequences {
                let _ = s.unpadded();
            }
            let _ = split.feature_dim();
        }
    });
    // The synthetic seeds are valid folds: a corpus that no longer parses
    // would fuzz only the error paths.
    for (path, bytes) in inputs("fold_pickle").iter().filter(|(p, _)| p.to_string_lossy().contains("/corpus/")) {
        let split = parse_fold_split(bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!split.sequences.is_empty(), "{}", path.display());
    }
}

#[test]
fn mat_corpus_never_panics() {
    let file = ParamsFile { path: "fuzz.mat".into(), maneuver: Maneuver::LChange, event_id: "fuzz".into() };
    replay("mat", 3, |data| {
        let _ = parse_params(data, &file);
        let _ = features_mat::parse_feature_sequences(data);
    });
    let seed = |name: &str| inputs("mat").into_iter().find(|(p, _)| p.ends_with(name)).expect(name).1;
    let ep = parse_params(&seed("synthetic-event.mat"), &file).expect("the synthetic event reads");
    assert_eq!(ep.inside.len(), 3);
    let seqs = features_mat::parse_feature_sequences(&seed("synthetic-features.mat")).expect("the synthetic features read");
    assert_eq!(seqs.len(), 2);
}

#[test]
fn episode_mcap_corpus_never_panics_and_the_seed_reads() {
    replay("episode_mcap", 1, |data| {
        let _ = anticipator::episode_mcap::read_episode_from_bytes(data);
    });
    let (path, bytes) = inputs("episode_mcap").into_iter().find(|(p, _)| p.ends_with("synthetic-40-frames.mcap")).expect("the seed");
    let episode = anticipator::episode_mcap::read_episode_from_bytes(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(episode.frame_count(), 40, "{}", path.display());
}

/// As fuzz/src/harness.rs: card JSON, a NUL, the safetensors bytes; loaded
/// as given and with the card naming the weights' hash.
fn load_model_input(data: &[u8]) -> Option<anticipator::model::Model> {
    let (card, weights) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let card = std::str::from_utf8(card).ok()?;
    let _ = from_parts("fuzz.safetensors", "fuzz.json", card, weights);
    let mut v: serde_json::Value = serde_json::from_str(card).ok()?;
    v.as_object_mut()?.insert("weights_sha256".into(), sha256_hex(weights).into());
    from_parts("fuzz.safetensors", "fuzz.json", &v.to_string(), weights).ok()
}

#[test]
fn model_corpus_never_panics_and_the_seeds_load() {
    replay("model", 2, |data| {
        let _ = load_model_input(data);
    });
    for (path, bytes) in inputs("model").iter().filter(|(p, _)| p.to_string_lossy().contains("/corpus/tiny")) {
        assert!(load_model_input(bytes).is_some(), "{} does not load", path.display());
    }
}

/// The tiny lane model's card and weights, with `edit` applied to the card
/// and the card then naming the weights' hash.
fn tiny_lane_with(edit: impl FnOnce(&mut serde_json::Value)) -> Result<anticipator::model::Model, anticipator::model::ModelError> {
    let (_, data) = inputs("model").into_iter().find(|(p, _)| p.ends_with("tiny-lane")).expect("tiny-lane seed");
    let nul = data.iter().position(|&b| b == 0).expect("card, NUL, weights");
    let weights = &data[nul + 1..];
    let mut card: serde_json::Value = serde_json::from_slice(&data[..nul]).expect("card JSON");
    edit(&mut card);
    card["weights_sha256"] = sha256_hex(weights).into();
    from_parts("w.safetensors", "w.json", &card.to_string(), weights)
}

#[test]
fn a_card_whose_shape_overflows_is_refused_not_a_panic() {
    // Fuzz crasher (fuzz/artifacts/model/crash-hidden-overflow): 4 * hidden
    // overflowed while laying out the tensors.
    let e = tiny_lane_with(|c| c["shape"]["hidden"] = (1u64 << 62).into()).err().expect("refused");
    assert!(e.to_string().contains("more parameters than a usize counts"), "{e}");
}

#[test]
fn a_card_with_absurd_members_is_refused_not_a_panic() {
    // Fuzz crasher (fuzz/artifacts/model/crash-members-overflow): tensors
    // per member times members overflowed.
    let e = tiny_lane_with(|c| c["members"] = (1u64 << 62).into()).err().expect("refused");
    assert!(e.to_string().contains("members"), "{e}");
}

#[test]
fn a_card_asking_for_more_weights_than_the_file_holds_is_refused_before_allocating() {
    // A large but countable shape must fail on the tensor shapes, not by
    // allocating its parameter count first.
    let e = tiny_lane_with(|c| c["shape"]["hidden"] = (1u64 << 28).into()).err().expect("refused");
    assert!(e.to_string().contains("expected F32"), "{e}");
}

#[test]
fn a_compressed_element_declaring_gigabytes_is_refused_before_matrw_reads_it() {
    // Fuzz OOM (fuzz/artifacts/mat/oom-*, rebuilt from the synthetic seed):
    // the array name inside a compressed element claimed 3.3 GB and matrw
    // reserved it before reading.
    let (_, bytes) = inputs("mat").into_iter().find(|(p, _)| p.ends_with("oom-name-length-in-compressed-element.mat")).expect("crasher");
    let file = ParamsFile { path: "oom.mat".into(), maneuver: Maneuver::LChange, event_id: "oom".into() };
    let e = parse_params(&bytes, &file).expect_err("refused");
    assert!(e.contains("inside the compressed element at byte 136 (inflated offsets): the element at byte 40 declares 3305111552 bytes"), "{e}");
}

/// The size guard must never refuse a real file: a tenth of the events and
/// every feature file still parse (skipped without the data). Kept to a
/// sample for CI time; tests/real_data_import.rs imports all 594 events.
#[test]
fn every_real_mat_file_passes_the_size_guard() {
    let Some(root) = require::real_data() else { return };
    let (files, _) = anticipator::import::params_mat::list_params_files(&root.join("params")).expect("the params folder lists");
    let guard_words = ["declares", "promise more elements", "nested more than", "inflates past", "MAT header", "endian indicator"];
    for f in files.iter().step_by(10) {
        let bytes = std::fs::read(&f.path).expect("read");
        if let Err(e) = parse_params(&bytes, f) {
            assert!(!guard_words.iter().any(|w| e.contains(w)), "{}: {e}", f.path.display());
        }
    }
    for entry in std::fs::read_dir(root.join("features")).expect("features") {
        let path = entry.expect("entry").path();
        let bytes = std::fs::read(&path).expect("read");
        features_mat::parse_feature_sequences(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    assert!(files.len() >= 594, "{} events", files.len());
}

/// MCAP bytes: magic, a header record, `records` (opcode, body), a data
/// end and a footer (CRCs 0: unchecked), magic.
fn mcap_with(records: &[(u8, Vec<u8>)]) -> Vec<u8> {
    let mut out = b"\x89MCAP0\r\n".to_vec();
    let header = (0x01, [0u32.to_le_bytes(), 0u32.to_le_bytes()].concat());
    let end = [(0x0f, vec![0u8; 4]), (0x02, vec![0u8; 20])];
    for (opcode, body) in std::iter::once(&header).chain(records).chain(&end) {
        out.push(*opcode);
        out.extend((body.len() as u64).to_le_bytes());
        out.extend(body);
    }
    out.extend(b"\x89MCAP0\r\n");
    out
}

#[test]
fn a_metadata_string_longer_than_its_record_is_refused_before_it_is_reserved() {
    // Fuzz OOM (115 of them, fuzz/README.md): mcap's parse_record reserved
    // a 4 GiB string a metadata record claimed.
    let body = [0xffff_ff00u32.to_le_bytes().to_vec(), b"name".to_vec()].concat();
    let e = anticipator::episode_mcap::read_episode_from_bytes(&mcap_with(&[(0x0c, body)])).expect_err("refused");
    assert!(e.to_string().contains("record 0x0c: a field's length runs past the record's 8 bytes"), "{e}");
}

#[test]
fn a_record_longer_than_its_uncompressed_chunk_is_refused_not_an_overflow() {
    // Fuzz crasher (3 of them): mcap's linear reader subtracted the inner
    // record's length from the chunk's remaining bytes and overflowed.
    let mut chunk = vec![0u8; 28]; // times, uncompressed size, CRC 0 (unchecked)
    chunk.extend(0u32.to_le_bytes()); // compression "": none
    let inner = [vec![0x0c], 1000u64.to_le_bytes().to_vec()].concat();
    chunk.extend((inner.len() as u64).to_le_bytes());
    chunk.extend(&inner);
    let e = anticipator::episode_mcap::read_episode_from_bytes(&mcap_with(&[(0x06, chunk)])).expect_err("refused");
    assert!(e.to_string().contains("the chunk at byte 25: the record at byte 0 of its records runs past their 9 bytes"), "{e}");
}

#[test]
fn a_chunk_whose_records_end_inside_a_record_header_is_refused_not_an_overflow() {
    // Run-file fuzz crasher (fuzz/artifacts/run_file): an uncompressed chunk
    // declaring 2 bytes of records; mcap's linear reader read a 9-byte
    // record header from past the chunk and subtracted it from the 2 left.
    let mut chunk = vec![0u8; 28];
    chunk.extend(0u32.to_le_bytes());
    chunk.extend(2u64.to_le_bytes());
    chunk.extend([0u8, 0]);
    let e = anticipator::episode_mcap::read_episode_from_bytes(&mcap_with(&[(0x06, chunk)])).expect_err("refused");
    assert!(e.to_string().contains("the records end 2 bytes into a record's 9-byte header at byte 0"), "{e}");
}
