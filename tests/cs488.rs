//! Every public CS488 A4 scene of both eras renders, unmodified, to a PNG of the size it
//! asks for: run from its own folder (a scratch copy, since the fixtures are read-only)
//! and from elsewhere (the script named by path, OBJ files found beside it).

mod common;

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

/// The image is not one flat colour: geometry and a gradient background both show.
fn assert_not_flat(png: &Png, what: &str) {
    let first = png.pixel(0, 0);
    let distinct = (0..png.height)
        .step_by(7)
        .flat_map(|y| (0..png.width).step_by(7).map(move |x| (x, y)))
        .filter(|&(x, y)| png.pixel(x, y) != first)
        .count();
    assert!(distinct > 50, "{what} looks blank");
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
        assert_not_flat(&png, &format!("{folder}/{script}"));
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
