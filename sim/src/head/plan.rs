//! Gaze plans: the timeline of what the driver looks at. Cues come from the
//! ego's intentions ([`CuePlanner`]), distraction glances from a Poisson
//! process ([`DistractionProcess`]); the head model follows the plan.

use anticipator::Maneuver;
use serde::{Deserialize, Serialize};

use super::params::{CueSpec, Direction, GazeParams, Sweep, BEND_POINTS};
use super::sample::{self, exponential};
use super::target::GazeTarget;
use anticipator::rng::SplitMix64 as Rng;

/// What the head-model input needs of an intention of the ego; an adapter
/// from the simulator's own intention type fills it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CueIntention {
    pub maneuver: Maneuver,
    /// When the driver decided; no cue comes before it.
    pub intention_time_s: f64,
    /// When the maneuver starts (the label's start).
    pub maneuver_start_s: f64,
}

/// Why a fixation is in the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FixationCause {
    /// Cue `cue_index` of the sequence before intention `intention`.
    Cue { intention: usize, maneuver: Maneuver, cue_index: usize },
    Distraction,
}

/// One glance away from the road: from `start_s` (the head starts to turn)
/// to `end_s` (it starts back).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fixation {
    pub start_s: f64,
    pub end_s: f64,
    pub target: GazeTarget,
    /// The direction drawn for this glance (target plus scatter).
    pub direction: Direction,
    pub cause: FixationCause,
}

/// Glances in time order, not overlapping; between them the driver looks
/// at the road; the sweeps into maneuvers turn both.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GazePlan {
    pub road: Option<Direction>,
    pub fixations: Vec<Fixation>,
    /// In time order, not overlapping.
    #[serde(default)]
    pub sweeps: Vec<RoadSweep>,
}

/// The road direction's yaw offset from `start_s` to `end_s`, linear from
/// `from_yaw_rad` to `to_yaw_rad` (a [`crate::head::params::Sweep`] placed
/// before one maneuver).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoadSweep {
    pub start_s: f64,
    pub end_s: f64,
    pub from_yaw_rad: f64,
    pub to_yaw_rad: f64,
    /// The sweep's bend and its full duration (the bend is placed from
    /// `end_s` back, even when the sweep starts late).
    #[serde(default)]
    pub bend_yaw_rad: [f64; BEND_POINTS],
    #[serde(default)]
    pub duration_s: f64,
}

impl GazePlan {
    /// Where the driver looks at time `t_s`.
    pub fn direction_at(&self, t_s: f64) -> Direction {
        let i = self.fixations.partition_point(|f| f.start_s <= t_s);
        let look = match i.checked_sub(1).map(|k| &self.fixations[k]) {
            Some(f) if t_s < f.end_s => f.direction,
            _ => self.road.unwrap_or(Direction { yaw_rad: 0.0, pitch_rad: 0.0 }),
        };
        // The sweep turns the whole gaze, glances too: fitted as the mean
        // course the cues leave over, it moves the course one for one
        // (moving the road look alone, the left turns' three glances hid
        // most of it, and the fit ran to 1.5 rad without the real shape).
        Direction { yaw_rad: look.yaw_rad + self.sweep_at(t_s), ..look }
    }

    /// The sweep's yaw offset at `t_s` (0 outside every sweep).
    pub fn sweep_at(&self, t_s: f64) -> f64 {
        let i = self.sweeps.partition_point(|s| s.start_s <= t_s);
        match i.checked_sub(1).map(|k| &self.sweeps[k]) {
            Some(s) if t_s < s.end_s && s.end_s > s.start_s => {
                s.from_yaw_rad
                    + (s.to_yaw_rad - s.from_yaw_rad) * (t_s - s.start_s) / (s.end_s - s.start_s)
                    + Sweep::bend_at(&s.bend_yaw_rad, s.duration_s, s.end_s - t_s)
            }
            _ => 0.0,
        }
    }

