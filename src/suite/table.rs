//! The plain-text table `b4c suite run` prints: one row per bound per run.

use super::exec::{fmt_value, Check, RunResult};

pub fn render(suite: &str, results: &[RunResult], checks: &[Check]) -> String {
    let failed = checks.iter().filter(|c| !c.passed).count();
    let mut s = format!(
        "suite {suite}: {} runs, {} checks, {} passed, {failed} failed\n",
        results.len(),
        checks.len(),
        checks.len() - failed
    );
    let w_run = checks.iter().map(|c| c.run.len()).chain([3]).max().unwrap_or(3);
    let w_metric = checks.iter().map(|c| c.metric.len()).chain([6]).max().unwrap_or(6);
    s += &format!("{:<w_run$}  {:<w_metric$}  {:>12}  {:<12}  result\n", "run", "metric", "value", "bound");
    for c in checks {
        let value = c.value.map_or_else(|| "-".to_string(), fmt_value);
        let result = if c.passed { "ok" } else { "FAIL" };
        s += &format!("{:<w_run$}  {:<w_metric$}  {value:>12}  {:<12}  {result}\n", c.run, c.metric, c.bound);
    }
    for r in results {
        for e in &r.errors {
            s += &format!("note {}: {e}\n", r.id);
        }
    }
    s
}
