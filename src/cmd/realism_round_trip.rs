//! The calibration round trip of `b4c realism`: what `b4c calibrate` reads
//! of the real events and of the synthetic episodes (the same reading,
//! [`sim::driver::calibrate::measure`], no simulation), side by side. The
//! fits by simulation aim at the real reading; where the synthetic reading
//! is far from it, a fit missed (the cue glances' length and count were
//! found this way: 0.3-0.6 s longer than the real ones and fewer).

use std::fmt::Write as _;

use anticipator::Episode;
use anyhow::{Context, Result};
use serde::Serialize;
use sim::driver::calibrate::measure;
use sim::driver::DriverProfile;

/// One figure of the reading on both sides.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundTripRow {
    /// The report's field path, as `b4c calibrate --report` names it.
    pub figure: String,
    pub real: f64,
    pub synthetic: f64,
    /// (synthetic - real) over the mean of their magnitudes, or over
    /// [`SMALL`] where that is smaller (a pose angle or a share near 0
    /// would otherwise rank first for a hundredth of a radian).
    pub relative_difference: f64,
}

/// The smallest scale of a difference.
pub const SMALL: f64 = 0.05;

/// Leaves that are counts of the data rather than what it shows, that only
/// a fit sets, or that are one per event (the rest-pose pool).
fn skipped(path: &str) -> bool {
    let last = path.rsplit('.').next().unwrap_or(path);
    matches!(last, "n" | "episodes" | "events" | "tracked_frames" | "pivot_behind_m" | "shift_drift_share")
        || path.split('.').any(|p| p.starts_with("simulated") || p.starts_with("rest_pose_pool"))
}

fn leaves(v: &serde_json::Value, path: String, out: &mut Vec<(String, f64)>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                leaves(x, if path.is_empty() { k.clone() } else { format!("{path}.{k}") }, out);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                leaves(x, format!("{path}[{i}]"), out);
            }
        }
        serde_json::Value::Number(n) => {
            if let Some(x) = n.as_f64().filter(|x| x.is_finite()) {
                out.push((path, x));
            }
        }
        _ => {}
    }
}

/// Every figure both readings hold, the largest relative difference first.
pub fn round_trip(real: &[Episode], synthetic: &[Episode]) -> Result<Vec<RoundTripRow>> {
    let base = DriverProfile::fitted_default().context("the embedded driver profile")?;
    let r = measure(real, &base).context("reading the real events")?;
    let s = measure(synthetic, &base).context("reading the synthetic episodes")?;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    leaves(&serde_json::to_value(&r)?, String::new(), &mut a);
    leaves(&serde_json::to_value(&s)?, String::new(), &mut b);
    let synthetic: std::collections::BTreeMap<String, f64> = b.into_iter().collect();
    let mut rows: Vec<RoundTripRow> = a
        .into_iter()
        .filter(|(p, _)| !skipped(p))
        .filter_map(|(figure, real)| {
            let synthetic = *synthetic.get(&figure)?;
            let scale = ((real.abs() + synthetic.abs()) / 2.0).max(SMALL);
            let relative_difference = (synthetic - real) / scale;
            Some(RoundTripRow { figure, real, synthetic, relative_difference })
        })
        .collect();
    rows.sort_by(|x, y| y.relative_difference.abs().total_cmp(&x.relative_difference.abs()).then_with(|| x.figure.cmp(&y.figure)));
    Ok(rows)
}

/// The `top` largest differences as a table.
pub fn round_trip_md(md: &mut String, rows: &[RoundTripRow], top: usize) {
    let _ = writeln!(md, "## Calibration round trip\n");
    let _ = writeln!(
        md,
        "`b4c calibrate`'s reading of the real events and of the synthetic episodes (the same reading, no simulation; field names as in `b4c calibrate --report`). The {top} largest relative differences, (synthetic - real) over the mean magnitude (at least {SMALL}); every figure is in realism.json (`round_trip`).\n"
    );
    let _ = writeln!(md, "| figure | real | synthetic | relative difference |");
    let _ = writeln!(md, "|---|---|---|---|");
    for r in rows.iter().take(top) {
        let _ = writeln!(md, "| `{}` | {:.4} | {:.4} | {:+.2} |", r.figure, r.real, r.synthetic, r.relative_difference);
    }
    md.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaves_are_named_by_path_and_counts_are_skipped() {
        let v = serde_json::json!({"a": {"n": 3, "median": 1.5}, "b": [1.0, 2.0], "simulated_x": {"median": 9.0}, "rest_pose_pool_rad": [[0.1]], "c": "text"});
        let mut out = Vec::new();
        leaves(&v, String::new(), &mut out);
        let kept: Vec<&str> = out.iter().map(|(p, _)| p.as_str()).filter(|p| !skipped(p)).collect();
        assert_eq!(kept, ["a.median", "b[0]", "b[1]"]);
    }
}
