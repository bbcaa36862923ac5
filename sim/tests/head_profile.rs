//! Profile files: errors name the file, line and column; a bad profile is
//! an error, never a panic.

use sim::driver::simulate_inside;
use sim::driver::DriverProfile;
use sim::head::CueIntention;

#[test]
fn the_committed_default_parses_and_says_how_it_was_made() {
    let p = DriverProfile::fitted_default().unwrap();
    assert_eq!(p.name, "fitted");
    assert!(sim::driver::profile::DEFAULT_PROFILE_TOML.starts_with("# Driver profile fitted to"));
    assert!(sim::driver::profile::DEFAULT_PROFILE_TOML.contains("b4c calibrate --params"));
}

#[test]
fn syntax_errors_name_file_line_and_column() {
    let text = "name = \"x\"\n[head]\nnatural_frequency_rad_s = = 3\n";
    let e = DriverProfile::from_toml_str(text, "drivers/bad.toml").unwrap_err();
    assert_eq!((e.origin.as_str(), e.line), ("drivers/bad.toml", 3), "{e}");
    assert!(e.column > 0);
    assert!(e.to_string().starts_with("drivers/bad.toml:3:"), "{e}");
}

#[test]
fn unknown_keys_and_wrong_types_are_located() {
    let e = DriverProfile::from_toml_str("[tracker]\nlandmark_jiter_px = 0.3\n", "p.toml").unwrap_err();
    assert_eq!(e.line, 2, "{e}");
    assert!(e.message.contains("landmark_jiter_px"), "{e}");
    let e = DriverProfile::from_toml_str("[distraction]\nrate_per_min = \"often\"\n", "p.toml").unwrap_err();
    assert_eq!(e.line, 2, "{e}");
    let e = DriverProfile::from_toml_str("[cues.lchange]\nsequence = [\"left_mirror\", \"moon\"]\n", "p.toml").unwrap_err();
    assert_eq!(e.line, 2, "{e}");
}

#[test]
fn out_of_range_values_are_located() {
    let text = "name = \"x\"\n\n[distraction]\nrate_per_min = -3.0\n";
    let e = DriverProfile::from_toml_str(text, "p.toml").unwrap_err();
    assert_eq!((e.line, e.column), (4, 1), "{e}");
    assert!(e.message.contains("rate_per_min"), "{e}");
    let text = "[cues.rchange]\nomit_probability = 1.5\n";
    let e = DriverProfile::from_toml_str(text, "p.toml").unwrap_err();
    assert_eq!(e.line, 2, "{e}");
    let text = "[cues.lturn.sweep]\nfrom_yaw_rad = 0.0\nto_yaw_rad = 0.5\nduration_s = 6.0\nbend_yaw_rad = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]\n";
    let e = DriverProfile::from_toml_str(text, "p.toml").unwrap_err();
    assert!(e.message.contains("bend_yaw_rad") && e.line == 5, "{e}");
    let text = "[cues.lturn.sweep]\nfrom_yaw_rad = 0.0\nto_yaw_rad = 0.5\nduration_s = 6.0\nbend_yaw_rad = [0.0, 0.1]\n";
    assert!(DriverProfile::from_toml_str(text, "p.toml").is_err(), "a bend of two points is not one of seven");
    let text = "[head]\nglance_speed_log_sd = -0.5\n";
    let e = DriverProfile::from_toml_str(text, "p.toml").unwrap_err();
    assert!(e.message.contains("glance_speed_log_sd") && e.line == 2, "{e}");
    let text = "[distraction]\nrate_per_min = 4.0\nintersection_rate_factor = -1.0\n";
    let e = DriverProfile::from_toml_str(text, "p.toml").unwrap_err();
    assert!(e.message.contains("intersection_rate_factor") && e.line == 3, "{e}");
}

#[test]
fn bad_overrides_are_errors() {
    let p = DriverProfile::default();
    assert!(p.with_overrides(&[("distraction.rate".into(), "2".into())]).is_err());
    assert!(p.with_overrides(&[("distraction.rate_per_min".into(), "fast".into())]).is_err());
    assert!(p.with_overrides(&[("distraction.rate_per_min".into(), "-1".into())]).is_err());
    let q = p.with_overrides(&[("cues.lchange.lead_time.mean_s".into(), "2".into())]).unwrap();
    assert_eq!(q.cues.lchange.lead_time.mean_s, 2.0);
}

/// Seeded mutations of the default profile text: each gives an error or a
/// profile, and every profile that parses simulates without a panic.
#[test]
fn mutated_profiles_never_panic() {
    let base = sim::driver::profile::DEFAULT_PROFILE_TOML.as_bytes().to_vec();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut parsed = 0;
    for round in 0..300 {
        let mut m = base.clone();
        match round % 3 {
            0 => {
                let i = (next() as usize) % m.len();
                m[i] = b"0123456789-.e=[]\"x \n"[(next() as usize) % 20];
            }
            1 => {
                let i = (next() as usize) % m.len();
                m.truncate(i);
            }
            _ => {
                // Replace a number with an extreme one.
                let text = String::from_utf8_lossy(&m).into_owned();
                let spots: Vec<usize> = text.match_indices(" = ").map(|(i, _)| i + 3).collect();
                let at = spots[(next() as usize) % spots.len()];
                let extreme = ["1e308", "-1e308", "0", "-0.0", "nan", "inf", "1e-300", "99999"][(next() as usize) % 8];
                let end = text[at..].find('\n').map_or(text.len(), |e| at + e);
                m = format!("{}{}{}", &text[..at], extreme, &text[end..]).into_bytes();
            }
        }
        let text = String::from_utf8_lossy(&m);
        if let Ok(p) = DriverProfile::from_toml_str(&text, "mutant.toml") {
            parsed += 1;
            let its = [CueIntention { maneuver: anticipator::Maneuver::LTurn, intention_time_s: 0.5, maneuver_start_s: 3.0 }];
            let trace = simulate_inside(100, &its, &p, round);
            assert_eq!(trace.frames.len(), 100);
        }
    }
    assert!(parsed > 20, "some mutants should still parse ({parsed})");
}
