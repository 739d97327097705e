//! `examples/face.lua` without a display: every style renders to its own PNG, and the
//! styles look different from one another.

mod common;

use common::*;

#[test]
fn headless_face_renders_one_distinct_png_per_style() {
    let s = Scratch::new("face");
    let face = project().join("examples/face.lua");
    run_ok(s.path(), &["--quiet", face.to_str().unwrap(), "--headless"]);
    let styles = ["long", "bob", "side_part", "ponytail", "crop"];
    let pngs: Vec<Png> = styles.iter().map(|n| Png::read(&s.path().join(format!("face-{n}.png")))).collect();
    for i in 0..pngs.len() {
        for j in i + 1..pngs.len() {
            let differing = pngs[i]
                .rgb
                .chunks(3)
                .zip(pngs[j].rgb.chunks(3))
                .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 24))
                .count();
            assert!(differing > 1500, "styles {} and {} differ in only {differing} pixels", styles[i], styles[j]);
        }
    }
}

#[test]
fn a_missing_head_mesh_fails_at_start_naming_the_file() {
    // face.lua and its scene module, without the assets folder beside them.
    let s = Scratch::new("face-no-head");
    std::fs::create_dir_all(s.path().join("lib")).unwrap();
    for f in ["face.lua", "lib/face_scene.lua"] {
        std::fs::copy(project().join("examples").join(f), s.path().join(f)).unwrap();
    }
    let err = run_fail(s.path(), &["face.lua", "--headless"]);
    assert!(err.contains("head mesh") && err.contains("head.obj") && err.contains("missing"), "{err}");
    assert!(err.contains("face.lua:"), "the error should name the script line: {err}");
    let pngs = std::fs::read_dir(s.path())
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
        .count();
    assert_eq!(pngs, 0, "nothing should be rendered");
}

#[test]
fn a_display_that_is_not_there_falls_back_to_the_headless_renders() {
    let s = Scratch::new("face-bad-display");
    let face = project().join("examples/face.lua");
    let out =
        grsh().args(["--quiet", face.to_str().unwrap()]).env("DISPLAY", ":987").current_dir(s.path()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "face.lua failed with DISPLAY=:987: {err}");
    assert!(err.contains("cannot open a display") && err.contains("rendering every style"), "{err}");
    for n in ["long", "bob", "side_part", "ponytail", "crop"] {
        assert!(s.path().join(format!("face-{n}.png")).is_file(), "no face-{n}.png; stderr: {err}");
    }
}
