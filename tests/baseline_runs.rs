//! Full baseline runs on the published folds, for the numbers in the
//! report. Ignored by default (minutes, not seconds); run with
//! `cargo test --release --test baseline_runs -- --ignored --nocapture`.
//! Environment: `B4C_BASELINE_MODELS` (comma list of row names, default
//! all), `B4C_BASELINE_SETTINGS` (default lane,turns,all),
//! `B4C_BASELINE_FOLDS` (first n folds, default all), `B4C_BASELINE_OUT`
//! (JSON rows file, default none).

mod common;

use std::time::Instant;

use anticipator::baselines::{BaselineConfig, BaselineFitter, BaselineKind};
use anticipator::setting::Setting;
use anticipator::paper::folds::published_folds;
use anticipator::paper::report::markdown_table;
use anticipator::paper::{evaluate, Protocol};

fn env_list(name: &str, default: &str) -> Vec<String> {
    std::env::var(name).unwrap_or_else(|_| default.to_string()).split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

#[test]
#[ignore = "minutes of training; run explicitly"]
fn baseline_rows_on_published_folds() {
    let Some(root) = common::data_root() else { return };
    let all_names = BaselineKind::ALL.map(|k| k.name()).join(",");
    let models: Vec<BaselineKind> = env_list("B4C_BASELINE_MODELS", &all_names)
        .iter()
        .map(|n| BaselineKind::from_name(n).unwrap_or_else(|| panic!("unknown baseline {n}")))
        .collect();
    let settings: Vec<Setting> = env_list("B4C_BASELINE_SETTINGS", "lane,turns,all").iter().map(|s| s.parse().expect("setting")).collect();
    let max_folds: usize = std::env::var("B4C_BASELINE_FOLDS").ok().and_then(|v| v.parse().ok()).unwrap_or(usize::MAX);
    let mut rows = Vec::new();
    for setting in settings {
        let mut folds = published_folds(&root, setting, usize::MAX).expect("folds");
        folds.truncate(max_folds);
        for &kind in &models {
            let fitter = BaselineFitter::new(kind, BaselineConfig::default());
            for protocol in [Protocol::Reference, Protocol::Validation] {
                let start = Instant::now();
                let row = evaluate(&fitter, setting, "published", &folds, protocol, 0.2, 7).expect("evaluate");
                eprintln!(
                    "{setting} {} {}: pr {:.3} re {:.3} f1 {:.3}±{:.3} ttm {:.2} fpp {:.3} ({:.1} s) picks {:?}",
                    kind.name(),
                    protocol.name(),
                    row.pr.mean,
                    row.re.mean,
                    row.f1.mean,
                    row.f1.se,
                    row.ttm_s.mean,
                    row.fpp.mean,
                    start.elapsed().as_secs_f64(),
                    row.per_fold.iter().map(|f| format!("{} @{}", f.candidate, f.threshold)).collect::<Vec<_>>()
                );
                rows.push(row);
                // Written after every row so a long run can be read early.
                if let Ok(path) = std::env::var("B4C_BASELINE_OUT") {
                    std::fs::write(&path, serde_json::to_string_pretty(&rows).expect("json")).expect("write rows");
                }
            }
        }
    }
    println!("{}", markdown_table(&rows, false));
    if let Ok(path) = std::env::var("B4C_BASELINE_OUT") {
        std::fs::write(&path, serde_json::to_string_pretty(&rows).expect("json")).expect("write rows");
    }
}

/// The benchmark's per-fold training times: every candidate of every
/// baseline trained once on fold 1 (`B4C_BASELINE_SETTINGS`' first
/// setting, default all); JSON on stdout and to `B4C_BASELINE_OUT`.
#[test]
#[ignore = "minutes of training; run explicitly"]
fn baseline_training_times_on_one_fold() {
    let Some(root) = common::data_root() else { return };
    let all_names = BaselineKind::ALL.map(|k| k.name()).join(",");
    let models: Vec<BaselineKind> = env_list("B4C_BASELINE_MODELS", &all_names).iter().filter_map(|n| BaselineKind::from_name(n)).collect();
    let setting: Setting = env_list("B4C_BASELINE_SETTINGS", "all")[0].parse().expect("setting");
    let folds = published_folds(&root, setting, usize::MAX).expect("folds");
    let times = anticipator::baselines::bench::training_times(setting, &folds[0].train, &models, &BaselineConfig::default()).expect("train");
    let json = serde_json::to_string_pretty(&times).expect("json");
    println!("{json}");
    if let Ok(path) = std::env::var("B4C_BASELINE_OUT") {
        std::fs::write(&path, &json).expect("write times");
    }
}