    /// Total time looking at the road within `[0, duration_s)`.
    pub fn road_time_s(&self, duration_s: f64) -> f64 {
        let away: f64 = self.fixations.iter().map(|f| (f.end_s.min(duration_s) - f.start_s.max(0.0)).max(0.0)).sum();
        duration_s - away
    }
}

/// Onset of the first cue and the drawn lead time, for each intention the
/// planner gave cues (tests and reports read these).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CueOnset {
    pub intention: usize,
    pub lead_time_s: f64,
    pub onset_s: f64,
}

/// Further passes over a sequence's cues at most (a bound the time before
/// the maneuver nearly always sets first).
const MAX_EXTRA_PASSES: usize = 8;

/// Turns intentions into cue fixations.
pub struct CuePlanner<'p> {
    pub profile: GazeParams<'p>,
}

impl CuePlanner<'_> {
    /// Cue fixations of every intention, in time order, and the drawn lead
    /// times. A cue sequence starts `lead_time` before the maneuver (never
    /// before the intention, nor before the previous maneuver's start) and
    /// is cut at the maneuver start; with `hold_probability` its last cue
    /// lasts until then.
    pub fn plan(&self, intentions: &[CueIntention], rng: &mut Rng) -> (Vec<Fixation>, Vec<CueOnset>) {
        let mut order: Vec<usize> = (0..intentions.len()).collect();
        order.sort_by(|&a, &b| intentions[a].maneuver_start_s.total_cmp(&intentions[b].maneuver_start_s));
        let mut out = Vec::new();
        let mut onsets = Vec::new();
        let mut busy_until_s = f64::NEG_INFINITY;
        for i in order {
            let it = intentions[i];
            let Some(spec) = self.profile.cues.for_maneuver(it.maneuver) else { continue };
            // Draw everything first, so an omitted cue changes no other draw.
            let lead_s = spec.lead_time.sample(rng);
            let kept: Vec<bool> = spec.sequence.iter().map(|_| rng.uniform() >= spec.omit_probability).collect();
            let durations: Vec<(f64, f64)> = spec.sequence.iter().map(|_| (spec.fixation.sample(rng), spec.gap.sample(rng))).collect();
            let scatter: Vec<(f64, f64)> = spec.sequence.iter().map(|_| (sample::normal(rng), sample::normal(rng))).collect();
            let hold = rng.uniform() < spec.hold_probability;
            // Looking again: further passes over the cues kept, each with
            // its own durations and scatter. Drawn only for a profile that
            // repeats, so one that does not draws as before.
            let mut passes: Vec<(usize, (f64, f64), (f64, f64))> =
                (0..spec.sequence.len()).filter(|&k| kept[k]).map(|k| (k, durations[k], scatter[k])).collect();
            if spec.repeat_probability > 0.0 && !passes.is_empty() {
                let first: Vec<usize> = passes.iter().map(|p| p.0).collect();
                let horizon_s = it.maneuver_start_s - (it.maneuver_start_s - lead_s).max(it.intention_time_s).max(busy_until_s);
                let mut planned_s: f64 = passes.iter().map(|p| p.1 .0 + p.1 .1).sum();
                let mut more = 0;
                while more < MAX_EXTRA_PASSES && planned_s < horizon_s && rng.uniform() < spec.repeat_probability {
                    more += 1;
                    for &k in &first {
                        let d = (spec.fixation.sample(rng), spec.gap.sample(rng));
                        planned_s += d.0 + d.1;
                        passes.push((k, d, (sample::normal(rng), sample::normal(rng))));
                    }
                }
            }
            let last_kept = passes.len().checked_sub(1);
            let onset_s = (it.maneuver_start_s - lead_s).max(it.intention_time_s).max(busy_until_s);
            let mut t = onset_s;
            let first_here = out.len();
            for (n, &(k, (fix_s, gap_s), z)) in passes.iter().enumerate() {
                let target = spec.sequence[k];
                let held = hold && last_kept == Some(n);
                // A held cue is shown whatever the time left: it starts at
                // the latest its fixation before the maneuver, cutting the
                // cue before it short (or dropping it) if need be.
                if held {
                    t = t.min(it.maneuver_start_s - fix_s).max(onset_s);
                    while out.len() > first_here && out.last().is_some_and(|f: &Fixation| f.start_s >= t) {
                        out.pop();
                    }
                    if let Some(f) = out[first_here..].last_mut() {
                        f.end_s = f.end_s.min(t);
                    }
                }
                if t >= it.maneuver_start_s {
                    break;
                }
                let end_s = if held { it.maneuver_start_s } else { (t + fix_s).min(it.maneuver_start_s) };
                out.push(Fixation {
                    start_s: t,
                    end_s,
                    target,
                    direction: self.scattered(target, spec, z),
                    cause: FixationCause::Cue { intention: i, maneuver: it.maneuver, cue_index: k },
                });
                t = end_s + gap_s;
            }
            let any = out.len() > first_here;
            if any {
                // A held cue may have displaced the first: the onset is the
                // first glance given.
                let onset_s = out[first_here].start_s;
                onsets.push(CueOnset { intention: i, lead_time_s: it.maneuver_start_s - onset_s, onset_s });
            }
            busy_until_s = busy_until_s.max(it.maneuver_start_s);
        }
        (out, onsets)
    }

    fn scattered(&self, target: GazeTarget, spec: &CueSpec, (zy, zp): (f64, f64)) -> Direction {
        let t = &self.profile.targets;
        let d = t.direction(target);
        Direction { yaw_rad: d.yaw_rad * spec.yaw_scale(d.yaw_rad) + t.yaw_sd_rad * zy, pitch_rad: d.pitch_rad + t.pitch_sd_rad * zp }
    }
}

