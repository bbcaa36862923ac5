//! Distraction glances occur at the configured rate.

use sim::driver::DriverProfile;
use sim::head::{plan_drive, FixationCause};
use anticipator::rng::SplitMix64 as Rng;

/// 99% two-sided interval of a Poisson count with mean `mu` (normal
/// approximation; mu is in the hundreds here).
fn poisson_99(mu: f64) -> (f64, f64) {
    let half = 2.576 * mu.sqrt();
    (mu - half, mu + half)
}

#[test]
fn distraction_count_matches_the_rate_over_a_long_drive() {
    // Ten one-hour drives per rate, fixed seeds: the total count is Poisson
    // with mean rate x total road time.
    for rate in [2.0, 6.0, 12.0] {
        let profile = DriverProfile::fitted_default()
            .unwrap()
            .with_overrides(&[("distraction.rate_per_min".into(), format!("{rate}"))])
            .unwrap();
        let duration_s = 3600.0;
        let (mut n, mut mu) = (0.0, 0.0);
        for seed in 0..10u64 {
            let (plan, _) = plan_drive(profile.gaze(), duration_s, &[], &[], &mut Rng::new(1000 * rate as u64 + seed));
            n += plan.fixations.iter().filter(|f| f.cause == FixationCause::Distraction).count() as f64;
            // The rate is per minute of eyes-on-road time.
            mu += rate * plan.road_time_s(duration_s) / 60.0;
            // Glances never overlap.
            for w in plan.fixations.windows(2) {
                assert!(w[0].end_s <= w[1].start_s);
            }
        }
        let (lo, hi) = poisson_99(mu);
        assert!(n >= lo && n <= hi, "rate {rate}/min: {n} glances, expected {mu:.1} (99% {lo:.1}..{hi:.1})");
    }
}

#[test]
fn distraction_glances_show_in_the_yaw_trace() {
    let profile = DriverProfile::fitted_default()
        .unwrap()
        // One head speed for every glance: a glance drawn slow from the
        // fitted spread may turn back before it is half way, which is the
        // spread's doing, not the plan's.
        .with_overrides(&[
            ("distraction.rate_per_min".into(), "6".into()),
            ("targets.yaw_sd_rad".into(), "0.02".into()),
            ("head.glance_speed_log_sd".into(), "0".into()),
        ])
        .unwrap();
    let trace = sim::driver::simulate_inside(25 * 300, &[], &profile, 9);
    let rest = trace.head_poses[0].yaw_rad;
    // Every planned glance to a target well off the road moves the head there.
    for f in &trace.plan.fixations {
        if f.direction.yaw_rad.abs() < 0.3 || f.end_s - f.start_s < 0.4 {
            continue;
        }
        let k = ((f.end_s - 0.04) * 25.0) as usize;
        let dev = trace.head_poses[k].yaw_rad - rest;
        assert!(dev * f.direction.yaw_rad.signum() > f.direction.yaw_rad.abs() / 2.0, "{f:?}: yaw {dev}");
    }
}

#[test]
fn zero_rate_means_no_distraction() {
    let profile = DriverProfile::fitted_default()
        .unwrap()
        .with_overrides(&[("distraction.rate_per_min".into(), "0".into())])
        .unwrap();
    let (plan, _) = plan_drive(profile.gaze(), 3600.0, &[], &[], &mut Rng::new(4));
    assert!(plan.fixations.is_empty());
}

/// Road time (s) of `plan` inside `windows` over `[0, duration_s)`: the
/// windows' length less the glances' time in them.
fn road_time_in(plan: &sim::head::GazePlan, windows: &[(f64, f64)]) -> f64 {
    windows
        .iter()
        .map(|&(a, b)| {
            let away: f64 = plan.fixations.iter().map(|f| (f.end_s.min(b) - f.start_s.max(a)).max(0.0)).sum();
            b - a - away
        })
        .sum()
}

#[test]
fn near_intersections_the_rate_is_multiplied_and_elsewhere_kept() {
    let rate = 6.0;
    let with = |factor: f64| {
        DriverProfile::fitted_default()
            .unwrap()
            .with_overrides(&[
                ("distraction.rate_per_min".into(), format!("{rate}")),
                ("distraction.intersection_rate_factor".into(), format!("{factor}")),
            ])
            .unwrap()
    };
    let duration_s = 3600.0;
    // A minute near an intersection in every three.
    let windows: Vec<(f64, f64)> = (0..20).map(|k| (180.0 * k as f64 + 60.0, 180.0 * k as f64 + 120.0)).collect();
    let outside: Vec<(f64, f64)> = std::iter::once((0.0, 60.0)).chain(windows.windows(2).map(|w| (w[0].1, w[1].0))).chain([(3480.0, 3600.0)]).collect();
    let (mut n_in, mut n_out, mut mu_in, mut mu_out) = (0.0, 0.0, 0.0, 0.0);
    let p = with(3.0);
    for seed in 0..10u64 {
        let (plan, _) = plan_drive(p.gaze(), duration_s, &[], &windows, &mut Rng::new(77 + seed));
        let inside = |t: f64| windows.iter().any(|&(a, b)| t >= a && t < b);
        for f in plan.fixations.iter().filter(|f| f.cause == FixationCause::Distraction) {
            if inside(f.start_s) { n_in += 1.0 } else { n_out += 1.0 }
        }
        mu_in += 3.0 * rate * road_time_in(&plan, &windows) / 60.0;
        mu_out += rate * road_time_in(&plan, &outside) / 60.0;
    }
    for (n, mu, what) in [(n_in, mu_in, "near intersections"), (n_out, mu_out, "elsewhere")] {
        let (lo, hi) = poisson_99(mu);
        assert!(n >= lo && n <= hi, "{what}: {n} glances, expected {mu:.1} (99% {lo:.1}..{hi:.1})");
    }
    // A factor of 1, or no window, is the plan without intersections.
    let (a, _) = plan_drive(with(1.0).gaze(), duration_s, &[], &windows, &mut Rng::new(5));
    let (b, _) = plan_drive(with(1.0).gaze(), duration_s, &[], &[], &mut Rng::new(5));
    let (c, _) = plan_drive(p.gaze(), duration_s, &[], &[], &mut Rng::new(5));
    assert_eq!(a, b);
    assert_eq!(b, c);
}
