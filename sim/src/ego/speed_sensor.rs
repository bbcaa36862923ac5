//! The speed the outside stream reports: a receiver that reads the car's
//! speed on its own slow clock, as the real data's does.
//!
//! The real events' speed is not the car's speed frame by frame. Over the
//! 448 events with one, it holds each value for whole ticks of 1.2 s (30 or
//! 60 frames between changes; 25, 50 and 75 rarely), and how many ticks
//! depends on the speed: below 80 km/h a value holds two ticks (every one
//! of 137 runs between changes in the 20-60 km/h events, 38 of 44 at 60-80
//! km/h), at 100-120 km/h
//! one tick in 78 % of 331 runs, at 80-100 km/h one or two about evenly.
//! That is a receiver that reports after about 32 m of travel (36 m a tick
//! at 110 km/h, 30 m at 90), and at the latest every second tick once the
//! car has moved at all. A generated event carried the exact speed each
//! frame, and its within-event speed spread (10th percentile 0.9-2.1
//! km/h, against 0.0-0.7 real) and last window were what a random forest
//! told the two apart by first.

use anticipator::rng::SplitMix64 as Rng;
use serde::{Deserialize, Serialize};

/// The receiver of a scenario's `[ego.speed_sensor]`. Absent, the stream
/// carries the exact speed every frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedSensorSpec {
    /// The receiver's clock (s): the reading changes only on its ticks.
    #[serde(default = "default_tick_s")]
    pub tick_s: f64,
    /// Travel (m) since the last report after which a tick reports the
    /// speed: drawn for each report, normal with this mean and sd.
    #[serde(default = "default_report_after_m")]
    pub report_after_m: f64,
    #[serde(default = "default_report_after_sd_m")]
    pub report_after_sd_m: f64,
    /// Ticks after which a report comes anyway (a standing car's reading
    /// falls to its stop: the real events that stand read 0-1 km/h).
    #[serde(default = "default_hold_ticks")]
    pub hold_ticks: u32,
}

fn default_tick_s() -> f64 {
    1.2
}
fn default_report_after_m() -> f64 {
    32.0
}
fn default_report_after_sd_m() -> f64 {
    6.0
}
fn default_hold_ticks() -> u32 {
    2
}

impl Default for SpeedSensorSpec {
    fn default() -> Self {
        SpeedSensorSpec {
            tick_s: default_tick_s(),
            report_after_m: default_report_after_m(),
            report_after_sd_m: default_report_after_sd_m(),
            hold_ticks: default_hold_ticks(),
        }
    }
}

impl SpeedSensorSpec {
    /// A spec's values out of range, said in words.
    pub fn check(&self) -> Result<(), String> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.tick_s, 0.04, 60.0) {
            return Err(format!("speed_sensor.tick_s must be between 0.04 and 60, got {}", self.tick_s));
        }
        if !ok(self.report_after_m, 0.0, 10_000.0) {
            return Err(format!("speed_sensor.report_after_m must be between 0 and 10000, got {}", self.report_after_m));
        }
        if !ok(self.report_after_sd_m, 0.0, 1_000.0) {
            return Err(format!("speed_sensor.report_after_sd_m must be between 0 and 1000, got {}", self.report_after_sd_m));
        }
        if self.hold_ticks == 0 || self.hold_ticks > 1000 {
            return Err(format!("speed_sensor.hold_ticks must be between 1 and 1000, got {}", self.hold_ticks));
        }
        Ok(())
    }
}

/// A receiver while a drive runs.
#[derive(Debug, Clone)]
pub struct SpeedSensor {
    spec: SpeedSensorSpec,
    rng: Rng,
    /// Time of the next tick (s).
    next_tick_s: f64,
    reading_kmh: Option<f64>,
    moved_m: f64,
    ticks_since: u32,
    report_after_m: f64,
}

/// Below this (km/h) a report reads 0.
const STANDING_BELOW_KMH: f64 = 0.1;

/// Salt of the receiver's draws, apart from the drive's other seeded parts.
const SENSOR_SALT: u64 = 0x5BEE_D5E2;

impl SpeedSensor {
    /// The receiver of a drive seeded `seed`; its clock starts at a seeded
    /// point of its tick.
    pub fn new(spec: SpeedSensorSpec, seed: u64) -> SpeedSensor {
        let mut rng = Rng::new(seed ^ SENSOR_SALT);
        let next_tick_s = rng.uniform() * spec.tick_s;
        let mut s = SpeedSensor { spec, rng, next_tick_s, reading_kmh: None, moved_m: 0.0, ticks_since: 0, report_after_m: 0.0 };
        s.report_after_m = s.draw_report_after_m();
        s
    }

    fn draw_report_after_m(&mut self) -> f64 {
        (self.spec.report_after_m + self.spec.report_after_sd_m * self.rng.normal()).max(0.0)
    }

