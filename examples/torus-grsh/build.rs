//! Puts Embree's library folder on this binary's rpath (the same two lines as grsh's own
//! build.rs: Cargo hands link arguments only to the package whose build script prints
//! them, and `DEP_EMBREE4_LIBDIR` only to direct dependents of `grsh-embree`).
fn main() {
    if let Ok(dir) = std::env::var("DEP_EMBREE4_LIBDIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
