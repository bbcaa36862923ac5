//! A row of the paper's tables (a model, a setting, a protocol, over
//! folds) and the markdown tables of rows.

use serde::{Deserialize, Serialize};

use super::figures::published_figures;
use super::Protocol;
use crate::horizon_metrics::HorizonScore;
use crate::scoring::{ConfusionMatrix, SweepPoint};

/// Mean and standard error (sample std / sqrt(n); 0 for one fold).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    pub mean: f64,
    pub se: f64,
}

impl MeanSe {
    pub fn of(values: &[f64]) -> MeanSe {
        let n = values.len();
        if n == 0 {
            return MeanSe { mean: 0.0, se: 0.0 };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let se = if n < 2 {
            0.0
        } else {
            let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        };
        MeanSe { mean, se }
    }
}

/// One fold's test scores (macro Pr/Re/F1 as the paper's tables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldScore {
    pub fold: usize,
    pub pr: f64,
    pub re: f64,
    pub f1: f64,
    pub ttm_s: f64,
    pub fpp: f64,
    pub pr_micro: f64,
    pub re_micro: f64,
    pub threshold: f32,
    /// Which candidate was picked (e.g. `epoch 150`).
    pub candidate: String,
    /// The F1 that picked it, on the selection set.
    pub selection_f1: f64,
    pub test_events: u64,
    /// The picked candidate's macro F1 on the test fold at every threshold
    /// of the grid (the paper's F1-threshold figure).
    #[serde(default)]
    pub test_curve: Vec<SweepPoint>,
    /// The test fold's confusion matrix at the picked threshold.
    #[serde(default)]
    pub confusion: Option<ConfusionMatrix>,
    /// Accuracy and macro F1 of the picked candidate's argmax decision at
    /// fixed horizons before the maneuver ([`crate::horizon_metrics`]).
    #[serde(default)]
    pub horizons: Vec<HorizonScore>,
}

/// One row of a table: a model, a setting, a protocol, over folds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperRow {
    /// `published` (the paper's folds) or `grouped` (drive-grouped CV).
    pub table: String,
    pub setting: String,
    pub model: String,
    pub protocol: Protocol,
    pub pr: MeanSe,
    pub re: MeanSe,
    pub f1: MeanSe,
    pub ttm_s: MeanSe,
    pub fpp: MeanSe,
    pub folds: usize,
    pub per_fold: Vec<FoldScore>,
}

impl PaperRow {
    pub fn from_folds(table: &str, setting: &str, model: &str, protocol: Protocol, per_fold: Vec<FoldScore>) -> PaperRow {
        let col = |f: fn(&FoldScore) -> f64| MeanSe::of(&per_fold.iter().map(f).collect::<Vec<_>>());
        PaperRow {
            table: table.into(),
            setting: setting.into(),
            model: model.into(),
            protocol,
            pr: col(|s| s.pr),
            re: col(|s| s.re),
            f1: col(|s| s.f1),
            ttm_s: col(|s| s.ttm_s),
            fpp: col(|s| s.fpp),
            folds: per_fold.len(),
            per_fold,
        }
    }
}

fn pct(m: &MeanSe) -> String {
    format!("{:.1} ± {:.1}", 100.0 * m.mean, 100.0 * m.se)
}

/// A markdown table of rows (one table name), grouped by protocol.
pub fn markdown_table(rows: &[PaperRow], with_paper: bool) -> String {
    let mut out = String::new();
    for protocol in [Protocol::Reference, Protocol::Validation] {
        let mine: Vec<&PaperRow> = rows.iter().filter(|r| r.protocol == protocol).collect();
        if mine.is_empty() {
            continue;
        }
        out.push_str(&format!("\n**Protocol `{}`**\n\n", protocol.name()));
        out.push_str("| setting | model | Pr (%) | Re (%) | F1 (%) | TTM (s) | fpp (%) | folds |");
        if with_paper {
            out.push_str(" paper Pr / Re / F1 / TTM / fpp |");
        }
        out.push('\n');
        out.push_str("|---|---|---|---|---|---|---|---|");
        if with_paper {
            out.push_str("---|");
        }
        out.push('\n');
        for r in mine {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {} | {} |",
                r.setting,
                r.model,
                pct(&r.pr),
                pct(&r.re),
                pct(&r.f1),
                r.ttm_s.mean,
                r.ttm_s.se,
                pct(&r.fpp),
                r.folds
            ));
            if with_paper {
                match published_figures(&r.setting, &r.model) {
                    Some(paper) => {
                        let (p, q, t) = (paper.pr_pct, paper.re_pct, paper.ttm_s);
                        let f1 = paper.f1_pct();
                        let fpp = paper.fpp_pct.map_or("-".to_string(), |v| format!("{v:.1}"));
                        out.push_str(&format!(" {p:.1} / {q:.1} / {f1:.1} / {t:.2} / {fpp} |"));
                    }
                    None => out.push_str(" - |"),
                }
            }
            out.push('\n');
        }
    }
    out
}

