//! Hair shadows on a plane through the real shell (Lua, Embree, the ray tracer, the
//! hybrid frame): the default deep opacity maps give fractional, smooth shadows with no
//! pattern at the map's texel frequency, while the seed's shadow cube without PCF shows
//! the comb this test is there to catch (so the check demonstrably detects it).

mod common;

use std::fmt::Write as _;

use common::*;

const W: u32 = 192;
const H: u32 = 192;
/// The camera looks straight down at the plane y = 0 from this height (below the lock,
/// so the hair itself is not in the picture), with this vertical field of view.
const EYE_Y: f64 = 6.0;
const FOV: f64 = 60.0;
/// The light above the plane and the lock between them.
const LIGHT_Y: f64 = 20.0;
const LOCK_Y: f64 = 10.0;
/// Texels on a side of the shadow maps in this test: coarse, so that a texel spans many
/// pixels and a texel-scale pattern is plain.
const RES: u32 = 64;

/// A lock in Mitsuba curve text: one sheet of straight strands 0.5 apart (about 1.6
/// texels of the maps at the lock, so that a binary map draws each strand as its own
/// staircase of texels), at 20° to the z axis (so that the staircase cannot line up with
/// the pixels), radius 0.05: it covers a fifth of the light, so the plane should get
/// exp(−0.2) of it.
fn lock() -> String {
    let (s, c) = (20f64.to_radians().sin(), 20f64.to_radians().cos());
    let mut text = String::new();
    let y = LOCK_Y;
    {
        for i in 0..12 {
            let offset = -3.0 + 0.5 * i as f64;
            for k in 0..=16 {
                let along = -3.0 + 6.0 * k as f64 / 16.0;
                let (x, z) = (offset * c + along * s, -offset * s + along * c);
                writeln!(text, "{x} {y} {z} 0.05").unwrap();
            }
            text.push('\n');
        }
    }
    text
}

fn scene(with_hair: bool, options: &str) -> String {
    format!(
        "grey = gr.material({{0.8, 0.8, 0.8}}, {{0, 0, 0}}, 0)
root = gr.node('root')
plane = gr.mesh('plane', {{{{-10, 0, 10}}, {{10, 0, 10}}, {{10, 0, -10}}, {{-10, 0, -10}}}}, {{{{0, 1, 2, 3}}}})
plane:set_material(grey)
root:add_child(plane)
{}
gr.render(root, 'out.png', {W}, {H}, {{0, {EYE_Y}, 0}}, {{0, -1, 0}}, {{0, 0, -1}}, {FOV}, {{0, 0, 0}},
          {{gr.light({{0, {LIGHT_Y}, 0}}, {{1, 1, 1}}, {{1, 0, 0}})}}, {{{options}}})
",
        if with_hair { "root:add_child(gr.curves('lock', 'lock.txt'))" } else { "" }
    )
}

fn render(tag: &str, with_hair: bool, options: &str) -> Png {
    let s = Scratch::new(tag);
    s.write("lock.txt", &lock());
    s.write("scene.lua", &scene(with_hair, options));
    run_ok(s.path(), &["--quiet", "scene.lua"]);
    let png = Png::read(&s.path().join("out.png"));
    if let Ok(dir) = std::env::var("GRSH_TEST_PICTURES") {
        Png::write(&std::path::Path::new(&dir).join(format!("{tag}.png")), png.width, png.height, &png.rgb);
    }
    png
}

/// The middle of the image, inside the lock's shadow: rows and columns 40..152.
const REGION: std::ops::Range<u32> = 40..152;

/// The amplitude (8-bit levels per pixel) of the component at `frequency` (cycles per
/// pixel) of the mean absolute difference between neighbouring rows, and the same for
/// columns, the larger of the two. A binary map's shadow changes only where a texel
/// boundary passes, so these differences spike once per texel and the component at the
/// texel frequency is about their mean; a filtered shadow changes a little everywhere.
fn texel_frequency_amplitude(p: &Png, frequency: f64) -> f64 {
    let value = |x: u32, y: u32| f64::from(p.pixel(x, y)[0]);
    let amplitude = |d: &[f64]| {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, v) in d.iter().enumerate() {
            let phase = 2.0 * std::f64::consts::PI * frequency * i as f64;
            re += v * phase.cos();
            im += v * phase.sin();
        }
        2.0 * (re * re + im * im).sqrt() / d.len() as f64
    };
    let n = REGION.len() as f64;
    let rows: Vec<f64> = REGION
        .take(REGION.len() - 1)
        .map(|y| REGION.map(|x| (value(x, y + 1) - value(x, y)).abs()).sum::<f64>() / n)
        .collect();
    let cols: Vec<f64> = REGION
        .take(REGION.len() - 1)
        .map(|x| REGION.map(|y| (value(x + 1, y) - value(x, y)).abs()).sum::<f64>() / n)
        .collect();
    amplitude(&rows).max(amplitude(&cols))
}

