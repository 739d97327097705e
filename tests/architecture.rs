//! What ARCHITECTURE.md's invariants claim, checked.
//!
//! - The dependency rule, from `cargo metadata`: the engine depends on no other crate of
//!   the workspace (and on no FFI, Lua or GL crate); every plugin, and the example
//!   third-party plugin, depends on the engine alone; the gr module on the engine alone,
//!   and the window module (lua/ui) on the engine and the gr module. Only the shell (the
//!   root package and the example binary) wires plugins together.
//! - lua/gr and lua/ui name no plugin: their sources mention no plugin crate and no stage
//!   that plugins register, but the presets that gr starts frames from.
//! - GL and EGL are called only in plugins/gl (headless) and in lua/ui's `app.rs` (the
//!   window's own context and painter), and only those two crates depend on GL crates.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The workspace's packages as `cargo metadata` describes them.
fn packages() -> (String, Vec<Value>) {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: Value = serde_json::from_slice(&out.stdout).unwrap();
    let root = meta["workspace_root"].as_str().unwrap().to_string();
    (root, meta["packages"].as_array().unwrap().clone())
}

/// A package's folder relative to the workspace root, with a trailing `/` ("" for the root).
fn folder(root: &str, p: &Value) -> String {
    let manifest = p["manifest_path"].as_str().unwrap().trim_start_matches(root).trim_start_matches('/');
    manifest.trim_end_matches("Cargo.toml").to_string()
}

fn dependency_names(p: &Value) -> Vec<String> {
    p["dependencies"].as_array().unwrap().iter().map(|d| d["name"].as_str().unwrap().to_string()).collect()
}

#[test]
fn plugins_depend_only_on_the_engine() {
    let (root, packages) = packages();
    let members: BTreeSet<String> = packages.iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();

    let mut plugins = 0;
    for p in &packages {
        let name = p["name"].as_str().unwrap();
        let dir = folder(&root, p);
        let deps = dependency_names(p);
        let internal: BTreeSet<&str> = deps.iter().filter(|d| members.contains(*d)).map(|d| d.as_str()).collect();
        if dir.starts_with("engine/") {
            assert!(internal.is_empty(), "the engine must depend on no workspace crate, but uses {internal:?}");
            for forbidden in ["mlua", "gl", "glutin", "glow", "egui", "winit", "libc", "bindgen"] {
                assert!(!deps.iter().any(|d| d == forbidden), "the engine must not depend on {forbidden}");
            }
        } else if dir.starts_with("plugins/") || dir.starts_with("examples/torus-plugin/") || dir.starts_with("lua/gr/")
        {
            assert!(
                internal.iter().all(|d| *d == "grsh-engine"),
                "{name} ({dir}) may depend on grsh-engine alone among workspace crates, but uses {internal:?}"
            );
            assert!(internal.contains("grsh-engine"), "{name} should build on grsh-engine");
            if !dir.starts_with("lua/") {
                plugins += 1;
            }
        } else if dir.starts_with("lua/ui/") {
            // The window module builds on the gr module's frames and images, and reaches
            // plugins only through the registry that gr hands it.
            assert!(
                internal.iter().all(|d| *d == "grsh-engine" || *d == "grsh-gr"),
                "{name} ({dir}) may depend on grsh-engine and grsh-gr alone among workspace crates, but uses {internal:?}"
            );
        } else {
            // Everything else is a shell; a new kind of crate must say where it belongs.
            assert!(
                dir.is_empty() || dir.starts_with("examples/torus-grsh/"),
                "{name} ({dir}) is in no layer that ARCHITECTURE.md names; add it there and here"
            );
        }
    }
    assert!(plugins >= 3, "expected the embree, raytracer and torus plugins, found {plugins}");
}

/// Every `.rs` file below `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = e.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The code of a Rust file without its comments, and its string literals, so that what a
/// file says about other crates in its docs does not count as naming them.
fn code_and_strings(text: &str) -> (String, Vec<String>) {
    let b = text.as_bytes();
    let (mut code, mut strings) = (String::new(), Vec::new());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'"' => {
                let start = i + 1;
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    i += if b[i] == b'\\' { 2 } else { 1 };
                }
                strings.push(text[start..i.min(b.len())].to_string());
                code.push_str("\"\"");
                i += 1;
            }
            // A character literal ('"' or '\''), not a lifetime.
            b'\'' if b.get(i + 2) == Some(&b'\'') => {
                code.push_str("' '");
                i += 3;
            }
            b'\'' if b.get(i + 1) == Some(&b'\\') => {
                i += 2;
                while i < b.len() && b[i] != b'\'' {
                    i += 1;
                }
                code.push_str("' '");
                i += 1;
            }
            _ => {
                let c = text[i..].chars().next().unwrap();
                code.push(c);
                i += c.len_utf8();
            }
        }
    }
    (code, strings)
}

