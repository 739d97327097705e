//! Deep opacity maps against hair whose transmittance is known.

use std::sync::Arc;

use grsh_deep_opacity::{DeepOpacityMaps, DeepOpacityOptions, DeepOpacityPlugin};
use grsh_engine::cube_faces::FACE_COUNT;
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{CurveSet, ParamValue, PointLight, Registry, ShadowProvider, StageParams};

fn light(p: Vec3) -> PointLight {
    PointLight { position: p.as_dvec3(), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] }
}

fn curves(strands: &[Vec<Vec3>], radius: f32) -> Arc<CurveSet> {
    let mut c = CurveSet::default();
    for s in strands {
        c.strand_starts.push(c.points.len() as u32);
        c.points.extend(s.iter().map(|&p| (p, radius)));
        c.strand_colours.push([1.0; 4]);
    }
    Arc::new(c)
}

/// A tiny deterministic generator (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

const LIGHT: Vec3 = Vec3::new(0.0, 20.0, 0.0);
const RADIUS: f32 = 0.002;
const SPACING: f32 = 0.02;
const LOCK_Y: f32 = 10.0;
const LAYER_GAP: f32 = 0.05;

/// A stepped lock: four sheets of parallel strands (along z, `SPACING` apart in x) at
/// heights `LOCK_Y − k·LAYER_GAP`; sheet k spans x ∈ [−2 + k, 2], so that above
/// x ∈ [−2 + k, −1 + k] lie exactly k + 1 sheets.
fn stepped_lock() -> Vec<Vec<Vec3>> {
    let mut strands = Vec::new();
    for k in 0..4 {
        let y = LOCK_Y - k as f32 * LAYER_GAP;
        let mut x = -2.0 + k as f32 + 0.5 * SPACING;
        while x < 2.0 {
            strands.push((0..=8).map(|i| Vec3::new(x, y, -1.5 + 3.0 * i as f32 / 8.0)).collect());
            x += SPACING;
        }
    }
    strands
}

#[test]
fn a_plane_under_a_stepped_lock_sees_exp_of_minus_sigma_per_layer() {
    let absorption = 2.5;
    // Coverage of one sheet seen straight on: strand diameter over spacing.
    let sigma = absorption * 2.0 * RADIUS / SPACING;
    let options = DeepOpacityOptions { resolution: 256, absorption, ..DeepOpacityOptions::default() };
    let maps =
        DeepOpacityMaps::build(&[light(LIGHT)], &[(curves(&stepped_lock(), RADIUS), Mat4::IDENTITY)], options).unwrap();
    let mut rng = Rng(7);
    let mut previous = 1.0f32;
    for layers in 1..=4 {
        // The middle of the step's shadow on the plane y = 0 (twice as far from the light
        // as the lock), away from its edges.
        let x_lock = -2.5 + layers as f32;
        let mut sum = 0.0;
        let n = 400;
        for _ in 0..n {
            let (dx, dz) = (rng.next() - 0.5, rng.next() - 0.5);
            let p = Vec3::new(2.0 * (x_lock + 0.6 * dx), 0.0, 2.0 * 2.0 * dz);
            sum += maps.visibility(0, p);
        }
        let v = sum / n as f32;
        // Rays cross the sheets at an angle: a sheet's strands look closer together by
        // cos θ, so its optical depth is σ / cos θ.
        let cos = (LIGHT.y - LOCK_Y) / Vec3::new(x_lock, LIGHT.y - LOCK_Y, 0.0).length();
        let expected = (-sigma * layers as f32 / cos).exp();
        assert!(
            (v - expected).abs() <= 0.1 * expected,
            "{layers} layers: transmittance {v}, expected exp(-{sigma} x {layers} / {cos}) = {expected}"
        );
        eprintln!("{layers} layers: {v:.4} (exp: {expected:.4})");
        assert!(v < previous, "{layers} layers let through {v}, no less than {previous} with one fewer");
        previous = v;
    }
    // Away from the lock the plane is lit; so is everything in front of the first hair.
    assert_eq!(maps.visibility(0, Vec3::new(8.0, 0.0, 0.0)), 1.0);
    assert_eq!(maps.visibility(0, Vec3::new(1.5, LOCK_Y + 1.0, 0.0)), 1.0);
    assert_eq!(maps.visibility(0, Vec3::new(1.5, LOCK_Y + 0.01, 0.1)), 1.0);
}

