//! The composited hair frame through the real shell (Lua, Embree, the shadow cube, EGL
//! and llvmpipe): hair is hidden behind opaque geometry and blended in front of it, it
//! shadows what lies under it, the gallery pairs differ where they should, and the same
//! script gives the same image run to run.

mod common;

use common::*;

fn differing(a: &Png, b: &Png, threshold: u8) -> usize {
    a.rgb
        .chunks(3)
        .zip(b.rgb.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > threshold))
        .count()
}

/// A sphere at the origin seen from +z, and a tuft of hair at `z`; `with_hair` says
/// whether the hair node is in the scene.
/// The scene asks for the seed's strand shader: these checks pin its colours and its
/// linear files (the default `fibre` writes sRGB wherever it draws hair).
fn sphere_and_tuft(z: f64, with_hair: bool) -> String {
    format!(
        "red = gr.material({{0.8, 0.1, 0.1}}, {{0, 0, 0}}, 0)
root = gr.node('root')
ball = gr.sphere('ball')
ball:set_material(red)
root:add_child(ball)
tuft = gr.hair('tuft', {{centre = {{0, 0, {z}}}, radii = {{0.3, 0.3, 0.05}}, density = 500, segments = 4,
                        length = 0.4, force = {{0, 0, 0}}, collision = false, colour = {{0.1, 0.9, 0.1}}, alpha = 0.7}})
{}
gr.render(root, 'out.png', 96, 96, {{0, 0, 6}}, {{0, 0, -1}}, {{0, 1, 0}}, 30, {{0.3, 0.3, 0.3}},
          {{gr.light({{0, 0, 10}}, {{1, 1, 1}}, {{1, 0, 0}})}}, {{strand_shader = 'seed'}})
",
        if with_hair { "root:add_child(tuft)" } else { "" }
    )
}

fn render(tag: &str, script: &str) -> Png {
    let s = Scratch::new(tag);
    s.write("scene.lua", script);
    run_ok(s.path(), &["--quiet", "scene.lua"]);
    Png::read(&s.path().join("out.png"))
}

#[test]
fn hair_behind_a_sphere_is_hidden_and_in_front_is_blended() {
    let plain = render("plain", &sphere_and_tuft(-3.0, false));
    let behind = render("behind", &sphere_and_tuft(-3.0, true));
    let front = render("front", &sphere_and_tuft(1.6, true));
    // The sphere covers the middle of the image; the tuft is smaller than the sphere's
    // silhouette, so behind it the tuft must leave every sphere pixel untouched.
    let centre: Vec<(u32, u32)> = (30..66).flat_map(|y| (30..66).map(move |x| (x, y))).collect();
    for &(x, y) in &centre {
        assert_eq!(plain.pixel(x, y), behind.pixel(x, y), "hair behind the sphere changed pixel ({x}, {y})");
    }
    let changed = centre.iter().filter(|&&(x, y)| plain.pixel(x, y) != front.pixel(x, y)).count();
    assert!(changed > 200, "hair in front of the sphere changed only {changed} of its pixels");
    // Blended, not painted over: the sphere's red still shows through the green hair.
    let mixed = centre
        .iter()
        .filter(|&&(x, y)| {
            let p = front.pixel(x, y);
            p != plain.pixel(x, y) && p[0] > 40 && p[1] > 40
        })
        .count();
    assert!(mixed > 50, "only {mixed} pixels mix the hair and the sphere");
}

