//! Links the system OpenBLAS (Debian: `libopenblas-dev`) through pkg-config, as upstream
//! `openblas-src`'s build script does with its `system` feature.
//!
//! Dynamically. clarabel asks for `static`, but with the library in a system directory the
//! upstream script (through pkg-config's `statik`) links it dynamically too: the binaries were
//! linked against `libopenblas.so.0` before this crate replaced it, and still are. The `static`
//! feature is accepted and has no effect.

fn main() {
    if let Err(e) = pkg_config::Config::new().probe("openblas") {
        panic!(
            "OpenBLAS not found through pkg-config ({e}). On Debian or Ubuntu: \
             apt-get install libopenblas-dev pkg-config (scripts/test installs both)"
        );
    }
}
