//! Finds an Embree 4 shared library and tells Cargo how to link it.
//!
//! Search order (the first hit wins):
//!
//! 1. `EMBREE_DIR`: an install prefix with `lib/` (or `lib64/`) holding `libembree4.so`, or
//!    that library folder itself. When it is set but holds no library the build fails rather
//!    than silently using another Embree.
//! 2. pkg-config package `embree4`, version 4 or newer (Ubuntu 24.04 `libembree-dev`,
//!    Debian trixie `libembree4-dev`, Homebrew, Arch).
//! 3. The folder `scripts/fetch-embree.sh` fills:
//!    `${GRSH_EMBREE_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/grsh/embree-4.4.0}/lib`.
//!
//! Nothing found is a build error with instructions; there is no silent fallback and no stub.
//!
//! What it emits for the folder `DIR` it found:
//!
//! * `cargo:rustc-link-search=native=DIR` and `cargo:rustc-link-lib=dylib=embree4`: these
//!   travel with the rlib, so every binary that depends on this crate links Embree.
//! * `cargo:rustc-link-arg=-Wl,-rpath,DIR`: Cargo applies link arguments from a library's
//!   build script only to that package's own tests, examples and benches, so `cargo test -p
//!   grsh-embree` runs without `LD_LIBRARY_PATH`. It does **not** reach dependents.
//! * `cargo:libdir=DIR`: because the package says `links = "embree4"`, the build scripts of
//!   packages that depend on it *directly* see this as `DEP_EMBREE4_LIBDIR` and can emit
//!   their own `cargo:rustc-link-arg=-Wl,-rpath,$DEP_EMBREE4_LIBDIR` (the fetched library's
//!   SONAME is `libembree4-4aef3270.so.4`, which no system folder holds). Binaries built
//!   without that need `LD_LIBRARY_PATH=DIR` at run time.

use std::env;
use std::path::{Path, PathBuf};
use std::process::Command;

const NOT_FOUND: &str = "Embree 4 was not found. Run `bash scripts/fetch-embree.sh` (or install a \
     system Embree 4: Ubuntu 24.04 libembree-dev, Debian trixie libembree4-dev), or set EMBREE_DIR.";

fn main() {
    for var in [
        "EMBREE_DIR",
        "GRSH_EMBREE_DIR",
        "XDG_CACHE_HOME",
        "HOME",
        "PKG_CONFIG",
        "PKG_CONFIG_PATH",
        "PKG_CONFIG_LIBDIR",
    ] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    println!("cargo:rerun-if-changed=build.rs");

    let (dir, how) = match find() {
        Ok(found) => found,
        Err(why) => {
            // Cargo prints a failed build script's stderr; no panic backtrace in the way.
            eprintln!("\n{NOT_FOUND}\n{why}\n");
            std::process::exit(1);
        }
    };
    let dir = dir.canonicalize().unwrap_or(dir);
    let d = dir.display();
    // Rebuild when the library disappears or is replaced (e.g. the cache was deleted).
    println!("cargo:rerun-if-changed={}", dir.join(lib_file_name()).display());
    println!("cargo:rustc-link-search=native={d}");
    println!("cargo:rustc-link-lib=dylib=embree4");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{d}");
    println!("cargo:libdir={d}");
    println!("cargo:found_by={how}");
}

fn lib_file_name() -> &'static str {
    match env::var("CARGO_CFG_TARGET_OS").as_deref() {
        Ok("macos") => "libembree4.dylib",
        _ => "libembree4.so",
    }
}

fn has_lib(dir: &Path) -> bool {
    dir.join(lib_file_name()).exists()
}

/// Returns the library folder and how it was found, or what was tried.
fn find() -> Result<(PathBuf, &'static str), String> {
    let mut tried = Vec::new();

    if let Some(root) = env::var_os("EMBREE_DIR").filter(|v| !v.is_empty()) {
        let root = PathBuf::from(root);
        for dir in [root.join("lib"), root.join("lib64"), root.clone()] {
            if has_lib(&dir) {
                return Ok((dir, "EMBREE_DIR"));
            }
        }
        return Err(format!(
            "EMBREE_DIR is set to {} but neither it nor its lib/ or lib64/ holds {}.",
            root.display(),
            lib_file_name()
        ));
    }
    tried.push("EMBREE_DIR (not set)".to_string());

    match pkg_config() {
        Ok(dir) => return Ok((dir, "pkg-config")),
        Err(why) => tried.push(format!("pkg-config embree4: {why}")),
    }

    let cache = cache_dir().map(|d| d.join("lib"));
    match cache {
        Some(dir) if has_lib(&dir) => return Ok((dir, "scripts/fetch-embree.sh cache")),
        Some(dir) => tried.push(format!("{} (no {})", dir.display(), lib_file_name())),
        None => tried.push("the fetch cache (neither GRSH_EMBREE_DIR, XDG_CACHE_HOME nor HOME is set)".to_string()),
    }
    Err(format!("Looked in:\n  - {}", tried.join("\n  - ")))
}

/// The folder `scripts/fetch-embree.sh` installs into (same rules as the script).
fn cache_dir() -> Option<PathBuf> {
    let nonempty = |name: &str| env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(dir) = nonempty("GRSH_EMBREE_DIR") {
        return Some(dir);
    }
    let cache = nonempty("XDG_CACHE_HOME").or_else(|| nonempty("HOME").map(|h| h.join(".cache")))?;
    Some(cache.join("grsh").join("embree-4.4.0"))
}

fn run_pkg_config(args: &[&str]) -> Result<String, String> {
    let pkg_config = env::var("PKG_CONFIG").unwrap_or_else(|_| "pkg-config".to_string());
    let out = Command::new(&pkg_config).args(args).output().map_err(|e| format!("cannot run {pkg_config}: {e}"))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let err = stderr.lines().next().unwrap_or("").trim().to_string();
        return Err(if err.is_empty() { format!("{pkg_config} {} failed", args.join(" ")) } else { err });
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn pkg_config() -> Result<PathBuf, String> {
    let version = run_pkg_config(&["--modversion", "embree4"])?;
    let major: u32 = version.split('.').next().and_then(|m| m.parse().ok()).unwrap_or(0);
    if major < 4 {
        return Err(format!("found version {version}, need 4 or newer"));
    }
    let mut candidates = Vec::new();
    if let Ok(libdir) = run_pkg_config(&["--variable=libdir", "embree4"]) {
        if !libdir.is_empty() {
            candidates.push(PathBuf::from(libdir));
        }
    }
    if let Ok(flags) = run_pkg_config(&["--libs-only-L", "embree4"]) {
        candidates.extend(flags.split_whitespace().filter_map(|f| f.strip_prefix("-L")).map(PathBuf::from));
    }
    candidates
        .into_iter()
        .find(|d| has_lib(d))
        .ok_or_else(|| format!("version {version} is registered, but its libdir holds no {}", lib_file_name()))
}
