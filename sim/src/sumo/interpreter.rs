//! The embedded CPython and the libsumo module in it.
//!
//! pyo3 links the libpython of the interpreter it found at build time
//! (`PYO3_PYTHON`, else `python3` on `PATH`); that interpreter's own stdlib
//! is used. The project venv was made from the same `python3` by
//! `scripts/setup-venv.sh`, so its compiled wheels (libsumo, numpy) fit; we
//! check the major.minor anyway. Rather than running the venv's `python`
//! (impossible in-process), we do what `site` does for a venv: put its
//! site-packages (with its `.pth` files) first on `sys.path`, and drop the
//! base interpreter's site-packages unless the venv includes them.
//!
//! Python and libsumo are loaded once per process and stay loaded: libsumo
//! is global state in the process, and CPython cannot be re-initialised.

use std::ffi::CStr;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use pyo3::prelude::*;
use pyo3::types::PyModule;

use super::error::{one_line, SumoError};
use crate::sumo::python_env::PythonEnv;

/// The libsumo release b4c is written against; `requirements.txt` pins the
/// same (a test checks).
pub const LIBSUMO_VERSION: &str = "1.28.0";

/// libsumo's modules and exception classes, imported once.
pub(crate) struct Libsumo {
    /// The venv root it was loaded from.
    pub root: PathBuf,
    pub module: Py<PyModule>,
    pub simulation: Py<PyAny>,
    pub vehicle: Py<PyAny>,
    pub edge: Py<PyAny>,
    pub lane: Py<PyAny>,
    pub route: Py<PyAny>,
    pub fatal_error: Py<PyAny>,
    pub traci_exception: Py<PyAny>,
    /// `libsumo.INVALID_DOUBLE_VALUE`, SUMO's "not given" for doubles.
    pub invalid_double: f64,
    /// `libsumo.getVersion()[1]`, e.g. "SUMO 1.28.0".
    pub version_label: String,
    /// The calls of every frame, straight to SUMO.
    pub direct: Direct,
}

/// `_libsumo`'s C functions behind the calls b4c makes every frame.
/// `libsumo.vehicle.getPosition(id)` is a Python function that calls
/// `_libsumo.vehicle_getPosition(id, False)`; calling the latter, looked up
/// once, skips a Python frame, an argument repack and two attribute
/// lookups per call (a tenth of a run's CPU went to the Python layer).
pub(crate) struct Direct {
    pub vehicle_get_position: Py<PyAny>,
    /// Returns `("", -1.0)` with no leader (the wrapper's `None`).
    pub vehicle_get_leader: Py<PyAny>,
    pub vehicle_get_neighbors: Py<PyAny>,
    pub vehicle_get_speed_without_traci: Py<PyAny>,
    pub vehicle_get_speed: Py<PyAny>,
    pub vehicle_get_lane_change_state: Py<PyAny>,
    pub vehicle_move_to_xy: Py<PyAny>,
    pub vehicle_set_speed_factor: Py<PyAny>,
    pub vehicle_get_next_tls: Py<PyAny>,
    pub simulation_get_departed_number: Py<PyAny>,
    pub simulation_get_colliding_vehicles_number: Py<PyAny>,
}

impl Libsumo {
    /// Map a Python exception using libsumo's classes.
    pub fn error(&self, py: Python<'_>, err: &PyErr) -> SumoError {
        SumoError::from_py(
            py,
            err,
            Some((self.fatal_error.bind(py), self.traci_exception.bind(py))),
        )
    }
}

static LOADED: OnceLock<Libsumo> = OnceLock::new();
/// Serialises first loads; taken before attaching to Python, never while
/// attached, so it cannot deadlock against the GIL.
static LOADING: Mutex<()> = Mutex::new(());

/// Python code run inside the interpreter; kept as Python because it is
/// `site`'s own logic.
const ACTIVATE: &CStr = cr#"
import os, site, sys

def activate(site_packages, include_system, executable):
    if site_packages in sys.path:
        return
    # libsumo's import pulls in numpy, whose OpenBLAS starts a spinning
    # thread per core; b4c never calls BLAS from Python, and with one b4c
    # process per core (generate, suite) those threads steal the other
    # workers' CPU. Read by OpenBLAS when it loads, so set before the import.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # Embedded, sys.executable is a guess from PATH; code that spawns
    # "itself" (multiprocessing, some sumolib helpers) needs the venv's.
    if executable:
        sys.executable = executable
    if not include_system:
        base = set(site.getsitepackages())
        try:
            base.add(site.getusersitepackages())
        except Exception:
            pass
        sys.path[:] = [p for p in sys.path if p not in base]
    before = list(sys.path)
    site.addsitedir(site_packages)
    added = [p for p in sys.path if p not in before]
    sys.path[:] = added + before
"#;

/// Start Python (if needed), activate `env` and import libsumo, checking
/// its version. Idempotent for the same env.
pub(crate) fn load(env: &PythonEnv) -> Result<&'static Libsumo, SumoError> {
    if let Some(lib) = LOADED.get() {
        return same_env(lib, env);
    }
    // A poisoned lock only means another thread panicked mid-load; the
    // state it protects (LOADED) is still consistent.
    let _guard = LOADING.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(lib) = LOADED.get() {
        return same_env(lib, env);
    }
    // Signal handlers stay Rust's: pyo3 initialises without them.
    Python::initialize();
    let lib = Python::attach(|py| import(py, env))?;
    Ok(LOADED.get_or_init(|| lib))
}

