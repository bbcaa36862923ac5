//! The head's parameters, sections of the driver profile
//! ([`crate::driver::DriverProfile`]): the head model's dynamics, where the
//! gaze targets are, the cue sequences before each maneuver and the
//! distraction process.
//!
//! Angles are in the driver frame: yaw positive to the driver's left, pitch
//! positive up.

use anticipator::Maneuver;
use serde::{Deserialize, Serialize};

use super::sample::DurationDist;
use super::target::GazeTarget;

/// Where the driver looks for each target, and how much one glance there
/// scatters around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Direction {
    pub yaw_rad: f64,
    pub pitch_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Targets {
    pub road: Direction,
    pub left_mirror: Direction,
    pub right_mirror: Direction,
    pub rear_mirror: Direction,
    pub left_shoulder: Direction,
    pub right_shoulder: Direction,
    pub cross_left: Direction,
    pub cross_right: Direction,
    pub passenger: Direction,
    pub infotainment: Direction,
    pub phone: Direction,
    pub scenery_left: Direction,
    pub scenery_right: Direction,
    /// Per-glance scatter of the yaw around the target (people do not hit
    /// the same angle twice).
    pub yaw_sd_rad: f64,
    pub pitch_sd_rad: f64,
}

impl Default for Targets {
    fn default() -> Self {
        let d = |yaw_rad: f64, pitch_rad: f64| Direction { yaw_rad, pitch_rad };
        Targets {
            road: d(0.0, 0.0),
            left_mirror: d(0.70, -0.05),
            right_mirror: d(-0.95, -0.10),
            rear_mirror: d(-0.35, 0.15),
            left_shoulder: d(1.30, 0.0),
            right_shoulder: d(-1.40, 0.0),
            cross_left: d(0.90, 0.0),
            cross_right: d(-0.90, 0.0),
            passenger: d(-0.80, -0.10),
            infotainment: d(-0.45, -0.45),
            phone: d(-0.10, -0.70),
            scenery_left: d(0.60, 0.05),
            scenery_right: d(-0.60, 0.05),
            yaw_sd_rad: 0.08,
            pitch_sd_rad: 0.03,
        }
    }
}

impl Targets {
    pub fn direction(&self, t: GazeTarget) -> Direction {
        match t {
            GazeTarget::Road => self.road,
            GazeTarget::LeftMirror => self.left_mirror,
            GazeTarget::RightMirror => self.right_mirror,
            GazeTarget::RearMirror => self.rear_mirror,
            GazeTarget::LeftShoulder => self.left_shoulder,
            GazeTarget::RightShoulder => self.right_shoulder,
            GazeTarget::CrossLeft => self.cross_left,
            GazeTarget::CrossRight => self.cross_right,
            GazeTarget::Passenger => self.passenger,
            GazeTarget::Infotainment => self.infotainment,
            GazeTarget::Phone => self.phone,
            GazeTarget::SceneryLeft => self.scenery_left,
            GazeTarget::SceneryRight => self.scenery_right,
        }
    }
}

/// Head motion: a second-order system toward the current target, with a
/// velocity limit, plus slow sway while fixating.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadDynamics {
    /// Undamped natural frequency; 10 rad/s settles a glance in about 0.5 s,
    /// the duration of a real head turn of 40-60 degrees.
    pub natural_frequency_rad_s: f64,
    pub damping_ratio: f64,
    /// Peak head angular speed (people rarely exceed 3-4 rad/s).
    pub max_rate_rad_s: f64,
    /// Sway: an Ornstein-Uhlenbeck drift of the fixation point.
    pub sway_sd_rad: f64,
    pub sway_time_constant_s: f64,
    /// Roll that comes with yaw (the head tilts slightly into a turn).
    pub roll_per_yaw: f64,
    /// With a value above 0: each glance's natural frequency (and the way
    /// back to the road after it) is the profile's times a log-normal
    /// factor of this log sd, drawn as the glance starts. One stiffness
    /// moved every glance at one speed: the real glances' fastest frames
    /// spread wider than the simulated ones about the same median (5th
    /// and 90th percentiles 3.3 and 29.1 px a frame against 3.8 and 25.4),
    /// and a quarter of the real lane changes move the face less than 4 px
    /// a frame in every window, of the generated ones less than 7.3.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub glance_speed_log_sd: f64,
}

