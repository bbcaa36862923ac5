//! The project's Python environment (the venv holding libsumo), looked up
//! from this process: the CLI reads the variables, the simulator library
//! only decides from what it is given.

use sim::sumo::python_env::{self, EnvError, Lookup, PythonEnv};

/// `B4C_PYTHON_ENV`, `VIRTUAL_ENV` and the project's `.venv` above the
/// current or the executable's directory (see `sim::sumo::python_env`).
pub fn find() -> Result<PythonEnv, EnvError> {
    let lookup = Lookup::new(std::env::var_os("B4C_PYTHON_ENV"), std::env::var_os("VIRTUAL_ENV"), Lookup::process_dirs());
    python_env::find(&lookup)
}
