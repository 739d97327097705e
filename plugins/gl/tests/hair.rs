//! The pixel-blending hair pass, on a real EGL device.

mod common;

use common::{byte, bytes, bytes_of};
use grsh_engine::glam::Vec3;
use grsh_engine::{Camera, Image};
use grsh_gl::{GlContext, HairInput, HairOutput, HairPass, HairStrands};

fn render(
    ctx: &GlContext,
    camera: Camera,
    w: u32,
    h: u32,
    strands: &HairStrands,
    bg: Option<&Image>,
    blend: bool,
) -> HairOutput {
    let mut pass = HairPass::new(ctx).unwrap();
    pass.blend = blend;
    pass.render(&HairInput { camera, width: w, height: h, strands, background: bg }).unwrap()
}

/// A horizontal strand at height `y` and depth `z` (in front of the eye at the origin),
/// wider than the view, cut into `segments` pieces.
fn horizontal(strands: &mut HairStrands, y: f32, z: f32, segments: usize, colour: [f32; 4]) {
    let pts: Vec<Vec3> = (0..=segments).map(|k| Vec3::new(-20.0 + 40.0 * k as f32 / segments as f32, y, z)).collect();
    strands.push_strand_uniform(&pts, colour);
}

#[test]
fn the_background_is_loaded_exactly_colour_and_depth() {
    let ctx = common::context();
    let cam = common::camera(40.0);
    let (w, h) = (48, 40);
    let bg = common::sphere_image(&cam, w, h, Vec3::new(0.3, -0.2, -5.0), 1.2);
    let out = render(&ctx, cam, w, h, &HairStrands::new(), Some(&bg), true);
    assert_eq!(bytes(&out.image), bytes(&bg), "colour is the background quantised to 8 bits");
    let mut finite = 0;
    for (got, want) in out.image.depth.iter().zip(&bg.depth) {
        if want.is_finite() {
            finite += 1;
            assert!((got - want).abs() <= 2e-6 * want, "depth {got} vs {want}");
        } else {
            assert_eq!(*got, f32::INFINITY);
        }
    }
    assert!(finite > 100);
}

#[test]
fn hair_behind_an_opaque_sphere_is_hidden_and_hair_in_front_is_blended() {
    let ctx = common::context();
    let cam = common::camera(40.0);
    let (w, h) = (64, 65);
    let centre = Vec3::new(0.0, 0.0, -5.0);
    let bg = common::sphere_image(&cam, w, h, centre, 1.0);
    let plain = render(&ctx, cam, w, h, &HairStrands::new(), Some(&bg), true);

    let mut behind = HairStrands::new();
    horizontal(&mut behind, 0.0, -8.0, 8, [1.0, 1.0, 1.0, 0.5]);
    let out = render(&ctx, cam, w, h, &behind, Some(&bg), true);
    let (mut sphere_pixels, mut changed_outside) = (0, 0);
    for i in 0..bg.depth.len() {
        if bg.depth[i].is_finite() {
            sphere_pixels += 1;
            assert_eq!(out.image.colour[i], plain.image.colour[i], "sphere pixel {i} changed by hair behind it");
        } else if out.image.colour[i] != plain.image.colour[i] {
            changed_outside += 1;
        }
        assert_eq!(out.image.depth[i], plain.image.depth[i], "blended hair must not write depth");
    }
    assert!(sphere_pixels > 200, "{sphere_pixels}");
    assert!(changed_outside > 20, "the strand should show beside the sphere: {changed_outside} pixels");

    let mut in_front = HairStrands::new();
    horizontal(&mut in_front, 0.0, -3.0, 8, [1.0, 1.0, 1.0, 0.5]);
    let out = render(&ctx, cam, w, h, &in_front, Some(&bg), true);
    let changed_on_sphere = (0..bg.depth.len())
        .filter(|&i| bg.depth[i].is_finite() && out.image.colour[i] != plain.image.colour[i])
        .count();
    assert!(changed_on_sphere > 10, "hair in front of the sphere must blend over it: {changed_on_sphere} pixels");
    // Blended: half-way between the sphere's colour and white, not white.
    let row = h / 2;
    let i = out.image.index(w / 2, row);
    let (under, got) = (plain.image.colour[i], out.image.colour[i]);
    let expect = under * 0.5 + Vec3::splat(0.5);
    assert!((got - expect).abs().max_element() <= 1.5 / 255.0, "{got} vs {expect}");
}

