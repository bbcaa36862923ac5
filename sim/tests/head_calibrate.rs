//! Calibration on the real `params` events (skipped with a note when the
//! data is absent, unless B4C_REQUIRE_DATA=1).

use std::path::PathBuf;

use anticipator::import::params_mat::{list_params_files, read_params_file};
use sim::head::calibrate::fit_profile;
use sim::head::DriverProfile;

fn params_dir() -> Option<PathBuf> {
    let root = std::env::var_os("B4C_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/brain4cars"));
    let dir = root.join("params");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(std::env::var("B4C_REQUIRE_DATA").as_deref() != Ok("1"), "B4C_REQUIRE_DATA=1 but {} is missing", dir.display());
    eprintln!("skipped: {} is missing", dir.display());
    None
}

#[test]
fn the_committed_default_is_the_fit_of_the_real_data() {
    let Some(dir) = params_dir() else { return };
    let (files, _) = list_params_files(&dir).unwrap();
    let episodes: Vec<_> = files.iter().filter_map(|f| read_params_file(f).ok()).collect();
    assert_eq!(episodes.len(), 594);
    let (fitted, report) = fit_profile(&episodes, &DriverProfile::default()).unwrap();
    let committed = DriverProfile::fitted_default().unwrap();
    assert_eq!(fitted, committed, "scenarios/drivers/default.toml is stale: re-run the command at its top");
    // The data's conventions, as the tracker model assumes them.
    assert!(report.rest_euler_rad[1] > 0.2, "rest yaw {}", report.rest_euler_rad[1]);
    assert!(report.lchange.peak_yaw_rad.median > 0.2 && report.rchange.peak_yaw_rad.median < -0.2);
    assert!(report.face_width_px.median > 200.0 && report.face_width_px.median < 500.0);
}
