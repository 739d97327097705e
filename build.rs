//! Build-time facts for the `grsh` binary and its end-to-end tests.
//!
//! 1. Adds `$ORIGIN/../lib/grsh` and `$ORIGIN` to the rpath, then Embree's library folder. `grsh-embree`'s build script finds
//!    Embree 4 (system, `EMBREE_DIR`, or the copy that `scripts/fetch-embree.sh` keeps in a
//!    cache folder) and publishes the folder as `DEP_EMBREE4_LIBDIR`. Cargo passes link
//!    arguments only to the package whose build script prints them, so each package that
//!    produces binaries linking Embree repeats this.
//! 2. Tells the tests whether the course fixtures in `../shared/cs488` exist: they ship
//!    with the project's CI, not with a user's clone, and tests that need them report
//!    themselves ignored, by name and with the reason, where they are absent.
fn main() {
    // First the folders beside the binary: an installed grsh (`scripts/install.sh`, which
    // copies Embree and TBB to PREFIX/lib/grsh) and a copy on a cluster's shared file
    // system find their own libraries, for any user, without the building user's cache.
    // They come before the cache so that an installed binary never depends on it.
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/../lib/grsh");
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN");
    println!("cargo:rerun-if-env-changed=DEP_EMBREE4_LIBDIR");
    if let Ok(dir) = std::env::var("DEP_EMBREE4_LIBDIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo:rustc-check-cfg=cfg(has_cs488)");
    let manifest = std::path::PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let cs488 = manifest.join("../shared/cs488");
    println!("cargo:rerun-if-changed={}", cs488.display());
    if cs488.join("a4-2024").is_dir() {
        println!("cargo:rustc-cfg=has_cs488");
    }
    // Likewise the physically based references rendered by Mitsuba 3.
    println!("cargo:rustc-check-cfg=cfg(has_hair_pbr)");
    let pbr = manifest.join("../shared/reference/hair-pbr");
    println!("cargo:rerun-if-changed={}", pbr.display());
    if pbr.join("ball/reference.exr").is_file() {
        println!("cargo:rustc-cfg=has_hair_pbr");
    }
}