/// Glances not followed by a maneuver: onsets are a Poisson process with
/// `rate_per_min` on the eyes-on-road clock (after each glance the next gap
/// is exponential), so over a drive the count is Poisson with mean
/// `rate * road time` whatever the glance durations.
pub struct DistractionProcess<'p> {
    pub profile: GazeParams<'p>,
}

impl DistractionProcess<'_> {
    /// Distraction glances over `[0, duration_s)`, skipping the windows in
    /// `blocked` (cue sequences: the driver is busy with the maneuver), at
    /// `intersection_rate_factor` times the rate inside `near_intersections`
    /// (sorted, disjoint: the driver looks out for the crossing street).
    pub fn plan(&self, duration_s: f64, blocked: &[(f64, f64)], near_intersections: &[(f64, f64)], rng: &mut Rng) -> Vec<Fixation> {
        let d = &self.profile.distraction;
        let mut out = Vec::new();
        if d.rate_per_min <= 0.0 {
            return out;
        }
        let weights = d.mix.weights();
        let total: f64 = weights.iter().map(|(_, w)| w).sum();
        if total <= 0.0 {
            return out;
        }
        let mean_gap_s = 60.0 / d.rate_per_min;
        let boost = RateBoost { windows: near_intersections, factor: d.intersection_rate_factor };
        let mut t = boost.advance(0.0, exponential(rng, mean_gap_s));
        while t < duration_s {
            let dur_s = d.duration.sample(rng);
            let mut pick = rng.uniform() * total;
            let mut target = weights[0].0;
            for (g, w) in weights {
                if pick < w {
                    target = g;
                    break;
                }
                pick -= w;
            }
            let (zy, zp) = (sample::normal(rng), sample::normal(rng));
            let end_s = t + dur_s;
            // A glance that would run into a cue window is not started; the
            // road clock goes on from the end of the window.
            if let Some(&(_, b_end)) = blocked.iter().find(|&&(b0, b1)| t < b1 && end_s > b0) {
                t = boost.advance(b_end, exponential(rng, mean_gap_s));
                continue;
            }
            let tg = &self.profile.targets;
            let base = tg.direction(target);
            out.push(Fixation {
                start_s: t,
                end_s,
                target,
                direction: Direction { yaw_rad: d.yaw_scale * (base.yaw_rad + tg.yaw_sd_rad * zy), pitch_rad: base.pitch_rad + tg.pitch_sd_rad * zp },
                cause: FixationCause::Distraction,
            });
            t = boost.advance(end_s, exponential(rng, mean_gap_s));
        }
        out
    }
}

