//! The hair pass's speed on the project's standard hair frame: 50,000 strands × 16
//! segments (800k segments) over an ellipsoid head, 512² (sizes and frame count can be
//! changed: `hair_pass_speed [strands] [size] [frames]`).
//!
//! `cargo run --release -p grsh-gl --example hair_pass_speed`
//!
//! Prints, for each way of drawing, the median over the frames of the sort, upload, draw
//! and readback times and the segments drawn per second of drawing; the `fibre` model's
//! GPU shading pass and the CPU's wide lines on the same hair with a width (the face
//! demo's Hair Lighting path on llvmpipe), best and median, for changes to `fibre.glsl`;
//! and, for the sort alone, the crate's radix sort against rayon's `par_sort_unstable` on
//! the same keys. `HPS_FIBRE_ONLY=1` measures the fibre line alone.
//!
//! Why the pass draws separate segments: blending needs back-to-front order *per
//! segment* (strands cross each other in depth: a strand that hangs down the back of the
//! head has its root behind the head and its tip beside the face), and strips can only be
//! ordered per strand. PLATFORM.md measured strips ~2× faster than separate segments on
//! llvmpipe; this pass draws segments as *indexed* `GL_LINES` over the shared vertex
//! buffer (each point uploaded once, the sorted index list the only per-frame data), and
//! here, on 2 busy cores, strips cost about 0.5 s of llvmpipe CPU a frame against 0.75 s
//! for segments (≈ 1.4×), with both frames well inside the 1.5 s budget. Correct order
//! wins, so the strips were removed; this example measures only what the renderer runs
//! (blended, and opaque for the seed's `NO_PIXEL_BLEND`).
//!
//! A run (llvmpipe 15.0.6, 2 cores shared with other builds, so wall times vary ±50 %),
//! from when the strips were still measured:
//! ```text
//! segments, blended (default)  sort 22.9 ms  upload 7.8 ms  draw 397 ms  readback 2.1 ms  frame 438 ms  2.0 Msegments/s  CPU 743 ms
//! strips per strand, blended   sort  2.5 ms  upload 4.0 ms  draw 474 ms  readback 2.2 ms  frame 497 ms  1.7 Msegments/s  CPU 493 ms
//! segments, opaque             sort 21.7 ms  upload 8.2 ms  draw 328 ms  readback 2.3 ms  frame 371 ms  2.4 Msegments/s  CPU 679 ms
//! sort only: radix 28.0 ms, par_sort_unstable 35.1 ms (same order)
//! ```

use std::time::Instant;

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::Camera;
use grsh_gl::hair::sort_segments_back_to_front;
use grsh_gl::{GlContext, HairInput, HairPass, HairStrands, HairTimings};
use rayon::prelude::*;

/// Deterministic pseudo-random numbers in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Strands on the upper part of an ellipsoid head, falling under gravity, lit-looking
/// colours along their length, alpha 0.35.
fn hair(strands: usize, segments: usize) -> HairStrands {
    let radii = Vec3::new(1.0, 1.2, 1.1);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut out = HairStrands::new();
    out.points.reserve(strands * (segments + 1));
    out.colours.reserve(strands * (segments + 1));
    let mut pts = Vec::with_capacity(segments + 1);
    let mut cols = Vec::with_capacity(segments + 1);
    for _ in 0..strands {
        // Uniform on the cap above y = -0.2 of the unit sphere, mapped to the ellipsoid.
        let y = -0.2 + 1.2 * rng.next();
        let phi = std::f32::consts::TAU * rng.next();
        let r = (1.0 - y * y).max(0.0).sqrt();
        let n = Vec3::new(r * phi.cos(), y, r * phi.sin());
        let root = n * radii;
        let length = 0.9 + 0.6 * rng.next();
        let step = length / segments as f32;
        let mut dir = n;
        let mut p = root;
        pts.clear();
        cols.clear();
        for k in 0..=segments {
            pts.push(p);
            let s = k as f32 / segments as f32;
            let shade = 0.25 + 0.6 * (0.5 + 0.5 * (phi * 3.0 + s * 4.0).sin());
            cols.push([0.45 * shade, 0.28 * shade, 0.12 * shade, 0.35]);
            dir = (dir + Vec3::new(0.0, -0.25, 0.0)).normalize();
            p += dir * step;
            // Keep outside the head.
            let q = p / radii;
            if q.length() < 1.02 {
                p = q.normalize() * 1.02 * radii;
            }
        }
        out.push_strand(&pts, &cols);
    }
    out
}

