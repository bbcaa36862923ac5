//! sim links libpython through pyo3; without its rpath the fuzz binaries
//! would look for libpython in the system directories only (see sim/build.rs).
fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
    println!("cargo:rerun-if-changed=build.rs");
}