#[test]
fn strands_inside_the_lock_are_shadowed_by_the_hair_in_front_of_them() {
    let options = DeepOpacityOptions { resolution: 256, absorption: 2.5, ..DeepOpacityOptions::default() };
    let maps =
        DeepOpacityMaps::build(&[light(LIGHT)], &[(curves(&stepped_lock(), RADIUS), Mat4::IDENTITY)], options).unwrap();
    // Over x ∈ [1, 2] all four sheets lie: the top one is lit, each lower one darker.
    let mut previous = 1.01f32;
    for k in 0..4 {
        let p = Vec3::new(1.5 + 0.5 * SPACING, LOCK_Y - k as f32 * LAYER_GAP, 0.1);
        let v = maps.visibility(0, p);
        if k == 0 {
            assert!(v > 0.97, "the top sheet shadows itself: {v}");
        }
        assert!(v < previous, "sheet {k}: {v}, not darker than {previous}");
        previous = v;
    }
    assert!(previous < 0.5, "the bottom sheet, under three others, gets {previous}");
}

/// Strands of random direction around a ball of radius 1.
fn groom(n: usize, segments: usize, seed: u64) -> Vec<Vec<Vec3>> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let d = Vec3::new(rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5).normalize_or(Vec3::Y);
            let mut p = d;
            let mut dir = d;
            let mut s = vec![p];
            for _ in 0..segments {
                dir = (dir + 0.3 * Vec3::new(rng.next() - 0.5, -0.5, rng.next() - 0.5)).normalize();
                p += 0.04 * dir;
                s.push(p);
            }
            s
        })
        .collect()
}

#[test]
fn the_same_input_gives_identical_maps_on_any_number_of_threads() {
    let lights = [light(Vec3::new(0.5, 1.8, 0.9)), light(Vec3::new(-0.2, 0.1, 0.3))];
    let occluders = [(curves(&groom(3000, 16, 11), 0.002), Mat4::from_scale(Vec3::splat(1.5)))];
    let options = DeepOpacityOptions { resolution: 128, ..DeepOpacityOptions::default() };
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    let a = pool(1).install(|| DeepOpacityMaps::build(&lights, &occluders, options).unwrap());
    let b = pool(2).install(|| DeepOpacityMaps::build(&lights, &occluders, options).unwrap());
    let c = pool(5).install(|| DeepOpacityMaps::build(&lights, &occluders, options).unwrap());
    let mut drawn = 0;
    for light in 0..2 {
        assert_eq!(a.layer_bounds(light), b.layer_bounds(light));
        for face in 0..FACE_COUNT {
            let (fa, ma) = a.face(light, face);
            for other in [&b, &c] {
                let (fb, mb) = other.face(light, face);
                assert_eq!(ma, mb);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert!(bits(&fa.depth) == bits(&fb.depth), "light {light} face {face}: depths differ");
                assert!(bits(&fa.opacity) == bits(&fb.opacity), "light {light} face {face}: opacities differ");
            }
            drawn += usize::from(!fa.depth.is_empty());
        }
    }
    assert!(drawn >= 7, "{drawn} faces drawn");
    let mut rng = Rng(3);
    let mut partial = 0;
    for _ in 0..2000 {
        let p = Vec3::new(rng.next() * 4.0 - 2.0, rng.next() * 4.0 - 2.0, rng.next() * 4.0 - 2.0);
        for l in 0..2 {
            let v = a.visibility(l, p);
            assert_eq!(v.to_bits(), c.visibility(l, p).to_bits());
            assert!((0.0..=1.0).contains(&v));
            partial += usize::from(v > 0.02 && v < 0.98);
        }
    }
    assert!(partial > 100, "only {partial} of 4000 lookups are fractional");
}

