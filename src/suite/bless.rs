//! `b4c suite bless`: every bound of a suite file rewritten from measured
//! runs, widened by a margin, in place (toml_edit keeps the comments,
//! order and layout; only the bound strings change).

use std::collections::BTreeMap;

use anyhow::{anyhow, bail, Context, Result};
use toml_edit::{DocumentMut, Item, Value};

use super::exec::{fmt_value, RunPlan, RunResult};
use super::metrics;
use super::spec::{Bound, BoundSpec, Op, Scope, Suite};

#[derive(Debug, Clone, Copy)]
pub struct Margins {
    /// Relative widening of bounds on deterministic metrics.
    pub relative: f64,
    /// Relative widening of wall-clock metrics (machine speed and load).
    pub wall_clock: f64,
}

/// One rewritten bound, for the report.
#[derive(Debug, Clone)]
pub struct Change {
    pub scope: String,
    pub metric: String,
    pub old: Bound,
    pub new: Bound,
    /// The worst value over the runs the bound applies to.
    pub worst: f64,
}

/// `worst` moved outward by the margin, rounded outward (to a whole number
/// for counts, else to 1e-3), so the measured runs stay inside.
pub fn widened(op: Op, worst: f64, metric: &str, m: Margins) -> Bound {
    let info = metrics::lookup(metric).unwrap_or(metrics::MetricInfo { integer: false, wall_clock: false });
    let margin = if info.wall_clock { m.wall_clock } else { m.relative };
    let delta = margin * worst.abs();
    let (raw, round): (f64, fn(f64) -> f64) = match op {
        Op::AtLeast => (worst - delta, f64::floor),
        Op::AtMost => (worst + delta, f64::ceil),
    };
    // Snap float noise first (0.7 + 0.07 is 0.7699999...), so rounding
    // outward does not step past a value that is exact in decimal.
    let snap = |x: f64| (x * 1e6).round() / 1e6;
    let mut value = if info.integer { round(snap(raw)) } else { round(snap(raw * 1000.0)) / 1000.0 };
    // A count that was positive stays required to be positive: a margin
    // must not turn `>= 1` into the vacuous `>= 0`.
    if info.integer && op == Op::AtLeast && worst >= 1.0 {
        value = value.max(1.0);
    }
    // -0 would print as "-0".
    Bound { op, value: if value == 0.0 { 0.0 } else { value } }
}

fn bound_text(b: Bound) -> String {
    format!("{} {}", b.op.symbol(), fmt_bound_value(b.value))
}

fn fmt_bound_value(v: f64) -> String {
    if v == v.trunc() { fmt_value(v) } else { format!("{v}") }
}

/// The new bound of `spec` over the runs it applies to.
fn blessed(suite: &Suite, spec: &BoundSpec, plans: &[RunPlan], results: &BTreeMap<String, &RunResult>, m: Margins) -> Result<(Bound, f64)> {
    let mut values = Vec::new();
    for p in plans.iter().filter(|p| spec.scope == Scope::Suite || spec.scope == Scope::Case(p.case)) {
        let r = results.get(&p.id).ok_or_else(|| anyhow!("no result for run {} (run the suite again)", p.id))?;
        let v = r.metrics.get(&spec.metric).copied().ok_or_else(|| {
            anyhow!("cannot bless `{}`: run {} has no value ({})", spec.metric, p.id, r.errors.join("; "))
        })?;
        values.push(v);
    }
    let worst = match spec.bound.op {
        Op::AtLeast => values.iter().copied().fold(f64::INFINITY, f64::min),
        Op::AtMost => values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    };
    if !worst.is_finite() {
        bail!("cannot bless `{}` in {}: no run applies", spec.metric, suite.path.display());
    }
    Ok((widened(spec.bound.op, worst, &spec.metric, m), worst))
}

fn slot<'a>(doc: &'a mut DocumentMut, spec: &BoundSpec) -> Option<&'a mut Item> {
    let bounds = match spec.scope {
        Scope::Suite => doc.get_mut("bounds")?,
        Scope::Case(i) => doc.get_mut("case")?.as_array_of_tables_mut()?.get_mut(i)?.get_mut("bounds")?,
    };
    bounds.get_mut(spec.metric.as_str())
}

fn replace_keeping_decor(old: &mut Value, text: &str) {
    let mut new = Value::from(text);
    *new.decor_mut() = old.decor().clone();
    *old = new;
}