/// Pixels per texel on the plane: a texel of the face looking down spans 2·d/RES at
/// distance d from the light, and the camera sees H pixels over 2·h·tan(fov/2).
fn texel_pixels() -> f64 {
    let texel = 2.0 * LIGHT_Y / f64::from(RES);
    let pixels_per_unit = f64::from(H) / (2.0 * EYE_Y * (FOV.to_radians() / 2.0).tan());
    texel * pixels_per_unit
}

fn mean(p: &Png) -> f64 {
    let n = (REGION.len() * REGION.len()) as f64;
    REGION.flat_map(|y| REGION.map(move |x| (x, y))).map(|(x, y)| f64::from(p.pixel(x, y)[0])).sum::<f64>() / n
}

#[test]
fn deep_opacity_shadows_are_fractional_and_show_no_comb_where_the_shadow_cube_does() {
    let frequency = 1.0 / texel_pixels();
    let lit = render("lit", false, "");
    // The seed's strand shader: these frames measure the shadow on the plane, and the
    // fibre default would write them sRGB-encoded (its pixels are radiance) where the
    // frame without hair stays linear.
    let deep = render("deep", true, &format!("resolution = {RES}, strand_shader = 'seed'"));
    let cube = render(
        "cube",
        true,
        &format!("shadows = 'shadow-cube', pcf = false, resolution = {RES}, strand_shader = 'seed'"),
    );
    let (l, d, c) = (mean(&lit), mean(&deep), mean(&cube));
    // The default is the deep opacity maps: the lock lets exp(−0.2) of the light through
    // on average, where the binary cube blocks most of it.
    assert!(l > 150.0, "the plane should be lit without hair: {l}");
    let expected = (-0.2f64).exp();
    assert!((d / l - expected).abs() < 0.05, "deep opacity lets {d} of {l} through, not about {expected} of it");
    assert!(c < 0.5 * l, "the shadow cube should block most of the light: {c} of {l}");
    let (a_deep, a_cube, a_lit) = (
        texel_frequency_amplitude(&deep, frequency),
        texel_frequency_amplitude(&cube, frequency),
        texel_frequency_amplitude(&lit, frequency),
    );
    eprintln!(
        "texel period {:.1} px; amplitude at the texel frequency: lit {a_lit:.3}, deep opacity {a_deep:.3}, \
         shadow cube without pcf {a_cube:.3}; means {l:.1} {d:.1} {c:.1}",
        texel_pixels()
    );
    assert!(a_cube > 3.0, "the check should see the shadow cube's comb (amplitude {a_cube:.3})");
    assert!(a_deep < 0.75, "deep opacity shows a pattern at the texel frequency (amplitude {a_deep:.3})");
    assert!(a_cube > 5.0 * a_deep, "deep opacity {a_deep:.3} against the cube's {a_cube:.3}");
}

#[test]
fn the_presets_shadow_hair_with_deep_opacity_and_the_shadow_cube_stays_selectable() {
    let out = grsh().arg("--plugins").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("deep-opacity") && text.contains("shadow-cube"), "{text}");
    for preset in ["hybrid", "hair-lighting"] {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{preset}:")))
            .unwrap_or_else(|| panic!("{text}"));
        assert!(line.contains("shadows deep-opacity"), "{preset}: {line}");
    }
    // A deep-opacity key with the shadow cube chosen is an error naming the valid keys.
    let s = Scratch::new("keys");
    s.write("lock.txt", &lock());
    s.write("scene.lua", &scene(true, "shadows = 'shadow-cube', layers = 3"));
    let e = run_fail(s.path(), &["--quiet", "scene.lua"]);
    assert!(e.contains("layers") && e.contains("pcf"), "{e}");
}