    /// The reading at `t_s`, with the car at `speed_kmh` having moved
    /// `moved_m` since the previous call. The first call reports.
    pub fn read(&mut self, t_s: f64, speed_kmh: f64, moved_m: f64) -> f64 {
        self.moved_m += moved_m.max(0.0);
        let Some(mut reading) = self.reading_kmh else {
            return self.report(speed_kmh);
        };
        while t_s + 1e-9 >= self.next_tick_s {
            self.next_tick_s += self.spec.tick_s;
            self.ticks_since += 1;
            let far = self.moved_m >= self.report_after_m;
            if far || self.ticks_since >= self.spec.hold_ticks {
                reading = self.report(speed_kmh);
            }
        }
        reading
    }

    fn report(&mut self, speed_kmh: f64) -> f64 {
        // A standing car reads 0: the body comes to rest by a decay
        // (1e-3 to 1e-20 km/h at successive reports), which would make
        // every report of a stop a new value. The real stops read 0.0.
        let speed_kmh = if speed_kmh < STANDING_BELOW_KMH { 0.0 } else { speed_kmh };
        self.reading_kmh = Some(speed_kmh);
        self.moved_m = 0.0;
        self.ticks_since = 0;
        self.report_after_m = self.draw_report_after_m();
        speed_kmh
    }
}

/// What an outside stream's speed shows of its receiver: per band of an
/// event's mean known speed, the share of the holds between two changes of
/// the reading that last one tick of [`SpeedSensorSpec::default`] (the
/// rest mostly two), and the share of events whose reading holds 3 ticks or
/// more somewhere (standing, or stuck). `b4c calibrate --report` reads it
/// off the real events, `b4c realism`'s round trip off both domains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct SpeedHolds {
    pub kmh_20_80: HoldBand,
    pub kmh_80_100: HoldBand,
    pub kmh_100_140: HoldBand,
    pub held_3_ticks_share: f64,
    /// Events with a known speed.
    pub events: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct HoldBand {
    /// Holds between two changes (a hold at an event's edge is cut short).
    pub n: usize,
    pub one_tick_share: f64,
}