impl Default for HeadDynamics {
    fn default() -> Self {
        HeadDynamics {
            natural_frequency_rad_s: 10.0,
            damping_ratio: 0.9,
            max_rate_rad_s: 3.0,
            sway_sd_rad: 0.015,
            sway_time_constant_s: 1.5,
            roll_per_yaw: 0.05,
            glance_speed_log_sd: 0.0,
        }
    }
}

/// The largest `repeat_probability` a profile may hold: each pass is one
/// more draw, so this bounds the mean passes at 20 (and the planner stops
/// at the maneuver start anyway).
pub const MAX_REPEAT_PROBABILITY: f64 = 0.95;

fn one() -> f64 {
    1.0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The cues before one maneuver class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CueSpec {
    /// Targets glanced at, in order, each followed by a look back at the road.
    pub sequence: Vec<GazeTarget>,
    /// Time from the first cue's onset to the maneuver start.
    pub lead_time: DurationDist,
    /// Probability that one cue of the sequence is left out.
    pub omit_probability: f64,
    /// How long each glance holds its target.
    pub fixation: DurationDist,
    /// Road fixation between two cues.
    pub gap: DurationDist,
    /// Probability that the last cue given is held until the maneuver
    /// starts (the driver keeps looking into a turn as it begins).
    pub hold_probability: f64,
    /// Probability that, with time left before the maneuver, the driver
    /// looks again at the cues given (each further pass one more draw):
    /// the real events show more glances before a maneuver than their
    /// sequences hold (1.7 before a right change, 2.4 before a right
    /// turn). 0 when not written.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub repeat_probability: f64,
    /// This class's glances to the left (right) are the targets' yaw times
    /// this: the two turns share their crossing targets, but the real
    /// drivers look further left before a right turn (median peak 0.73
    /// rad) than before a left one (0.47). 1 when not written.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub left_yaw_scale: f64,
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub right_yaw_scale: f64,
    /// The road direction's slow turn into the maneuver, under the cues.
    pub sweep: Sweep,
}

/// A slow turn of the head's road direction before a maneuver: yaw
/// offsets (driver frame, left positive) ramping linearly from `from_yaw_rad`
/// `duration_s` before the maneuver start to `to_yaw_rad` at it, then back
/// to the road, plus the `bend_yaw_rad` course on top. The real turns show
/// it (the mean yaw into a left turn moves 0.35 rad left over the last 6 s,
/// more than its glances explain).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    pub from_yaw_rad: f64,
    pub to_yaw_rad: f64,
    pub duration_s: f64,
    /// Offsets from the ramp at [`BEND_BEFORE_S`] before the maneuver start
    /// (the centres of an event's seven feature windows), linear between
    /// them, from 0 at the sweep's start to the first and held from the
    /// last to the maneuver start. A ramp has one shape; the real courses
    /// bend: the mean yaw into a left turn levels off over its last 1.6 s,
    /// and the glances the cues end on made the generated one climb there
    /// instead (0.71 rad left in the last window against the real 0.55).
    /// All 0 when not written.
    #[serde(default, skip_serializing_if = "is_flat")]
    pub bend_yaw_rad: [f64; BEND_POINTS],
}

/// Points of a sweep's bend.
pub const BEND_POINTS: usize = 7;

/// When the bend's points are, in s before the maneuver start, first to
/// last: the centres of the 0.8 s feature windows of a 6 s event.
pub const BEND_BEFORE_S: [f64; BEND_POINTS] = [5.2, 4.4, 3.6, 2.8, 2.0, 1.2, 0.4];

fn is_flat(bend: &[f64; BEND_POINTS]) -> bool {
    bend.iter().all(|x| *x == 0.0)
}

