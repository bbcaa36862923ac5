//! `b4c calibrate`: fit a driver profile to the real `params` events and
//! write it as TOML (the committed `scenarios/drivers/default.toml` is one).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use sim::driver::calibrate::fit_profile;
use sim::driver::DriverProfile;

use super::features::SourceArgs;

#[derive(Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Profile to start from: what the data cannot measure is kept from it
    /// [default: the built-in profile]
    #[arg(long)]
    base: Option<PathBuf>,
    /// Where to write the fitted profile (TOML)
    #[arg(long)]
    out: PathBuf,
    /// Also write the numbers behind the fit (JSON)
    #[arg(long)]
    report: Option<PathBuf>,
}

pub fn run(a: CalibrateArgs) -> Result<ExitCode> {
    let base = match &a.base {
        Some(p) => DriverProfile::load(p)?,
        None => DriverProfile::default(),
    };
    let (episodes, failures) = super::features::load_episodes(&a.source)?;
    let (profile, report) = fit_profile(&episodes, &base)?;
    let command: Vec<String> = std::env::args().skip(1).collect();
    let header = format!(
        "# Driver profile fitted to {} real Brain4Cars events by\n#   b4c {}\n# Angles in the driver frame: yaw positive to the left, pitch positive up.\n\n",
        report.episodes,
        command.join(" ")
    );
    let text = header + &profile.to_toml()?;
    // Refuse to write what would not read back.
    DriverProfile::from_toml_str(&text, &a.out.display().to_string())?;
    std::fs::write(&a.out, &text).with_context(|| format!("cannot write {}", a.out.display()))?;
    if let Some(path) = &a.report {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "fitted on {} events ({} tracked frames): face {:.0}x{:.0} px at ({:.0}, {:.0}), rest yaw {:.3} rad, jitter {:.3} px",
        report.episodes,
        report.tracked_frames,
        report.face_width_px.median,
        report.face_height_px.median,
        report.face_centre_x_px.median,
        report.face_centre_y_px.median,
        report.rest_euler_rad[1],
        report.landmark_jitter_px
    );
    for (name, f) in [("lchange", &report.lchange), ("rchange", &report.rchange), ("lturn", &report.lturn), ("rturn", &report.rturn)] {
        println!(
            "  {name:<8} {:>3}/{:<3} with a glance, lead {:.2} s (sd {:.2}), fixation {:.2} s, peak yaw {:+.3} rad",
            f.with_glance, f.events, f.lead_time_s.mean, f.lead_time_s.sd, f.fixation_s.median, f.peak_yaw_rad.median
        );
    }
    println!(
        "  distraction {:.2}/min of road time, {:.2} s, {:.0}% left; track loss {:.2}/min frontal, {:.2}/min turned",
        report.distraction_per_min,
        report.distraction_duration_s.median,
        100.0 * report.distraction_left_share,
        report.loss_per_min,
        report.loss_turned_per_min
    );
    println!("written to {}", a.out.display());
    for f in &failures {
        eprintln!("could not read {f}");
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
