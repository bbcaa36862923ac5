//! The importers on the real Brain4Cars files: a raw event (`params/`), the
//! published folds (`folds/`, against numpy's reading of them) and the
//! reference feature files (`features/`). Skipped without the data, under
//! `tests/common/require.rs`'s rule (`B4C_REQUIRE_DATA=1` makes them fail).

#[path = "../../tests/common/require.rs"]
mod require;

mod params_mat {
    use anticipator::import::params_mat::{parse_params, ParamsFile};
    use anticipator::{LanePosition, Maneuver};

    use super::require;

    /// One real lchange event (151 frames), read whole.
    fn real_event() -> Option<(Vec<u8>, ParamsFile)> {
        let root = require::real_data()?;
        let event = "20141019_132535_1229_1379";
        let path = root.join(format!("params/lchange/{event}/new_param_{event}.mat"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        Some((bytes, ParamsFile { path, maneuver: Maneuver::LChange, event_id: event.into() }))
    }

    #[test]
    fn a_real_event_reads_with_its_frames_and_lane() {
        let Some((bytes, file)) = real_event() else { return };
        let ep = parse_params(&bytes, &file).unwrap();
        assert_eq!(ep.frame_count(), 151);
        assert_eq!((ep.first_tracked_frame, ep.maneuver_start_frame), (0, 150));
        assert_eq!(ep.outside[0].lane, Some(LanePosition { lane_no: 2, total_lanes: 3 }));
        assert_eq!(ep.outside[0].intersection, Some(false));
        // Values read off the file with matrw in exploration (frame 1).
        assert_eq!(ep.outside[0].speed_kmh, Some(122.7205042639));
        assert_eq!(ep.inside[0].face_box_px.unwrap()[0], 799.256555058353);
        assert_eq!(ep.inside[0].landmarks_px.len(), 68);
        assert_eq!(ep.inside[1].match_prev_px.len(), 68);
    }

    /// Seeded mutations of a real event file (bit flips, truncations,
    /// overwritten lengths) must give errors or episodes, never a panic or
    /// an abort.
    #[test]
    fn mutated_event_files_never_panic() {
        let Some((bytes, file)) = real_event() else { return };
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut errors = 0;
        for round in 0..400 {
            let mut m = bytes.clone();
            match round % 4 {
                0 => m.truncate((next() as usize) % bytes.len()),
                1 => {
                    for _ in 0..1 + next() % 4 {
                        let i = (next() as usize) % m.len();
                        m[i] ^= 1 << (next() % 8);
                    }
                }
                2 => {
                    // Header and first element tags: where lengths live.
                    let i = 128 + (next() as usize) % 64;
                    m[i] = next() as u8;
                }
                _ => {
                    let i = (next() as usize) % m.len();
                    m.splice(i..i, (0..(next() % 16)).map(|_| next() as u8));
                }
            }
            if parse_params(&m, &file).is_err() {
                errors += 1;
            }
        }
        assert!(errors > 300, "most mutations should be rejected, {errors} were");
    }
}

mod fold_pickle {
    use std::path::{Path, PathBuf};

    use anticipator::import::fold_pickle::{fold_dirs, parse_fold_split, read_fold, read_fold_file, FoldSplit};

    use super::mutation::{mutate, XorShift};
    use super::require;

    fn setting_id(setting: &str) -> u32 {
        match setting {
            "all" => 356988,
            "all_new_features" => 846483,
            "lane" => 723759,
            "turns" => 209221,
            _ => panic!("unknown setting {setting}"),
        }
    }

    fn fold_file(root: &Path, setting: &str, split: &str) -> PathBuf {
        root.join(format!("folds/{setting}/fold_1/{split}_data_{}.pik", setting_id(setting)))
    }

    /// Reference values for fold_1 of each setting, from numpy:
    ///
    /// ```python
    /// d = pickle.load(open(path, 'rb'), encoding='latin1')
    /// f, l = d['features'], d['labels']
    /// if split == 'test':  # a list of [T, 1, D] -> one [T, N, D]
    ///     f, l = np.concatenate(f, axis=1), np.concatenate(l, axis=1)
    /// f64 = f.astype(np.float64)
    /// n, d = f.shape[1], f.shape[2]
    /// sum, abs_sum = float(f64.sum()), float(np.abs(f64).sum())
    /// label_counts = np.bincount(l.ravel(), minlength=len(d['actions']) + 1)
    /// first, last = f[0, 0], f[-1, -1]     # printed as str(np.float32)
    /// labels_first, labels_last = l[:, 0], l[:, -1]
    /// ```
    struct Expected {
        setting: &'static str,
        split: &'static str,
        n: usize,
        d: usize,
        sum: f64,
        abs_sum: f64,
        label_counts: &'static [usize],
        first: &'static [f32],
        last: &'static [f32],
        labels_first: &'static [u8],
        labels_last: &'static [u8],
        actions: &'static [&'static str],
    }

    #[rustfmt::skip]
    const EXPECTED: &[Expected] = &[
    Expected { setting: "all", split: "train", n: 1888, d: 13,
        sum: 56539.794205171595, abs_sum: 67821.34860871716,
        label_counts: &[1715, 2782, 2569, 2545, 1827, 1778],
        first: &[0.0, 0.4741, 0.880471, 0.0, 0.347395, 0.657689, 0.650943, 0.151774, 0.278789, 1.0, 0.0, 0.0, 0.577001],
        last: &[0.0, 0.644658, 0.725241, 0.241747, 0.224816, 0.429455, 0.688858, 0.538981, 0.641151, 1.0, 0.0, 1.0, 0.645189],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[0, 0, 0, 5, 5, 5, 5],
        actions: &["end_action", "lchange", "rchange", "lturn", "rturn"] },
    Expected { setting: "all", split: "test", n: 99, d: 13,
        sum: 3391.821867665247, abs_sum: 3989.8238049615466,
        label_counts: &[0, 182, 175, 175, 84, 77],
        first: &[0.503509, 0.755263, 0.419591, 0.0, 0.777463, 0.56778, 0.0586266, 0.264084, -1.01933, 1.0, 1.0, 0.0, 0.665884],
        last: &[0.0, 0.880471, 0.4741, 0.0, 0.48121, 0.600097, 0.0792581, 0.634065, -0.287665, 1.0, 0.0, 1.0, 0.0029777],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[5, 5, 5, 5, 5, 5, 5],
        actions: &["end_action", "lchange", "rchange", "lturn", "rturn"] },
    Expected { setting: "all_new_features", split: "train", n: 1816, d: 16,
        sum: 57649.096921085555, abs_sum: 88150.65027636602,
        label_counts: &[1676, 2751, 2508, 2366, 1795, 1616],
        first: &[-0.0843307, 0.292027, -0.0405069, 0.0, 0.331042, 0.744845, 0.579324, 0.329302, 0.626781, 0.650302, 0.275341, 1.2221, 1.0, 1.0, 0.0, 0.751015],
        last: &[0.012391, 0.527192, -0.0513622, 0.712697, 0.62361, 0.267261, 0.178174, 0.448887, 0.453083, 0.283876, 0.715982, -0.807737, 0.0, 0.0, 1.0, 0.1875],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[0, 0, 5, 5, 5, 5, 5],
        actions: &["end_action", "lchange", "rchange", "lturn", "rturn"] },
    Expected { setting: "all_new_features", split: "test", n: 94, d: 16,
        sum: 3437.425379643627, abs_sum: 5045.230209333092,
        label_counts: &[0, 182, 168, 161, 84, 63],
        first: &[-0.0433344, 0.223872, -0.00421681, 0.0, 0.147442, 0.884652, 0.442326, 0.153936, 0.404528, 0.883041, 0.181381, 1.2268, 1.0, 1.0, 0.0, 0.59137],
        last: &[0.0853111, 0.635697, -0.06926, 0.62361, 0.178174, 0.267261, 0.712697, 0.323118, 0.552473, 0.527951, 0.558243, 1.2894, 0.0, 0.0, 1.0, 0.12939],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[5, 5, 5, 5, 5, 5, 5],
        actions: &["end_action", "lchange", "rchange", "lturn", "rturn"] },
    Expected { setting: "lane", split: "train", n: 1289, d: 13,
        sum: 39921.17711722288, abs_sum: 46554.247921871065,
        label_counts: &[1065, 2792, 2607, 2559],
        first: &[0.0, 0.4741, 0.880471, 0.0, 0.347395, 0.657689, 0.650943, 0.151774, 0.278789, 1.0, 0.0, 0.0, 0.577001],
        last: &[0.0, 0.0, 1.0, 0.0, 0.0349271, 0.738984, 0.672807, 0.00367654, 0.791798, 1.0, 1.0, 1.0, 0.24504],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[0, 0, 3, 3, 3, 3, 3],
        actions: &["end_action", "lchange", "rchange"] },
    Expected { setting: "lane", split: "test", n: 76, d: 13,
        sum: 2581.499048662954, abs_sum: 3031.9340034107445,
        label_counts: &[0, 182, 175, 175],
        first: &[0.503509, 0.755263, 0.419591, 0.0, 0.777463, 0.56778, 0.0586266, 0.264084, -1.01933, 1.0, 1.0, 0.0, 0.665884],
        last: &[0.0, 0.755263, 0.419591, 0.503509, 0.691375, 0.49951, 0.496202, 0.162093, 0.976846, 0.0, 1.0, 0.0, 0.597789],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[3, 3, 3, 3, 3, 3, 3],
        actions: &["end_action", "lchange", "rchange"] },
    Expected { setting: "turns", split: "train", n: 591, d: 13,
        sum: 17918.903130209248, abs_sum: 21466.201119793404,
        label_counts: &[479, 1295, 1272, 1091],
        first: &[0.0, 0.773957, 0.633238, 0.0, 0.572937, 0.280363, 0.49381, 0.591009, -0.204234, 1.0, 1.0, 0.0, 0.622112],
        last: &[0.0, 0.880471, 0.4741, 0.0, 0.764597, 0.131827, 0.547082, 0.314188, 0.0767278, 1.0, 0.0, 1.0, 0.619486],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[3, 3, 3, 3, 3, 3, 3],
        actions: &["end_action", "lturn", "rturn"] },
    Expected { setting: "turns", split: "test", n: 35, d: 13,
        sum: 1236.1147485560214, abs_sum: 1433.765491876431,
        label_counts: &[0, 84, 84, 77],
        first: &[0.136083, 0.952579, 0.272166, 0.0, 0.26401, 0.228157, 0.123857, 0.928925, -0.792573, 0.0, 0.0, 0.0, 0.43598],
        last: &[0.0, 0.880471, 0.4741, 0.0, 0.48121, 0.600097, 0.0792581, 0.634065, -0.287665, 1.0, 0.0, 1.0, 0.0029777],
        labels_first: &[1, 1, 1, 1, 1, 1, 1], labels_last: &[3, 3, 3, 3, 3, 3, 3],
        actions: &["end_action", "lturn", "rturn"] },
    ];

    fn check_split(split: &FoldSplit, e: &Expected) {
        let what = format!("{} {}", e.setting, e.split);
        assert_eq!(split.actions, e.actions, "{what}: actions");
        assert_eq!(split.sequences.len(), e.n, "{what}: sequence count");
        let mut counts = vec![0usize; e.actions.len() + 1];
        let (mut sum, mut abs_sum) = (0.0f64, 0.0f64);
        for s in &split.sequences {
            assert_eq!((s.features.len(), s.labels.len()), (7, 7), "{what}: T");
            for (step, &label) in s.features.iter().zip(&s.labels) {
                assert_eq!(step.len(), e.d, "{what}: D");
                sum += step.iter().map(|&v| f64::from(v)).sum::<f64>();
                abs_sum += step.iter().map(|&v| f64::from(v).abs()).sum::<f64>();
                counts[usize::from(label)] += 1;
            }
        }
        assert_eq!(counts, e.label_counts, "{what}: label counts");
        // numpy sums pairwise, this sums in order: equal to ~1e-12 relative.
        assert!((sum - e.sum).abs() <= 1e-9 * e.sum.abs(), "{what}: sum {sum} vs {}", e.sum);
        assert!((abs_sum - e.abs_sum).abs() <= 1e-9 * e.abs_sum, "{what}: abs sum {abs_sum} vs {}", e.abs_sum);
        let (first, last) = (&split.sequences[0], &split.sequences[e.n - 1]);
        assert_eq!(first.features[0], e.first, "{what}: first step of the first sequence");
        assert_eq!(last.features[6], e.last, "{what}: last step of the last sequence");
        assert_eq!(first.labels, e.labels_first, "{what}: labels of the first sequence");
        assert_eq!(last.labels, e.labels_last, "{what}: labels of the last sequence");
    }

    #[test]
    fn fold_1_matches_numpy() {
        let Some(root) = require::real_data() else { return };
        for e in EXPECTED {
            let split = read_fold_file(&fold_file(&root, e.setting, e.split)).unwrap();
            check_split(&split, e);
        }
    }

    #[test]
    fn every_fold_reads_consistently() {
        let Some(root) = require::real_data() else { return };
        for (setting, d, classes, test_events) in [
            ("all", 13, 5, &[99][..]),
            ("all_new_features", 16, 5, &[94, 93][..]),
            ("lane", 13, 3, &[76][..]),
            ("turns", 13, 3, &[35][..]),
        ] {
            let dirs = fold_dirs(&root.join("folds").join(setting)).unwrap();
            let names: Vec<_> = dirs.iter().filter_map(|d| d.file_name()?.to_str()).collect();
            assert_eq!(names, ["fold_1", "fold_2", "fold_3", "fold_4", "fold_5"], "{setting}");
            for dir in &dirs {
                let fold = read_fold(dir).unwrap();
                for split in [&fold.train, &fold.test] {
                    assert_eq!(split.actions.len(), classes, "{}", dir.display());
                    assert_eq!(split.feature_dim(), Some(d), "{}", dir.display());
                    assert!(split.sequences.iter().all(|s| s.len() == 7), "{}", dir.display());
                    // Padding, where present, only ever leads a sequence.
                    assert!(split.sequences.iter().all(|s| !s.unpadded().labels.contains(&0)), "{}", dir.display());
                }
                assert!(
                    test_events.contains(&fold.test.sequences.len()),
                    "{}: {}",
                    dir.display(),
                    fold.test.sequences.len()
                );
                assert!(fold.test.sequences.iter().all(|s| s.labels[0] != 0), "{}: test padding", dir.display());
                eprintln!(
                    "{}: train {} sequences, test {}",
                    dir.display(),
                    fold.train.sequences.len(),
                    fold.test.sequences.len()
                );
            }
        }
    }

    #[test]
    fn mutated_real_pickle_never_panics() {
        let Some(root) = require::real_data() else { return };
        // The smallest real file (turns test, 48 kB) keeps this fast.
        let original = std::fs::read(fold_file(&root, "turns", "test")).unwrap();
        assert!(parse_fold_split(&original).is_ok());
        let mut rng = XorShift::new(20_240_601);
        let (mut ok, mut err) = (0, 0);
        for round in 0..3000u32 {
            let input = mutate(&original, &mut rng);
            let outcome = std::panic::catch_unwind(|| parse_fold_split(&input).is_ok());
            match outcome {
                Ok(true) => ok += 1,
                Ok(false) => err += 1,
                Err(_) => panic!("round {round} panicked on a {}-byte input", input.len()),
            }
        }
        eprintln!("mutations: {ok} still read, {err} rejected");
        // A reader that accepted most corruptions would not be checking the
        // layout (this seed: 39 read, 2961 rejected).
        assert!(err > 2500, "only {err} of 3000 mutations rejected");
    }
}

mod features_mat {
    use anticipator::import::features_mat::read_feature_file;
    use anticipator::import::fold_pickle::{fold_dirs, read_fold};
    use anticipator::reference_check::ReferenceIndex;
    use anticipator::Maneuver;

