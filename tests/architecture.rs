//! The dependency rule, checked from `cargo metadata`: the engine depends on no other
//! crate of the workspace (and on no FFI, Lua or GL crate); every plugin, and the example
//! third-party plugin, depends on the engine alone; the Lua layer depends on the engine
//! alone, and the window module (lua/ui) on the engine and the gr module. Only the shell
//! (the root package) wires plugins together.

use std::collections::BTreeSet;
use std::process::Command;

use serde_json::Value;

#[test]
fn plugins_depend_only_on_the_engine() {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: Value = serde_json::from_slice(&out.stdout).unwrap();
    let root = meta["workspace_root"].as_str().unwrap().to_string();
    let packages = meta["packages"].as_array().unwrap();
    let members: BTreeSet<String> = packages.iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();

    let mut plugins = 0;
    for p in packages {
        let name = p["name"].as_str().unwrap();
        let dir = p["manifest_path"].as_str().unwrap().trim_start_matches(&root).trim_start_matches('/').to_string();
        let deps: Vec<(String, String)> = p["dependencies"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| (d["name"].as_str().unwrap().to_string(), d["kind"].as_str().unwrap_or("normal").to_string()))
            .collect();
        let internal: BTreeSet<&str> =
            deps.iter().filter(|(d, _)| members.contains(d)).map(|(d, _)| d.as_str()).collect();
        if dir.starts_with("engine/") {
            assert!(internal.is_empty(), "the engine must depend on no workspace crate, but uses {internal:?}");
            for forbidden in ["mlua", "gl", "glutin", "glow", "egui", "winit", "libc", "bindgen"] {
                assert!(!deps.iter().any(|(d, _)| d == forbidden), "the engine must not depend on {forbidden}");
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
            // The window module builds on the gr module's frames and images.
            assert!(
                internal.iter().all(|d| *d == "grsh-engine" || *d == "grsh-gr"),
                "{name} ({dir}) may depend on grsh-engine and grsh-gr alone among workspace crates, but uses {internal:?}"
            );
            for forbidden in ["grsh-embree", "grsh-gl", "grsh-raytracer", "grsh-hair"] {
                assert!(
                    !internal.contains(forbidden),
                    "{name} must reach plugins through the registry, not {forbidden}"
                );
            }
        }
    }
    assert!(plugins >= 3, "expected the embree, raytracer and torus plugins, found {plugins}");
}