/// [`SpeedHolds`] of the events' outside streams at `frame_rate_hz`.
pub fn read_holds(streams: &[(&[anticipator::OutsideFrame], f64)]) -> SpeedHolds {
    let tick_s = default_tick_s();
    let mut bands = [(0usize, 0usize); 3];
    let (mut events, mut held_long) = (0usize, 0usize);
    for (frames, fps) in streams {
        let known: Vec<f64> = frames.iter().filter_map(|f| f.speed_kmh).collect();
        if known.is_empty() || !fps.is_finite() || *fps <= 0.0 {
            continue;
        }
        events += 1;
        let mean_kmh = known.iter().sum::<f64>() / known.len() as f64;
        let band = match mean_kmh {
            v if (20.0..80.0).contains(&v) => Some(0),
            v if (80.0..100.0).contains(&v) => Some(1),
            v if (100.0..140.0).contains(&v) => Some(2),
            _ => None,
        };
        // Changes of the reading (unknown counts as a value of its own).
        let changes: Vec<usize> = (1..frames.len()).filter(|&i| frames[i].speed_kmh != frames[i - 1].speed_kmh).collect();
        let ticks = |frames_held: usize| (frames_held as f64 / fps / tick_s).round() as usize;
        let mut edges = vec![0];
        edges.extend(&changes);
        edges.push(frames.len());
        if edges.windows(2).any(|w| ticks(w[1] - w[0]) >= 3) {
            held_long += 1;
        }
        if let Some(b) = band {
            for w in changes.windows(2) {
                if frames[w[0]].speed_kmh.is_none() {
                    continue;
                }
                bands[b].0 += 1;
                bands[b].1 += usize::from(ticks(w[1] - w[0]) == 1);
            }
        }
    }
    let band = |(n, one): (usize, usize)| HoldBand { n, one_tick_share: if n > 0 { round3(one as f64 / n as f64) } else { 0.0 } };
    SpeedHolds {
        kmh_20_80: band(bands[0]),
        kmh_80_100: band(bands[1]),
        kmh_100_140: band(bands[2]),
        held_3_ticks_share: if events > 0 { round3(held_long as f64 / events as f64) } else { 0.0 },
        events,
    }
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A drive's outside stream through the receiver at a steady speed.
    fn stream(speed_kmh: f64, frames: usize, seed: u64) -> Vec<anticipator::OutsideFrame> {
        let mut s = SpeedSensor::new(SpeedSensorSpec::default(), seed);
        (0..frames)
            .map(|k| {
                let v = speed_kmh + 0.01 * (k as f64 * 0.3).sin();
                anticipator::OutsideFrame { speed_kmh: Some(s.read(k as f64 * 0.04, v, v / 3.6 * 0.04)), ..Default::default() }
            })
            .collect()
    }

    #[test]
    fn the_holds_read_back_what_the_receiver_made() {
        let town: Vec<Vec<anticipator::OutsideFrame>> = (0..20).map(|i| stream(50.0, 151, i)).collect();
        let fast: Vec<Vec<anticipator::OutsideFrame>> = (0..20).map(|i| stream(115.0, 151, 100 + i)).collect();
        let all: Vec<(&[anticipator::OutsideFrame], f64)> = town.iter().chain(&fast).map(|f| (f.as_slice(), 25.0)).collect();
        let h = read_holds(&all);
        assert_eq!(h.events, 40);
        assert!(h.kmh_20_80.n >= 15 && h.kmh_20_80.one_tick_share < 0.05, "{h:?}");
        assert!(h.kmh_100_140.n > 40 && h.kmh_100_140.one_tick_share > 0.7, "{h:?}");
        assert_eq!(h.held_3_ticks_share, 0.0, "{h:?}");
        // The exact speed of every frame changes every frame: no tick-long holds.
        let exact: Vec<anticipator::OutsideFrame> = (0..151).map(|k| anticipator::OutsideFrame { speed_kmh: Some(60.0 + k as f64 * 0.01), ..Default::default() }).collect();
        let h = read_holds(&[(&exact, 25.0)]);
        assert_eq!(h.kmh_20_80.one_tick_share, 0.0);
        // A stop holds.
        let stopped = vec![anticipator::OutsideFrame { speed_kmh: Some(0.0), ..Default::default() }; 151];
        assert_eq!(read_holds(&[(&stopped, 25.0)]).held_3_ticks_share, 1.0);
    }

    /// Ticks between changes of the reading at a steady speed whose value
    /// moves a little each frame (so every report is a change).
    fn ticks_between_reports(speed_kmh: f64) -> Vec<u32> {
        let spec = SpeedSensorSpec::default();
        let mut s = SpeedSensor::new(spec, 5);
        let dt = 0.04;
        let mut last = f64::NAN;
        let mut last_change_s = 0.0;
        let mut out = Vec::new();
        for k in 0..20_000 {
            let t = k as f64 * dt;
            let v = speed_kmh + 1e-6 * k as f64;
            let r = s.read(t, v, v / 3.6 * dt);
            if r != last {
                if k > 0 && last_change_s > 0.0 {
                    out.push(((t - last_change_s) / spec.tick_s).round() as u32);
                }
                last = r;
                last_change_s = t;
            }
        }
        out
    }

    fn share(xs: &[u32], v: u32) -> f64 {
        xs.iter().filter(|&&x| x == v).count() as f64 / xs.len() as f64
    }

    #[test]
    fn the_reading_holds_two_ticks_in_town_and_mostly_one_on_the_highway() {
        // The real runs: every one two ticks at 20-80 km/h, 78 % one tick
        // at 100-120 km/h.
        for v in [30.0, 50.0, 70.0] {
            let t = ticks_between_reports(v);
            assert!(share(&t, 2) > 0.9, "{v} km/h: {t:?}");
        }
        let t = ticks_between_reports(110.0);
        assert!((0.6..0.95).contains(&share(&t, 1)), "110 km/h: one tick in {}", share(&t, 1));
    }

    #[test]
    fn a_standing_car_reads_its_stop_within_the_hold_and_then_holds_it() {
        let spec = SpeedSensorSpec::default();
        let mut s = SpeedSensor::new(spec, 1);
        assert_eq!(s.read(0.0, 20.0, 0.0), 20.0);
        // It stops at once and stands for a minute.
        let hold_s = spec.tick_s * f64::from(spec.hold_ticks);
        for k in 1..1500 {
            let t = k as f64 * 0.04;
            let r = s.read(t, 0.0, 0.0);
            if t < hold_s - spec.tick_s {
                assert_eq!(r, 20.0, "at {t} s");
            }
            if t > hold_s + 1e-9 {
                assert_eq!(r, 0.0, "at {t} s");
            }
        }
    }

    #[test]
    fn bad_specs_are_refused() {
        let bad = [
            SpeedSensorSpec { tick_s: 0.0, ..SpeedSensorSpec::default() },
            SpeedSensorSpec { report_after_m: f64::NAN, ..SpeedSensorSpec::default() },
            SpeedSensorSpec { hold_ticks: 0, ..SpeedSensorSpec::default() },
            SpeedSensorSpec { report_after_sd_m: -1.0, ..SpeedSensorSpec::default() },
        ];
        for b in bad {
            assert!(b.check().is_err(), "{b:?}");
        }
        assert!(SpeedSensorSpec::default().check().is_ok());
    }
}
