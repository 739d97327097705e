//! Builds the deep opacity maps of the standard groom — 50,000 strands × 16 segments of
//! length 0.05 curving down from an ellipsoidal scalp (radii {0.9, 1.1, 1.0}), the face
//! demo's long hair in size — for one light at distance 5 with the default options, and
//! prints the build time and visibility queries/s.
//!
//! Run with `cargo run --release -p grsh-deep-opacity --example deep_opacity_speed [reps] [resolution] [queries]`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use grsh_deep_opacity::{DeepOpacityMaps, DeepOpacityOptions, PASS_NAMES};
use grsh_engine::cube_faces::FACE_NAMES;
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{CurveSet, PointLight, ShadowProvider};
use rayon::prelude::*;

/// `println!`, but a closed output (the figures piped into `head`, say) ends the run
/// quietly where `println!` would panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write;
        if writeln!(std::io::stdout().lock(), $($arg)*).is_err() {
            std::process::exit(0);
        }
    }};
}

const RADII: Vec3 = Vec3::new(0.9, 1.1, 1.0);
const STRANDS: usize = 50_000;
const SEGMENTS: usize = 16;

/// Roots on a Fibonacci lattice over the ellipsoid, keeping the scalp (normals with
/// y > −0.25); each strand starts along the normal and bends down a little per segment.
fn groom() -> CurveSet {
    let lattice = (STRANDS as f64 / 0.625).ceil() as usize + 64;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let mut c = CurveSet::default();
    for i in 0..lattice {
        if c.strand_count() == STRANDS {
            break;
        }
        let y = 1.0 - 2.0 * (i as f32 + 0.5) / lattice as f32;
        let ring = (1.0 - y * y).max(0.0).sqrt();
        let u = Vec3::new(ring * (golden * i as f32).cos(), y, ring * (golden * i as f32).sin());
        let root = u * RADII;
        let normal = (root / (RADII * RADII)).normalize();
        if normal.y < -0.25 {
            continue;
        }
        c.strand_starts.push(c.points.len() as u32);
        c.strand_colours.push([0.35, 0.2, 0.1, 0.5]);
        let (mut p, mut d) = (root, normal);
        c.points.push((p, 0.002));
        for _ in 0..SEGMENTS {
            d = (d + Vec3::new(0.0, -0.22, 0.0)).normalize();
            p += 0.05 * d;
            c.points.push((p, 0.002));
        }
    }
    c
}

fn main() {
    let reps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(9);
    let defaults = DeepOpacityOptions::default();
    let resolution: u32 = std::env::args().nth(2).and_then(|a| a.parse().ok()).unwrap_or(defaults.resolution);
    let options = DeepOpacityOptions { resolution, ..defaults };
    let curves = Arc::new(groom());
    let light_at = Vec3::new(3.0, 3.5, 2.0);
    let lights = [PointLight { position: light_at.as_dvec3(), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] }];
    let occluders = [(curves.clone(), Mat4::IDENTITY)];
    say!(
        "standard groom: {} strands, {} segments; light at {light_at} (distance {:.2}); {resolution}² texels per face, \
         {} layers; {} threads",
        curves.strand_count(),
        curves.segment_count(),
        light_at.length(),
        options.layers,
        rayon::current_num_threads()
    );

    let mut times = Vec::new();
    let mut pass_best = [f64::INFINITY; PASS_NAMES.len()];
    let mut maps = None;
    for _ in 0..reps.max(1) {
        let m = DeepOpacityMaps::build(&lights, &occluders, options).unwrap();
        times.push(m.build_seconds());
        pass_best.iter_mut().zip(m.pass_seconds()).for_each(|(b, p)| *b = b.min(p));
        maps = Some(m);
    }
    let maps = maps.unwrap();
    times.sort_by(f64::total_cmp);
    say!(
        "build: best {:.1} ms, median {:.1} ms over {} runs ({:.1} M segments/s at best)",
        times[0] * 1e3,
        times[times.len() / 2] * 1e3,
        times.len(),
        maps.segment_count() as f64 / times[0] / 1e6
    );
    let passes: Vec<String> = PASS_NAMES.iter().zip(pass_best).map(|(n, t)| format!("{n} {:.1} ms", t * 1e3)).collect();
    say!("each part's best: {}", passes.join(", "));
    say!("layer bounds behind the first hair: {:?}", maps.layer_bounds(0).unwrap());
    // A hash of every face's maps, bit for bit: a change to how the maps are built that
    // should not change them can be checked against the figure printed before it.
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut mix = |bits: u32| {
        hash ^= u64::from(bits);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    };
    let mut reached = Vec::new();
    for (face, name) in FACE_NAMES.iter().enumerate() {
        let (f, _) = maps.face(0, face);
        if !f.depth.is_empty() {
            reached.push(name);
        }
        mix(f.depth.len() as u32);
        f.depth.iter().chain(&f.opacity).for_each(|v| mix(v.to_bits()));
    }
    say!("maps of faces {reached:?}: hash {hash:016x}");

    // A third argument sets the number of queries (0: time the build alone).
    let n: usize = std::env::args().nth(3).and_then(|a| a.parse().ok()).unwrap_or(2_000_000);
    if n == 0 {
        return;
    }
    let mut state = 0x1234_5678_9abc_def0u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let points: Vec<Vec3> =
        (0..n).map(|_| Vec3::new(next() * 3.2 - 1.6, next() * 3.0 - 1.2, next() * 3.2 - 1.6)).collect();
    let provider: &dyn ShadowProvider = &maps;
    let start = Instant::now();
    let mut dark = 0.0f32;
    for &p in &points {
        dark += 1.0 - provider.visibility(black_box(0), black_box(p));
    }
    let one = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let dark_par: f32 = points.par_iter().map(|&p| 1.0 - provider.visibility(0, p)).sum();
    let all = start.elapsed().as_secs_f64();
    say!(
        "visibility: {:.1} M queries/s on one thread, {:.1} M queries/s on {} ({:.1} % of the box's light blocked)",
        n as f64 / one / 1e6,
        n as f64 / all / 1e6,
        rayon::current_num_threads(),
        100.0 * black_box(dark) / n as f32,
    );
    let _ = black_box(dark_par);
}
