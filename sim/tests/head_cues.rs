//! Cue tests, one per maneuver kind: the head's yaw leaves the road at the
//! drawn lead time toward the cue's side; a cue omitted with probability 1
//! leaves no trace; same seed, same frames.

use anticipator::Maneuver;
use sim::driver::simulate_inside;
use sim::driver::DriverProfile;
use sim::head::{CueIntention, FixationCause};

/// The fitted default, made quiet: no distraction, small glance scatter,
/// no cue omitted, each glance held 0.6 s or more, no sweep, one glance
/// speed, so each test sees exactly the cues it plants.
fn quiet_profile(extra: &[(&str, &str)]) -> DriverProfile {
    let mut overrides: Vec<(String, String)> = vec![
        ("distraction.rate_per_min".into(), "0".into()),
        ("targets.yaw_sd_rad".into(), "0.03".into()),
    ];
    for kind in ["lchange", "rchange", "lturn", "rturn"] {
        overrides.push((format!("cues.{kind}.omit_probability"), "0".into()));
        // Long enough to get half-way to the target: the fitted plan holds
        // glances of a few frames, which the head's rise reads as longer.
        overrides.push((format!("cues.{kind}.fixation.mean_s"), "0.8".into()));
        overrides.push((format!("cues.{kind}.fixation.min_s"), "0.6".into()));
        // No slow turn of the road direction under the cues: it would
        // carry the head half-way before a small glance starts.
        overrides.push((format!("cues.{kind}.sweep.from_yaw_rad"), "0".into()));
        overrides.push((format!("cues.{kind}.sweep.to_yaw_rad"), "0".into()));
    }
    overrides.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    let mut p = DriverProfile::fitted_default().unwrap().with_overrides(&overrides).unwrap();
    // One speed for every glance: the onset tolerance is the profile's
    // stiffness's, and a slow draw would take longer.
    p.head.glance_speed_log_sd = 0.0;
    for kind in [Maneuver::LChange, Maneuver::RChange, Maneuver::LTurn, Maneuver::RTurn] {
        if let Some(spec) = p.cues.for_maneuver_mut(kind) {
            spec.sweep.bend_yaw_rad = [0.0; sim::head::params::BEND_POINTS];
        }
    }
    p
}

const FPS: f64 = 25.0;
/// The yaw must reach half the first cue's amplitude within this long
/// after the drawn onset: a damped second-order head of natural frequency
/// w gets half-way through a step in about 1.7 / w (0.29 s for the fitted
/// 5.8 rad/s); 0.15 s more leaves room for the rate limit and the sway.
fn onset_tolerance_s(profile: &DriverProfile) -> f64 {
    1.7 / profile.head.natural_frequency_rad_s + 0.15
}

fn check_glance_at_lead_time(kind: Maneuver, expect_left: bool) {
    let profile = quiet_profile(&[]);
    for seed in 0..20u64 {
        let intention = CueIntention { maneuver: kind, intention_time_s: 1.0, maneuver_start_s: 10.0 };
        let trace = simulate_inside(300, &[intention], &profile, seed);
        assert_eq!(trace.cue_onsets.len(), 1, "seed {seed}");
        let onset = trace.cue_onsets[0];
        let spec = profile.cues.for_maneuver(kind).unwrap();
        assert!(onset.lead_time_s >= spec.lead_time.min_s - 1e-9 && onset.lead_time_s <= spec.lead_time.max_s + 1e-9);
        assert!((onset.onset_s - (10.0 - onset.lead_time_s)).abs() < 1e-9);
        let first = trace
            .plan
            .fixations
            .iter()
            .find(|f| matches!(f.cause, FixationCause::Cue { .. }))
            .unwrap();
        assert!((first.start_s - onset.onset_s).abs() < 1e-9);
        let amp = first.direction.yaw_rad;
        assert_eq!(amp > 0.0, expect_left, "seed {seed}: first cue of {kind} looks the wrong way ({amp})");
        let rest = trace.head_poses[0].yaw_rad;
        let crossing = trace
            .head_poses
            .iter()
            .position(|p| (p.yaw_rad - rest) * amp.signum() > amp.abs() / 2.0)
            .unwrap();
        let t_cross = crossing as f64 / FPS;
        assert!(
            t_cross >= onset.onset_s && t_cross <= onset.onset_s + onset_tolerance_s(&profile),
            "seed {seed} {kind}: half-way at {t_cross:.2} s, drawn onset {:.2} s",
            onset.onset_s
        );
        // The tracker sees it too: its yaw (index 1) falls when the driver
        // looks left, as in the real data.
        let k = crossing + 3;
        let e0 = trace.frames[0].head_euler_rad.unwrap()[1];
        let e = trace.frames[k].head_euler_rad.unwrap()[1];
        assert_eq!(e < e0, expect_left, "seed {seed}: tracker yaw {e0} -> {e}");
    }
}

