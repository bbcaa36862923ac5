//! `b4c calibrate`: fit a driver profile to the real `params` events and
//! write it as TOML (the committed `scenarios/drivers/default.toml` is one),
//! and the population of drivers around it (the committed
//! `scenarios/drivers/default.population.toml`). `--holdout-fold K` fits on
//! the events outside fold K of the drive-grouped 5-fold split, so realism
//! can be measured on drives the fit never saw.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use anticipator::Episode;
use sim::driver::calibrate::fit_profile;
use sim::driver::spread::fit_population;
use sim::driver::{DriverPopulation, DriverProfile};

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
    /// Also fit the population of drivers around the profile and write it
    /// (TOML; scenarios name it by `driver_population`)
    #[arg(long)]
    population_out: Option<PathBuf>,
    /// Fit on the drives outside fold K (1 to 5, as `b4c split --folds 5`
    /// prints them and `b4c realism --real-fold K` keeps them) of the
    /// drive-grouped split of the events with a window
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
    holdout_fold: Option<u8>,
}

/// Folds of `--holdout-fold`.
const FOLDS: usize = 5;

/// The episodes outside fold `k` (1-based) of the drive-grouped split:
/// every event of a held-out drive leaves, window-less ones too (they
/// carry only the track start).
fn outside_fold(episodes: Vec<Episode>, k: usize) -> Result<Vec<Episode>> {
    let (_, held_drives) = anticipator::realism::fold_members(&episodes, FOLDS, k)?;
    Ok(episodes.into_iter().filter(|ep| !held_drives.contains(anticipator::episode::drive_id_of(&ep.id))).collect())
}

pub fn run(a: CalibrateArgs) -> Result<ExitCode> {
    let base = match &a.base {
        Some(p) => DriverProfile::load(p)?,
        None => DriverProfile::default(),
    };
    let (episodes, failures) = super::features::load_episodes(&a.source)?;
    let all = episodes.len();
    let episodes = match a.holdout_fold {
        Some(k) => outside_fold(episodes, usize::from(k))?,
        None => episodes,
    };
    if let Some(k) = a.holdout_fold {
        println!("fold {k} of {FOLDS} held out: fitting on {} of {all} events", episodes.len());
    }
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
    use anticipator::Maneuver;
    for (name, m, f) in [
        ("lchange", &Maneuver::LChange, &report.lchange),
        ("rchange", &Maneuver::RChange, &report.rchange),
        ("lturn", &Maneuver::LTurn, &report.lturn),
        ("rturn", &Maneuver::RTurn, &report.rturn),
    ] {
        println!(
            "  {name:<8} {:>3}/{:<3} with a glance, lead {:.2} s (sd {:.2}), fixation {:.2} s, peak yaw {:+.3} rad",
            f.with_glance, f.events, f.lead_time_s.mean, f.lead_time_s.sd, f.fixation_s.median, f.peak_yaw_rad.median
        );
        if let Some(spec) = profile.cues.for_maneuver(*m) {
            let course: Vec<String> = f.yaw_course_rad.iter().map(|x| format!("{x:+.2}")).collect();
            let bend: Vec<String> = spec.sweep.bend_yaw_rad.iter().map(|x| format!("{x:+.2}")).collect();
            println!(
                "           mean yaw by window {} rad; sweep {:+.3} -> {:+.3} rad over {} s, bent by {} rad",
                course.join(" "),
                spec.sweep.from_yaw_rad,
                spec.sweep.to_yaw_rad,
                spec.sweep.duration_s,
                bend.join(" ")
            );
        }
    }
    let (real, seen) = (&report.glance_speed_px, &report.simulated_glance_speed_px);
    println!(
        "  glance speed {:.1} px a frame median, {:.1} at the 90th percentile ({:.1} and {:.1} simulated): head {:.2} rad/s, each glance's speed log sd {:.3}",
        real.median, real.p90, seen.median, seen.p90, profile.head.natural_frequency_rad_s, profile.head.glance_speed_log_sd
    );
    println!(
        "  distraction {:.2}/min of road time (x{:.2} at intersections), {:.2} s, {:.0}% left; track loss {:.2}/min frontal, {:.2}/min turned",
        report.distraction_per_min,
        report.distraction_intersection_factor,
        report.distraction_duration_s.median,
        100.0 * report.distraction_left_share,
        report.loss_per_min,
        report.loss_turned_per_min
    );
    println!("written to {}", a.out.display());
    if let Some(path) = &a.population_out {
        let (population, pop_report) = fit_population(&episodes, "fitted");
        let header = format!(
            "# Driver population fitted to {} real Brain4Cars events of {} drives by\n#   b4c {}\n# Centred on the scenario's driver_profile; each spread is a normal random\n# effect per driver with the between-drive sd of the one-way random-effects\n# (ANOVA) estimator over the drives (sim/src/driver/spread.rs), plus its\n# setup_shift for the drives recorded without the speed sensor\n# (speed_missing_share of them).\n\n",
            pop_report.events,
            pop_report.drives,
            command.join(" ")
        );
        let text = header + &population.to_toml()?;
        DriverPopulation::from_toml_str(&text, &path.display().to_string())?;
        std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
        println!("  drives without the speed sensor: {} of {} (their traits' difference from the others: 'setup')", pop_report.drives_without_speed, pop_report.drives);
        for t in &pop_report.traits {
            println!(
                "  {:<72} between drives {:.4}, within {:.4}, setup {:+.4} ({} events, {} drives)",
                t.what, t.between_sd, t.within_sd, t.setup_difference, t.events, t.drives
            );
        }
        for (class, c) in &pop_report.window_counts {
            println!("  {class:<10} events by window count 0..7: {c:?}");
        }
        println!("population written to {}", path.display());
    }
    for f in &failures {
        eprintln!("could not read {f}");
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