/// A row's fixed-horizon scores over its folds: per horizon, the mean ±
/// standard error over folds of the accuracy and the macro F1 (folds with
/// no event at a horizon left out), and the events scored in all.
pub fn horizon_summary(row: &PaperRow) -> Vec<(f64, MeanSe, MeanSe, u64)> {
    let Some(first) = row.per_fold.iter().find(|f| !f.horizons.is_empty()) else { return Vec::new() };
    (0..first.horizons.len())
        .map(|i| {
            let at: Vec<&HorizonScore> = row.per_fold.iter().filter_map(|f| f.horizons.get(i)).filter(|h| h.events > 0).collect();
            let acc: Vec<f64> = at.iter().map(|h| h.accuracy).collect();
            let f1: Vec<f64> = at.iter().map(|h| h.f1_macro).filter(|v| v.is_finite()).collect();
            (first.horizons[i].horizon_s, MeanSe::of(&acc), MeanSe::of(&f1), at.iter().map(|h| h.events).sum())
        })
        .collect()
}

/// The fixed-horizon table of rows: accuracy / macro F1 (%) per horizon.
pub fn horizon_markdown(rows: &[PaperRow]) -> String {
    let Some(horizons) = rows.iter().map(horizon_summary).find(|h| !h.is_empty()) else { return String::new() };
    let mut out = String::from("| split | setting | model |");
    for (h, ..) in &horizons {
        out.push_str(&format!(" {h:.0} s: Acc / F1 (%) |"));
    }
    out.push_str(" events at 0 s |\n|---|---|---|");
    out.push_str(&"---|".repeat(horizons.len() + 1));
    out.push('\n');
    for r in rows {
        let summary = horizon_summary(r);
        if summary.is_empty() {
            continue;
        }
        out.push_str(&format!("| {} | {} | {} |", r.table, r.setting, r.model));
        for (_, acc, f1, _) in &summary {
            out.push_str(&format!(" {:.1} / {:.1} |", 100.0 * acc.mean, 100.0 * f1.mean));
        }
        out.push_str(&format!(" {} |\n", summary[0].3));
    }
    out
}

/// Two-sided 95 % quantile of Student's t with `df` degrees of freedom:
/// the table for 1..=30, then the Cornish-Fisher expansion around the
/// normal quantile (error below 1e-3 there).
pub fn t_quantile_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
        2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    if (1..=30).contains(&df) {
        return TABLE[df - 1];
    }
    let (z, n) = (1.959_964f64, df.max(1) as f64);
    z + (z.powi(3) + z) / (4.0 * n) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
}

/// A mean over folds with its standard error and the 95 % t-interval's
/// half-width (`None` for fewer than two folds: no spread to go on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    pub mean: f64,
    pub se: f64,
    pub ci95_half: Option<f64>,
}

impl MeanCi {
    pub fn of(values: &[f64]) -> MeanCi {
        let MeanSe { mean, se } = MeanSe::of(values);
        let ci95_half = (values.len() >= 2).then(|| t_quantile_975(values.len() - 1) * se);
        MeanCi { mean, se, ci95_half }
    }
}

/// One fold's difference `model - baseline`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldDiff {
    pub fold: usize,
    pub pr: f64,
    pub re: f64,
    pub f1: f64,
    pub ttm_s: f64,
    pub fpp: f64,
}

/// Two rows compared fold by fold on the same test folds: the mean of the
/// per-fold differences `model - baseline` with a t-interval over folds.
/// Pairing removes the fold-to-fold spread both rows share (some folds are
/// harder than others), which the two rows' own intervals keep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedDiff {
    pub table: String,
    pub setting: String,
    pub protocol: Protocol,
    pub baseline: String,
    pub model: String,
    pub folds: usize,
    pub pr: MeanCi,
    pub re: MeanCi,
    pub f1: MeanCi,
    pub ttm_s: MeanCi,
    pub fpp: MeanCi,
    pub per_fold: Vec<FoldDiff>,
}

impl PairedDiff {
    /// `model - baseline`; an error unless both rows are of one table,
    /// setting and protocol and scored the same test folds.
    pub fn of(baseline: &PaperRow, model: &PaperRow) -> Result<PairedDiff, String> {
        let same = baseline.table == model.table && baseline.setting == model.setting && baseline.protocol == model.protocol;
        let folds_of = |r: &PaperRow| r.per_fold.iter().map(|f| (f.fold, f.test_events)).collect::<Vec<_>>();
        if !same || folds_of(baseline) != folds_of(model) {
            return Err(format!(
                "{} and {} are not on the same folds ({} {} {} vs {} {} {})",
                baseline.model, model.model, baseline.table, baseline.setting, baseline.protocol.name(), model.table, model.setting, model.protocol.name()
            ));
        }
        let per_fold: Vec<FoldDiff> = baseline
            .per_fold
            .iter()
            .zip(&model.per_fold)
            .map(|(a, b)| FoldDiff { fold: a.fold, pr: b.pr - a.pr, re: b.re - a.re, f1: b.f1 - a.f1, ttm_s: b.ttm_s - a.ttm_s, fpp: b.fpp - a.fpp })
            .collect();
        let col = |f: fn(&FoldDiff) -> f64| MeanCi::of(&per_fold.iter().map(f).collect::<Vec<_>>());
        Ok(PairedDiff {
            table: model.table.clone(),
            setting: model.setting.clone(),
            protocol: model.protocol,
            baseline: baseline.model.clone(),
            model: model.model.clone(),
            folds: per_fold.len(),
            pr: col(|d| d.pr),
            re: col(|d| d.re),
            f1: col(|d| d.f1),
            ttm_s: col(|d| d.ttm_s),
            fpp: col(|d| d.fpp),
            per_fold,
        })
    }
}