fn same_env(lib: &'static Libsumo, env: &PythonEnv) -> Result<&'static Libsumo, SumoError> {
    if lib.root == env.root {
        Ok(lib)
    } else {
        Err(SumoError::EnvConflict {
            loaded: lib.root.clone(),
            requested: env.root.clone(),
        })
    }
}

fn import(py: Python<'_>, env: &PythonEnv) -> Result<Libsumo, SumoError> {
    let embedded = py.version_info();
    if let Some((major, minor)) = env.python_version {
        if (major, minor) != (u32::from(embedded.major), u32::from(embedded.minor)) {
            return Err(SumoError::PythonMismatch {
                root: env.root.clone(),
                venv: format!("{major}.{minor}"),
                embedded: format!("{}.{}", embedded.major, embedded.minor),
            });
        }
    }
    let plain = |err: PyErr| SumoError::from_py(py, &err, None);

    let helper =
        PyModule::from_code(py, ACTIVATE, c"b4c_activate.py", c"b4c_activate").map_err(plain)?;
    helper
        .getattr("activate")
        .and_then(|f| {
            let python = env.python_executable();
            let executable = python
                .is_file()
                .then(|| python.to_string_lossy().into_owned());
            f.call1((
                env.site_packages.to_string_lossy().into_owned(),
                env.include_system_site_packages,
                executable,
            ))
        })
        .map_err(plain)?;

    let import_error = |err: PyErr| SumoError::Import {
        site_packages: env.site_packages.clone(),
        message: one_line(&SumoError::from_py(py, &err, None).to_string()),
    };
    // libsumo prints notices (a pyarrow mismatch, for one) with `print` at
    // import; b4c's stdout carries JSON summaries, so they go to stderr.
    let sys = py.import("sys").map_err(plain)?;
    let stdout = sys.getattr("stdout").map_err(plain)?;
    sys.setattr("stdout", sys.getattr("stderr").map_err(plain)?).map_err(plain)?;
    let module = py.import("libsumo");
    sys.setattr("stdout", stdout).map_err(plain)?;
    let module = module.map_err(import_error)?;

    // Two version sources: the wheel's metadata and the compiled library's
    // own label; both must be the pinned release.
    let metadata: String = module
        .getattr("__version__")
        .and_then(|v| v.extract())
        .map_err(import_error)?;
    let (_api, version_label): (i32, String) = module
        .getattr("getVersion")
        .and_then(|f| f.call0())
        .and_then(|v| v.extract())
        .map_err(import_error)?;
    let label_version = version_label.trim_start_matches("SUMO ").trim();
    if metadata != LIBSUMO_VERSION || label_version != LIBSUMO_VERSION {
        return Err(SumoError::VersionMismatch {
            site_packages: env.site_packages.clone(),
            found: if metadata == label_version {
                metadata
            } else {
                format!("{metadata} ({version_label})")
            },
            expected: LIBSUMO_VERSION.into(),
        });
    }

    let attr = |name: &str| -> Result<Py<PyAny>, SumoError> {
        module
            .getattr(name)
            .map(Bound::unbind)
            .map_err(import_error)
    };
    let native = py.import("libsumo._libsumo").map_err(import_error)?;
    let c = |name: &str| -> Result<Py<PyAny>, SumoError> { native.getattr(name).map(Bound::unbind).map_err(import_error) };
    let direct = Direct {
        vehicle_get_position: c("vehicle_getPosition")?,
        vehicle_get_leader: c("vehicle_getLeader")?,
        vehicle_get_neighbors: c("vehicle_getNeighbors")?,
        vehicle_get_speed_without_traci: c("vehicle_getSpeedWithoutTraCI")?,
        vehicle_get_speed: c("vehicle_getSpeed")?,
        vehicle_get_lane_change_state: c("vehicle_getLaneChangeState")?,
        vehicle_move_to_xy: c("vehicle_moveToXY")?,
        vehicle_set_speed_factor: c("vehicle_setSpeedFactor")?,
        vehicle_get_next_tls: c("vehicle_getNextTLS")?,
        simulation_get_departed_number: c("simulation_getDepartedNumber")?,
        simulation_get_colliding_vehicles_number: c("simulation_getCollidingVehiclesNumber")?,
    };
    Ok(Libsumo {
        direct,
        root: env.root.clone(),
        simulation: attr("simulation")?,
        vehicle: attr("vehicle")?,
        edge: attr("edge")?,
        lane: attr("lane")?,
        route: attr("route")?,
        fatal_error: attr("FatalTraCIError")?,
        traci_exception: attr("TraCIException")?,
        invalid_double: module
            .getattr("INVALID_DOUBLE_VALUE")
            .and_then(|v| v.extract())
            .map_err(import_error)?,
        version_label,
        module: module.unbind(),
    })
}
