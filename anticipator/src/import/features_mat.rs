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
