//! A row of the paper's tables (a model, a setting, a protocol, over
//! folds) and the markdown tables of rows.

use serde::{Deserialize, Serialize};

use super::figures::published_figures;
use super::Protocol;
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
