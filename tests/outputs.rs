//! What the physically based renderer's files hold, end to end from a script: EXR is
//! linear radiance (a scene with an analytic answer), PNG is the same image sRGB-encoded,
//! and `image:save` of a path-traced frame follows the same rule as `gr.render`.

mod common;

use common::*;
use grsh_engine::Image;

/// A diffuse sphere of albedo 0.5 under a uniform environment of radiance 0.6 and no
/// lights: every point of a convex sphere sees the whole sky over its hemisphere, so its
/// radiance is exactly albedo × 0.6 = 0.3 at any depth; rays that miss see 0.6.
fn scene(out: &str) -> String {
    format!(
        "local root = gr.node('root')\n\
         local s = gr.sphere('s')\n\
         s:set_material(gr.material({{0.5, 0.5, 0.5}}, {{0, 0, 0}}, 0))\n\
         root:add_child(s)\n\
         gr.render(root, '{out}', 48, 48, {{0, 0, 5}}, {{0, 0, -1}}, {{0, 1, 0}}, 30, {{0.6, 0.6, 0.6}}, {{}},\n\
                   {{renderer = 'path', samples = 64, seed = 3}})\n"
    )
}

fn srgb(x: f32) -> u8 {
    let x = x.clamp(0.0, 1.0);
    let e = if x <= 0.003_130_8 { 12.92 * x } else { 1.055 * x.powf(1.0 / 2.4) - 0.055 };
    (e * 255.0).round() as u8
}

#[test]
fn path_traced_exr_is_linear_radiance_and_png_is_its_srgb_encoding() {
    let scratch = Scratch::new("outputs-path");
    scratch.write("exr.lua", &scene("out.exr"));
    scratch.write("png.lua", &scene("out.png"));
    run_ok(scratch.path(), &["--quiet", "exr.lua"]);
    run_ok(scratch.path(), &["--quiet", "png.lua"]);
    let exr = Image::read(&scratch.path().join("out.exr")).unwrap();

    // The background is the environment itself, exactly.
    for (x, y) in [(0, 0), (47, 0), (0, 47), (47, 47)] {
        let c = exr.colour[exr.index(x, y)];
        assert!(
            (c - grsh_engine::glam::Vec3::splat(0.6)).abs().max_element() < 1e-6,
            "background at ({x}, {y}) is {c}"
        );
    }
    // The sphere's middle (it covers about a third of the frame's height) averages to
    // albedo × environment.
    let mut sum = 0.0f64;
    let mut n = 0;
    for y in 20..28 {
        for x in 20..28 {
            let c = exr.colour[exr.index(x, y)];
            sum += f64::from(c.x + c.y + c.z) / 3.0;
            n += 1;
        }
    }
    let mean = sum / f64::from(n);
    assert!((mean - 0.3).abs() < 0.3 * 0.02, "the sphere's radiance is {mean}, not 0.3");

    // The PNG is the same render, sRGB-encoded (so 0.6 is 203, not 153).
    let png = Png::read(&scratch.path().join("out.png"));
    let mut worst = 0i32;
    for y in 0..48 {
        for x in 0..48 {
            let c = exr.colour[exr.index(x, y)];
            let want = [srgb(c.x), srgb(c.y), srgb(c.z)];
            let got = png.pixel(x, y);
            for k in 0..3 {
                worst = worst.max((i32::from(got[k]) - i32::from(want[k])).abs());
            }
        }
    }
    assert!(worst <= 1, "the PNG differs from the sRGB encoding of the EXR by up to {worst} levels");
    assert_eq!(png.pixel(0, 0), [203, 203, 203]);

    // image:save of the same frame through gr.frame follows the same rule.
    scratch.write(
        "save.lua",
        "local root = gr.node('root')\n\
         local s = gr.sphere('s')\n\
         s:set_material(gr.material({0.5, 0.5, 0.5}, {0, 0, 0}, 0))\n\
         root:add_child(s)\n\
         local f = gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 30, {0.6, 0.6, 0.6}, {},\n\
                            {renderer = 'path', samples = 64, seed = 3})\n\
         f:render(48, 48):save('saved.png')\n",
    );
    run_ok(scratch.path(), &["--quiet", "save.lua"]);
    let saved = Png::read(&scratch.path().join("saved.png"));
    assert_eq!(saved.rgb, png.rgb, "image:save of a path-traced frame differs from gr.render's PNG of it");
}