    use super::require;

    /// PROTOCOL.md 1.3: the `all` folds hold the f_13 sequences (every one
    /// of the 124 lchange sequences).
    #[test]
    fn f13_lchange_sequences_are_the_all_folds_sequences() {
        let Some(root) = require::real_data() else { return };
        let lchange = read_feature_file(&root.join("features/lchange_f_13_ww_20_df_20.mat")).unwrap();
        assert_eq!(lchange.maneuver, Maneuver::LChange);
        assert_eq!(lchange.sequences.len(), 124);
        assert!(lchange.sequences.iter().all(|s| s.iter().all(|w| w.len() == 13)));

        let mut published = Vec::new();
        for dir in fold_dirs(&root.join("folds/all")).unwrap() {
            let fold = read_fold(&dir).unwrap();
            published.extend(fold.train.sequences.iter().chain(&fold.test.sequences).map(|s| s.unpadded().features));
        }
        let index = ReferenceIndex::new(published);
        let mut worst = 0.0f64;
        for (i, seq) in lchange.sequences.iter().enumerate() {
            let (_, diff) = index.nearest(seq).unwrap_or_else(|| panic!("no published sequence of length {}", seq.len()));
            assert!(diff < 1e-4, "lchange sequence {i} is {diff} from the nearest published one");
            worst = worst.max(diff);
        }
        eprintln!("124 lchange f_13 sequences found in the all folds, worst difference {worst:e}");
    }

    #[test]
    fn every_feature_file_reads() {
        let Some(root) = require::real_data() else { return };
        // One sequence per event; the earlier tracker run behind these files
        // kept one more straight event than params/ holds (235, not 234).
        let expected = [("end_action", 235), ("lchange", 124), ("rchange", 123), ("lturn", 58), ("rturn", 55)];
        for (class, events) in expected {
            for dims in [12usize, 13] {
                let f = read_feature_file(&root.join(format!("features/{class}_f_{dims}_ww_20_df_20.mat"))).unwrap();
                assert_eq!(f.maneuver.name(), class);
                assert_eq!(f.sequences.len(), events, "{class} f_{dims}");
                for s in &f.sequences {
                    assert!(s.iter().all(|w| w.len() == if dims == 12 { 9 } else { 13 }), "{class} f_{dims}");
                }
            }
        }
    }
}

/// The pickle fuzzer's mutator, the one the crate's unit tests use.
#[path = "../src/import/pickle/mutation.rs"]
mod mutation;
