//! Builds the shadow cube of the standard groom — 50,000 strands × 16 segments of length
//! 0.05 curving down from an ellipsoidal scalp (radii {0.9, 1.1, 1.0}) — for one light at
//! distance 5, 512 texels per face, and prints the build time and visibility queries/s.
//!
//! Run with `cargo run --release -p grsh-shadow-cube --example shadow_speed [reps] [resolution]`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{CurveSet, PointLight, ShadowProvider};
use grsh_shadow_cube::{ShadowCubeOptions, ShadowCubes, FACE_NAMES};
use rayon::prelude::*;

const RADII: Vec3 = Vec3::new(0.9, 1.1, 1.0);
const STRANDS: usize = 50_000;
const SEGMENTS: usize = 16;

/// Roots on a Fibonacci lattice over the ellipsoid, keeping the scalp (normals with
/// y > −0.25); each strand starts along the normal and bends down a little per segment.
fn groom() -> CurveSet {
    // The kept fraction of a uniform lattice over the unit sphere is (1 + 0.25)/2 by
    // height; ask for enough lattice points that about STRANDS survive.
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
    let resolution: u32 = std::env::args().nth(2).and_then(|a| a.parse().ok()).unwrap_or(512);
    let curves = Arc::new(groom());
    let light_at = Vec3::new(3.0, 3.5, 2.0);
    let lights = [PointLight { position: light_at.as_dvec3(), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] }];
    let occluders = [(curves.clone(), Mat4::IDENTITY)];
    println!(
        "standard groom: {} strands, {} segments; light at {light_at} (distance {:.2}); {resolution}² texels per face; \
         {} threads",
        curves.strand_count(),
        curves.segment_count(),
        light_at.length(),
        rayon::current_num_threads()
    );

    let options = ShadowCubeOptions::default();
    let mut times = Vec::new();
    let mut cubes = None;
    for _ in 0..reps.max(1) {
        let c = ShadowCubes::build(&lights, &occluders, resolution, options).unwrap();
        times.push(c.build_seconds());
        cubes = Some(c);
    }
    let cubes = cubes.unwrap();
    times.sort_by(f64::total_cmp);
    println!(
        "build: best {:.1} ms, median {:.1} ms over {} runs ({:.1} M segments/s at best)",
        times[0] * 1e3,
        times[times.len() / 2] * 1e3,
        times.len(),
        cubes.segment_count() as f64 / times[0] / 1e6
    );
    for (face, name) in FACE_NAMES.iter().enumerate() {
        let (map, _) = cubes.face(0, face);
        if !map.is_empty() {
            let covered = map.iter().filter(|d| d.is_finite()).count();
            println!("  face {name}: {covered} texels hold hair");
        }
    }

    // Queries at random points around the head, and on the ellipsoid under the hair.
    let n = 4_000_000usize;
    let mut state = 0x1234_5678_9abc_def0u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let points: Vec<Vec3> =
        (0..n).map(|_| Vec3::new(next() * 3.2 - 1.6, next() * 3.0 - 1.2, next() * 3.2 - 1.6)).collect();
    let provider: &dyn ShadowProvider = &cubes;
    let start = Instant::now();
    let mut dark = 0.0f32;
    for &p in &points {
        dark += 1.0 - provider.visibility(black_box(0), black_box(p));
    }
    let one = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let dark_par: f32 = points.par_iter().map(|&p| 1.0 - provider.visibility(0, p)).sum();
    let all = start.elapsed().as_secs_f64();
    println!(
        "visibility: {:.1} M queries/s on one thread, {:.1} M queries/s on {} ({:.1} % of the box shadowed)",
        n as f64 / one / 1e6,
        n as f64 / all / 1e6,
        rayon::current_num_threads(),
        100.0 * black_box(dark) / n as f32,
    );
    let _ = black_box(dark_par);

    let surface: Vec<Vec3> = (0..100_000)
        .map(|_| {
            let u = Vec3::new(next() * 2.0 - 1.0, next() * 2.0 - 1.0, next() * 2.0 - 1.0).normalize_or(Vec3::Y);
            u * RADII
        })
        .collect();
    let facing: Vec<Vec3> = surface.into_iter().filter(|&p| (p / (RADII * RADII)).dot(light_at - p) > 0.0).collect();
    let shadowed = facing.iter().filter(|&&p| provider.visibility(0, p) < 0.5).count();
    println!(
        "scalp under the hair (ellipsoid points facing the light): {:.1} % shadowed ({} points)",
        100.0 * shadowed as f64 / facing.len() as f64,
        facing.len()
    );
}