/// A rate `factor` times the base one inside `windows`: the road clock's
/// exponential gaps are in base-rate time, so inside a window a gap takes
/// 1 / factor of its length (an inhomogeneous Poisson process by time
/// rescaling). Without windows a gap is its length, as before.
struct RateBoost<'w> {
    windows: &'w [(f64, f64)],
    factor: f64,
}

impl RateBoost<'_> {
    /// The time `gap` of base-rate time after `t`.
    fn advance(&self, mut t: f64, mut gap: f64) -> f64 {
        if !(self.factor > 0.0) || self.factor == 1.0 {
            return t + gap;
        }
        let from = self.windows.partition_point(|w| w.1 <= t);
        for &(w0, w1) in &self.windows[from..] {
            if t + gap <= w0 {
                return t + gap;
            }
            if t < w0 {
                gap -= w0 - t;
                t = w0;
            }
            let inside = (w1 - t) * self.factor;
            if gap <= inside {
                return t + gap / self.factor;
            }
            gap -= inside;
            t = w1;
        }
        t + gap
    }
}

/// The whole plan of a drive: cues, then distraction glances around them.
pub fn plan_drive(
    profile: GazeParams<'_>,
    duration_s: f64,
    intentions: &[CueIntention],
    near_intersections: &[(f64, f64)],
    rng: &mut Rng,
) -> (GazePlan, Vec<CueOnset>) {
    let (cues, onsets) = CuePlanner { profile }.plan(intentions, rng);
    // Cue windows, padded so a distraction glance does not merge into one.
    let mut blocked: Vec<(f64, f64)> = onsets
        .iter()
        .map(|o| (o.onset_s - 1.0, intentions[o.intention].maneuver_start_s + 1.0))
        .collect();
    blocked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let distraction = DistractionProcess { profile }.plan(duration_s, &blocked, near_intersections, rng);
    let mut fixations: Vec<Fixation> = cues.into_iter().chain(distraction).collect();
    fixations.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    let sweeps = road_sweeps(profile, intentions);
    (GazePlan { road: Some(profile.targets.road), fixations, sweeps }, onsets)
}

/// The sweep of every intention's class, ending at its maneuver start; one
/// that would begin before the intention or the previous sweep's end starts
/// there, part way along its ramp (the head's dynamics smooth the step).
fn road_sweeps(profile: GazeParams<'_>, intentions: &[CueIntention]) -> Vec<RoadSweep> {
    let mut order: Vec<&CueIntention> = intentions.iter().collect();
    order.sort_by(|a, b| a.maneuver_start_s.total_cmp(&b.maneuver_start_s));
    let mut out: Vec<RoadSweep> = Vec::new();
    for it in order {
        let Some(spec) = profile.cues.for_maneuver(it.maneuver) else { continue };
        let w = spec.sweep;
        if w.is_none() || w.duration_s <= 0.0 {
            continue;
        }
        let full_start_s = it.maneuver_start_s - w.duration_s;
        let start_s = full_start_s.max(it.intention_time_s).max(out.last().map_or(f64::NEG_INFINITY, |s| s.end_s));
        if start_s >= it.maneuver_start_s {
            continue;
        }
        let along = (start_s - full_start_s) / w.duration_s;
        out.push(RoadSweep {
            start_s,
            end_s: it.maneuver_start_s,
            from_yaw_rad: w.from_yaw_rad + (w.to_yaw_rad - w.from_yaw_rad) * along,
            to_yaw_rad: w.to_yaw_rad,
            bend_yaw_rad: w.bend_yaw_rad,
            duration_s: w.duration_s,
        });
    }
    out
}
