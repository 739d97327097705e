//! `scripts/install.sh PREFIX` gives a grsh that finds its Embree and TBB in
//! PREFIX/lib/grsh, not in the building user's cache, and that another user can run.

mod common;

use std::path::Path;
use std::process::Command;

use common::Scratch;

#[test]
fn the_installed_binary_uses_its_own_libraries_and_runs_for_another_user() {
    let s = Scratch::new("install");
    let prefix = s.path().join("prefix");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("bash")
        .arg(root.join("scripts/install.sh"))
        .arg(&prefix)
        .env("GRSH_BINARY", env!("CARGO_BIN_EXE_grsh"))
        .output()
        .unwrap();
    assert!(out.status.success(), "install.sh failed: {}", String::from_utf8_lossy(&out.stderr));
    let installed = prefix.join("bin/grsh");
    let ldd = Command::new("ldd").arg(&installed).output().unwrap();
    let ldd = String::from_utf8_lossy(&ldd.stdout).into_owned();
    let embree = ldd.lines().find(|l| l.contains("libembree4")).unwrap_or_else(|| panic!("no Embree in:\n{ldd}"));
    // A system Embree (from a package) needs no copy; any other must resolve beside the binary.
    let system = embree.contains("=> /usr/") || embree.contains("=> /lib");
    if !system {
        let lib = prefix.join("lib/grsh").canonicalize().unwrap();
        let resolved = embree.split("=> ").nth(1).and_then(|r| r.split(" (").next()).unwrap_or_default();
        let resolved = Path::new(resolved.trim()).canonicalize().unwrap_or_default();
        assert!(resolved.starts_with(&lib), "Embree does not resolve in {}:\n{ldd}", lib.display());
    }
    // Without a home folder, the installed binary renders.
    s.write(
        "ball.lua",
        "root = gr.node('r') root:add_child(gr.sphere('s'))\n\
        gr.render(root, 'ball.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.2, 0.2, 0.2}, {})\n",
    );
    let out = Command::new(&installed)
        .args(["-q", "ball.lua"])
        .current_dir(s.path())
        .env("HOME", "/nonexistent")
        .env_remove("XDG_CACHE_HOME")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(s.path().join("ball.png").is_file());
    // As another user, who cannot read the building user's home (root's is 0700).
    let is_root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let runuser = Command::new("runuser").arg("--help").output().is_ok();
    if !(is_root && runuser) {
        eprintln!("skipped the other-user run: it needs root and runuser");
        return;
    }
    let out = Command::new("runuser").args(["-u", "nobody", "--"]).arg(&installed).arg("--version").output().unwrap();
    assert!(
        out.status.success(),
        "user nobody cannot run the installed grsh: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