/// CPU seconds (user + system) used so far by every thread of this process, from
/// `/proc/self/stat` (Linux; 0 elsewhere). llvmpipe draws on its own threads, so on a busy
/// machine this is steadier than wall time.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')').map_or("", |r| r.1);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (field(11) + field(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let strands = args.first().copied().unwrap_or(50_000);
    let size = args.get(1).copied().unwrap_or(512) as u32;
    let frames = args.get(2).copied().unwrap_or(5).max(1);
    let segments_per_strand = 16;

    let t = Instant::now();
    let ctx = GlContext::headless()?;
    println!("context: {} | {} | created in {:.1} ms", ctx.renderer(), ctx.version(), t.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let second = GlContext::headless()?;
    println!("a second context: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    drop(second);

    let t = Instant::now();
    let strands_data = hair(strands, segments_per_strand);
    println!(
        "hair: {} strands, {} segments, made in {:.0} ms; {size}x{size}, {frames} frames, {} threads",
        strands_data.strand_count(),
        strands_data.segment_count(),
        t.elapsed().as_secs_f64() * 1e3,
        rayon::current_num_threads()
    );
    let camera = Camera {
        eye: DVec3::new(0.6, 0.4, 5.0),
        view: DVec3::new(-0.6, -0.5, -5.0),
        up: DVec3::Y,
        fov_y_degrees: 40.0,
    };
    let input = HairInput { camera, width: size, height: size, strands: &strands_data, background: None };

    let t = Instant::now();
    let mut pass = HairPass::new(&ctx)?;
    println!("shaders: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);

    let modes = if std::env::var_os("HPS_FIBRE_ONLY").is_some() { 0 } else { 2 };
    for (name, blend) in
        [("segments, blended (default)", true), ("segments, opaque (NO_PIXEL_BLEND)", false)].into_iter().take(modes)
    {
        pass.blend = blend;
        // A first frame compiles llvmpipe's shader variants and allocates; not counted.
        let first = Instant::now();
        pass.render(&input)?;
        let first = first.elapsed().as_secs_f64();
        let mut runs: Vec<(HairTimings, f64)> = Vec::new();
        let cpu = cpu_seconds();
        for _ in 0..frames {
            let t = Instant::now();
            let out = pass.render(&input)?;
            runs.push((out.timings, t.elapsed().as_secs_f64()));
        }
        let cpu = (cpu_seconds() - cpu) / frames as f64 * 1e3;
        let m = |f: fn(&HairTimings) -> f64| median(runs.iter().map(|(t, _)| f(t)).collect()) * 1e3;
        let frame = median(runs.iter().map(|r| r.1).collect()) * 1e3;
        let draw = m(|t| t.draw_seconds);
        let best_draw = runs.iter().map(|(t, _)| t.draw_seconds).fold(f64::INFINITY, f64::min) * 1e3;
        let segs = runs[0].0.segments as f64;
        println!(
            "{name:36} sort {:6.1} ms  upload {:6.1} ms  draw {:7.1} ms  readback {:5.1} ms  frame {:7.1} ms  \
             {:5.2} Msegments/s  (best draw {:.1} ms; CPU {:.0} ms a frame; first frame {:.0} ms)",
            m(|t| t.sort_seconds),
            m(|t| t.upload_seconds),
            draw,
            m(|t| t.readback_seconds),
            frame,
            segs / (draw / 1e3) / 1e6,
            best_draw,
            cpu,
            first * 1e3,
        );
    }

    // The face demo's Hair Lighting on this hair: strands with a width, shaded per point
    // by the `fibre` model on the GPU (two lights, each point's transmittance varied),
    // and on llvmpipe drawn as the CPU's wide lines. The shading pass's time is printed
    // on its own, for changes to `fibre.glsl`.
    let mut lit = strands_data.clone();
    let n = lit.points.len();
    lit.radii = vec![0.004; n];
    for c in &mut lit.colours {
        // Absorption (the GPU model reads σ_a where colours are) of a mid brown.
        *c = [0.42, 0.69, 1.2, 0.9];
    }
    let ends: std::collections::HashSet<u32> =
        (0..lit.strand_count()).map(|s| lit.strand_range(s).end as u32 - 1).collect();
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    lit.gpu = Some(grsh_engine::GpuStrandShading {
        model: "fibre".into(),
        eye: camera.eye.as_vec3(),
        ambient: Vec3::splat(0.05),
        lights: vec![
            grsh_engine::PointLight {
                position: DVec3::new(3.0, 4.0, 5.0),
                colour: Vec3::splat(20.0),
                falloff: [0.0, 0.0, 1.0],
            },
            grsh_engine::PointLight {
                position: DVec3::new(-4.0, 2.0, -3.0),
                colour: Vec3::splat(8.0),
                falloff: [0.0, 0.0, 1.0],
            },
        ],
        materials: vec![grsh_engine::fibre::FibreParams::new(None, Vec3::ONE)],
        point_material: (0..n as u32).map(|i| if ends.contains(&i) { 1 << 31 } else { 0 }).collect(),
        transmittance: (0..n).map(|_| [1 + (254.0 * rng.next()) as u8, 1 + (254.0 * rng.next()) as u8, 0, 0]).collect(),
    });
    let input = HairInput { strands: &lit, ..input };
    pass.blend = true;
    pass.strand_lines = grsh_gl::StrandLines::Cpu;
    pass.render(&input)?;
    let mut shade = Vec::new();
    let mut draw = Vec::new();
    for _ in 0..frames {
        let out = pass.render(&input)?;
        shade.push(out.timings.shade_seconds);
        draw.push(out.timings.draw_seconds);
    }
    let best = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min) * 1e3;
    println!(
        "fibre on the GPU, CPU wide lines    gpu shading {:.1} ms best / {:.1} median  draw {:.1} ms best / {:.1} median",
        best(&shade),
        median(shade.clone()) * 1e3,
        best(&draw),
        median(draw.clone()) * 1e3
    );

    // The sort alone: the crate's radix sort against a parallel comparison sort.
    let mut radix = Vec::new();
    let mut comparison = Vec::new();
    let forward = camera.frame().forward.as_vec3();
    let eye = camera.eye.as_vec3();
    for _ in 0..frames {
        let t = Instant::now();
        let order = sort_segments_back_to_front(&strands_data, &camera);
        radix.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let points = &strands_data.points;
        let mut keyed: Vec<(f32, u32)> = (0..strands_data.strand_count())
            .into_par_iter()
            .flat_map_iter(|s| {
                let r = strands_data.strand_range(s);
                (r.start..r.end.saturating_sub(1))
                    .map(|i| (((points[i] + points[i + 1]) * 0.5 - eye).dot(forward), i as u32))
            })
            .collect();
        keyed.par_sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        comparison.push(t.elapsed().as_secs_f64());
        assert!(keyed.iter().map(|k| k.1).eq(order.iter().copied()), "the two sorts disagree");
    }
    println!(
        "sort only: radix {:.1} ms, par_sort_unstable {:.1} ms (same order)",
        median(radix) * 1e3,
        median(comparison) * 1e3
    );
    Ok(())
}
