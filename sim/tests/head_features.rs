//! The synthetic inside stream goes through the one feature extractor
//! (`anticipator::features::extract`) and has the real frames' form.

use anticipator::features::{extract, FeatureLayout};
use anticipator::{Maneuver, OutsideFrame};
use sim::cabin::synthetic_episode;
use sim::driver::inside_stream;
use sim::driver::DriverProfile;
use sim::head::CueIntention;

fn quiet() -> DriverProfile {
    DriverProfile::fitted_default()
        .unwrap()
        .with_overrides(&[
            ("distraction.rate_per_min".into(), "0".into()),
            ("cues.lchange.omit_probability".into(), "0".into()),
        ])
        .unwrap()
}

fn episode(maneuver: Maneuver, seed: u64, profile: &DriverProfile) -> anticipator::Episode {
    // 150 frames ending at the maneuver start, as the real events.
    let start_frame = 149;
    let intentions = if maneuver.is_maneuver() {
        vec![CueIntention { maneuver, intention_time_s: 0.0, maneuver_start_s: start_frame as f64 / 25.0 }]
    } else {
        Vec::new()
    };
    let inside = inside_stream(150, &intentions, profile, seed);
    let outside = vec![OutsideFrame { speed_kmh: Some(100.0), ..OutsideFrame::default() }; 150];
    synthetic_episode("test", seed, maneuver, start_frame, inside, outside).unwrap()
}

/// Share of the per-frame mean horizontal motions in the outer bins
/// (|m| >= 2 px) of the window's motion histogram.
fn outer_motion(features: &[f64]) -> f64 {
    // HeadPose16: 3 pose, then the 4-bin motion histogram (L2-normalised).
    let h = &features[3..7];
    (h[0] * h[0] + h[3] * h[3]) / h.iter().map(|x| x * x).sum::<f64>()
}

#[test]
fn extractor_gives_finite_16_dim_features_with_the_glance_visible() {
    let profile = quiet();
    // Straight driving without distraction: the tracker's wobble alone
    // (real straight windows have about a fifth of their frame motions
    // beyond 2 px, and the fitted jitter gives some too).
    let mut straight = Vec::new();
    for seed in 0..5 {
        let ep = episode(Maneuver::EndAction, seed, &profile);
        straight.extend(extract(&ep, FeatureLayout::HeadPose16).iter().map(|w| outer_motion(w)));
    }
    let straight_mean = straight.iter().sum::<f64>() / straight.len() as f64;
    assert!(straight_mean < 0.3, "straight windows: outer share {straight_mean}");
    let mut glance_windows = 0;
    for seed in 0..10 {
        let ep = episode(Maneuver::LChange, seed, &profile);
        let f = extract(&ep, FeatureLayout::HeadPose16);
        assert_eq!(f.len(), 7, "150 frames give 7 windows");
        assert!(f.iter().all(|w| w.len() == 16 && w.iter().all(|x| x.is_finite())));
        // The glance moves the face well beyond the wobble in some window.
        if f.iter().any(|w| outer_motion(w) > 2.0 * straight_mean) {
            glance_windows += 1;
        }
        // The head-pose dims carry the glance: the yaw (dim 1) of some
        // window drops below the windows' median (looking left lowers it;
        // a cue up to 6 s ahead may fall in the first window already).
        let mut yaws: Vec<f64> = f.iter().map(|w| w[1]).collect();
        let min_yaw = yaws.iter().copied().fold(f64::INFINITY, f64::min);
        yaws.sort_by(f64::total_cmp);
        let median = yaws[yaws.len() / 2];
        assert!(min_yaw < median - 0.02, "seed {seed}: yaw dims {:?}", f.iter().map(|w| w[1]).collect::<Vec<_>>());
    }
    assert!(glance_windows >= 9, "only {glance_windows}/10 lane changes moved the face beyond the tracker's wobble");
}

#[test]
fn frames_have_the_real_form_and_pixel_scale() {
    let profile = DriverProfile::fitted_default().unwrap();
    let ep = episode(Maneuver::RChange, 3, &profile);
    for f in &ep.inside {
        if f.landmarks_px.is_empty() {
            assert!(f.match_prev_px.is_empty() && f.match_next_px.is_empty() && f.head_euler_rad.is_none());
            continue;
        }
        assert_eq!(f.landmarks_px.len(), 68);
        assert_eq!(f.match_prev_px, f.landmarks_px);
        assert_eq!(f.match_next_px, f.landmarks_px);
        let b = f.face_box_px.unwrap();
        let min_x = f.landmarks_px.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        assert_eq!(b[0], min_x, "the box is the landmarks' bounding box");
        assert!(f.head_euler_rad.is_some() && f.likelihood.is_some());
    }
    // At rest the face is where and as big as the real one (fitted numbers).
    let rest = &ep.inside[0];
    let b = rest.face_box_px.unwrap();
    let c = profile.camera.face_centre_px;
    assert!((b[0] + b[2] / 2.0 - c[0]).abs() < 40.0 && (b[1] + b[3] / 2.0 - c[1]).abs() < 60.0, "box {b:?}, centre {c:?}");
    assert!(b[2] > 250.0 && b[2] < 450.0, "face width {} px", b[2]);
    // The estimate's rest yaw carries a per-drive bias (fitted sd 0.16
    // rad, the spread between real drives): over drives it centres on the
    // camera's azimuth.
    let mut rest_yaws: Vec<f64> = (0..15)
        .map(|seed| episode(Maneuver::EndAction, seed, &profile))
        .filter_map(|ep| ep.inside.iter().find_map(|f| f.head_euler_rad).map(|e| e[1]))
        .collect();
    rest_yaws.sort_by(f64::total_cmp);
    let median = rest_yaws[rest_yaws.len() / 2];
    assert!((median - profile.camera.azimuth_rad).abs() < 0.1, "median rest yaw {median} over {rest_yaws:?}");
}