impl Default for Sweep {
    fn default() -> Self {
        Sweep { from_yaw_rad: 0.0, to_yaw_rad: 0.0, duration_s: 6.0, bend_yaw_rad: [0.0; BEND_POINTS] }
    }
}

impl Sweep {
    pub fn is_none(&self) -> bool {
        self.from_yaw_rad == 0.0 && self.to_yaw_rad == 0.0 && is_flat(&self.bend_yaw_rad)
    }

    /// The bend's offset `before_s` before the maneuver start, for a sweep
    /// of `duration_s` (0 at and before its start).
    pub fn bend_at(bend: &[f64; BEND_POINTS], duration_s: f64, before_s: f64) -> f64 {
        if is_flat(bend) || before_s >= duration_s {
            return 0.0;
        }
        let last = BEND_POINTS - 1;
        if before_s <= BEND_BEFORE_S[last] {
            return bend[last];
        }
        if before_s >= BEND_BEFORE_S[0] {
            // From 0 at the sweep's start to the first point.
            let span = duration_s - BEND_BEFORE_S[0];
            return if span > 0.0 { bend[0] * (duration_s - before_s) / span } else { bend[0] };
        }
        let k = BEND_BEFORE_S.iter().position(|&b| b <= before_s).unwrap_or(last).max(1);
        let (b0, b1) = (BEND_BEFORE_S[k - 1], BEND_BEFORE_S[k]);
        bend[k - 1] + (bend[k] - bend[k - 1]) * (b0 - before_s) / (b0 - b1)
    }
}

/// Cue specs as written: every key optional, filled from the kind's default.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CueSpecFile {
    sequence: Option<Vec<GazeTarget>>,
    lead_time: Option<DurationDist>,
    omit_probability: Option<f64>,
    fixation: Option<DurationDist>,
    gap: Option<DurationDist>,
    hold_probability: Option<f64>,
    repeat_probability: Option<f64>,
    left_yaw_scale: Option<f64>,
    right_yaw_scale: Option<f64>,
    sweep: Option<Sweep>,
}

