//! The reference feature sequences `features/<maneuver>_f_<13|12>_ww_20_df_20.mat`:
//! one `dims x windows` matrix per event in the cell `data`, from an earlier
//! tracker run (the Table I features). Imported as data; they cannot be
//! recomputed from `params/`.

use std::path::Path;

use super::mat_access as mat;
use super::ImportError;
use crate::episode::Maneuver;

/// The feature sequences of one class.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassSequences {
    pub maneuver: Maneuver,
    /// Per event, `windows x dims`, in time order.
    pub sequences: Vec<Vec<Vec<f64>>>,
}

/// Reads `<maneuver>_f_<dims>_ww_20_df_20.mat`; the class comes from the
/// file name.
pub fn read_feature_file(path: &Path) -> Result<ClassSequences, ImportError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let maneuver = maneuver_of_file_name(&name).ok_or_else(|| {
        ImportError::new(path, "the file name does not start with a maneuver (end_action_, lchange_, ...) followed by _f_")
    })?;
    let bytes = std::fs::read(path).map_err(|e| ImportError::new(path, format!("cannot read: {e}")))?;
    let sequences = parse_feature_sequences(&bytes).map_err(|what| ImportError::new(path, what))?;
    Ok(ClassSequences { maneuver, sequences })
}

fn maneuver_of_file_name(name: &str) -> Option<Maneuver> {
    let (class, _) = name.split_once("_f_")?;
    Maneuver::from_name(class)
}

/// Parses the `data` cell of a feature file.
pub fn parse_feature_sequences(bytes: &[u8]) -> Result<Vec<Vec<Vec<f64>>>, String> {
    let file = mat::parse(bytes)?;
    let cells = mat::elements(mat::variable(&file, "data")?, "data")?;
    let mut out = Vec::with_capacity(cells.len());
    let mut dims_seen = None;
    for (i, cell) in cells.iter().enumerate() {
        let what = format!("data{{{}}}", i + 1);
        let (dim, values) = mat::numeric(cell, &what)?;
        let [rows, cols] = dim.as_slice() else {
            return Err(format!("`{what}`: expected a dims x windows matrix, found dimensions {dim:?}"));
        };
        if *dims_seen.get_or_insert(*rows) != *rows {
            return Err(format!("`{what}`: {rows} dimensions where earlier events have {}", dims_seen.unwrap_or(0)));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!("`{what}`: holds a value that is not a finite number"));
        }
        // Column-major: each column is one window's feature vector.
        let seq = values.chunks_exact((*rows).max(1)).take(*cols).map(<[f64]>::to_vec).collect();
        out.push(seq);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_comes_from_the_file_name() {
        assert_eq!(maneuver_of_file_name("end_action_f_13_ww_20_df_20.mat"), Some(Maneuver::EndAction));
        assert_eq!(maneuver_of_file_name("rturn_f_12_ww_20_df_20.mat"), Some(Maneuver::RTurn));
        assert_eq!(maneuver_of_file_name("uturn_f_13_ww_20_df_20.mat"), None);
        assert_eq!(maneuver_of_file_name("lchange.mat"), None);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(parse_feature_sequences(b"").is_err());
        assert!(parse_feature_sequences(&[0u8; 200]).is_err());
        assert!(parse_feature_sequences(&[0xffu8; 4096]).is_err());
    }
}

#[cfg(test)]
mod real_data {
    use std::path::PathBuf;

    use super::*;
    use crate::import::fold_pickle::{fold_dirs, read_fold};
    use crate::reference_check::ReferenceIndex;

    fn data_root() -> Option<PathBuf> {
        let dir = std::env::var_os("B4C_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/brain4cars"));
        if dir.join("features").is_dir() {
            return Some(dir);
        }
        assert!(std::env::var("B4C_REQUIRE_DATA").as_deref() != Ok("1"), "B4C_REQUIRE_DATA=1 but no data at {}", dir.display());
        eprintln!("skipped: no Brain4Cars data at {}", dir.display());
        None
    }

    /// PROTOCOL.md 1.3: the `all` folds hold the f_13 sequences (every one
    /// of the 124 lchange sequences).
    #[test]
    fn f13_lchange_sequences_are_the_all_folds_sequences() {
        let Some(root) = data_root() else { return };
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
        let Some(root) = data_root() else { return };
        let expected = [("end_action", 234), ("lchange", 124), ("rchange", 123), ("lturn", 58), ("rturn", 55)];
        for (class, _) in expected {
            for dims in [12usize, 13] {
                let f = read_feature_file(&root.join(format!("features/{class}_f_{dims}_ww_20_df_20.mat"))).unwrap();
                assert_eq!(f.maneuver.name(), class);
                assert!(!f.sequences.is_empty());
                for s in &f.sequences {
                    assert!(s.iter().all(|w| w.len() == if dims == 12 { 9 } else { 13 }), "{class} f_{dims}");
                }
            }
        }
    }
}
