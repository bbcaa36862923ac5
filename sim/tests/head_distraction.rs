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
            let (plan, _) = plan_drive(profile.gaze(), duration_s, &[], &mut Rng::new(1000 * rate as u64 + seed));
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
        .with_overrides(&[("distraction.rate_per_min".into(), "6".into()), ("targets.yaw_sd_rad".into(), "0.02".into())])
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
    let (plan, _) = plan_drive(profile.gaze(), 3600.0, &[], &mut Rng::new(4));
    assert!(plan.fixations.is_empty());
}
