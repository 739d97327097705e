//! Rays per second through the accelerator: a ~100k-triangle mesh and ~200k hair segments,
//! primary rays from a 1024² pinhole camera, single rays vs 16-wide packets, 1 thread vs all.
//!
//! `cargo run -p grsh-embree --release --example raw_speed`

use std::sync::Arc;
use std::time::Instant;

use grsh_embree::EmbreeAccelerator;
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{
    Accelerator, CurveSet, Geometry, Hit, InstanceDesc, Ray, SceneGeometry, TraceableScene, TriangleMesh,
};
use rayon::prelude::*;

const SIDE: usize = 1024;

/// A bumpy height field of `2·n²` triangles over [-1, 1]², facing +z.
fn terrain(n: usize) -> TriangleMesh {
    let mut positions = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32 * 2.0 - 1.0, j as f32 / n as f32 * 2.0 - 1.0);
            positions.push(Vec3::new(x, y, 0.1 * (7.0 * x).sin() * (5.0 * y).cos()));
        }
    }
    let mut triangles = Vec::with_capacity(2 * n * n);
    let at = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    TriangleMesh { positions, triangles, normals: Vec::new() }
}

/// `strands` wavy strands of `segments` segments growing up from [-1, 1]².
fn hair(strands: usize, segments: usize) -> CurveSet {
    let mut c = CurveSet::default();
    let side = (strands as f32).sqrt() as usize;
    for s in 0..side * side {
        c.strand_starts.push(c.points.len() as u32);
        c.strand_colours.push([1.0; 4]);
        let (x0, y0) = ((s % side) as f32 / side as f32 * 2.0 - 1.0, (s / side) as f32 / side as f32 * 2.0 - 1.0);
        for k in 0..=segments {
            let h = k as f32 / segments as f32;
            let p = Vec3::new(x0 + 0.05 * (h * 9.0 + s as f32).sin(), y0 + 0.05 * (h * 7.0).cos(), h * 0.5);
            c.points.push((p, 0.002 * (1.0 - 0.5 * h)));
        }
    }
    c
}

fn camera_rays() -> Vec<Ray> {
    let origin = Vec3::new(0.0, -2.5, 1.5);
    let forward = (Vec3::new(0.0, 0.0, 0.1) - origin).normalize();
    let right = forward.cross(Vec3::Z).normalize();
    let up = right.cross(forward);
    (0..SIDE * SIDE)
        .map(|p| {
            let (x, y) = ((p % SIDE) as f32 / SIDE as f32 - 0.5, 0.5 - (p / SIDE) as f32 / SIDE as f32);
            Ray { origin, direction: (forward + right * (0.8 * x) + up * (0.8 * y)).normalize() }
        })
        .collect()
}

fn mrays(n: usize, seconds: f64) -> f64 {
    n as f64 / seconds / 1e6
}

fn bench(name: &str, accel: &EmbreeAccelerator, geometry: Geometry) {
    let t = Instant::now();
    let scene = accel
        .build(&SceneGeometry {
            prototypes: vec![geometry],
            instances: vec![InstanceDesc { prototype: 0, world_from_object: Mat4::IDENTITY }],
        })
        .unwrap();
    let build = t.elapsed().as_secs_f64();
    let rays = camera_rays();
    let n = rays.len();
    let single =
        |rays: &[Ray]| -> usize { rays.iter().filter(|r| scene.intersect(r, 0.0, f32::INFINITY).is_some()).count() };
    let packets = |rays: &[Ray]| -> usize {
        let mut hits: Vec<Option<Hit>> = vec![None; rays.len()];
        scene.intersect_many(rays, 0.0, f32::INFINITY, &mut hits);
        hits.iter().filter(|h| h.is_some()).count()
    };
    let shadow = |rays: &[Ray]| -> usize { rays.iter().filter(|r| scene.occluded(r, 0.0, f32::INFINITY)).count() };
    let scene: &dyn TraceableScene = &*scene;
    let _ = scene.bounds();

    println!("{name}: build {:.1} ms", build * 1e3);
    let mut hit_counts = Vec::new();
    for (label, f) in [
        ("rtcIntersect1 ", &single as &(dyn Fn(&[Ray]) -> usize + Sync)),
        ("rtcIntersect16", &packets),
        ("rtcOccluded1  ", &shadow),
    ] {
        // Best of three, after a warm-up pass.
        let serial = |rays: &[Ray]| -> usize { rays.chunks(SIDE).map(f).sum() };
        let h1 = serial(&rays);
        let (mut one, mut all, mut hn) = (f64::INFINITY, f64::INFINITY, 0);
        for _ in 0..3 {
            let t = Instant::now();
            assert_eq!(serial(&rays), h1);
            one = one.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            hn = rays.par_chunks(SIDE).map(f).sum();
            all = all.min(t.elapsed().as_secs_f64());
        }
        assert_eq!(h1, hn);
        hit_counts.push(h1);
        println!(
            "  {label}: {:6.2} Mrays/s on 1 thread, {:6.2} on {} threads ({} of {n} rays hit)",
            mrays(n, one),
            mrays(n, all),
            rayon::current_num_threads(),
            h1
        );
    }
}

fn main() {
    let accel = EmbreeAccelerator::new();
    rayon::ThreadPoolBuilder::new().start_handler(|_| grsh_embree::enable_flush_denormals()).build_global().unwrap();
    accel.prepare_thread();
    let device = accel.device().unwrap();
    println!("Embree {} (version property)", device.version());
    let mesh = terrain(224);
    println!("terrain: {} triangles", mesh.triangles.len());
    bench("terrain", &accel, Geometry::Triangles(Arc::new(mesh)));
    let curves = hair(20_000, 10);
    println!("hair: {} strands, {} round linear segments", curves.strand_count(), curves.segment_count());
    bench("hair", &accel, Geometry::Curves(Arc::new(curves)));
}
