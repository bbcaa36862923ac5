//! SUMO in-process through libsumo, imported into embedded CPython (pyo3)
//! from the project's Python environment.
//!
//! - [`Sumo`]: the running simulation (one per process) and its typed calls.
//! - [`SumoTools`]: SUMO's programs and scripts for scenario generation.
//! - [`SumoError`]: everything that can go wrong, SUMO's messages included.
//! - [`python_env`]: finding the project's Python environment (the venv
//!   holding libsumo) from what the caller read of the process.

mod bridge;
mod error;
mod interpreter;
mod preflight;
mod tools;
pub mod python_env;

pub use bridge::{Advice, Collision, JunctionFoe, JUNCTION_FOES_WITHIN_M, LonLat, Nearby, Neighbourhood, Preflight, SignalAhead, StepCounts, Sumo, VehicleSpec, XY};
pub use error::SumoError;
pub(crate) use error::one_line;
pub use interpreter::LIBSUMO_VERSION;
pub use tools::SumoTools;

/// Starts the embedded Python and imports libsumo from `env` now (it is
/// otherwise done by the first [`Sumo::start`]); returns the seconds it
/// took. For benchmarks that compare runs in one process: only the first
/// pays for the import.
pub fn preload(env: &python_env::PythonEnv) -> Result<f64, SumoError> {
    let t0 = std::time::Instant::now();
    interpreter::load(env)?;
    Ok(t0.elapsed().as_secs_f64())
}
