//! Follicle distributions: spacing, counts, poles, jitter.

mod support;

use std::collections::BTreeMap;
use std::f64::consts::{PI, TAU};

use grsh_engine::glam::DVec3;
use grsh_hair::{surface_offset, Distribution, Follicle, HairSpec, Layout};
use support::{min_distance, HEAD_RADII};

fn spec(distribution: Distribution, radii: DVec3, density: f64, jitter_position: f64) -> HairSpec {
    HairSpec { distribution, radii, density, jitter_position, ..HairSpec::default() }
}

fn follicles(spec: &HairSpec) -> Vec<Follicle> {
    let layout = Layout::plan(spec).unwrap();
    let f = layout.follicles(spec);
    assert_eq!(f.len() as u64, layout.count());
    f
}

/// The ellipsoid's area by integrating `|∂P/∂θ × ∂P/∂φ|` (independent of the crate's
/// closed-form approximation).
fn area(radii: DVec3) -> f64 {
    let (nt, np) = (600, 1200);
    let (ht, hp) = (PI / nt as f64, TAU / np as f64);
    let mut sum = 0.0;
    for i in 0..nt {
        let t = (i as f64 + 0.5) * ht;
        for j in 0..np {
            let p = (j as f64 + 0.5) * hp;
            let dt = DVec3::new(radii.x * t.cos() * p.sin(), -radii.y * t.sin(), radii.z * t.cos() * p.cos());
            let dp = DVec3::new(radii.x * t.sin() * p.cos(), 0.0, -radii.z * t.sin() * p.sin());
            sum += dt.cross(dp).length();
        }
    }
    sum * ht * hp
}

fn positions(f: &[Follicle]) -> Vec<DVec3> {
    f.iter().map(|f| f.offset).collect()
}

#[test]
fn rings_space_strands_along_a_ring_like_the_rings_themselves() {
    for radii in [DVec3::ONE, HEAD_RADII] {
        let spec = spec(Distribution::Rings, radii, 800.0, 0.0);
        let s = spec.spacing();
        let all = follicles(&spec);

        // Count: about area × density.
        let want = area(radii) * spec.density;
        let ratio = all.len() as f64 / want;
        assert!((0.85..=1.15).contains(&ratio), "{} follicles for {want:.0} expected", all.len());

        // Rings: follicles of one ring share theta exactly (no position jitter).
        let mut rings: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for f in &all {
            rings.entry(f.theta.to_bits()).or_default().push(f.phi);
        }
        let rings: Vec<(f64, Vec<f64>)> = rings
            .into_iter()
            .map(|(t, mut p)| {
                p.sort_by(f64::total_cmp);
                (f64::from_bits(t), p)
            })
            .collect();
        let dtheta = rings[1].0 - rings[0].0;
        for w in rings.windows(2) {
            assert!((w[1].0 - w[0].0 - dtheta).abs() < 1e-12, "rings are evenly spaced in theta");
        }

        // Away from the poles, the ratio of along-ring spacing to ring spacing (both as
        // chords at the same phi) lies within [0.75, 1.33]; both are within 25% of s.
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for j in 0..rings.len() - 1 {
            let (theta, phis) = (&rings[j].0, &rings[j].1);
            if *theta < 0.35 || *theta > PI - 0.35 {
                continue;
            }
            for (a, &phi) in phis.iter().enumerate() {
                let next = phis[(a + 1) % phis.len()];
                let here = surface_offset(radii, *theta, phi);
                let along = (surface_offset(radii, *theta, next) - here).length();
                let across = (surface_offset(radii, rings[j + 1].0, phi) - here).length();
                let r = along / across;
                lo = lo.min(r);
                hi = hi.max(r);
                assert!((0.75..=1.33).contains(&r), "ring {j} theta {theta:.3} phi {phi:.3}: {along:.4} / {across:.4}");
                assert!((0.75..=1.25).contains(&(along / s)) && (0.75..=1.25).contains(&(across / s)));
            }
        }
        eprintln!("radii {radii}: {} follicles, along/across ratio in [{lo:.3}, {hi:.3}]", all.len());

        // Fewer strands near the poles, and no clumping there.
        let equator = rings.iter().map(|r| r.1.len()).max().unwrap();
        assert!(rings[0].1.len() * 10 < equator && rings.last().unwrap().1.len() * 10 < equator);
        let min = min_distance(&positions(&all), s);
        assert!(min >= 0.5 * s, "closest follicles {min:.4} apart, spacing {s:.4}");
    }
}

#[test]
fn the_icosahedron_covers_the_scalp_evenly() {
    for (radii, density) in [(DVec3::ONE, 800.0), (HEAD_RADII, 2000.0), (DVec3::new(0.5, 1.0, 0.8), 3000.0)] {
        let spec = spec(Distribution::Icosahedron, radii, density, 0.0);
        let s = spec.spacing();
        let all = follicles(&spec);
        let want = area(radii) * density;
        let ratio = all.len() as f64 / want;
        assert!((0.85..=1.15).contains(&ratio), "{} follicles for {want:.0} expected", all.len());
        let min = min_distance(&positions(&all), s);
        assert!(min >= 0.5 * s, "closest follicles {min:.4} apart, spacing {s:.4}");
        for f in &all {
            // On the ellipsoid, with angles that agree with the offset.
            assert!(((f.offset / radii).length() - 1.0).abs() < 1e-12);
            assert!((surface_offset(radii, f.theta, f.phi) - f.offset).length() < 1e-12);
        }
    }
}

#[test]
fn position_jitter_moves_follicles_along_the_surface_by_at_most_its_fraction_of_the_spacing() {
    for distribution in [Distribution::Rings, Distribution::Icosahedron] {
        let still = follicles(&spec(distribution, HEAD_RADII, 500.0, 0.0));
        let moved_spec = spec(distribution, HEAD_RADII, 500.0, 0.3);
        let moved = follicles(&moved_spec);
        let s = moved_spec.spacing();
        let mut far = 0usize;
        for (a, b) in still.iter().zip(&moved) {
            assert_eq!(a.index, b.index);
            let d = (a.offset - b.offset).length();
            assert!(d <= 0.3 * s * 1.01, "moved {d} > 0.3 s");
            far += usize::from(d > 0.1 * s);
            assert!(((b.offset / HEAD_RADII).length() - 1.0).abs() < 1e-12);
            assert!((0.0..=PI).contains(&b.theta) && (0.0..TAU).contains(&b.phi));
        }
        assert!(far > still.len() / 2, "most follicles move noticeably");
        // Another seed moves them elsewhere.
        let other = follicles(&HairSpec { seed: 99, ..moved_spec });
        assert!(other.iter().zip(&moved).filter(|(a, b)| a.offset != b.offset).count() > moved.len() * 9 / 10);
    }
}
