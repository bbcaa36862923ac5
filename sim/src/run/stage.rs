//! The stages of a run, by name, and the wall time spent in each.

use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The network read and the routes written (b4c's side of the inputs).
    Prepare,
    /// SUMO's start (its dry run, the network load) through the ego's
    /// insertion, and its close.
    Start,
    SumoRead,
    Driver,
    Physics,
    Couple,
    SumoStep,
    Observe,
    Label,
    Inside,
    Record,
}

impl Stage {
    pub const ALL: [Stage; 11] = [
        Stage::Prepare,
        Stage::Start,
        Stage::SumoRead,
        Stage::Driver,
        Stage::Physics,
        Stage::Couple,
        Stage::SumoStep,
        Stage::Observe,
        Stage::Label,
        Stage::Inside,
        Stage::Record,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Stage::Prepare => "prepare",
            Stage::Start => "start",
            Stage::SumoRead => "sumo_read",
            Stage::Driver => "driver",
            Stage::Physics => "physics",
            Stage::Couple => "couple",
            Stage::SumoStep => "sumo_step",
            Stage::Observe => "observe",
            Stage::Label => "label",
            Stage::Inside => "inside",
            Stage::Record => "record",
        }
    }
}

/// Wall time per stage.
#[derive(Debug, Clone, Default)]
pub(super) struct Timers([f64; Stage::ALL.len()]);

impl Timers {
    /// Runs `f`, its wall time counted to `s`.
    pub(super) fn time<R>(&mut self, s: Stage, f: impl FnOnce() -> R) -> R {
        let t0 = Instant::now();
        let r = f();
        self.add(s, t0.elapsed());
        r
    }

    /// Counts `elapsed` to `s`, for a stage whose work is not one closure.
    pub(super) fn add(&mut self, s: Stage, elapsed: Duration) {
        self.0[s as usize] += elapsed.as_secs_f64();
    }

    /// Seconds by stage name, every stage listed.
    pub(super) fn by_name(&self) -> std::collections::BTreeMap<String, f64> {
        Stage::ALL.iter().map(|s| (s.name().to_string(), self.0[*s as usize])).collect()
    }
}
