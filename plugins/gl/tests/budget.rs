//! The hair pass under a small memory budget. The CPU's wide lines set up every segment of
//! a frame at once, so a frame whose segments would not fit the budget goes to the GL,
//! which streams them: the same picture as `strand_lines = "gl"`, and no error. This is
//! its own test binary because the budget is process-wide.

mod common;

use grsh_engine::budget;
use grsh_engine::glam::Vec3;
use grsh_engine::Image;
use grsh_gl::{HairInput, HairPass, HairStrands, StrandLines};

/// Whether two images hold the same bits.
fn same(a: &Image, b: &Image) -> bool {
    let bits = |i: &Image| {
        i.colour.iter().flat_map(|c| c.to_array()).chain(i.depth.iter().copied()).map(f32::to_bits).collect::<Vec<_>>()
    };
    bits(a) == bits(b)
}

#[test]
fn a_frame_past_the_budget_for_the_cpu_lines_is_drawn_by_the_gl() {
    let ctx = common::context();
    let (w, h) = (96u32, 64u32);
    let camera = common::camera(40.0);
    let background = common::sphere_image(&camera, w, h, Vec3::new(0.3, 0.0, -10.0), 2.0);
    // A lock of strands one to two pixels wide (a pixel is about 0.11 units at depth
    // 10), half-transparent so that blending order shows, in front of and behind the
    // sphere.
    let mut seed = 5u64;
    let mut rnd = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let mut s = HairStrands::new();
    for _ in 0..300 {
        let mut p = Vec3::new(4.0 * rnd(), 2.5 * rnd(), -10.0 + 3.0 * rnd());
        let colour = [0.5 + 0.4 * rnd(), 0.4, 0.3 + 0.2 * rnd(), 0.6];
        let mut pts = Vec::new();
        for _ in 0..9 {
            pts.push(p);
            p += Vec3::new(0.15 * rnd(), -0.3, 0.1 * rnd());
        }
        s.push_strand_uniform(&pts, colour);
        let r = 0.05 + 0.02 * (rnd() + 1.0);
        s.radii.extend((0..9).map(|k| r * (1.0 - k as f32 / 12.0)));
    }
    let render = |lines: StrandLines| {
        let mut pass = HairPass::new(&ctx).unwrap();
        pass.strand_lines = lines;
        let input = HairInput { camera, width: w, height: h, strands: &s, background: Some(&background) };
        pass.render(&input).unwrap_or_else(|e| panic!("{lines:?} under a budget of {}: {e}", budget::limit())).image
    };

    // Within the budget llvmpipe's frames take the CPU's lines, whose rounding differs
    // from the GL's: the comparisons below can tell the two apart.
    let (gl, cpu, auto) = (render(StrandLines::Gl), render(StrandLines::Cpu), render(StrandLines::Auto));
    let hair = (0..gl.colour.len()).filter(|&i| gl.colour[i] != background.colour[i]).count();
    assert!(hair > gl.colour.len() / 5, "the strands cover only {hair} pixels");
    assert!(!same(&gl, &cpu), "the GL's lines and the CPU's came out bit for bit the same");
    assert!(same(&auto, &cpu), "within the budget, `auto` did not draw the CPU's lines on llvmpipe");

    // The CPU's lines need a few hundred kilobytes here (a set-up segment a segment, the
    // pixels, the shading read back); the GL's framebuffer and buffers are the GL's own.
    budget::set_limit(64 << 10);
    for lines in [StrandLines::Auto, StrandLines::Cpu] {
        assert!(same(&render(lines), &gl), "{lines:?} past the budget is not the GL's picture");
    }
}
