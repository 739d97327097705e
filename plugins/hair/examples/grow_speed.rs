//! Grows the standard groom — about 50,000 strands × 16 segments on a head-sized
//! ellipsoid (radii {0.9, 1.1, 1.0}), collision on — and prints strands/s, segments/s
//! and times:
//!
//! 1. with constant fields (strands grow in parallel);
//! 2. with a force field given as a `ScriptFunction` written in Rust, so the figure is
//!    the plugin's own cost of joint-major growth (16 `call_rows` batches) without any
//!    interpreter;
//! 3. with all four fields as Rust script functions.
//!
//! Run with `cargo run --release -p grsh-hair --example grow_speed [reps]`.

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Instant;

use grsh_hair::{
    ellipsoid_area, grow, Fields, GrowStats, HairPrimitive, HairSpec, Layout, NumberField, PlanesField, VectorField,
};
use support::{func, Scalp, HEAD_RADII};

fn report(name: &str, runs: &mut [(f64, GrowStats)]) {
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (best, stats) = runs[0];
    let median = runs[runs.len() / 2].0;
    println!(
        "{name:<34} {:>6} strands {:>7} segments  best {:>7.2} ms  median {:>7.2} ms  script {:>7.2} ms ({} calls)  \
         {:>6.2} M strands/s  {:>6.2} M segments/s  ({} collisions)",
        stats.strands,
        stats.segments,
        best * 1e3,
        median * 1e3,
        stats.script_seconds * 1e3,
        stats.script_calls,
        stats.strands as f64 / best / 1e6,
        stats.segments as f64 / best / 1e6,
        stats.collisions,
    );
}

fn main() {
    let reps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(15);
    let only: Option<String> = std::env::args().nth(2);
    // Area × density gives the count to a few per cent; one correction makes it ≈ 50,000.
    let mut spec =
        HairSpec { radii: HEAD_RADII, density: 50_000.0 / ellipsoid_area(HEAD_RADII), ..HairSpec::default() };
    spec.density *= 50_000.0 / Layout::plan(&spec).unwrap().count() as f64;
    let density = spec.density;
    let colliders = [Scalp::arc(spec.centre, spec.radii)];
    println!(
        "standard groom: radii {{0.9, 1.1, 1.0}}, density {density:.1}, 16 segments, collision on, {} threads",
        rayon::current_num_threads()
    );

    let constant = Fields::default();
    let gravity_and_style = |a: &[f64], out: &mut Vec<f64>| {
        // Gravity plus a gentle push away from the face (+z) and outwards: the kind of
        // styling force a script writes.
        let (x, z) = (a[5], a[7]);
        out.extend_from_slice(&[0.3 * x, -1.0, -0.4 * (z - 0.5).max(0.0)]);
        Ok(())
    };
    let same_as_constant = Fields {
        force: VectorField::Function(func("gravity", |_, out| {
            out.extend_from_slice(&[0.0, -1.0, 0.0]);
            Ok(())
        })),
        ..Fields::default()
    };
    let scripted = Fields { force: VectorField::Function(func("style_force", gravity_and_style)), ..Fields::default() };
    let all_scripted = Fields {
        length: NumberField::Function(func("style_length", |a, out| {
            out.push(0.8 + 0.4 * a[0].cos().abs());
            Ok(())
        })),
        force: VectorField::Function(func("style_force", gravity_and_style)),
        clip: PlanesField::Function(func("face_planes", |_, out| {
            out.extend_from_slice(&[0.0, 0.0, 0.7, 0.0, 0.0, 1.0]);
            Ok(())
        })),
        rigidity: NumberField::Function(func("style_rigidity", |a, out| {
            out.push(1.0 + 0.5 * a[4].max(0.0));
            Ok(())
        })),
    };

    for (name, fields) in [
        ("constant fields: grow", &constant),
        ("script force = constant (Rust)", &same_as_constant),
        ("script styling force (Rust)", &scripted),
        ("all four fields scripted (Rust)", &all_scripted),
    ] {
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        // One untimed run warms the thread pool and the allocator.
        grow(&spec, fields, &colliders).unwrap();
        let mut runs: Vec<(f64, GrowStats)> = (0..reps)
            .map(|_| {
                let s = grow(&spec, fields, &colliders).unwrap();
                (s.stats.seconds, s.stats)
            })
            .collect();
        report(name, &mut runs);
    }

    if only.is_some() {
        return;
    }
    // The whole primitive: growth plus the f32 curve set backends read.
    let mut runs: Vec<(f64, GrowStats)> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            let h = HairPrimitive::grow(spec.clone(), &constant, &colliders).unwrap();
            (t.elapsed().as_secs_f64(), *h.stats())
        })
        .collect();
    report("constant fields: grow + curves", &mut runs);

    let no_collision = HairSpec { collision: false, ..spec.clone() };
    let mut runs: Vec<(f64, GrowStats)> = (0..reps)
        .map(|_| {
            let s = grow(&no_collision, &constant, &[]).unwrap();
            (s.stats.seconds, s.stats)
        })
        .collect();
    report("constant fields, collision off", &mut runs);
}