impl CueSpecFile {
    fn over(self, d: CueSpec) -> CueSpec {
        CueSpec {
            sequence: self.sequence.unwrap_or(d.sequence),
            lead_time: self.lead_time.unwrap_or(d.lead_time),
            omit_probability: self.omit_probability.unwrap_or(d.omit_probability),
            fixation: self.fixation.unwrap_or(d.fixation),
            gap: self.gap.unwrap_or(d.gap),
            hold_probability: self.hold_probability.unwrap_or(d.hold_probability),
            repeat_probability: self.repeat_probability.unwrap_or(d.repeat_probability),
            left_yaw_scale: self.left_yaw_scale.unwrap_or(d.left_yaw_scale),
            right_yaw_scale: self.right_yaw_scale.unwrap_or(d.right_yaw_scale),
            sweep: self.sweep.unwrap_or(d.sweep),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CuesFile {
    lchange: Option<CueSpecFile>,
    rchange: Option<CueSpecFile>,
    lturn: Option<CueSpecFile>,
    rturn: Option<CueSpecFile>,
}

impl<'de> Deserialize<'de> for Cues {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Cues, D::Error> {
        let f = CuesFile::deserialize(d)?;
        let base = Cues::default();
        let merge = |x: Option<CueSpecFile>, b: CueSpec| match x {
            Some(x) => x.over(b),
            None => b,
        };
        Ok(Cues {
            lchange: merge(f.lchange, base.lchange),
            rchange: merge(f.rchange, base.rchange),
            lturn: merge(f.lturn, base.lturn),
            rturn: merge(f.rturn, base.rturn),
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cues {
    pub lchange: CueSpec,
    pub rchange: CueSpec,
    pub lturn: CueSpec,
    pub rturn: CueSpec,
}

impl Default for Cues {
    fn default() -> Self {
        use GazeTarget::*;
        let spec = |sequence: Vec<GazeTarget>, lead_mean_s: f64| CueSpec {
            sequence,
            lead_time: DurationDist { mean_s: lead_mean_s, sd_s: 1.0, min_s: 0.8, max_s: 5.5 },
            omit_probability: 0.15,
            fixation: DurationDist { mean_s: 0.8, sd_s: 0.3, min_s: 0.3, max_s: 2.0 },
            gap: DurationDist { mean_s: 0.5, sd_s: 0.2, min_s: 0.2, max_s: 1.2 },
            hold_probability: 0.0,
            repeat_probability: 0.0,
            left_yaw_scale: 1.0,
            right_yaw_scale: 1.0,
            sweep: Sweep::default(),
        };
        Cues {
            lchange: spec(vec![LeftMirror, LeftShoulder], 3.5),
            rchange: spec(vec![RightMirror, RightShoulder], 3.5),
            lturn: spec(vec![CrossLeft, CrossRight, CrossLeft], 4.0),
            rturn: spec(vec![CrossLeft, CrossRight], 4.0),
        }
    }
}

impl CueSpec {
    /// The yaw scale of this class's glances to `yaw_rad`'s side.
    pub fn yaw_scale(&self, yaw_rad: f64) -> f64 {
        if yaw_rad > 0.0 { self.left_yaw_scale } else { self.right_yaw_scale }
    }
}

impl Cues {
    pub fn for_maneuver(&self, m: Maneuver) -> Option<&CueSpec> {
        match m {
            Maneuver::LChange => Some(&self.lchange),
            Maneuver::RChange => Some(&self.rchange),
            Maneuver::LTurn => Some(&self.lturn),
            Maneuver::RTurn => Some(&self.rturn),
            Maneuver::EndAction => None,
        }
    }

    pub fn for_maneuver_mut(&mut self, m: Maneuver) -> Option<&mut CueSpec> {
        match m {
            Maneuver::LChange => Some(&mut self.lchange),
            Maneuver::RChange => Some(&mut self.rchange),
            Maneuver::LTurn => Some(&mut self.lturn),
            Maneuver::RTurn => Some(&mut self.rturn),
            Maneuver::EndAction => None,
        }
    }
}

/// Glances not followed by a maneuver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Distraction {
    /// Onsets per minute of eyes-on-road time (a Poisson process on the
    /// road-looking clock, so the rate is exact whatever the durations).
    pub rate_per_min: f64,
    pub duration: DurationDist,
    /// Relative weights of the distraction targets (need not sum to 1).
    pub mix: DistractionMix,
    /// How far toward its drawn direction (target plus scatter) a
    /// distraction glance turns the head: the targets' directions are shared
    /// with the maneuver cues, while glances on straight drives are smaller
    /// (fitted by `b4c calibrate`).
    pub yaw_scale: f64,
    /// The rate's multiple in the 6 s before and while the car drives
    /// straight through an intersection (the driver looks out for the
    /// crossing street): the real straight events at one glance more
    /// (fitted by `b4c calibrate`; 1 leaves the rate alone).
    pub intersection_rate_factor: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DistractionMix {
    pub passenger: f64,
    pub infotainment: f64,
    pub phone: f64,
    pub scenery_left: f64,
    pub scenery_right: f64,
    /// Mirror checks while driving on: the glances that make lane keeping
    /// look like a lane change.
    pub left_mirror: f64,
    pub right_mirror: f64,
}

impl Default for DistractionMix {
    fn default() -> Self {
        DistractionMix {
            passenger: 0.15,
            infotainment: 0.2,
            phone: 0.1,
            scenery_left: 0.15,
            scenery_right: 0.15,
            left_mirror: 0.125,
            right_mirror: 0.125,
        }
    }
}

impl DistractionMix {
    pub fn weights(&self) -> [(GazeTarget, f64); 7] {
        [
            (GazeTarget::Passenger, self.passenger),
            (GazeTarget::Infotainment, self.infotainment),
            (GazeTarget::Phone, self.phone),
            (GazeTarget::SceneryLeft, self.scenery_left),
            (GazeTarget::SceneryRight, self.scenery_right),
            (GazeTarget::LeftMirror, self.left_mirror),
            (GazeTarget::RightMirror, self.right_mirror),
        ]
    }

    fn left_sum(&self) -> f64 {
        self.scenery_left + self.left_mirror
    }

    fn right_sum(&self) -> f64 {
        self.passenger + self.infotainment + self.phone + self.scenery_right + self.right_mirror
    }

    /// The weight of the targets to the left (scenery, mirror) in the
    /// whole; `None` for a mix without weight.
    pub fn left_share(&self) -> Option<f64> {
        let total = self.left_sum() + self.right_sum();
        (total > 0.0).then(|| self.left_sum() / total)
    }

    /// Scales the left and the right targets so the left ones weigh
    /// `share` of the whole, each side keeping its own proportions; a side
    /// without weight is left alone.
    pub fn set_left_share(&mut self, share: f64) {
        let (l, r) = (self.left_sum(), self.right_sum());
        if !(l > 0.0 && r > 0.0 && share.is_finite()) {
            return;
        }
        let share = share.clamp(0.0, 1.0);
        let (kl, kr) = (share / l, (1.0 - share) / r);
        self.scenery_left *= kl;
        self.left_mirror *= kl;
        for x in [&mut self.passenger, &mut self.infotainment, &mut self.phone, &mut self.scenery_right, &mut self.right_mirror] {
            *x *= kr;
        }
    }

    /// Each weight to 4 decimals, as profiles are written.
    pub fn rounded(&self) -> DistractionMix {
        let r = |x: f64| (x * 1e4).round() / 1e4;
        DistractionMix {
            passenger: r(self.passenger),
            infotainment: r(self.infotainment),
            phone: r(self.phone),
            scenery_left: r(self.scenery_left),
            scenery_right: r(self.scenery_right),
            left_mirror: r(self.left_mirror),
            right_mirror: r(self.right_mirror),
        }
    }
}

impl Default for Distraction {
    fn default() -> Self {
        Distraction {
            rate_per_min: 2.0,
            duration: DurationDist { mean_s: 0.9, sd_s: 0.4, min_s: 0.3, max_s: 2.5 },
            mix: DistractionMix::default(),
            yaw_scale: 1.0,
            intersection_rate_factor: 1.0,
        }
    }
}

/// What the gaze planner reads of a driver profile.
#[derive(Debug, Clone, Copy)]
pub struct GazeParams<'p> {
    pub targets: &'p Targets,
    pub cues: &'p Cues,
    pub distraction: &'p Distraction,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bend_rises_from_the_sweeps_start_runs_through_its_points_and_holds_to_the_maneuver() {
        let bend = [0.1, 0.2, 0.0, -0.2, 0.0, 0.3, -0.1];
        let at = |before_s: f64| Sweep::bend_at(&bend, 6.0, before_s);
        assert_eq!(at(6.0), 0.0, "nothing at the sweep's start");
        assert_eq!(at(7.0), 0.0, "nor before it");
        assert!((at(5.6) - 0.05).abs() < 1e-12, "half-way from the start to the first point: {}", at(5.6));
        for (b, want) in BEND_BEFORE_S.iter().zip(bend) {
            assert!((at(*b) - want).abs() < 1e-12, "{b} s before: {} against {want}", at(*b));
        }
        assert!((at(3.2) - (-0.1)).abs() < 1e-12, "linear between 3.6 and 2.8 s: {}", at(3.2));
        assert_eq!(at(0.2), -0.1, "held after the last point");
        assert_eq!(at(0.0), -0.1);
        assert_eq!(Sweep::bend_at(&[0.0; BEND_POINTS], 6.0, 2.0), 0.0);
        // A shorter sweep starts part way: its points before the start are not reached.
        assert_eq!(Sweep::bend_at(&bend, 3.0, 4.4), 0.0);
        assert!((Sweep::bend_at(&bend, 3.0, 2.0) - 0.0).abs() < 1e-12);
    }

    #[test]
    fn a_sweep_with_a_bend_only_is_a_sweep() {
        let mut s = Sweep::default();
        assert!(s.is_none());
        s.bend_yaw_rad[6] = -0.2;
        assert!(!s.is_none());
    }
}
