//! Smooth-shaded meshes through the shell: a sphere made of flat triangles (an icosahedron
//! subdivided twice, 320 faces, written by the test) rendered by the ray tracer, the path
//! tracer and the GL preview. Faceted (no options), its shading jumps where faces meet;
//! with `{smooth = true}` (normals averaged from the faces) or with the OBJ file's own
//! `vn` normals it changes gradually across the same pixels.

mod common;

use std::fmt::Write as _;

use common::*;
use grsh::icosphere::icosphere;

/// The sphere as OBJ text; with `normals`, one `vn` per vertex (the exact sphere normal)
/// and faces as `v//vn`.
fn obj(normals: bool) -> String {
    let (v, f) = icosphere(2);
    let mut s = String::new();
    for p in &v {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    if normals {
        for p in &v {
            let _ = writeln!(s, "vn {} {} {}", p[0], p[1], p[2]);
        }
    }
    for t in &f {
        let [a, b, c] = t.map(|i| i + 1);
        if normals {
            let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    s
}

const SIZE: u32 = 160;

/// Renders the sphere, loaded as `mesh`, with every renderer, to `<tag>-rt.png`,
/// `<tag>-path.png` and `<tag>-preview.png`. One white light beside the camera and no
/// ambient: the path tracer's only emitter is then the light, so with two bounces its
/// picture is direct lighting, the same at every sample but for the pixel jitter.
fn render(s: &Scratch, tag: &str, mesh: &str) {
    let script = format!(
        "local m = gr.material({{0.8, 0.8, 0.8}}, {{0, 0, 0}}, 0)\n\
         local root = gr.node('root')\n\
         local ball = {mesh}\n\
         ball:set_material(m)\n\
         root:add_child(ball)\n\
         local cam = {{{{0, 0, 4}}, {{0, 0, -1}}, {{0, 1, 0}}, 35}}\n\
         local lights = {{gr.light({{3, 2, 4}}, {{1, 1, 1}}, {{1, 0, 0}})}}\n\
         local none = {{0, 0, 0}}\n\
         gr.render(root, '{tag}-rt.png', {SIZE}, {SIZE}, cam[1], cam[2], cam[3], cam[4], none, lights)\n\
         gr.render(root, '{tag}-path.png', {SIZE}, {SIZE}, cam[1], cam[2], cam[3], cam[4], none, lights,\n\
                   {{renderer = 'path', samples = 16, max_depth = 2, seed = 1}})\n\
         gr.preview(root, '{tag}-preview.png', {SIZE}, {SIZE}, cam[1], cam[2], cam[3], cam[4], none, lights)\n"
    );
    s.write(&format!("{tag}.lua"), &script);
    run_ok(s.path(), &["--quiet", &format!("{tag}.lua")]);
}

/// The largest difference between horizontally or vertically adjacent pixels (any
/// channel) over the sphere's middle: the disc of half its radius round the centre, where
/// the smooth shading's own gradient is gentle.
fn max_step(png: &Png) -> u8 {
    let c = png.width as i32 / 2;
    // The sphere's radius in pixels: 1 unit at distance 4 with a 35° field of view.
    let radius = (png.height as f64 / 2.0) / (17.5f64.to_radians().tan() * 15f64.sqrt());
    let r = (radius * 0.5) as i32;
    let mut worst = 0u8;
    for y in c - r..c + r {
        for x in c - r..c + r {
            let inside = |x: i32, y: i32| (x - c) * (x - c) + (y - c) * (y - c) <= r * r;
            if !inside(x, y) || !inside(x + 1, y) || !inside(x, y + 1) {
                continue;
            }
            let p = png.pixel(x as u32, y as u32);
            for q in [png.pixel(x as u32 + 1, y as u32), png.pixel(x as u32, y as u32 + 1)] {
                for (a, b) in p.iter().zip(q) {
                    worst = worst.max(a.abs_diff(b));
                }
            }
        }
    }
    worst
}

#[test]
fn smooth_meshes_shade_without_steps_at_face_edges_in_every_renderer() {
    let s = Scratch::new("smooth");
    s.write("ball.obj", &obj(false));
    s.write("ball-vn.obj", &obj(true));
    render(&s, "faceted", "gr.mesh('ball', 'ball.obj')");
    render(&s, "smooth", "gr.mesh('ball', 'ball.obj', {smooth = true})");
    render(&s, "vn", "gr.mesh('ball', 'ball-vn.obj')");
    render(&s, "forced", "gr.mesh('ball', 'ball-vn.obj', {smooth = false})");
    let mut report = String::new();
    for renderer in ["rt", "path", "preview"] {
        let step = |tag: &str| max_step(&Png::read(&s.path().join(format!("{tag}-{renderer}.png"))));
        let (faceted, smooth, vn, forced) = (step("faceted"), step("smooth"), step("vn"), step("forced"));
        let _ = writeln!(report, "{renderer}: faceted {faceted}, smooth {smooth}, vn {vn}, smooth = false {forced}");
        // Neighbouring faces of this sphere are 12–14° apart: flat shading jumps by more
        // than a tenth of the range in places, smooth shading by a few levels at most
        // (the path tracer's jittered samples add a little).
        assert!(faceted >= 12, "{renderer}: the faceted sphere should show its faces\n{report}");
        assert!(forced >= 12, "{renderer}: smooth = false should show the faces\n{report}");
        let bound = if renderer == "path" { 8 } else { 5 };
        assert!(smooth <= bound, "{renderer}: the smooth sphere has a step of {smooth}\n{report}");
        assert!(vn <= bound, "{renderer}: the OBJ's own normals should shade smoothly\n{report}");
    }
    eprintln!("{report}");
    if let Some(dir) = std::env::var_os("GRSH_TEST_SHOTS") {
        let _ = std::fs::create_dir_all(&dir);
        for f in s.files().iter().filter(|f| f.ends_with(".png")) {
            let _ = std::fs::copy(s.path().join(f), std::path::Path::new(&dir).join(f));
        }
    }
}

#[test]
fn mesh_options_are_checked() {
    let s = Scratch::new("smooth-options");
    s.write("ball.obj", &obj(false));
    for (options, expect) in [
        ("{smooth = 1}", "`smooth` is true or false"),
        ("{smoth = true}", "unknown key `smoth`"),
        ("{smooth = true, crease = 200}", "from 0 to 180 degrees"),
        ("{crease = 30}", "`smooth = true` where `crease` is given"),
        ("'smooth'", "options {smooth"),
    ] {
        s.write("bad.lua", &format!("gr.mesh('ball', 'ball.obj', {options})\n"));
        let e = run_fail(s.path(), &["--quiet", "bad.lua"]);
        assert!(e.contains(expect) && e.contains("bad.lua:1"), "{options}: {e}");
    }
    // A crease angle below the faces' 12–14° keeps them sharp; above it they are smooth.
    s.write(
        "crease.lua",
        "gr.mesh('a', 'ball.obj', {smooth = true, crease = 30})\n\
         gr.mesh('b', 'ball.obj', {smooth = true, crease = 5})\n",
    );
    run_ok(s.path(), &["--quiet", "crease.lua"]);
}
