//! `--sweep KNOB=LO:HI:STEP` (or `KNOB=V1,V2,...`): the values one knob
//! takes. Sweeps are one knob at a time, the other knobs at the driver
//! profile's and scenario's own values, so each curve moves one thing.

use std::fmt;
use std::str::FromStr;

use sim::scenario::knobs::{Knob, KnobSetting};

#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    pub knob: Knob,
    /// Ascending, each inside the knob's range.
    pub values: Vec<f64>,
}

/// Every knob's name, for help texts: from [`Knob::ALL`], never typed.
pub fn knob_names() -> String {
    Knob::ALL.map(Knob::name).join(", ")
}

/// More points than this is a typo (a step of 0.0001), not a sweep.
const MAX_POINTS: usize = 200;

impl FromStr for Sweep {
    type Err = String;
    fn from_str(s: &str) -> Result<Sweep, String> {
        let (k, spec) = s.split_once('=').ok_or_else(|| format!("`{s}`: expected KNOB=LO:HI:STEP or KNOB=V1,V2,..."))?;
        let knob: Knob = k.parse().map_err(|e: sim::scenario::knobs::KnobError| e.to_string())?;
        let num = |t: &str| -> Result<f64, String> {
            let v: f64 = t.trim().parse().map_err(|_| format!("{knob}: `{}` is not a number", t.trim()))?;
            if v.is_finite() { Ok(v) } else { Err(format!("{knob}: `{}` is not finite", t.trim())) }
        };
        let mut values = if spec.contains(':') {
            let parts: Vec<&str> = spec.split(':').collect();
            let [lo, hi, step] = parts[..] else {
                return Err(format!("{knob}: `{spec}`: expected LO:HI:STEP"));
            };
            let (lo, hi, step) = (num(lo)?, num(hi)?, num(step)?);
            if hi < lo {
                return Err(format!("{knob}: HI {hi} is below LO {lo}"));
            }
            if step <= 0.0 {
                return Err(format!("{knob}: STEP must be positive, got {step}"));
            }
            // Counted, not accumulated, so 0.5:6:0.5 ends exactly at 6.
            let n = ((hi - lo) / step + 1e-9).floor() as usize + 1;
            if n > MAX_POINTS {
                return Err(format!("{knob}: {n} points; at most {MAX_POINTS}"));
            }
            (0..n).map(|i| round12(lo + i as f64 * step)).collect::<Vec<f64>>()
        } else {
            spec.split(',').map(num).collect::<Result<Vec<f64>, String>>()?
        };
        values.sort_by(f64::total_cmp);
        values.dedup();
        if values.len() > MAX_POINTS {
            return Err(format!("{knob}: {} points; at most {MAX_POINTS}", values.len()));
        }
        for &v in &values {
            KnobSetting::new(knob, v).map_err(|e| e.to_string())?;
        }
        Ok(Sweep { knob, values })
    }
}

/// Drops the binary noise of `lo + i * step` (0.1 * 3 = 0.30000000000000004)
/// so values print and name folders as written.
fn round12(x: f64) -> f64 {
    (x * 1e12).round() / 1e12
}

impl fmt::Display for Sweep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let vals: Vec<String> = self.values.iter().map(|v| v.to_string()).collect();
        write!(f, "{}={}", self.knob, vals.join(","))
    }
}

/// One grid point: a knob at a value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub sweep: usize,
    pub setting: KnobSetting,
}

impl Point {
    /// The point's data set folder name (`cue-lead-s=2.5`).
    pub fn dir_name(&self) -> String {
        self.setting.to_string()
    }
}

/// Every sweep's points, sweep by sweep, values ascending.
pub fn points(sweeps: &[Sweep]) -> Vec<Point> {
    sweeps
        .iter()
        .enumerate()
        .flat_map(|(i, s)| s.values.iter().map(move |&value| Point { sweep: i, setting: KnobSetting { knob: s.knob, value } }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_lists_and_errors() {
        let s: Sweep = "cue-lead-s=0.5:6:0.5".parse().unwrap();
        assert_eq!(s.values.len(), 12);
        assert_eq!(*s.values.last().unwrap(), 6.0);
        let s: Sweep = "cue-omit-p=0:0.3:0.1".parse().unwrap();
        assert_eq!(s.values, vec![0.0, 0.1, 0.2, 0.3]);
        let s: Sweep = "distraction-rate=4,0,2".parse().unwrap();
        assert_eq!((s.knob, s.values.clone()), (Knob::DistractionRatePerMin, vec![0.0, 2.0, 4.0]));
        for bad in ["cue-lead-s", "cue-lead-s=1:0:1", "cue-lead-s=0:1:0", "cue-lead-s=0:1", "nope=1", "cue-omit-p=0:2:1", "cue-lead-s=a", "cue-lead-s=0:1:0.000001"] {
            assert!(bad.parse::<Sweep>().is_err(), "{bad} parsed");
        }
        let pts = points(&["cue-lead-s=1,2".parse().unwrap(), "tracker-noise=1".parse().unwrap()]);
        assert_eq!(pts.len(), 3);
        assert_eq!(pts[2].dir_name(), "tracker-noise=1");
    }
}