/// N white lines of alpha α over black on the same pixel row give 1 − (1 − α)^N.
///
/// Tolerance: each blend writes an 8-bit value, so each of the N steps rounds by up to
/// half a unit, and an error made at one step shrinks by (1 − α) at every later step; one
/// more unit covers the blender's own arithmetic. So
/// |got − (1 − (1 − α)^N)| ≤ (1 + ½·Σ_{k<N} (1 − α)^k) / 255 (at most 1 + N/2 units;
/// llvmpipe measured ≤ 1.6 units, at α = 0.1, N = 5).
#[test]
fn overlapping_lines_cover_a_pixel_like_independent_alpha() {
    let ctx = common::context();
    let cam = common::camera(30.0);
    // An odd height puts y = 0 through the centres of row 16: one row exactly.
    let (w, h) = (65, 33);
    let row = 16;
    for alpha in [0.1f32, 0.25, 0.5, 0.8] {
        for n in [1usize, 2, 3, 5, 8] {
            let mut strands = HairStrands::new();
            for k in 0..n {
                horizontal(&mut strands, 0.0, -10.0 - 0.1 * k as f32, 1, [1.0, 1.0, 1.0, alpha]);
            }
            let out = render(&ctx, cam, w, h, &strands, None, true);
            let expect = 1.0 - (1.0 - alpha).powi(n as i32);
            let decay: f32 = (0..n).map(|k| (1.0 - alpha).powi(k as i32)).sum();
            let tol = (1.0 + 0.5 * decay) / 255.0;
            for x in 1..w - 1 {
                let c = out.image.pixel(x, row);
                assert!(
                    (c.x - expect).abs() <= tol && c.x == c.y && c.y == c.z,
                    "alpha {alpha}, {n} lines, pixel {x}: {c} vs {expect} ± {tol}"
                );
                assert_eq!(out.image.pixel(x, row - 1), Vec3::ZERO, "the row above stays black");
                assert_eq!(out.image.pixel(x, row + 1), Vec3::ZERO, "the row below stays black");
            }
            // Without blending (NO_PIXEL_BLEND) the lines are opaque.
            let opaque = render(&ctx, cam, w, h, &strands, None, false);
            for x in 1..w - 1 {
                assert_eq!(bytes_of(opaque.image.pixel(x, row)), [255; 3], "opaque line at {x}");
            }
        }
    }
}

#[test]
fn strands_blend_back_to_front_whatever_order_they_come_in() {
    let ctx = common::context();
    let cam = common::camera(30.0);
    let (w, h) = (40, 21);
    let near = |s: &mut HairStrands| horizontal(s, 0.0, -5.0, 4, [1.0, 0.0, 0.0, 0.5]);
    let far = |s: &mut HairStrands| horizontal(s, 0.0, -10.0, 4, [0.0, 0.0, 1.0, 0.5]);
    let mut a = HairStrands::new();
    near(&mut a);
    far(&mut a);
    let mut b = HairStrands::new();
    far(&mut b);
    near(&mut b);
    let out_a = render(&ctx, cam, w, h, &a, None, true);
    let out_b = render(&ctx, cam, w, h, &b, None, true);
    assert_eq!(out_a.image, out_b.image, "the order strands are passed in must not matter");
    // Far (blue) first over black: (0, 0, ½); then near (red): (½, 0, ¼).
    let b1 = byte(0.5) as f32 / 255.0;
    let expect = [byte(0.5), 0, byte(0.5 * b1)];
    for x in 1..w - 1 {
        let got = bytes_of(out_a.image.pixel(x, h / 2));
        assert!(got.iter().zip(expect).all(|(g, e)| g.abs_diff(e) <= 1), "pixel {x}: {got:?} vs {expect:?}");
    }
}

#[test]
fn one_strand_with_segments_crossing_another_blends_per_segment() {
    // A strand that goes from behind to in front of another: only per-segment order gets
    // both halves right. Strand A runs along x at depth 8 on the left half and 4 on the
    // right; strand B (blue) at depth 6 across. Left: A (red) is behind B; right: in front.
    let ctx = common::context();
    let cam = common::camera(30.0);
    let (w, h) = (64, 21);
    let mut s = HairStrands::new();
    let a: Vec<Vec3> = [(-20.0, -8.0), (-0.5, -8.0), (0.5, -4.0), (20.0, -4.0)]
        .iter()
        .map(|&(x, z)| Vec3::new(x * -z / 10.0, 0.0, z))
        .collect();
    s.push_strand_uniform(&a, [1.0, 0.0, 0.0, 0.5]);
    horizontal(&mut s, 0.0, -6.0, 4, [0.0, 0.0, 1.0, 0.5]);
    let out = render(&ctx, cam, w, h, &s, None, true);
    let left = bytes_of(out.image.pixel(8, h / 2));
    let right = bytes_of(out.image.pixel(w - 8, h / 2));
    assert!(left[2] > left[0], "left: blue drawn last: {left:?}");
    assert!(right[0] > right[2], "right: red drawn last: {right:?}");
}

#[test]
fn opaque_lines_write_their_depth() {
    let ctx = common::context();
    let cam = common::camera(30.0);
    let (w, h) = (33, 33);
    let mut s = HairStrands::new();
    horizontal(&mut s, 0.0, -7.0, 6, [0.2, 0.6, 0.4, 0.3]);
    let out = render(&ctx, cam, w, h, &s, None, false);
    let rays = cam.rays(w, h);
    for x in 1..w - 1 {
        let d = rays.direction(x as f32 + 0.5, (h / 2) as f32 + 0.5);
        let expect = 7.0 * d.length();
        let got = out.image.depth[out.image.index(x, h / 2)];
        assert!((got - expect).abs() < 1e-4 * expect, "pixel {x}: depth {got} vs {expect}");
        assert_eq!(bytes_of(out.image.pixel(x, h / 2)), [byte(0.2), byte(0.6), byte(0.4)]);
    }
    assert_eq!(out.image.depth[0], f32::INFINITY);
}