#[test]
fn without_occluders_or_for_other_lights_everything_is_lit() {
    let maps = DeepOpacityMaps::build(&[light(Vec3::ZERO)], &[], DeepOpacityOptions::default()).unwrap();
    assert_eq!(maps.visibility(0, Vec3::new(0.0, -3.0, 0.0)), 1.0);
    let maps = DeepOpacityMaps::build(
        &[light(LIGHT)],
        &[(curves(&stepped_lock(), RADIUS), Mat4::IDENTITY)],
        DeepOpacityOptions { resolution: 64, ..DeepOpacityOptions::default() },
    )
    .unwrap();
    assert!(maps.visibility(0, Vec3::new(2.0, 0.0, 0.0)) < 0.9);
    assert_eq!(maps.visibility(1, Vec3::new(2.0, 0.0, 0.0)), 1.0);
    assert_eq!(maps.visibility(0, LIGHT), 1.0);
    assert_eq!(maps.visibility(0, Vec3::splat(f32::NAN)), 1.0);
}

fn params(given: &[(&str, f64)]) -> grsh_engine::Result<StageParams> {
    let factory = grsh_deep_opacity::DeepOpacityFactory::default();
    let given: Vec<(String, ParamValue)> = given.iter().map(|(k, v)| (k.to_string(), ParamValue::Number(*v))).collect();
    StageParams::check(grsh_engine::ShadowProviderFactory::params(&factory), &given)
}

#[test]
fn the_plugin_registers_the_factory_and_bad_parameters_are_clear_errors() {
    let mut registry = Registry::new();
    registry.add(DeepOpacityPlugin).unwrap();
    let factory = registry.shadow_provider("deep-opacity").unwrap();
    assert_eq!(factory.name(), "deep-opacity");
    let names: Vec<&str> = factory.params().iter().map(|s| s.name).collect();
    assert_eq!(names, ["resolution", "layers", "layer_thickness", "absorption", "filter", "depth_bias"]);
    let lock = [(curves(&stepped_lock(), RADIUS), Mat4::IDENTITY)];
    let ok = params(&[("resolution", 64.0), ("layers", 3.0), ("filter", 2.0)]).unwrap();
    let provider = factory.build(&[light(LIGHT)], &lock, &ok).unwrap();
    assert!(provider.visibility(0, Vec3::new(3.0, 0.0, 0.0)) < 0.9);

    // Out of range: the error names the key, the range and the value.
    for (key, value, words) in [
        ("layers", 17.0, "1 to 16"),
        ("resolution", 100000.0, "1 to 8192"),
        ("layer_thickness", 0.0, "greater than 0"),
        ("absorption", -1.0, "at least 0"),
        ("filter", 0.5, "1 (bilinear) to 16"),
        ("depth_bias", -0.5, "at least 0"),
    ] {
        let e = params(&[(key, value)]).and_then(|p| factory.build(&[light(LIGHT)], &lock, &p).map(drop)).unwrap_err();
        let e = e.to_string();
        assert!(e.contains(key) && e.contains(words) && e.contains("deep-opacity"), "{key} = {value}: {e}");
    }
    // Not a whole number, or unknown: the engine's checks say so.
    let e = params(&[("layers", 2.5)]).unwrap_err().to_string();
    assert!(e.contains("layers"), "{e}");
    let e = params(&[("layer", 2.0)]).unwrap_err().to_string();
    assert!(e.contains("layers, layer_thickness") || e.contains("layer_thickness"), "{e}");
    // Bad strands are refused.
    let broken = CurveSet {
        points: vec![(Vec3::ZERO, 0.1)],
        strand_starts: vec![0, 5],
        strand_colours: vec![[1.0; 4]; 2],
        ..Default::default()
    };
    let e =
        DeepOpacityMaps::build(&[light(LIGHT)], &[(Arc::new(broken), Mat4::IDENTITY)], DeepOpacityOptions::default())
            .unwrap_err();
    assert!(e.to_string().contains("strand 0"), "{e}");
}

