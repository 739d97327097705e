//! The GL preview through the shell: `gr.preview` rasterises the scene with the same
//! camera arguments as `gr.render` (no back-face culling, so negative scales still
//! draw), and an A3 script that returns its root node gets a preview instead of nothing.

mod common;

use common::*;

#[test]
fn gr_preview_draws_spheres_and_negatively_scaled_meshes() {
    let s = Scratch::new("preview");
    s.write(
        "prev.lua",
        "local green = gr.material({0.2, 0.8, 0.2}, {0, 0, 0}, 0)
local root = gr.node('root')
local ball = gr.sphere('ball'); ball:set_material(green); root:add_child(ball)
-- The unit cube moved to x in [1, 2] and mirrored to x in [-2, -1]: its winding flips.
local box = gr.cube('box'); box:translate(1, -0.5, -0.5); box:scale(-1, 1, 1); root:add_child(box)
gr.preview(root, 'prev.png', 128, 96, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.3, 0.3, 0.3},
           {gr.light({2, 3, 5}, {1, 1, 1}, {1, 0, 0})})
",
    );
    run_ok(s.path(), &["--quiet", "prev.lua"]);
    let png = Png::read(&s.path().join("prev.png"));
    assert_eq!((png.width, png.height), (128, 96));
    // The sphere's centre projects to the image centre and is green.
    let c = png.pixel(64, 48);
    assert!(c[1] > c[0] + 60 && c[1] > c[2] + 60, "the sphere should be green at the centre, got {c:?}");
    // The mirrored box covers x = -1.5 (pixel column 33) at mid height: grey, not sky.
    let b = png.pixel(33, 48);
    assert!(b[0].abs_diff(b[2]) < 20 && b[0] > 60, "the mirrored box should be drawn (grey), got {b:?}");
    // Left of the box there is only background.
    let sky = png.pixel(2, 48);
    assert_ne!(sky, b);
}

#[test]
fn an_a3_script_returning_its_root_is_previewed() {
    let s = Scratch::new("a3");
    s.write(
        "puppet.lua",
        "local red = gr.material({0.8, 0.2, 0.2}, {0.1, 0.1, 0.1}, 10)
local root = gr.node('root')
local torso = gr.mesh('cube', 'torso')
torso:scale(1, 1.6, 0.6)
root:add_child(torso)
local neck = gr.joint('neck', {-30, 0, 30}, {-60, 0, 60})
neck:translate(0, 1.1, 0)
root:add_child(neck)
local head = gr.mesh('sphere', 'head')
head:scale(0.45, 0.45, 0.45)
head:set_material(red)
neck:add_child(head)
return root
",
    );
    run_ok(s.path(), &["--quiet", "--size", "200x200", "puppet.lua"]);
    let png = Png::read(&s.path().join("puppet.png"));
    assert_eq!((png.width, png.height), (200, 200));
    // The camera frames the puppet: its torso (the default grey material) is in the middle
    // of the image, where the sky beside it in the same row is bluish. (The sky is a
    // vertical gradient, so comparing pixels of different rows would pass on sky alone.)
    let mid = png.pixel(100, 120);
    let edge = png.pixel(2, 120);
    let grey = |p: [u8; 3]| p.iter().max().unwrap() - p.iter().min().unwrap() <= 6;
    assert!(grey(mid) && !grey(edge), "the torso should be grey at the middle ({mid:?}), beside the sky ({edge:?})");
    // Its head is red, a colour the sky has nowhere.
    let red = (0..png.height)
        .flat_map(|y| (0..png.width).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let [r, g, b] = png.pixel(x, y);
            r > g.saturating_add(80) && r > b.saturating_add(80)
        })
        .count();
    assert!(red > 1000, "the red head should be drawn, found {red} red pixels");
}

#[test]
fn no_usable_egl_is_a_clear_error() {
    // Point glvnd at no EGL vendor at all: the GL plugin must say what to install, and
    // grsh must fail cleanly, not crash.
    let s = Scratch::new("noegl");
    s.write(
        "prev.lua",
        "root = gr.node('root')\nroot:add_child(gr.sphere('s'))\n\
         gr.preview(root, 'p.png', 16, 16, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.3, 0.3, 0.3}, {})\n",
    );
    let out = grsh()
        .current_dir(s.path())
        .env("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/egl.json")
        .arg("prev.lua")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("prev.lua:3:") && stderr.contains("install libegl1 and libgl1-mesa-dri"), "{stderr}");
    assert_eq!(s.files(), vec!["prev.lua".to_string()], "no image may be written");
}