/// Deterministic hair over a sphere, like the benchmark's but smaller.
fn scalp(n: usize) -> HairStrands {
    let mut s = HairStrands::new();
    let mut seed = 12345u64;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..n {
        let (y, phi) = (rnd(), std::f32::consts::TAU * rnd());
        let r = (1.0 - y * y).sqrt();
        let root = Vec3::new(r * phi.cos(), y, r * phi.sin() - 5.0);
        let dir = Vec3::new(r * phi.cos(), y, r * phi.sin());
        let pts: Vec<Vec3> = (0..9).map(|k| root + (dir * 0.1 - Vec3::Y * 0.05 * k as f32) * k as f32).collect();
        let cols: Vec<[f32; 4]> = (0..9).map(|k| [0.5, 0.3 + 0.05 * k as f32, 0.1, 0.4]).collect();
        s.push_strand(&pts, &cols);
    }
    s
}

#[test]
fn the_same_input_gives_a_bit_identical_image() {
    let ctx = common::context();
    let cam = common::camera(35.0);
    let (w, h) = (96, 80);
    let bg = common::sphere_image(&cam, w, h, Vec3::new(0.0, 0.0, -5.0), 1.0);
    let hair = scalp(3000);
    let mut pass = HairPass::new(&ctx).unwrap();
    let input = HairInput { camera: cam, width: w, height: h, strands: &hair, background: Some(&bg) };
    let a = pass.render(&input).unwrap();
    let b = pass.render(&input).unwrap();
    let other = common::context();
    let c = render(&other, cam, w, h, &hair, Some(&bg), true);
    assert_eq!(a.image, b.image);
    assert_eq!(a.image, c.image);
    // The sphere hides the hair behind it, which is left out: the image is the same as
    // with every segment drawn, bit for bit.
    assert!(a.timings.segments < 3000 * 8 * 9 / 10, "{} of {} segments drawn", a.timings.segments, 3000 * 8);
    let mut all = HairPass::new(&ctx).unwrap();
    all.cull_hidden = false;
    let d = all.render(&input).unwrap();
    assert_eq!(d.timings.segments, 3000 * 8);
    assert_eq!(a.image, d.image, "culling hidden segments changed the image");
    assert!(a.image != render(&ctx, cam, w, h, &HairStrands::new(), Some(&bg), true).image);
}

#[test]
fn bad_input_is_a_clear_error() {
    let ctx = common::context();
    let cam = common::camera(35.0);
    let mut pass = HairPass::new(&ctx).unwrap();
    let mut s = HairStrands::new();
    s.push_strand_uniform(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)], [1.0; 4]);
    let e = pass.render(&HairInput { camera: cam, width: 8, height: 8, strands: &s, background: None }).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    let bg = Image::try_new(4, 4).unwrap();
    let e = pass
        .render(&HairInput { camera: cam, width: 8, height: 8, strands: &HairStrands::new(), background: Some(&bg) })
        .unwrap_err();
    assert!(e.to_string().contains("4 x 4"), "{e}");
    let mut s = HairStrands::new();
    s.points.push(Vec3::ZERO);
    let e = pass.render(&HairInput { camera: cam, width: 8, height: 8, strands: &s, background: None }).unwrap_err();
    assert!(e.to_string().contains("colours"), "{e}");
}

#[test]
fn segments_the_background_hides_are_left_out_and_only_those() {
    let ctx = common::context();
    let cam = common::camera(40.0);
    let (w, h) = (64, 64);
    // A big sphere filling the middle of the view, its front at depth 3.
    let bg = common::sphere_image(&cam, w, h, Vec3::new(0.0, 0.0, -5.0), 2.0);
    let short = |strands: &mut HairStrands, x: f32, y: f32, z: f32| {
        let pts: Vec<Vec3> = (0..=4).map(|k| Vec3::new(x + 0.05 * k as f32, y, z)).collect();
        strands.push_strand_uniform(&pts, [0.8, 0.5, 0.2, 0.5]);
    };
    let mut hair = HairStrands::new();
    short(&mut hair, -0.1, 0.0, -8.0); // behind the sphere's middle: hidden
    short(&mut hair, -0.1, 0.1, -2.5); // in front of it: drawn
    short(&mut hair, -0.1, 0.0, -4.2); // inside the sphere, behind its front: hidden
    let mut pass = HairPass::new(&ctx).unwrap();
    let input = HairInput { camera: cam, width: w, height: h, strands: &hair, background: Some(&bg) };
    let out = pass.render(&input).unwrap();
    assert_eq!(out.timings.segments, 4, "only the strand in front is drawn");
    pass.cull_hidden = false;
    let all = pass.render(&input).unwrap();
    assert_eq!(all.timings.segments, 12);
    assert_eq!(out.image, all.image);
    assert!(out.image != render(&ctx, cam, w, h, &HairStrands::new(), Some(&bg), true).image, "the front strand shows");
}
