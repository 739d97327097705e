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
