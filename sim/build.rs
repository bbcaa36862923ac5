//! Bake the rpath of the libpython that pyo3 links into this crate's tests,
//! examples and binaries. Without it the loader looks for
//! libpython3.X.so.1.0 in the system directories only: it fails on a machine
//! whose Python lives elsewhere (pyenv), or silently loads a different
//! 3.X build (Debian's) than the one pyo3 was configured with.
//!
//! `cargo:rustc-link-arg` from a library's build script does not reach other
//! packages' binaries: a binary crate that embeds Python through this crate
//! needs the same one-line build.rs.
fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
    println!("cargo:rerun-if-changed=build.rs");
}