#[test]
fn hair_the_sphere_hides_is_left_unlit_without_changing_the_image() {
    // Fibre-shaded hair (lit on the GPU) all round the sphere, half of it behind: the
    // pipeline does not light the points the sphere hides, and the picture is the same, bit
    // for bit, as with every point lit (GRSH_NO_OCCLUSION).
    let script = "red = gr.material({0.8, 0.1, 0.1}, {0, 0, 0}, 0)
root = gr.node('root')
ball = gr.sphere('ball')
ball:set_material(red)
root:add_child(ball)
hair = gr.hair('hair', {centre = {0, 0, 0}, radii = {1, 1, 1}, density = 400, segments = 6, length = 0.6,
                        force = {0, -1, 0}, collision = true, radius = 0.004, colour = {0.5, 0.35, 0.2}})
root:add_child(hair)
gr.render(root, 'out.png', 96, 96, {0, 0, 6}, {0, 0, -1}, {0, 1, 0}, 30, {0.3, 0.3, 0.3},
          {gr.light({3, 4, 10}, {1, 1, 1}, {1, 0, 0})}, {strand_shader = 'fibre'})
";
    let s = Scratch::new("occluded");
    s.write("scene.lua", script);
    run_ok(s.path(), &["--quiet", "scene.lua"]);
    let culled = std::fs::read(s.path().join("out.png")).unwrap();
    let out =
        grsh().current_dir(s.path()).env("GRSH_NO_OCCLUSION", "1").args(["--quiet", "scene.lua"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let all = std::fs::read(s.path().join("out.png")).unwrap();
    assert!(culled == all, "leaving hidden hair unlit changed the image");
    let plain = render("occluded-plain", &script.replace("root:add_child(hair)", ""));
    let png = Png::read(&s.path().join("out.png"));
    let changed = (0..96)
        .flat_map(|y| (0..96).map(move |x| (x, y)))
        .filter(|&(x, y)| png.pixel(x, y) != plain.pixel(x, y))
        .count();
    assert!(changed > 500, "the hair shows in only {changed} pixels");
}

#[test]
fn hair_shadows_a_sphere_under_it() {
    // A canopy: a flat scalp above the sphere, its strands standing up and down, lit from
    // above and seen from the side.
    let script = |with_hair: bool| {
        format!(
            "grey = gr.material({{0.8, 0.8, 0.8}}, {{0, 0, 0}}, 0)
root = gr.node('root')
ball = gr.sphere('ball')
ball:set_material(grey)
root:add_child(ball)
canopy = gr.hair('canopy', {{centre = {{0, 2.2, 0}}, radii = {{2.5, 0.05, 2.5}}, density = 300, segments = 3,
                             length = 0.3, force = {{0, 0, 0}}, collision = false, radius = 0.01}})
{}
gr.render(root, 'out.png', 96, 96, {{0, 0.6, 7}}, {{0, -0.1, -1}}, {{0, 1, 0}}, 30, {{0.1, 0.1, 0.1}},
          {{gr.light({{0, 8, 0}}, {{1, 1, 1}}, {{1, 0, 0}})}}, {{strand_shader = 'seed'}})
",
            if with_hair { "root:add_child(canopy)" } else { "" }
        )
    };
    let lit = render("lit", &script(false));
    let shaded = render("shaded", &script(true));
    // The lit top of the sphere (rows 22..34 of its silhouette, under the canopy) is
    // darker.
    let brightness = |p: &Png| -> u64 {
        (22..34).flat_map(|y| (40..56).map(move |x| (x, y))).map(|(x, y)| p.pixel(x, y)[0] as u64).sum()
    };
    let (a, b) = (brightness(&lit), brightness(&shaded));
    assert!(b * 10 < a * 7, "the canopy's shadow should darken the sphere: {a} without hair, {b} with");
}

#[test]
fn gallery_pairs_differ_and_renders_repeat_exactly() {
    let s = Scratch::new("gallery");
    let gallery = project().join("examples/gallery");
    run_ok(s.path(), &["--quiet", gallery.join("collision.lua").to_str().unwrap()]);
    run_ok(s.path(), &["--quiet", gallery.join("blending.lua").to_str().unwrap()]);
    let read = |n: &str| Png::read(&s.path().join(n));
    let (inter, nointer) = (read("intersect.png"), read("no-intersect.png"));
    let (opaque, blended) = (read("no-pixel-blend.png"), read("pixel-blend.png"));
    let d = differing(&inter, &nointer, 24);
    assert!(d > 2000, "collision on and off differ in only {d} pixels");
    let d = differing(&opaque, &blended, 8);
    assert!(d > 2000, "blending on and off differ in only {d} pixels");
    // The same script gives the same image, byte for byte, on llvmpipe.
    let first = std::fs::read(s.path().join("pixel-blend.png")).unwrap();
    run_ok(s.path(), &["--quiet", gallery.join("blending.lua").to_str().unwrap()]);
    assert_eq!(first, std::fs::read(s.path().join("pixel-blend.png")).unwrap(), "renders differ run to run");
}
