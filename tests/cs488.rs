//! Every public CS488 A4 scene of both eras renders, unmodified, to a PNG of the size it
//! asks for: run from its own folder (a scratch copy, since the fixtures are read-only)
//! and from elsewhere (the script named by path, OBJ files found beside it).

mod common;

use std::path::Path;

use common::*;

const SKIP: &str = "../shared/cs488 is absent: the course fixtures ship with the project's CI, not with clones";

/// (folder, script, image it writes, width, height)
const SCENES: &[(&str, &str, &str, u32, u32)] = &[
    ("a4-2024", "simple.lua", "simple.png", 256, 256),
    ("a4-2024", "nonhier.lua", "nonhier.png", 512, 512),
    ("a4-2024", "hier.lua", "hier.png", 256, 256),
    ("a4-2024", "macho-cows.lua", "macho-cows.png", 256, 256),
    ("a4-2015-legacy", "simple.lua", "simple.png", 256, 256),
    ("a4-2015-legacy", "nonhier.lua", "nonhier.png", 256, 256),
    ("a4-2015-legacy", "hier.lua", "hier.png", 256, 256),
];

/// The scene draws over its background: many pixels differ from what the same script
/// renders, with the same camera, when `gr.render` is handed an empty root (the sky alone).
/// The sky is a gradient, so counting colours alone would pass on an empty picture.
fn assert_draws_over_background(dir: &Path, script: &str, png: &Png, what: &str) {
    let wrapper = format!(
        "local render = gr.render\n\
         gr.render = function(_, file, ...) return render(gr.node('nothing'), 'background-' .. file, ...) end\n\
         dofile('{script}')\n"
    );
    std::fs::write(dir.join("background-only.lua"), wrapper).unwrap();
    let before: Vec<String> = list(dir);
    run_ok(dir, &["--quiet", "background-only.lua"]);
    let written: Vec<String> = list(dir).into_iter().filter(|f| !before.contains(f)).collect();
    assert_eq!(written.len(), 1, "{what}: the background-only run wrote {written:?}");
    let sky = Png::read(&dir.join(&written[0]));
    assert_eq!((sky.width, sky.height), (png.width, png.height), "{what}");
    let drawn = png
        .rgb
        .chunks(3)
        .zip(sky.rgb.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count();
    let total = (png.width * png.height) as usize;
    assert!(drawn * 50 > total, "{what} draws nothing over its background ({drawn} of {total} pixels differ from it)");
}

fn list(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()
}

#[test]
#[cfg_attr(
    not(has_cs488),
    ignore = "../shared/cs488 is absent: the course fixtures ship with the project's CI, not with clones"
)]
fn every_scene_renders_from_its_own_folder() {
    assert!(cs488().is_dir(), "{SKIP}");
    for &(folder, script, image, w, h) in SCENES {
        let scratch = Scratch::new("own");
        copy_folder(&cs488().join(folder), scratch.path());
        run_ok(scratch.path(), &["--quiet", script]);
        let png = Png::read(&scratch.path().join(image));
        assert_eq!((png.width, png.height), (w, h), "{folder}/{script}");
        assert_draws_over_background(scratch.path(), script, &png, &format!("{folder}/{script}"));
    }
}

#[test]
#[cfg_attr(
    not(has_cs488),
    ignore = "../shared/cs488 is absent: the course fixtures ship with the project's CI, not with clones"
)]
fn every_scene_renders_from_elsewhere() {
    for &(folder, script, image, w, h) in SCENES {
        let scratch = Scratch::new("elsewhere");
        let path = cs488().join(folder).join(script);
        run_ok(scratch.path(), &["--quiet", path.to_str().unwrap()]);
        let png = Png::read(&scratch.path().join(image));
        assert_eq!((png.width, png.height), (w, h), "{folder}/{script}");
        // Nothing but the image lands in the working directory: no temporary files.
        assert_eq!(scratch.files(), vec![image.to_string()]);
    }
}

/// Both eras of the same scene draw the same picture where the scenes agree: the old
/// `hier.lua` (inline meshes, post-multiplied transforms) and the new one (OBJ files,
/// pre-multiplied) differ only by floating-point noise.
#[test]
#[cfg_attr(
    not(has_cs488),
    ignore = "../shared/cs488 is absent: the course fixtures ship with the project's CI, not with clones"
)]
fn both_eras_of_hier_draw_the_same_picture() {
    let scratch = Scratch::new("hier");
    let old = cs488().join("a4-2015-legacy/hier.lua");
    let new = cs488().join("a4-2024/hier.lua");
    run_ok(scratch.path(), &["--quiet", old.to_str().unwrap()]);
    std::fs::rename(scratch.path().join("hier.png"), scratch.path().join("old.png")).unwrap();
    run_ok(scratch.path(), &["--quiet", new.to_str().unwrap()]);
    let a = Png::read(&scratch.path().join("old.png"));
    let b = Png::read(&scratch.path().join("hier.png"));
    let differing = a
        .rgb
        .chunks(3)
        .zip(b.rgb.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count();
    assert!(differing < (a.width * a.height / 200) as usize, "{differing} pixels differ between the eras' hier.lua");
    // Forcing the wrong era changes the picture, so the order really matters.
    run_ok(scratch.path(), &["--quiet", "--era", "legacy", new.to_str().unwrap()]);
    let c = Png::read(&scratch.path().join("hier.png"));
    let changed = b.rgb.chunks(3).zip(c.rgb.chunks(3)).filter(|(p, q)| p != q).count();
    assert!(changed > 1000, "forcing the legacy order on the new script should move things ({changed} pixels changed)");
}
