//! Calibration on the real `params` events (skipped without the data,
//! under `tests/common/require.rs`'s rule).

use anticipator::import::params_mat::{list_params_files, read_params_file};
use sim::driver::calibrate::fit_profile;
use sim::driver::DriverProfile;

#[path = "../../tests/common/require.rs"]
mod require;

#[test]
fn the_committed_default_is_the_fit_of_the_real_data() {
    let Some(data) = require::real_data() else { return };
    let dir = data.join("params");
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