/// The suite file's text with every bound rewritten, and what changed.
pub fn bless(text: &str, suite: &Suite, plans: &[RunPlan], results: &[RunResult], m: Margins) -> Result<(String, Vec<Change>)> {
    let mut doc: DocumentMut = text.parse().with_context(|| format!("{}: not TOML", suite.path.display()))?;
    let by_id: BTreeMap<String, &RunResult> = results.iter().map(|r| (r.id.clone(), r)).collect();
    let mut changes = Vec::new();
    for spec in &suite.bounds {
        let (new, worst) = blessed(suite, spec, plans, &by_id, m)?;
        let item = slot(&mut doc, spec).ok_or_else(|| anyhow!("cannot find the bound on `{}` to rewrite", spec.metric))?;
        let value = item.as_value_mut().ok_or_else(|| anyhow!("the bound on `{}` is not a value", spec.metric))?;
        let target = match (spec.index, value) {
            (None, v) => v,
            (Some(i), Value::Array(a)) => a.get_mut(i).ok_or_else(|| anyhow!("bound {i} of `{}` vanished", spec.metric))?,
            (Some(_), _) => bail!("the bounds on `{}` are not a list", spec.metric),
        };
        replace_keeping_decor(target, &bound_text(new));
        let scope = match spec.scope {
            Scope::Suite => "[bounds]".to_string(),
            Scope::Case(i) => format!("case {}", suite.cases[i].name),
        };
        changes.push(Change { scope, metric: spec.metric.clone(), old: spec.bound, new, worst });
    }
    Ok((doc.to_string(), changes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const M: Margins = Margins { relative: 0.1, wall_clock: 0.5 };

    #[test]
    fn widens_outward() {
        assert_eq!(widened(Op::AtLeast, 7.0, "vehicles", M), Bound { op: Op::AtLeast, value: 6.0 });
        assert_eq!(widened(Op::AtMost, 0.0, "ego_collisions", M), Bound { op: Op::AtMost, value: 0.0 });
        assert_eq!(widened(Op::AtLeast, 0.8123, "anticipator.f1", M), Bound { op: Op::AtLeast, value: 0.731 });
        assert_eq!(widened(Op::AtLeast, 40.0, "real_time_factor", M), Bound { op: Op::AtLeast, value: 20.0 });
        assert_eq!(widened(Op::AtLeast, 1.0, "maneuvers.rchange", M), Bound { op: Op::AtLeast, value: 1.0 });
    }

    #[test]
    fn rewrites_in_place_keeping_comments() {
        let text = "# top comment\n[bounds]\nvehicles = \">= 1\"  # keep me\n\n[[case]]\nscenario = \"default\"\nseeds = [1, 2]\n[case.bounds]\n# why\n\"anticipator.f1\" = [\">= 0\", \"<= 1\"]\n";
        let suite = Suite::parse(text, Path::new("t.toml")).unwrap();
        let plans = super::super::exec::plan(&suite, Path::new("/tmp/x"));
        let results: Vec<RunResult> = plans
            .iter()
            .zip([(10.0, 0.5), (12.0, 0.7)])
            .map(|(p, (v, f1))| RunResult {
                id: p.id.clone(),
                case: "default".into(),
                seed: p.seed,
                args: p.args.clone(),
                summary: Some(serde_json::json!({})),
                metrics: [("vehicles".to_string(), v), ("anticipator.f1".to_string(), f1)].into(),
                errors: vec![],
                wall_s: 0.0,
                reused: false,
            })
            .collect();
        let (out, changes) = bless(text, &suite, &plans, &results, M).unwrap();
        assert_eq!(changes.len(), 3);
        assert!(out.contains("vehicles = \">= 9\"  # keep me"), "{out}");
        assert!(out.contains("\"anticipator.f1\" = [\">= 0.45\", \"<= 0.77\"]"), "{out}");
        assert!(out.starts_with("# top comment\n") && out.contains("# why\n"), "{out}");
        // The rewritten file parses to the new bounds.
        let again = Suite::parse(&out, Path::new("t.toml")).unwrap();
        assert_eq!(again.bounds[0].bound, Bound { op: Op::AtLeast, value: 9.0 });
        // A missing value is an error that names the run.
        let mut partial = results.clone();
        partial[1].metrics.remove("anticipator.f1");
        let e = bless(text, &suite, &plans, &partial, M).unwrap_err().to_string();
        assert!(e.contains("default-s2"), "{e}");
    }
}
