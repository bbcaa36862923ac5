//! The b4c binary embeds CPython through `sim` (pyo3). Bake the rpath of the
//! libpython pyo3 was configured with, so the loader does not pick another
//! build of the same version from the system directories (see sim/build.rs).
fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
    println!("cargo:rerun-if-changed=build.rs");
}
