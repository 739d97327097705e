//! `examples/face.lua` without a display: every style renders to its own PNG, and the
//! styles look different from one another; the ponytail has a tail and a tie.

mod common;

use common::*;

/// The demo's styles, in its Style menu's order, and the seed's, kept as `seed_*`.
const STYLES: [&str; 6] = ["long", "wavy", "curly", "bob", "ponytail", "crop"];
const SEED_STYLES: [&str; 5] = ["seed_long", "seed_bob", "seed_side_part", "seed_ponytail", "seed_crop"];

#[test]
fn headless_face_renders_one_distinct_png_per_style() {
    let s = Scratch::new("face");
    let face = project().join("examples/face.lua");
    // --seed-styles adds the seed's five styles after the demo's six.
    run_ok(s.path(), &["--quiet", face.to_str().unwrap(), "--headless", "--seed-styles"]);
    let styles = STYLES.iter().chain(SEED_STYLES.iter()).collect::<Vec<_>>();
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
    for n in STYLES {
        assert!(s.path().join(format!("face-{n}.png")).is_file(), "no face-{n}.png; stderr: {err}");
    }
    // Without --seed-styles the seed's styles are not rendered.
    assert!(!s.path().join("face-seed_bob.png").exists(), "face-seed_bob.png without --seed-styles");
}

#[test]
fn every_demo_style_grows_a_full_head_of_hair_and_the_ponytail_has_a_tail_and_a_tie() {
    // Each style's hair node, and what face.grow returns beside it.
    let s = Scratch::new("face-styles");
    let script = s.path().join("styles.lua");
    std::fs::write(
        &script,
        format!(
            "package.path = '{}/examples/lib/?.lua;' .. package.path\n\
             local face = require('face_scene')\n\
             for _, name in ipairs(face.style_names) do\n\
               local hair, parts = face.grow(name)\n\
               local st = hair:stats()\n\
               local names = {{}}\n\
               for _, p in ipairs(parts) do names[#names + 1] = p:name() end\n\
               print(('%s %d %d %s'):format(name, st.strands, st.follicles, table.concat(names, ',')))\n\
             end\n",
            project().display()
        ),
    )
    .unwrap();
    let out = String::from_utf8_lossy(&run_ok(s.path(), &["--quiet", script.to_str().unwrap()]).stdout).to_string();
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), STYLES.len(), "{out}");
    for (line, name) in lines.iter().zip(STYLES) {
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(words[0], name, "{out}");
        let strands: u64 = words[1].parse().unwrap();
        // The demo's density over the hairline's part of the head mesh: tens of thousands.
        assert!(strands > 20_000, "{name}: only {strands} strands: {out}");
        let parts = words.get(3).copied().unwrap_or("");
        if name == "ponytail" {
            assert_eq!(parts, "tail,tie", "{out}");
        } else {
            assert_eq!(parts, "", "{name} should be one hair node: {out}");
        }
    }
}