/// A light outside the hair's bounds gets one frustum fitted around the hair (face 0,
/// the other five empty): every strand point projects inside it and the hair fills a
/// good part of its texels, where a cube face, 90° wide, would spend most of them on
/// nothing. A light among the hair keeps the six faces.
#[test]
fn a_light_outside_the_hair_gets_one_frustum_fitted_around_it() {
    let lock = curves(&stepped_lock(), RADIUS);
    let options = DeepOpacityOptions { resolution: 128, ..DeepOpacityOptions::default() };
    let maps = DeepOpacityMaps::build(&[light(LIGHT)], &[(lock.clone(), Mat4::IDENTITY)], options).unwrap();
    let (face, m) = maps.face(0, 0);
    for other in 1..FACE_COUNT {
        assert!(maps.face(0, other).0.depth.is_empty(), "face {other} has maps");
    }
    for &(p, _) in &lock.points {
        let c = m * p.extend(1.0);
        assert!(c.x.abs() <= c.w && c.y.abs() <= c.w, "{p} projects to {c}, outside the fitted frustum");
    }
    let covered = face.depth.iter().filter(|d| d.is_finite()).count() as f32 / face.depth.len() as f32;
    assert!(covered > 0.2, "the lock covers {covered} of the fitted frustum's texels");
    // The lock seen from the middle of its bottom sheet's level: the light is inside the
    // hair's bounds, so every side is a cube face.
    let inside =
        DeepOpacityMaps::build(&[light(Vec3::new(0.5, LOCK_Y - 0.07, 0.0))], &[(lock, Mat4::IDENTITY)], options)
            .unwrap();
    let drawn = (0..FACE_COUNT).filter(|&f| !inside.face(0, f).0.depth.is_empty()).count();
    assert!(drawn >= 4, "a light among the hair draws {drawn} faces");
}

/// A strand under a sheet of hair: its `strand_visibility` leaves its own coverage out,
/// so it gets what the point would get with the strand taken away (the sheet's shadow
/// alone), while the plain `visibility` of the same point (for a surface there) also
/// counts the strand's own coverage spread over the layer it lies in.
#[test]
fn a_strand_is_not_shadowed_by_its_own_coverage() {
    // Layers thick enough that the strand's samples and the point looked up share one.
    let options =
        DeepOpacityOptions { resolution: 1024, absorption: 2.5, layer_thickness: 0.2, ..DeepOpacityOptions::default() };
    let sheet: Vec<Vec<Vec3>> = stepped_lock().into_iter().filter(|s| s[0].y == LOCK_Y).collect();
    // Deeper than the depth bias (0.0015 of the distance, 0.015) behind the sheet.
    let y = LOCK_Y - 0.03;
    let x = 1.5 + 0.5 * SPACING;
    let lower: Vec<Vec3> = (0..=8).map(|i| Vec3::new(x, y, -1.5 + 3.0 * i as f32 / 8.0)).collect();
    let mut with = sheet.clone();
    with.push(lower);
    let both = DeepOpacityMaps::build(&[light(LIGHT)], &[(curves(&with, RADIUS), Mat4::IDENTITY)], options).unwrap();
    let alone = DeepOpacityMaps::build(&[light(LIGHT)], &[(curves(&sheet, RADIUS), Mat4::IDENTITY)], options).unwrap();
    let (mut own, mut plain, mut without) = (0.0, 0.0, 0.0);
    for i in 0..40 {
        let p = Vec3::new(x, y, -1.0 + 2.0 * i as f32 / 40.0);
        own += both.strand_visibility(0, p, RADIUS) / 40.0;
        plain += both.visibility(0, p) / 40.0;
        without += alone.visibility(0, p) / 40.0;
    }
    assert!(without < 0.9, "the sheet lets {without} through to the strand under it");
    assert!((own - without).abs() <= 0.05 * without, "the strand's own visibility {own}, {without} without it");
    assert!(plain < own - 0.03, "the plain lookup {plain} leaves out nothing of the strand's own {own}");
}
