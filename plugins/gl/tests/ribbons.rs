//! Strands with width: anti-aliased ribbons (coverage of sub-pixel strands, no stair
//! steps on a tilted edge) and the `fibre` model run on the GPU against its CPU half.

mod common;

use grsh_engine::fibre::FibreParams;
use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::{
    transmittance_byte, GpuStrandShading, HairMaterial, LightSample, PointLight, StrandPoint, StrandShader,
};
use grsh_gl::{FibreShader, GlContext, HairInput, HairOutput, HairPass, HairStrands, StrandLines};

const W: u32 = 65;
const H: u32 = 41;
const FOV: f64 = 30.0;
const DEPTH: f32 = 10.0;

fn render(ctx: &GlContext, strands: &HairStrands) -> HairOutput {
    let mut pass = HairPass::new(ctx).unwrap();
    pass.render(&HairInput { camera: common::camera(FOV), width: W, height: H, strands, background: None }).unwrap()
}

/// World units per pixel at the strands' depth.
fn unit_per_pixel() -> f32 {
    2.0 * DEPTH * (FOV as f32 / 2.0).to_radians().tan() / H as f32
}

/// A white strand `width` pixels wide from (x0, y0) to (x1, y1), in pixels from the image
/// centre (y up), cut into 8 segments; with `radii` false it is the seed's 1-pixel line.
fn strand(width: f32, from: (f32, f32), to: (f32, f32), radii: bool) -> HairStrands {
    let u = unit_per_pixel();
    let pts: Vec<Vec3> = (0..=8)
        .map(|k| {
            let f = k as f32 / 8.0;
            Vec3::new((from.0 + (to.0 - from.0) * f) * u, (from.1 + (to.1 - from.1) * f) * u, -DEPTH)
        })
        .collect();
    let mut s = HairStrands::new();
    s.push_strand_uniform(&pts, [1.0, 1.0, 1.0, 1.0]);
    if radii {
        s.radii = vec![0.5 * width * u; pts.len()];
    }
    s
}

/// Each column's summed coverage and its centroid (rows from the top), for columns away
/// from the ends.
fn columns(out: &HairOutput) -> Vec<(f32, f32)> {
    (8..W - 8)
        .map(|x| {
            let (mut sum, mut moment) = (0.0, 0.0);
            for y in 0..H {
                let c = out.image.pixel(x, y).x;
                sum += c;
                moment += c * y as f32;
            }
            (sum, moment / sum.max(1e-9))
        })
        .collect()
}

#[test]
fn a_strand_covers_its_width_of_each_column_at_sub_pixel_widths() {
    let ctx = common::context();
    for width in [0.2f32, 0.35, 0.5, 0.75, 1.0, 1.5, 3.0] {
        // Off the pixel centres, so the edge filter is what decides.
        for y in [0.0f32, 0.3, 0.5] {
            let out = render(&ctx, &strand(width, (-40.0, y), (40.0, y), true));
            for (x, (sum, _)) in columns(&out).into_iter().enumerate() {
                assert!(
                    (sum - width).abs() <= 0.1 * width + 1.0 / 255.0,
                    "width {width} px at {y}: column {x} covers {sum}"
                );
            }
        }
    }
}