/// Whether `code` uses the path `name::` (not as the end of a longer name, so
/// `grsh_gl::` does not count as `gl::`).
fn uses_path(code: &str, name: &str) -> bool {
    let pat = format!("{name}::");
    code.match_indices(&pat)
        .any(|(i, _)| !code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':'))
}

/// The names of the frame's stages that plugins register: renderers, accelerators, shadow
/// providers, strand shaders and compositors. (Collider factories and primitives are named
/// by scripts, so their names, `mesh` among them, are the script's vocabulary.)
fn stage_names() -> BTreeSet<String> {
    let r = grsh::default_registry().unwrap();
    let mut names = BTreeSet::new();
    names.extend(r.renderers().map(|(s, _)| s.name().to_string()));
    names.extend(r.accelerators().map(|(s, _)| s.name().to_string()));
    names.extend(r.shadow_providers().map(|(s, _)| s.name().to_string()));
    names.extend(r.strand_shaders().map(|(s, _)| s.name().to_string()));
    names.extend(r.strand_compositors().map(|(s, _)| s.name().to_string()));
    names
}

#[test]
fn the_lua_layers_name_no_plugin_or_stage() {
    let (root, packages) = packages();
    let plugin_crates: Vec<String> = packages
        .iter()
        .filter(|p| {
            let dir = folder(&root, p);
            dir.starts_with("plugins/") || dir.starts_with("examples/torus-plugin/")
        })
        .map(|p| p["name"].as_str().unwrap().replace('-', "_"))
        .collect();
    assert!(plugin_crates.iter().any(|c| c == "grsh_gl"), "found the plugins {plugin_crates:?}");
    // The presets gr starts frames from (`FrameMode::preset`) are the engine's frame
    // vocabulary, not a plugin's.
    let presets = ["preview", "hair-lighting", "hybrid"];
    // Words that are also Lua's own: `package.path` is not the path tracer.
    let lua_words = ["path"];
    let stages = stage_names();
    assert!(stages.contains("shadow-cube") && stages.contains("gl-hair"), "found the stages {stages:?}");

    let mut files = 0;
    for layer in ["lua/gr/src", "lua/ui/src"] {
        for file in rust_files(&Path::new(&root).join(layer)) {
            files += 1;
            let text = std::fs::read_to_string(&file).unwrap();
            let (code, strings) = code_and_strings(&text);
            let shown = file.strip_prefix(&root).unwrap().display().to_string();
            for c in &plugin_crates {
                assert!(!code.contains(c.as_str()), "{shown} names the plugin crate {c}");
            }
            for s in &strings {
                assert!(
                    !stages.contains(s) || presets.contains(&s.as_str()) || lua_words.contains(&s.as_str()),
                    "{shown} names the stage \"{s}\": the lua layers choose stages through presets and options"
                );
            }
        }
    }
    assert!(files >= 10, "read only {files} files of lua/gr and lua/ui");
}

#[test]
fn gl_and_egl_are_called_only_where_architecture_md_says() {
    let (root, packages) = packages();
    let gl_crates = ["gl", "glow", "glutin", "glutin-winit", "egui_glow", "khronos-egl"];
    for p in &packages {
        let dir = folder(&root, p);
        if dir == "plugins/gl/" || dir == "lua/ui/" {
            continue;
        }
        for d in dependency_names(p) {
            assert!(!gl_crates.contains(&d.as_str()), "{dir} depends on {d}: GL lives in plugins/gl and lua/ui");
        }
    }
    let allowed = |f: &Path| f.starts_with(Path::new(&root).join("plugins/gl")) || f.ends_with("lua/ui/src/app.rs");
    let paths = ["gl", "glow", "glutin", "glutin_winit", "egui_glow", "khronos_egl"];
    let mut files = 0;
    for dir in ["engine", "plugins", "lua", "src", "examples"] {
        for file in rust_files(&Path::new(&root).join(dir)) {
            if allowed(&file) {
                continue;
            }
            files += 1;
            let (code, _) = code_and_strings(&std::fs::read_to_string(&file).unwrap());
            let shown = file.strip_prefix(&root).unwrap().display().to_string();
            for name in paths {
                assert!(
                    !uses_path(&code, name),
                    "{shown} uses {name}::, but GL and EGL belong in plugins/gl and lua/ui/src/app.rs"
                );
            }
        }
    }
    assert!(files >= 30, "read only {files} files");
}

/// The checks above would see what they look for.
#[test]
fn the_source_checks_see_what_they_look_for() {
    let (code, strings) =
        code_and_strings("// gl::Finish()\nlet c = '\"'; let s = \"shadow-cube\"; grsh_gl::X; gl::Y;");
    assert_eq!(strings, vec!["shadow-cube".to_string()]);
    assert!(uses_path(&code, "gl"), "{code}");
    assert!(!uses_path("grsh_gl::X; egui_glow::Z", "gl"));
    assert!(!uses_path(&code_and_strings("// gl::Finish()").0, "gl"));
}
