//! The metrics a suite can bound: a run's JSON summary (`b4c run`), flattened
//! with dots (`maneuvers.lchange`), and the shipped anticipator's scores on
//! the run's episodes (`anticipator.f1`).
//!
//! The catalogue is closed so a typo in a suite file is an error at its
//! line and column instead of a bound that silently never matches.

use std::collections::BTreeMap;

/// What bless needs to know about a metric to widen a bound sensibly.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricInfo {
    /// Counts: bounds are rounded to whole numbers, outward.
    pub integer: bool,
    /// Depends on the machine's speed and load, not only on the seed:
    /// bless gives it the loose wall-clock margin.
    pub wall_clock: bool,
}

const COUNT: MetricInfo = MetricInfo { integer: true, wall_clock: false };
const REAL: MetricInfo = MetricInfo { integer: false, wall_clock: false };
const WALL: MetricInfo = MetricInfo { integer: false, wall_clock: true };

/// Every fixed metric name with its kind, in the order tables show them.
pub const CATALOGUE: &[(&str, MetricInfo)] = &[
    ("simulated_s", REAL),
    ("vehicles", COUNT),
    ("maneuvers.lchange", COUNT),
    ("maneuvers.rchange", COUNT),
    ("maneuvers.lturn", COUNT),
    ("maneuvers.rturn", COUNT),
    ("maneuvers.end_action", COUNT),
    ("intentions", COUNT),
    ("physical_maneuvers", COUNT),
    ("unlabelled_maneuvers", COUNT),
    ("straight_overlaps", COUNT),
    ("episodes", COUNT),
    ("max_coupling_error_m", REAL),
    ("ego_collisions", COUNT),
    ("wall_s", WALL),
    ("real_time_factor", WALL),
    ("anticipator.events", COUNT),
    ("anticipator.too_short", COUNT),
    ("anticipator.other_class", COUNT),
    ("anticipator.pr", REAL),
    ("anticipator.re", REAL),
    ("anticipator.f1", REAL),
    ("anticipator.pr_micro", REAL),
    ("anticipator.re_micro", REAL),
    ("anticipator.ttm_s", REAL),
    ("anticipator.fpp", REAL),
];

/// Per-stage wall times are open-ended (`stages_s.sumo_step`): the stage
/// list belongs to the simulator.
const STAGE_PREFIX: &str = "stages_s.";
/// Intentions by fate (`intention_fates.no_lane`), named by the driver's
/// `Fate`.
const FATE_PREFIX: &str = "intention_fates.";

pub fn lookup(name: &str) -> Option<MetricInfo> {
    if let Some(stage) = name.strip_prefix(STAGE_PREFIX) {
        let ok = !stage.is_empty() && stage.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        return ok.then_some(WALL);
    }
    if let Some(fate) = name.strip_prefix(FATE_PREFIX) {
        return sim::ego::driver::Fate::ALL.iter().any(|f| f.name() == fate).then_some(COUNT);
    }
    CATALOGUE.iter().find(|(n, _)| *n == name).map(|(_, i)| *i)
}

pub fn known_names() -> String {
    let mut names: Vec<String> = CATALOGUE.iter().map(|(n, _)| n.to_string()).collect();
    names.extend(sim::ego::driver::Fate::ALL.iter().map(|f| format!("{FATE_PREFIX}{}", f.name())));
    names.push("stages_s.<stage>".into());
    names.join(", ")
}

/// The numeric leaves of a run summary, keyed by dotted path; strings
/// (scenario, out) are left out, and so is `seed`, an input rather than
/// a measurement.
pub fn flatten_summary(summary: &serde_json::Value) -> BTreeMap<String, f64> {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, f64>) {
        match v {
            serde_json::Value::Number(n) => {
                if let Some(x) = n.as_f64() {
                    out.insert(prefix.to_string(), x);
                }
            }
            serde_json::Value::Object(map) => {
                for (k, child) in map {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, child, out);
                }
            }
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    walk("", summary, &mut out);
    out.remove("seed");
    out
}

/// The anticipator's scores on a run's episodes, as `anticipator.*`
/// metrics. When no episode can be scored the counts are still given and
/// the reason comes back as the error, so bounds on the scores fail with
/// it rather than with a bare "missing".
pub fn anticipator_metrics(
    model: &dyn anticipator::sequence_model::SequenceModel,
    threshold: f32,
    episodes: &[anticipator::Episode],
) -> (BTreeMap<String, f64>, Option<String>) {
    use anticipator::episode_eval::{evaluate_episodes, EvalError};
    let mut m = BTreeMap::new();
    match evaluate_episodes(model, episodes, threshold) {
        Ok(eval) => {
            let r = &eval.report;
            for (k, v) in [
                ("events", r.events as f64),
                ("too_short", eval.too_short as f64),
                ("other_class", eval.other_class as f64),
                ("pr", r.pr_macro),
                ("re", r.re_macro),
                ("f1", r.f1_macro),
                ("pr_micro", r.pr_micro),
                ("re_micro", r.re_micro),
                ("ttm_s", r.ttm_s),
                ("fpp", r.fpp),
            ] {
                m.insert(format!("anticipator.{k}"), v);
            }
            (m, None)
        }
        Err(e) => {
            if let EvalError::Nothing { too_short, other_class } = &e {
                m.insert("anticipator.events".into(), 0.0);
                m.insert("anticipator.too_short".into(), *too_short as f64);
                m.insert("anticipator.other_class".into(), *other_class as f64);
            }
            (m, Some(format!("anticipator not scored: {e}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_and_stages() {
        assert_eq!(lookup("ego_collisions"), Some(COUNT));
        assert_eq!(lookup("stages_s.sumo_step"), Some(WALL));
        assert_eq!(lookup("stages_s."), None);
        assert_eq!(lookup("anticipator.f2"), None);
        assert_eq!(lookup("intention_fates.no_lane"), Some(COUNT));
        assert_eq!(lookup("intention_fates.lost"), None);
        assert_eq!(lookup("unlabelled_maneuvers"), Some(COUNT));
    }

    #[test]
    fn flattens_numbers_only() {
        let v = serde_json::json!({"scenario": "x", "seed": 3, "episodes": 4, "maneuvers": {"lchange": 1}, "out": null});
        let m = flatten_summary(&v);
        assert_eq!(m.len(), 2);
        assert_eq!(m["maneuvers.lchange"], 1.0);
    }
}
