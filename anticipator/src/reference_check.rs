//! Does our extractor compute the reference's features? Compares feature
//! sequences computed from `params/` with the published fold sequences.

use std::collections::BTreeMap;

use serde::Serialize;

/// A computed sequence whose nearest published sequence of the same length
/// differs by at most this is taken to be the same event; the report then
/// says how close it is. Distinct events differ by far more (the nearest
/// non-matching event is more than 0.1 away on the real data).
pub const SAME_EVENT_TOLERANCE: f64 = 1e-3;

/// The JSON line `b4c features check` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// Events with at least one window.
    pub events: usize,
    /// Events whose sequence stands in the reference.
    pub matched: usize,
    /// Largest difference over the matched events, our full-precision
    /// values (as f32) against the published ones.
    pub max_abs_diff: f64,
    /// Matched events equal bit for bit once our values are rounded to 6
    /// significant digits, the precision the published folds were stored at.
    pub exact_at_6_digits: usize,
}

/// Published sequences without padding, deduplicated and bucketed by length.
pub struct ReferenceIndex {
    by_len: BTreeMap<usize, Vec<Vec<Vec<f32>>>>,
}

impl ReferenceIndex {
    pub fn new(sequences: impl IntoIterator<Item = Vec<Vec<f32>>>) -> Self {
        let mut by_len: BTreeMap<usize, Vec<Vec<Vec<f32>>>> = BTreeMap::new();
        for s in sequences {
            if !s.is_empty() {
                by_len.entry(s.len()).or_default().push(s);
            }
        }
        for v in by_len.values_mut() {
            v.sort_by(|a, b| cmp_seq(a, b));
            v.dedup();
        }
        ReferenceIndex { by_len }
    }

    pub fn len(&self) -> usize {
        self.by_len.values().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The published sequence nearest to `seq` (same length, max-abs
    /// distance on f32 values), with the distance.
    pub fn nearest(&self, seq: &[Vec<f64>]) -> Option<(&[Vec<f32>], f64)> {
        let ours: Vec<Vec<f32>> = seq.iter().map(|r| r.iter().map(|&x| x as f32).collect()).collect();
        self.by_len
            .get(&seq.len())?
            .iter()
            .map(|r| (r.as_slice(), max_abs_diff(&ours, r)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

fn cmp_seq(a: &[Vec<f32>], b: &[Vec<f32>]) -> std::cmp::Ordering {
    for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
        match x.total_cmp(y) {
            std::cmp::Ordering::Equal => continue,
            other => return other,
        }
    }
    a.len().cmp(&b.len())
}

fn max_abs_diff(a: &[Vec<f32>], b: &[Vec<f32>]) -> f64 {
    let mut worst = 0.0f64;
    for (ra, rb) in a.iter().zip(b) {
        if ra.len() != rb.len() {
            return f64::INFINITY;
        }
        for (x, y) in ra.iter().zip(rb) {
            worst = worst.max((f64::from(*x) - f64::from(*y)).abs());
        }
    }
    worst
}

/// `x` rounded to 6 significant digits, as C's `%.6g` prints it.
pub fn round_6_digits(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Compares every computed sequence (events with no window are not counted).
pub fn check(computed: &[Vec<Vec<f64>>], reference: &ReferenceIndex) -> CheckReport {
    let mut report = CheckReport { events: 0, matched: 0, max_abs_diff: 0.0, exact_at_6_digits: 0 };
    for seq in computed.iter().filter(|s| !s.is_empty()) {
        report.events += 1;
        let Some((nearest, diff)) = reference.nearest(seq) else { continue };
        if diff > SAME_EVENT_TOLERANCE {
            continue;
        }
        report.matched += 1;
        report.max_abs_diff = report.max_abs_diff.max(diff);
        let exact = seq
            .iter()
            .flatten()
            .zip(nearest.iter().flatten())
            .all(|(ours, theirs)| round_6_digits(*ours) as f32 == *theirs);
        if exact {
            report.exact_at_6_digits += 1;
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_matches_printf_g() {
        // printf("%.6g") in C gives these.
        assert_eq!(round_6_digits(0.274558012), 0.274558);
        assert_eq!(round_6_digits(-0.0190234249), -0.0190234);
        assert_eq!(round_6_digits(123456.7), 123457.0);
        assert_eq!(round_6_digits(0.0), 0.0);
    }

    #[test]
    fn near_and_far_sequences() {
        let r = ReferenceIndex::new(vec![
            vec![vec![0.5f32, 1.0]],
            vec![vec![0.5f32, 1.0]],
            vec![vec![2.0f32, 3.0]],
            vec![vec![0.0f32, 0.0], vec![1.0, 1.0]],
        ]);
        assert_eq!(r.len(), 3, "duplicates are dropped");
        let computed = vec![
            vec![vec![0.5000001, 1.0]],        // the first, at float noise
            vec![vec![2.0, 3.5]],              // nothing this close
            vec![vec![0.0, 0.0], vec![1.0, 1.00002]], // second length bucket
            vec![],                            // no window: not an event
            vec![vec![1.0], vec![1.0], vec![1.0]], // no reference of length 3
        ];
        let rep = check(&computed, &r);
        assert_eq!(rep.events, 4);
        assert_eq!(rep.matched, 2);
        assert!(rep.max_abs_diff > 1e-5 && rep.max_abs_diff < 3e-5, "{}", rep.max_abs_diff);
        assert_eq!(rep.exact_at_6_digits, 1);
    }
}
