//! Run a scenario without the CLI: `cargo run -p sim --release --example
//! run_scenario -- [SCENARIO.toml] [OUT.mcap]`; prints the summary JSON.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let sc = match args.next().filter(|a| a != "-") {
        Some(p) => sim::Scenario::load(std::path::Path::new(&p))?,
        None => sim::Scenario::default_scenario(),
    };
    let out = args.next().map(PathBuf::from);
    let env = sim::python_env::find()?;
    let work_dir = std::env::var_os("B4C_WORK_DIR").map_or_else(|| std::env::temp_dir().join("b4c"), PathBuf::from);
    let output = sim::run::run(&env, &sc, &sim::run::RunOptions { work_dir, out })?;
    if let Some(path) = std::env::var_os("B4C_DUMP_FRAMES") {
        let mut text = String::new();
        for i in &output.intentions {
            text += &serde_json::to_string(i)?;
            text.push('\n');
        }
        for g in &output.maneuvers {
            text += &serde_json::to_string(g)?;
            text.push('\n');
        }
        for f in &output.frames {
            text += &serde_json::to_string(f)?;
            text.push('\n');
        }
        std::fs::write(path, text)?;
    }
    println!("{}", serde_json::to_string_pretty(&output.summary)?);
    Ok(())
}