#[test]
fn lane_change_left_glances_left_at_the_lead_time() {
    check_glance_at_lead_time(Maneuver::LChange, true);
}

#[test]
fn lane_change_right_glances_right_at_the_lead_time() {
    check_glance_at_lead_time(Maneuver::RChange, false);
}

#[test]
fn left_turn_scans_from_the_left_at_the_lead_time() {
    check_glance_at_lead_time(Maneuver::LTurn, true);
}

#[test]
fn right_turn_scans_from_the_left_at_the_lead_time() {
    // Right-hand traffic: before turning right the driver checks the cross
    // traffic coming from the left first.
    check_glance_at_lead_time(Maneuver::RTurn, true);
}

#[test]
fn right_turn_also_scans_right() {
    let profile = quiet_profile(&[]);
    let it = CueIntention { maneuver: Maneuver::RTurn, intention_time_s: 0.0, maneuver_start_s: 9.0 };
    let trace = simulate_inside(250, &[it], &profile, 5);
    let rest = trace.head_poses[0].yaw_rad;
    assert!(trace.head_poses.iter().any(|p| p.yaw_rad - rest < profile.targets.cross_right.yaw_rad / 2.0));
}

#[test]
fn omitted_cues_leave_the_yaw_on_the_road() {
    for (kind, key) in [(Maneuver::LChange, "lchange"), (Maneuver::RChange, "rchange"), (Maneuver::LTurn, "lturn"), (Maneuver::RTurn, "rturn")] {
        let profile = quiet_profile(&[(&format!("cues.{key}.omit_probability"), "1")]);
        for seed in 0..10u64 {
            let it = CueIntention { maneuver: kind, intention_time_s: 1.0, maneuver_start_s: 10.0 };
            let trace = simulate_inside(300, &[it], &profile, seed);
            assert!(trace.plan.fixations.is_empty() && trace.cue_onsets.is_empty(), "{kind} seed {seed}");
            // No glance: the yaw keeps to the road, turned only by the
            // class's fitted sweep (the real mean course into the maneuver,
            // which cues or not the whole gaze follows) and the sway (sd
            // 0.015 rad). The head takes a few tenths of a second to follow
            // the sweep's start and end, so those are left out.
            let rest = trace.head_poses[0].yaw_rad - trace.plan.sweep_at(0.0);
            let settling = |t: f64| trace.plan.sweeps.iter().any(|s| (t - s.start_s).abs() < 0.6 || (t - s.end_s).abs() < 0.6);
            let max_dev = trace
                .head_poses
                .iter()
                .enumerate()
                .map(|(i, p)| (i as f64 / FPS, p))
                .filter(|(t, _)| !settling(*t))
                .map(|(t, p)| (p.yaw_rad - rest - trace.plan.sweep_at(t)).abs())
                .fold(0.0, f64::max);
            assert!(max_dev < 0.12, "{kind} seed {seed}: yaw strayed {max_dev} rad from road and sweep");
        }
    }
}

#[test]
fn cues_never_come_before_the_intention() {
    let profile = quiet_profile(&[]);
    for seed in 0..20u64 {
        // A late decision: 1.2 s before the maneuver, shorter than most lead times.
        let it = CueIntention { maneuver: Maneuver::LChange, intention_time_s: 8.8, maneuver_start_s: 10.0 };
        let trace = simulate_inside(300, &[it], &profile, seed);
        for f in &trace.plan.fixations {
            assert!(f.start_s >= 8.8 - 1e-9 && f.end_s <= 10.0 + 1e-9, "seed {seed}: {f:?}");
        }
    }
}

#[test]
fn same_seed_same_frames() {
    let profile = DriverProfile::fitted_default().unwrap();
    let its = [
        CueIntention { maneuver: Maneuver::LChange, intention_time_s: 3.0, maneuver_start_s: 8.0 },
        CueIntention { maneuver: Maneuver::RTurn, intention_time_s: 14.0, maneuver_start_s: 20.0 },
    ];
    let a = simulate_inside(750, &its, &profile, 11);
    let b = simulate_inside(750, &its, &profile, 11);
    assert_eq!(a, b);
    let c = simulate_inside(750, &its, &profile, 12);
    assert_ne!(a.frames, c.frames);
}
