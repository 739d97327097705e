//! Adds Embree's library folder to the `grsh` binary's rpath.
//!
//! `grsh-embree`'s build script finds Embree 4 (system, `EMBREE_DIR`, or the copy that
//! `scripts/fetch-embree.sh` keeps in a cache folder) and publishes the folder as
//! `DEP_EMBREE4_LIBDIR`. Cargo passes link arguments only to the package whose build
//! script prints them, so each package that produces binaries linking Embree repeats this.
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_EMBREE4_LIBDIR");
    if let Ok(dir) = std::env::var("DEP_EMBREE4_LIBDIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
