//! Each sequence as one vector the domain classifiers and the single-feature
//! AUCs share: per feature its mean, standard deviation and last window,
//! and the number of windows (real tracks start late or break off, so real
//! events are often shorter; a classifier must be allowed to see that).

use super::{feature_names, mean_sd, windows_of, RealismError};
use crate::features::FeatureLayout;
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

/// The summary vectors of both domains in one layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequences {
    pub names: Vec<String>,
    pub real: Vec<Vec<f64>>,
    pub synthetic: Vec<Vec<f64>>,
}

fn summaries(episodes: &[Episode], layout: FeatureLayout, domain: &'static str, names: &[String]) -> Result<Vec<Vec<f64>>, RealismError> {
    let rows: Vec<Vec<f64>> = windows_of(episodes, layout)
        .iter()
        .map(|(id, _, w)| {
            let v = summary_vector(w);
            // A NaN would silently rank last in every AUC: name it instead.
            match v.iter().position(|x| !x.is_finite()) {
                Some(k) => Err(RealismError::NotFinite { domain, episode: id.to_string(), feature: names[k].clone() }),
                None => Ok(v),
            }
        })
        .collect::<Result<_, _>>()?;
    if rows.is_empty() {
        return Err(RealismError::NoWindows { domain });
    }
    Ok(rows)
}

impl Sequences {
    pub fn new(real: &[Episode], synthetic: &[Episode], layout: FeatureLayout) -> Result<Sequences, RealismError> {
        let names = summary_names(layout);
        let real = summaries(real, layout, "real", &names)?;
        let synthetic = summaries(synthetic, layout, "synthetic", &names)?;
        Ok(Sequences { names, real, synthetic })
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