/// `+1.2 ± 3.4` in points of percent (the interval's half-width; `n/a`
/// with one fold).
fn pct_ci(m: &MeanCi) -> String {
    match m.ci95_half {
        Some(h) => format!("{:+.1} ± {:.1}", 100.0 * m.mean, 100.0 * h),
        None => format!("{:+.1} (one fold)", 100.0 * m.mean),
    }
}

/// A markdown table of paired differences, then each one's per-fold F1.
pub fn paired_markdown(diffs: &[PairedDiff]) -> String {
    let mut out = String::from(
        "| setting | model − baseline | ΔPr (pt) | ΔRe (pt) | ΔF1 (pt) | ΔTTM (s) | Δfpp (pt) | folds | ΔF1 per fold (pt) |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for d in diffs {
        let ttm = match d.ttm_s.ci95_half {
            Some(h) => format!("{:+.2} ± {:.2}", d.ttm_s.mean, h),
            None => format!("{:+.2} (one fold)", d.ttm_s.mean),
        };
        let per_fold: Vec<String> = d.per_fold.iter().map(|f| format!("{:+.1}", 100.0 * f.f1)).collect();
        out.push_str(&format!(
            "| {} | {} − {} | {} | {} | {} | {ttm} | {} | {} | {} |\n",
            d.setting,
            d.model,
            d.baseline,
            pct_ci(&d.pr),
            pct_ci(&d.re),
            pct_ci(&d.f1),
            pct_ci(&d.fpp),
            d.folds,
            per_fold.join(", ")
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(model: &str, f1: &[f64]) -> PaperRow {
        let per_fold = f1
            .iter()
            .enumerate()
            .map(|(i, &f)| FoldScore {
                fold: i + 1,
                pr: f,
                re: f,
                f1: f,
                ttm_s: 3.0,
                fpp: 0.1,
                pr_micro: f,
                re_micro: f,
                threshold: 0.5,
                candidate: "epoch 1".into(),
                selection_f1: f,
                test_events: 100,
                test_curve: vec![],
                confusion: None,
                horizons: vec![],
            })
            .collect();
        PaperRow::from_folds("grouped", "all", model, Protocol::Validation, per_fold)
    }

    #[test]
    fn paired_difference_is_the_mean_of_per_fold_differences_with_a_t_interval() {
        let d = PairedDiff::of(&row("a", &[0.70, 0.80, 0.60]), &row("b", &[0.72, 0.81, 0.63])).unwrap();
        assert_eq!(d.per_fold.iter().map(|f| (f.f1 * 100.0).round() as i64).collect::<Vec<_>>(), [2, 1, 3]);
        assert!((d.f1.mean - 0.02).abs() < 1e-12);
        // sd of (2, 1, 3) points is 1, so se = 1/sqrt(3) points; t(2) = 4.303.
        let half = d.f1.ci95_half.unwrap();
        assert!((half - 4.303 * 0.01 / 3f64.sqrt()).abs() < 1e-9, "{half}");
        assert_eq!(d.ttm_s.ci95_half, Some(0.0));
        assert!(PairedDiff::of(&row("a", &[0.7]), &row("b", &[0.7, 0.8])).is_err(), "different folds cannot be paired");
        assert_eq!(MeanCi::of(&[0.5]).ci95_half, None);
        assert!((t_quantile_975(40) - 2.021).abs() < 1e-3 && (t_quantile_975(120) - 1.980).abs() < 1e-3);
    }

    #[test]
    fn horizon_summary_averages_folds_and_skips_empty_horizons() {
        let mut r = row("a", &[0.7, 0.8]);
        let h = |acc: f64, events: u64| HorizonScore { horizon_s: 2.0, window_end_s: 2.4, events, accuracy: acc, f1_macro: acc / 2.0 };
        r.per_fold[0].horizons = vec![h(0.6, 10)];
        r.per_fold[1].horizons = vec![h(0.8, 20)];
        let s = horizon_summary(&r);
        assert_eq!(s.len(), 1);
        assert!((s[0].1.mean - 0.7).abs() < 1e-12 && (s[0].2.mean - 0.35).abs() < 1e-12);
        assert_eq!(s[0].3, 30);
        r.per_fold[1].horizons = vec![h(f64::NAN, 0)];
        assert!((horizon_summary(&r)[0].1.mean - 0.6).abs() < 1e-12, "a fold with no event there is left out");
        assert!(horizon_markdown(&[r]).contains("| grouped | all | a | 60.0 / 30.0 |"));
    }
}
