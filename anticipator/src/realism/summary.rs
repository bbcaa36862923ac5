//! Each sequence as one vector the domain classifiers and the single-feature
//! AUCs share: per feature its mean, standard deviation and last window,
//! and the number of windows (real tracks start late or break off, so real
//! events are often shorter; a classifier must be allowed to see that).

use super::{feature_names, mean_sd, windows_of, RealismError};
use crate::features::FeatureLayout;
use crate::episode::drive_id_of;
use crate::Episode;

/// Names of the summary vector's entries, in order: `<feature>.mean`,
/// `<feature>.sd`, `<feature>.last` per feature, then `windows`.
pub fn summary_names(layout: FeatureLayout) -> Vec<String> {
    let mut names: Vec<String> =
        feature_names(layout).iter().flat_map(|f| [format!("{f}.mean"), format!("{f}.sd"), format!("{f}.last")]).collect();
    names.push("windows".into());
    names
}

/// One summary vector per sequence (at least one window), the maneuver
/// class not given.
fn summary_vector(windows: &[Vec<f32>]) -> Vec<f64> {
    let d = windows.first().map_or(0, Vec::len);
    let mut v = Vec::with_capacity(3 * d + 1);
    for k in 0..d {
        let col: Vec<f64> = windows.iter().map(|w| f64::from(w[k])).collect();
        let (m, sd) = mean_sd(&col);
        v.push(m);
        v.push(sd);
        v.push(col[col.len() - 1]);
    }
    v.push(windows.len() as f64);
    v
}

/// The summary vectors of both domains in one layout, with the drive of
/// each sequence (the `<date>_<time>` prefix of a real event, the seed and
/// scenario of a generated one): cross-validation keeps a drive on one side
/// so that a classifier cannot win by recognising a drive it trained on.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequences {
    pub names: Vec<String>,
    pub real: Vec<Vec<f64>>,
    pub synthetic: Vec<Vec<f64>>,
    pub real_drives: Vec<String>,
    pub synthetic_drives: Vec<String>,
}

type Rows = (Vec<Vec<f64>>, Vec<String>);

fn summaries(episodes: &[Episode], layout: FeatureLayout, domain: &'static str, names: &[String]) -> Result<Rows, RealismError> {
    let mut rows = Vec::new();
    let mut drives = Vec::new();
    for (id, _, w) in windows_of(episodes, layout) {
        let v = summary_vector(&w);
        // A NaN would silently rank last in every AUC: name it instead.
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(RealismError::NotFinite { domain, episode: id.to_string(), feature: names[k].clone() });
        }
        rows.push(v);
        drives.push(drive_id_of(id).to_string());
    }
    if rows.is_empty() {
        return Err(RealismError::NoWindows { domain });
    }
    Ok((rows, drives))
}

impl Sequences {
    pub fn new(real: &[Episode], synthetic: &[Episode], layout: FeatureLayout) -> Result<Sequences, RealismError> {
        let names = summary_names(layout);
        let (real, real_drives) = summaries(real, layout, "real", &names)?;
        let (synthetic, synthetic_drives) = summaries(synthetic, layout, "synthetic", &names)?;
        Ok(Sequences { names, real, synthetic, real_drives, synthetic_drives })
    }

    /// Summaries each of its own drive.
    pub fn ungrouped(names: Vec<String>, real: Vec<Vec<f64>>, synthetic: Vec<Vec<f64>>) -> Sequences {
        let own = |rows: &[Vec<f64>], tag: &str| (0..rows.len()).map(|i| format!("{tag}{i}")).collect();
        let (real_drives, synthetic_drives) = (own(&real, "r"), own(&synthetic, "s"));
        Sequences { names, real, synthetic, real_drives, synthetic_drives }
    }

    /// The value of summary entry `k` over each domain's sequences.
    pub fn column(&self, k: usize) -> (Vec<f64>, Vec<f64>) {
        (self.real.iter().map(|x| x[k]).collect(), self.synthetic.iter().map(|x| x[k]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_is_mean_sd_last_per_feature_then_length() {
        let w = vec![vec![1.0f32, 10.0], vec![3.0, 10.0]];
        assert_eq!(summary_vector(&w), vec![2.0, 1.0, 3.0, 10.0, 0.0, 10.0, 2.0]);
        let names = summary_names(FeatureLayout::Face13);
        assert_eq!(names.len(), 13 * 3 + 1);
        assert_eq!((names[0].as_str(), names[38].as_str(), names[39].as_str()), ("motion_hist_0.mean", "speed.last", "windows"));
    }
}