/// The centroid of a tilted strand's columns against a straight line fitted to them (the
/// worst jump from one column to the next beyond the line's slope): a stair-stepped edge
/// moves in whole-pixel jumps, an anti-aliased one in small steps. The box filter lets a
/// strand thinner than a pixel stay in one row for a while (its centroid is continuous in
/// its position, not linear), so the jumps, not the distance from the line, are what
/// tell the two apart.
fn centroid_residual(out: &HairOutput) -> (f32, f32) {
    let c = columns(out);
    let n = c.len() as f32;
    let (sx, sy): (f32, f32) = c.iter().enumerate().fold((0.0, 0.0), |a, (i, p)| (a.0 + i as f32, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, p) in c.iter().enumerate() {
        sxy += (i as f32 - mx) * (p.1 - my);
        sxx += (i as f32 - mx).powi(2);
    }
    let slope = sxy / sxx;
    let worst = c.windows(2).map(|w| (w[1].1 - w[0].1 - slope).abs()).fold(0.0, f32::max);
    let sums: Vec<f32> = c.iter().map(|p| p.0).collect();
    let mean = sums.iter().sum::<f32>() / n;
    let spread = sums.iter().map(|s| (s - mean).abs() / mean).fold(0.0, f32::max);
    (worst, spread)
}

#[test]
fn a_slightly_rotated_strand_has_no_stair_steps() {
    let ctx = common::context();
    // About 4.5 degrees: the seed's lines step one row every 13 columns.
    for width in [0.5f32, 1.2, 2.5] {
        let out = render(&ctx, &strand(width, (-40.0, -3.0), (40.0, 3.3), true));
        let (residual, spread) = centroid_residual(&out);
        assert!(residual < 0.2, "width {width}: the centre line jumps {residual} px from one column to the next");
        assert!(spread < 0.1, "width {width}: column coverage varies by {spread}");
    }
    // The check sees the seed's stair steps.
    let lines = render(&ctx, &strand(1.0, (-40.0, -3.0), (40.0, 3.3), false));
    let (residual, _) = centroid_residual(&lines);
    assert!(residual > 0.5, "1-pixel lines should step: {residual}");
}

#[test]
fn the_fibre_model_on_the_gpu_gives_the_cpu_colours() {
    let ctx = common::context();
    let light = PointLight {
        position: DVec3::new(3.0, 4.0, -2.0),
        colour: Vec3::new(300.0, 280.0, 250.0),
        falloff: [0.0, 0.0, 1.0],
    };
    let back = PointLight {
        position: DVec3::new(-1.0, 1.0, -20.0),
        colour: Vec3::new(40.0, 40.0, 40.0),
        falloff: [0.0, 0.0, 1.0],
    };
    let ambient = Vec3::splat(0.05);
    for (material, transmittance) in [
        (HairMaterial::default(), [1.0f32, 1.0]),
        (HairMaterial::default(), [0.5, 0.0]),
        (
            HairMaterial {
                pigment: grsh_engine::Pigment::Melanin { eumelanin: 0.3, pheomelanin: 0.8 },
                roughness: 0.2,
                tilt: 3.0,
                ..HairMaterial::default()
            },
            [0.25, 1.0],
        ),
    ] {
        // A wide strand (12 pixels) whose middle joint is at the image centre.
        let u = unit_per_pixel();
        let pts =
            [Vec3::new(-30.0 * u, -4.0 * u, -DEPTH), Vec3::new(0.0, 0.0, -DEPTH), Vec3::new(30.0 * u, 4.0 * u, -DEPTH)];
        let params = FibreParams::new(Some(&material), Vec3::ONE);
        let mut s = HairStrands::new();
        let sigma = params.sigma_a;
        s.push_strand_uniform(&pts, [sigma.x, sigma.y, sigma.z, 1.0]);
        s.radii = vec![6.0 * u; 3];
        // The back light is blocked by a surface where its transmittance is 0.
        let bytes = |t: f32, blocked: bool| if blocked { 0 } else { transmittance_byte(t) };
        let tb = [bytes(transmittance[0], false), bytes(transmittance[1], transmittance[1] == 0.0), 0, 0];
        s.gpu = Some(GpuStrandShading {
            model: "fibre".into(),
            eye: Vec3::ZERO,
            ambient,
            lights: vec![light, back],
            materials: vec![params],
            point_material: vec![0, 0, 1 << 31],
            transmittance: vec![tb; 3],
        });
        let out = render(&ctx, &s);
        // The fibre's colour averaged across its width: a column's pixels over the
        // strand's coverage of the column (its width over the cosine of its tilt), as each
        // pixel shows only the part of the fibre it covers. The column is 3 pixels past
        // the middle joint, so that all of it lies on the second segment, whose quarters
        // across the fibre are its first point's (a column through the joint would see
        // half of the width on each segment).
        let covered = 12.0 * (30.0f32.powi(2) + 4.0f32.powi(2)).sqrt() / 30.0;
        let got = (0..H).map(|y| out.image.pixel(W / 2 + 3, y)).sum::<Vec3>() / covered;
        // The CPU half, as the ray tracer's curve hits call it, at a point.
        let cpu = |p: Vec3| {
            let samples: Vec<LightSample> = [light, back]
                .iter()
                .zip(transmittance)
                .zip(tb)
                .filter(|(_, b)| *b != 0)
                .map(|((l, _), b)| {
                    let t = (b - 1) as f32 / 254.0;
                    let d = l.position.as_vec3() - p;
                    LightSample {
                        direction: d.normalize(),
                        colour: l.colour * l.attenuation(d.length()) * t,
                        transmittance: t,
                    }
                })
                .collect();
            let point = StrandPoint {
                position: p,
                tangent: (pts[2] - pts[1]).normalize(),
                to_eye: (-p).normalize(),
                colour: Vec3::ONE,
                material: Some(grsh_engine::Material {
                    hair: Some(material),
                    ..grsh_engine::Material::phong(Vec3::ONE, Vec3::ZERO, 0.0)
                }),
            };
            FibreShader.shade(&point, ambient, &mut samples.into_iter())
        };
        // The column's pixel centre lies 3 of the segment's 30 pixels along it.
        let f = 3.0 / 30.0;
        let want = cpu(pts[1]) * (1.0 - f) + cpu(pts[2]) * f;
        // The hair framebuffer is sRGB-encoded, so 8 bits resolve these to about 1 %.
        assert!(
            want.max_element() < 1.0 && want.min_element() > 0.005,
            "keep the test in 8-bit range: {want} (GPU {got})"
        );
        assert!(
            (got - want).abs().max_element() <= 0.02 * want.max_element() + 1.5 / 255.0,
            "{material:?} T {transmittance:?}: GPU {got} vs CPU {want}"
        );
    }
}

/// A wide fibre lit from above the eye: the light reflected off the cuticle (R) leaves
/// from the upper part of the fibre, where its surface faces half way between the eye
/// and the light, so each pixel shows the part of the width it covers and the upper half
/// is the brighter; the halves still average to the fibre's colour (the test above).
#[test]
fn a_fibre_lit_from_above_is_brighter_on_its_upper_half() {
    let ctx = common::context();
    let u = unit_per_pixel();
    let pts = [Vec3::new(-30.0 * u, 0.0, -DEPTH), Vec3::new(0.0, 0.0, -DEPTH), Vec3::new(30.0 * u, 0.0, -DEPTH)];
    let material = HairMaterial::default();
    let params = FibreParams::new(Some(&material), Vec3::ONE);
    let sigma = params.sigma_a;
    let mut s = HairStrands::new();
    s.push_strand_uniform(&pts, [sigma.x, sigma.y, sigma.z, 1.0]);
    s.radii = vec![6.0 * u; 3];
    let light =
        PointLight { position: DVec3::new(0.0, 10.0, 0.0), colour: Vec3::splat(400.0), falloff: [0.0, 0.0, 1.0] };
    s.gpu = Some(GpuStrandShading {
        model: "fibre".into(),
        eye: Vec3::ZERO,
        ambient: Vec3::ZERO,
        lights: vec![light],
        materials: vec![params],
        point_material: vec![0, 0, 1 << 31],
        transmittance: vec![[transmittance_byte(1.0), 0, 0, 0]; 3],
    });
    let out = render(&ctx, &s);
    // Rows from the top; the strand's centre line is the middle row's centre.
    let x = W / 2 + 3;
    let upper: f32 = (H / 2 - 5..H / 2).map(|y| out.image.pixel(x, y).element_sum()).sum();
    let lower: f32 = (H / 2 + 1..H / 2 + 6).map(|y| out.image.pixel(x, y).element_sum()).sum();
    assert!(lower > 0.0, "the lower half is lit too (TT, TRT): {lower}");
    assert!(upper > 1.3 * lower, "upper half {upper}, lower half {lower}");
}

/// Two horizontal strands, each half a pixel wide, lying side by side inside one row of
/// pixels (edge to edge, no overlap), as white over black: the row is covered once.
/// Coverage blending at one sample counts the two halves as overlapping (1 − ½·½ = ¾);
/// supersampled, each covers its own sub-pixels, and the row gets the strands' whole area,
/// what a box filter over the true picture gives. With the background loaded the
/// supersampled frame still shows it unchanged where no strand lies.
#[test]
fn supersampling_counts_strands_side_by_side_in_a_pixel_once() {
    let ctx = common::context();
    let pair = |y: f32| {
        let mut s = strand(0.5, (-40.0, y - 0.25), (40.0, y - 0.25), true);
        let other = strand(0.5, (-40.0, y + 0.25), (40.0, y + 0.25), true);
        s.push_strand_uniform(&other.points, [1.0, 1.0, 1.0, 1.0]);
        s.radii.extend_from_slice(&other.radii);
        s
    };
    // The row through the image centre (H is odd: its centre is a pixel's centre).
    let strands = pair(0.0);
    let grey = {
        let mut img = grsh_engine::Image::try_new(W, H).unwrap();
        img.colour.fill(Vec3::splat(0.2));
        img
    };
    let mut sums = Vec::new();
    for k in [1u32, 2, 4] {
        let mut pass = HairPass::new(&ctx).unwrap();
        pass.supersample = k;
        let input =
            HairInput { camera: common::camera(FOV), width: W, height: H, strands: &strands, background: Some(&grey) };
        let out = pass.render(&input).unwrap();
        let cols = columns(&out);
        // Over the grey background (51/255, exact in 8 bits) the row is grey + (1 − grey)
        // × coverage.
        let coverage: Vec<f32> = cols.iter().map(|&(sum, _)| (sum - 0.2 * H as f32) / 0.8).collect();
        let mean = coverage.iter().sum::<f32>() / coverage.len() as f32;
        for (x, c) in coverage.iter().enumerate() {
            assert!((c - mean).abs() < 0.05, "supersample {k}: column {x} covers {c}, the row's mean {mean}");
        }
        // Far from the strands the background is untouched.
        assert!((out.image.pixel(W / 2, 2).x - 0.2).abs() < 1.5 / 255.0, "supersample {k}: background changed");
        sums.push(mean);
    }
    // Two and four sub-rows per row both split the row where the strands meet.
    assert!((sums[0] - 0.75).abs() < 0.06, "one sample: the pair covers {} of the row, not about 3/4", sums[0]);
    for (k, s) in [(2, sums[1]), (4, sums[2])] {
        assert!((s - 1.0).abs() < 0.06, "supersample {k}: the pair covers {s} of the row, not about 1");
    }
}

/// A lock of random strands, one to two pixels wide and shaded on the GPU with the fibre
/// model, in front of, around and behind a ray-cast sphere: the wide lines set up and
/// blended on the CPU (what llvmpipe gets by default) are the GL's but for its half-float
/// blending and its rounding at the lines' ends and edges, the sphere hides the same
/// strands, and the seed's opaque strands (`blend` off, depth written) agree as well.
/// Compared as the sRGB bytes a file of the frame holds.
#[test]
fn wide_lines_drawn_on_the_cpu_are_the_gl_s() {
    let ctx = common::context();
    let (w, h) = (160u32, 120u32);
    let camera = common::camera(40.0);
    let background = common::sphere_image(&camera, w, h, Vec3::new(0.5, 0.0, -10.0), 2.0);
    let mut seed = 11u64;
    let mut rnd = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let material = HairMaterial {
        pigment: grsh_engine::Pigment::Melanin { eumelanin: 0.3, pheomelanin: 0.8 },
        ..HairMaterial::default()
    };
    let params = FibreParams::new(Some(&material), Vec3::ONE);
    let sigma = params.sigma_a;
    let mut s = HairStrands::new();
    let mut point_material = Vec::new();
    // A pixel is about 0.061 units wide at depth 10. The strands wander, mostly down,
    // and now and then sideways (x-major segments).
    for k in 0..500 {
        let mut p = Vec3::new(4.0 * rnd(), 3.0 * rnd(), -10.0 + 3.0 * rnd());
        let sideways = if k % 5 == 0 { 0.4 } else { 0.1 };
        let mut pts = Vec::new();
        for _ in 0..9 {
            pts.push(p);
            p += Vec3::new(sideways * rnd(), -0.25, 0.15 * rnd());
        }
        s.push_strand_uniform(&pts, [sigma.x, sigma.y, sigma.z, 0.8]);
        let r = 0.03 + 0.01 * (rnd() + 1.0);
        s.radii.extend((0..9).map(|k| r * (1.0 - k as f32 / 12.0)));
        point_material.extend((0..9).map(|k| if k == 8 { 1u32 << 31 } else { 0 }));
    }
    let n = s.points.len();
    s.gpu = Some(GpuStrandShading {
        model: "fibre".into(),
        eye: Vec3::ZERO,
        ambient: Vec3::splat(0.1),
        lights: vec![PointLight {
            position: DVec3::new(3.0, 6.0, -4.0),
            colour: Vec3::splat(200.0),
            falloff: [0.0, 0.0, 1.0],
        }],
        materials: vec![params],
        point_material,
        transmittance: vec![[transmittance_byte(0.7), 0, 0, 0]; n],
    });
    let srgb = |c: Vec3| [c.x, c.y, c.z].map(grsh_engine::image::srgb_u8);
    for blend in [true, false] {
        let render = |lines: StrandLines| {
            let mut pass = HairPass::new(&ctx).unwrap();
            pass.blend = blend;
            pass.strand_lines = lines;
            let input = HairInput { camera, width: w, height: h, strands: &s, background: Some(&background) };
            pass.render(&input).unwrap().image
        };
        let (gl, cpu) = (render(StrandLines::Gl), render(StrandLines::Cpu));
        let n = gl.colour.len();
        let levels: Vec<u8> = (0..n)
            .map(|i| {
                let (a, b) = (srgb(gl.colour[i]), srgb(cpu.colour[i]));
                (0..3).map(|k| a[k].abs_diff(b[k])).max().unwrap_or(0)
            })
            .collect();
        let hair = (0..n).filter(|&i| srgb(gl.colour[i]) != srgb(background.colour[i])).count();
        assert!(hair > n / 3, "blend {blend}: the strands cover {hair} pixels of {n}");
        let mean = levels.iter().map(|&l| f64::from(l)).sum::<f64>() / n as f64;
        let within = |l: u8| levels.iter().filter(|&&d| d <= l).count();
        // A level here and there is the GL's half-float framebuffer (the background
        // itself comes back a level off in places); more is where the two rasterisers
        // round a line's edge or end apart.
        assert!(mean < 0.3, "blend {blend}: the bytes differ by {mean} levels on average");
        assert!(within(1) * 1000 >= n * 995, "blend {blend}: {} of {n} pixels within a level", within(1));
        // The sphere hides the same strands: over it the two agree as well.
        let over: Vec<usize> = (0..n).filter(|&i| background.depth[i] < 9.0).collect();
        let over_mean = over.iter().map(|&i| f64::from(levels[i])).sum::<f64>() / over.len() as f64;
        assert!(over.len() > 1000 && over_mean < 0.3, "blend {blend}: over the sphere the bytes differ by {over_mean}");
        // Depth: the background's where blending (no depth writes), the strands' too where opaque.
        let same_depth = (0..gl.depth.len())
            .filter(|&i| {
                let (a, b) = (gl.depth[i], cpu.depth[i]);
                a == b || (a - b).abs() <= 1e-3 * a.abs()
            })
            .count();
        assert!(same_depth * 100 >= gl.depth.len() * 98, "blend {blend}: {same_depth} depths agree");
    }
}
