use std::sync::Arc;

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::{
    CustomGeometry, EngineError, Geometry, ParamSet, ParamValue, PrimitiveContext, PrimitiveFactory, Registry,
};

use super::*;

// ---------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------

/// SplitMix64: a small deterministic generator, so the tests need no dependency.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform on the unit sphere.
    fn direction(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0));
            let l2 = v.length_squared();
            if l2 > 1e-6 && l2 <= 1.0 {
                return v / l2.sqrt();
            }
        }
    }
}

/// The tori the randomised tests run on: default, thin, fat, large, tiny, and one more.
const TORI: [(f64, f64); 6] = [(1.0, 0.25), (1.0, 0.05), (1.0, 0.9), (20.0, 5.0), (0.01, 0.004), (3.0, 1.0)];

/// Makes a torus the way the shell does: registry, factory, checked params, primitive,
/// geometry description.
fn custom_torus(major: f64, minor: f64) -> Arc<dyn CustomGeometry> {
    let mut registry = Registry::new();
    registry.add(TorusPlugin).unwrap();
    let factory = registry.primitive_factory("torus").unwrap();
    let params = ParamSet::check(
        factory.params(),
        vec![("major_radius".into(), ParamValue::Number(major)), ("minor_radius".into(), ParamValue::Number(minor))],
    )
    .unwrap();
    let primitive = factory.create(&params, &PrimitiveContext { registry: &Registry::new() }).unwrap();
    assert_eq!(primitive.type_name(), "torus");
    match primitive.geometry().unwrap() {
        Geometry::Custom(c) => c,
        other => panic!("expected custom geometry, got {other:?}"),
    }
}

fn default_torus() -> Arc<dyn CustomGeometry> {
    custom_torus(DEFAULT_MAJOR_RADIUS, DEFAULT_MINOR_RADIUS)
}

/// `(sqrt(x² + z²) − R)² + y² − r²`: zero on the surface.
fn implicit(major: f64, minor: f64, p: DVec3) -> f64 {
    let ring = (p.x * p.x + p.z * p.z).sqrt() - major;
    ring * ring + p.y * p.y - minor * minor
}

/// The gradient of `implicit`, by central differences.
fn implicit_gradient(major: f64, minor: f64, p: DVec3) -> DVec3 {
    let h = 1e-6 * (major + minor);
    let f = |q: DVec3| implicit(major, minor, q);
    DVec3::new(
        f(p + DVec3::X * h) - f(p - DVec3::X * h),
        f(p + DVec3::Y * h) - f(p - DVec3::Y * h),
        f(p + DVec3::Z * h) - f(p - DVec3::Z * h),
    ) / (2.0 * h)
}

fn signed_distance(major: f64, minor: f64, p: DVec3) -> f64 {
    let ring = (p.x * p.x + p.z * p.z).sqrt() - major;
    (ring * ring + p.y * p.y).sqrt() - minor
}

/// Brute-force reference: march the ray in `f64` from `t_min`, in steps of
/// `max(|signed distance|, h)` with `h = 1e-7·(R + r)`. A step no longer than the distance
/// to the surface cannot cross it, so only dips shallower than about `h²/r` can be missed.
/// At the first sign change, bisect to `f64` precision. Returns `t` in the ray's own
/// parameterisation.
fn reference_hit(major: f64, minor: f64, origin: DVec3, direction: DVec3, t_min: f64, t_max: f64) -> Option<f64> {
    let length = direction.length();
    let u = direction / length;
    let outer = major + minor;
    // Beyond this the ray is outside the bounding sphere for good.
    let s_end = (t_max * length).min(origin.length() + outer * 1.01);
    let mut s = t_min * length;
    if s > s_end {
        return None;
    }
    let h = 1e-7 * outer;
    let sd = |s: f64| signed_distance(major, minor, origin + s * u);
    let mut g = sd(s);
    if g == 0.0 {
        return Some(s / length);
    }
    for _ in 0..50_000_000 {
        let next = (s + g.abs().max(h)).min(s_end);
        let g_next = sd(next);
        if g_next == 0.0 {
            return Some(next / length);
        }
        if (g_next < 0.0) != (g < 0.0) {
            let (mut a, mut b) = (s, next);
            for _ in 0..200 {
                let mid = 0.5 * (a + b);
                if mid <= a || mid >= b {
                    break;
                }
                if (sd(mid) < 0.0) == (g < 0.0) {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            return Some(0.5 * (a + b) / length);
        }
        if next >= s_end {
            return None;
        }
        s = next;
        g = g_next;
    }
    panic!("reference march did not finish");
}

/// A random ray for a torus: origins from inside the tube to four bounding radii away,
/// mostly aimed at the bounding box, with random direction lengths and `t` ranges.
struct TestRay {
    origin: Vec3,
    direction: Vec3,
    t_min: f32,
    t_max: f32,
}

fn random_ray(rng: &mut Rng, major: f64, minor: f64) -> TestRay {
    let outer = major + minor;
    loop {
        let origin = rng.direction() * rng.range(0.0, 4.0) * outer;
        let unit = if rng.unit() < 0.25 {
            rng.direction()
        } else {
            let target =
                DVec3::new(rng.range(-1.2, 1.2) * outer, rng.range(-1.2, 1.2) * minor, rng.range(-1.2, 1.2) * outer);
            let d = target - origin;
            if d.length() < 1e-3 * outer {
                continue;
            }
            d.normalize()
        };
        let length = rng.range(0.2, 5.0);
        let direction = (unit * length).as_vec3();
        if direction.length() == 0.0 {
            continue;
        }
        // The ray's scale in its own parameter: the bounding sphere's span.
        let span = (origin.length() + outer) / length;
        let t_min = if rng.unit() < 0.5 { 0.0 } else { rng.range(0.0, 0.7) * span } as f32;
        let t_max = if rng.unit() < 0.5 { f32::INFINITY } else { t_min + (rng.range(0.0, 1.5) * span) as f32 };
        return TestRay { origin: origin.as_vec3(), direction, t_min, t_max };
    }
}

fn hit_point(ray: &TestRay, t: f32) -> DVec3 {
    ray.origin.as_dvec3() + f64::from(t) * ray.direction.as_dvec3()
}

/// The cosine between the ray and the surface normal at `p`: near 0 for grazing rays.
fn incidence(major: f64, minor: f64, direction: DVec3, p: DVec3) -> f64 {
    let n = implicit_gradient(major, minor, p).normalize();
    n.dot(direction.normalize()).abs()
}

fn assert_close(got: f32, want: f64, tol: f64, what: &str) {
    assert!((f64::from(got) - want).abs() <= tol, "{what}: got {got}, want {want}");
}

// ---------------------------------------------------------------------------------------
// Plugin, factory and parameters
// ---------------------------------------------------------------------------------------

#[test]
fn plugin_registers_the_torus_factory() {
    let mut registry = Registry::new();
    registry.add(TorusPlugin).unwrap();
    assert_eq!(registry.plugin_names(), vec!["torus"]);
    let factory = registry.primitive_factory("torus").expect("torus factory registered");
    assert_eq!(factory.type_name(), "torus");
    assert!(!factory.summary().is_empty());
    let params: Vec<_> = factory.params().iter().map(|p| (p.name, p.default.clone())).collect();
    assert_eq!(
        params,
        vec![("major_radius", Some(ParamValue::Number(1.0))), ("minor_radius", Some(ParamValue::Number(0.25))),]
    );
    assert!(factory.params().iter().all(|p| p.doc.contains("scene units")));
}

#[test]
fn registering_the_plugin_twice_is_an_error() {
    let mut registry = Registry::new();
    registry.add(TorusPlugin).unwrap();
    let err = registry.add(TorusPlugin).err().expect("second add must fail");
    assert!(matches!(err, EngineError::DuplicatePlugin(ref name) if name == "torus"), "{err:?}");
    assert!(err.to_string().contains("already registered"), "{err}");
    assert_eq!(registry.plugin_names(), vec!["torus"]);
    assert_eq!(registry.primitive_factories().count(), 1);
}

#[test]
fn registering_a_second_torus_factory_is_an_error() {
    let mut registry = Registry::new();
    registry.add(TorusPlugin).unwrap();
    let err = registry.register_primitive(TorusFactory::new()).unwrap_err();
    assert!(matches!(err, EngineError::DuplicateName { .. }), "{err:?}");
}

#[test]
fn defaults_make_the_documented_torus() {
    let factory = TorusFactory::new();
    let params = ParamSet::check::<ParamValue>(factory.params(), vec![]).unwrap();
    let primitive = factory.create(&params, &PrimitiveContext { registry: &Registry::new() }).unwrap();
    let Geometry::Custom(custom) = primitive.geometry().unwrap() else { panic!("not custom geometry") };
    assert_eq!(custom.part_count(), 1);
    let b = custom.bounds(0);
    assert_eq!(b.min, Vec3::new(-1.25, -0.25, -1.25));
    assert_eq!(b.max, Vec3::new(1.25, 0.25, 1.25));
    assert_eq!(primitive.geometry().unwrap().bounds(), b);
}

#[test]
fn given_parameters_are_used() {
    let custom = custom_torus(2.0, 0.5);
    let b = custom.bounds(0);
    assert_eq!(b.min, Vec3::new(-2.5, -0.5, -2.5));
    assert_eq!(b.max, Vec3::new(2.5, 0.5, 2.5));
    // Whole numbers are accepted for numbers, as scripts write them.
    let factory = TorusFactory::new();
    let params = ParamSet::check(factory.params(), vec![("major_radius".into(), ParamValue::Count(3))]).unwrap();
    assert!(factory.create(&params, &PrimitiveContext { registry: &Registry::new() }).is_ok());
}

#[test]
fn invalid_parameters_are_errors_naming_the_parameter_and_value() {
    let factory = TorusFactory::new();
    let cases: [(f64, f64, &str, &str); 6] = [
        (-1.0, 0.25, "major_radius", "-1"),
        (0.0, 0.25, "major_radius", "0"),
        (1.0, 0.0, "minor_radius", "0"),
        (1.0, -0.5, "minor_radius", "-0.5"),
        (1.0, 1.5, "minor_radius", "1.5"),
        (2.0, 2.0, "minor_radius", "2"),
    ];
    for (major, minor, name, value) in cases {
        let params = ParamSet::check(
            factory.params(),
            vec![
                ("major_radius".into(), ParamValue::Number(major)),
                ("minor_radius".into(), ParamValue::Number(minor)),
            ],
        )
        .unwrap();
        let err = factory
            .create(&params, &PrimitiveContext { registry: &Registry::new() })
            .err()
            .unwrap_or_else(|| panic!("R = {major}, r = {minor} was accepted"));
        assert!(matches!(err, EngineError::Param(_)), "{err:?}");
        let message = err.to_string();
        assert!(message.contains(name) && message.contains(value), "R = {major}, r = {minor}: {message}");
    }
    // The ring comparison names both parameters.
    let err = TorusGeometry::new(1.0, 1.5).unwrap_err().to_string();
    assert!(err.contains("major_radius") && err.contains("smaller"), "{err}");
    // Non-finite values never get past the geometry either.
    let err = TorusGeometry::new(f64::INFINITY, 0.25).unwrap_err().to_string();
    assert!(err.contains("major_radius") && err.contains("finite"), "{err}");
    assert!(TorusGeometry::new(1.0, f64::NAN).unwrap_err().to_string().contains("minor_radius"));
}

#[test]
fn misspelled_parameters_list_the_valid_ones() {
    let factory = TorusFactory::new();
    let err = ParamSet::check(factory.params(), vec![("radius".into(), ParamValue::Number(1.0))]).unwrap_err();
    assert!(err.to_string().contains("major_radius, minor_radius"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Known rays
// ---------------------------------------------------------------------------------------

#[test]
fn ray_along_x_hits_all_four_crossings_in_order() {
    let torus = default_torus();
    let origin = Vec3::new(5.0, 0.0, 0.0);
    let direction = Vec3::new(-1.0, 0.0, 0.0);
    let expected = [(1.25, 1.0), (0.75, -1.0), (-0.75, 1.0), (-1.25, -1.0)];
    let mut t_min = 0.0;
    for (x, normal_x) in expected {
        let hit = torus.intersect(0, origin, direction, t_min, f32::INFINITY).expect("hit");
        assert_close(hit.t, 5.0 - x, 1e-6, "t");
        let n = hit.normal.normalize();
        assert!((n - Vec3::new(normal_x, 0.0, 0.0)).length() < 1e-6, "normal at x = {x}: {n}");
        t_min = hit.t + 1e-3;
    }
    assert_eq!(torus.intersect(0, origin, direction, t_min, f32::INFINITY), None);
}

#[test]
fn rays_along_z_and_down_y_hit_known_points() {
    let torus = default_torus();
    let hit = torus.intersect(0, Vec3::new(0.0, 0.0, -5.0), Vec3::Z, 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 5.0 - 1.25, 1e-6, "along z");
    assert!((hit.normal.normalize() - Vec3::NEG_Z).length() < 1e-6);
    // Straight down onto the top of the tube at x = R.
    let hit = torus.intersect(0, Vec3::new(1.0, 5.0, 0.0), Vec3::NEG_Y, 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 5.0 - 0.25, 1e-6, "down y");
    assert!((hit.normal.normalize() - Vec3::Y).length() < 1e-6);
    // Diagonal in xz at 45°, through the tube's centre line.
    let d = Vec3::new(-1.0, 0.0, -1.0);
    let hit = torus.intersect(0, Vec3::new(3.0, 0.0, 3.0), d, 0.0, f32::INFINITY).unwrap();
    let p = Vec3::new(3.0, 0.0, 3.0) + hit.t * d;
    assert!((p.length() - 1.25).abs() < 1e-6, "{p}");
}

#[test]
fn non_unit_directions_rescale_t() {
    let torus = default_torus();
    let hit = torus.intersect(0, Vec3::new(5.0, 0.0, 0.0), Vec3::new(-2.0, 0.0, 0.0), 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 1.875, 1e-6, "|d| = 2");
    let hit = torus.intersect(0, Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -0.5), 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 7.5, 1e-5, "|d| = 0.5");
    let hit = torus.intersect(0, Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -1e-3), 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 3750.0, 3750.0 * 1e-6, "|d| = 0.001");
}

#[test]
fn ray_through_the_hole_misses() {
    let torus = default_torus();
    assert_eq!(torus.intersect(0, Vec3::new(0.0, 5.0, 0.0), Vec3::NEG_Y, 0.0, f32::INFINITY), None);
    assert_eq!(torus.intersect(0, Vec3::new(0.0, -5.0, 0.0), Vec3::new(0.0, 3.0, 0.0), 0.0, f32::INFINITY), None);
    // Tilted through the hole, clear of the inner rim (R − r = 0.75).
    let d = Vec3::new(0.1, -1.0, 0.05);
    assert_eq!(torus.intersect(0, Vec3::new(-0.5, 5.0, -0.25), d, 0.0, f32::INFINITY), None);
    // Rays that pass beside the torus miss too.
    assert_eq!(torus.intersect(0, Vec3::new(5.0, 0.3, 0.0), Vec3::NEG_X, 0.0, f32::INFINITY), None);
    assert_eq!(torus.intersect(0, Vec3::new(1.3, 5.0, 0.0), Vec3::NEG_Y, 0.0, f32::INFINITY), None);
}

#[test]
fn grazing_ray_tangent_to_the_top_hits_at_the_tangent_point() {
    let torus = default_torus();
    // y = r = 0.25 is exact in f32: the ray touches the top of the tube at (−R, r, 0) and
    // (R, r, 0), a double root with no sign change.
    let origin = Vec3::new(-5.0, 0.25, 0.0);
    let hit = torus.intersect(0, origin, Vec3::X, 0.0, f32::INFINITY).expect("tangent ray must hit");
    let p = origin + hit.t * Vec3::X;
    assert!((p - Vec3::new(-1.0, 0.25, 0.0)).length() < 1e-4, "hit at {p}");
    assert!((hit.normal.normalize() - Vec3::Y).length() < 1e-3, "normal {}", hit.normal);
    // After the first touch, the second.
    let hit2 = torus.intersect(0, origin, Vec3::X, hit.t + 0.1, f32::INFINITY).expect("second touch");
    assert!(((origin + hit2.t * Vec3::X) - Vec3::new(1.0, 0.25, 0.0)).length() < 1e-4);
    // Tangent to the outer equator, along z at x = R + r.
    let origin = Vec3::new(1.25, 0.0, -5.0);
    let hit = torus.intersect(0, origin, Vec3::Z, 0.0, f32::INFINITY).expect("tangent to the equator");
    assert!(((origin + hit.t * Vec3::Z) - Vec3::new(1.25, 0.0, 0.0)).length() < 1e-4);
    // Just above the top misses; just below crosses near the tangent point.
    assert_eq!(torus.intersect(0, Vec3::new(-5.0, 0.2501, 0.0), Vec3::X, 0.0, f32::INFINITY), None);
    let origin = Vec3::new(-5.0, 0.2499, 0.0);
    let hit = torus.intersect(0, origin, Vec3::X, 0.0, f32::INFINITY).expect("just below the top");
    let p = origin + hit.t * Vec3::X;
    let expected_x = -1.0 - (0.25f64 * 0.25 - 0.2499f64 * 0.2499).sqrt();
    assert!((f64::from(p.x) - expected_x).abs() < 1e-4, "{p} vs x = {expected_x}");
}

#[test]
fn t_range_is_respected() {
    let torus = default_torus();
    let (o, d) = (Vec3::new(5.0, 0.0, 0.0), Vec3::NEG_X);
    // The first crossing is at t = 3.75, the second at 4.25.
    assert_eq!(torus.intersect(0, o, d, 0.0, 3.7), None);
    assert_close(torus.intersect(0, o, d, 0.0, 3.8).unwrap().t, 3.75, 1e-6, "t_max above first");
    assert_close(torus.intersect(0, o, d, 3.8, 10.0).unwrap().t, 4.25, 1e-6, "t_min past first");
    assert_eq!(torus.intersect(0, o, d, 4.3, 5.7), None);
    assert_eq!(torus.intersect(0, o, d, 6.3, f32::INFINITY), None);
    assert_eq!(torus.intersect(0, o, d, 5.0, 4.0), None);
    // Hits behind the origin are not hits.
    assert_eq!(torus.intersect(0, o, Vec3::X, 0.0, f32::INFINITY), None);
    // A negative t_min reaches behind the origin.
    let back = torus.intersect(0, Vec3::new(0.0, 0.0, 0.0), Vec3::X, -10.0, f32::INFINITY).unwrap();
    assert_close(back.t, -1.25, 1e-6, "negative t_min");
}

#[test]
fn ray_from_inside_the_tube_hits_its_wall() {
    let torus = default_torus();
    let hit = torus.intersect(0, Vec3::new(1.0, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 0.25, 1e-6, "exit");
    assert!((hit.normal.normalize() - Vec3::X).length() < 1e-6, "the normal points out of the tube");
    let hit = torus.intersect(0, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 2.0, 0.0), 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 0.125, 1e-6, "exit upwards");
}

#[test]
fn distant_rays_keep_their_precision() {
    let torus = default_torus();
    let hit = torus.intersect(0, Vec3::new(1e4, 0.0, 0.0), Vec3::NEG_X, 0.0, f32::INFINITY).unwrap();
    assert_close(hit.t, 1e4 - 1.25, 1e4 * 1e-7, "from 10⁴ away");
    // From far away at an angle, onto the top of the tube.
    let target = DVec3::new(0.0, 0.25, 1.0);
    let origin = DVec3::new(3e3, 2e3, -1e3);
    let d = (target - origin).normalize();
    let hit = torus.intersect(0, origin.as_vec3(), d.as_vec3(), 0.0, f32::INFINITY).unwrap();
    let p = origin + f64::from(hit.t) * d.as_vec3().as_dvec3();
    assert!(implicit(1.0, 0.25, p).abs() < 1e-3, "{p}");
}

#[test]
fn degenerate_rays_miss() {
    let torus = default_torus();
    assert_eq!(torus.intersect(0, Vec3::new(5.0, 0.0, 0.0), Vec3::ZERO, 0.0, f32::INFINITY), None);
    assert_eq!(torus.intersect(0, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY), None);
    assert_eq!(torus.intersect(0, Vec3::new(5.0, 0.0, 0.0), Vec3::new(f32::NAN, 0.0, 0.0), 0.0, 1.0), None);
    assert_eq!(torus.intersect(0, Vec3::new(5.0, 0.0, 0.0), Vec3::NEG_X, f32::NAN, 10.0), None);
}

// ---------------------------------------------------------------------------------------
// Random rays
// ---------------------------------------------------------------------------------------

#[test]
fn random_hits_lie_on_the_surface_with_perpendicular_normals() {
    let mut rng = Rng(0x7043_5e11);
    let mut hits = 0;
    for (major, minor) in TORI {
        let torus = custom_torus(major, minor);
        let scale = (major + minor).powi(2).max(1.0);
        let bounds = torus.bounds(0);
        for _ in 0..4000 {
            let ray = random_ray(&mut rng, major, minor);
            let Some(hit) = torus.intersect(0, ray.origin, ray.direction, ray.t_min, ray.t_max) else { continue };
            hits += 1;
            assert!(ray.t_min <= hit.t && hit.t <= ray.t_max, "t = {} outside [{}, {}]", hit.t, ray.t_min, ray.t_max);
            let p = hit_point(&ray, hit.t);
            let residual = implicit(major, minor, p);
            assert!(residual.abs() <= 1e-4 * scale, "R = {major}, r = {minor}: residual {residual} at {p}");
            let slack = 1e-5 * (major + minor);
            let (lo, hi) = (bounds.min.as_dvec3() - slack, bounds.max.as_dvec3() + slack);
            assert!(p.cmpge(lo).all() && p.cmple(hi).all(), "{p} outside the bounds");
            let n = hit.normal.as_dvec3().normalize();
            let g = implicit_gradient(major, minor, p).normalize();
            assert!(n.cross(g).length() < 1e-3, "normal {n} vs gradient {g} at {p}");
            assert!(n.dot(g) > 0.0, "normal {n} points inwards at {p}");
        }
    }
    assert!(hits > 8_000, "too few hits ({hits}) to mean anything");
}

#[test]
fn random_rays_agree_with_a_ray_marching_reference() {
    let mut rng = Rng(0x5eed_0f70);
    let (mut rays, mut hits, mut grazing) = (0, 0, 0);
    for (major, minor) in TORI {
        let torus = custom_torus(major, minor);
        for _ in 0..2500 {
            let ray = random_ray(&mut rng, major, minor);
            rays += 1;
            let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
            let reference = reference_hit(major, minor, o, d, f64::from(ray.t_min), f64::from(ray.t_max));
            let got = torus.intersect(0, ray.origin, ray.direction, ray.t_min, ray.t_max).map(|h| f64::from(h.t));
            let agree = match (got, reference) {
                (None, None) => true,
                (Some(a), Some(b)) => (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                _ => false,
            };
            if got.is_some() {
                hits += 1;
            }
            if agree {
                continue;
            }
            // The only excuse is a grazing ray: the earlier of the two hits must be where
            // the ray runs (nearly) tangent to the surface.
            let earlier = match (got, reference) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => unreachable!(),
            };
            let p = o + earlier * d;
            let cos = incidence(major, minor, d, p);
            assert!(
                cos < 1e-3 && signed_distance(major, minor, p).abs() < 1e-5 * (major + minor),
                "R = {major}, r = {minor}, origin {o}, direction {d}, t in [{}, {}]: solver {got:?}, reference {reference:?} (cos {cos})",
                ray.t_min,
                ray.t_max
            );
            grazing += 1;
        }
    }
    assert!(hits > rays / 3, "only {hits} of {rays} rays hit");
    assert!(grazing <= rays / 1000, "{grazing} grazing disagreements in {rays} rays");
}

#[test]
fn exact_tangent_rays_never_miss() {
    let mut rng = Rng(0x07a9_6e27);
    let mut touched = 0;
    for (major, minor) in TORI {
        let torus = TorusGeometry::new(major, minor).unwrap();
        let outer = major + minor;
        for _ in 0..3000 {
            // A random surface point, its normal, and a random tangent direction there.
            let (theta, phi) = (rng.range(0.0, std::f64::consts::TAU), rng.range(0.0, std::f64::consts::TAU));
            let n = DVec3::new(phi.cos() * theta.cos(), phi.sin(), phi.cos() * theta.sin());
            let p = DVec3::new(major * theta.cos(), 0.0, major * theta.sin()) + minor * n;
            let a = rng.direction();
            let tangent = (a - a.dot(n) * n).normalize();
            let length = rng.range(0.2, 5.0);
            let origin = p - 3.0 * outer * tangent;
            let t_touch = 3.0 * outer / length;
            let (t, normal) = torus
                .intersect_f64(origin, tangent * length, 0.0, f64::INFINITY)
                .unwrap_or_else(|| panic!("R = {major}, r = {minor}: the ray tangent at {p} missed"));
            let q = origin + t * tangent * length;
            assert!(t <= t_touch * (1.0 + 1e-6), "hit at t = {t} beyond the tangent point at {t_touch}");
            assert!(signed_distance(major, minor, q).abs() < 1e-9 * outer, "{q} is off the surface");
            let g = implicit_gradient(major, minor, q).normalize();
            assert!((normal - g).length() < 1e-4, "normal {normal} vs gradient {g} at {q}");
            if (q - p).length() < 1e-6 * outer {
                touched += 1;
            }
        }
    }
    // Most rays hit at the touch itself (about 78%); the rest cross the torus earlier.
    assert!(touched > TORI.len() * 3000 / 2, "only {touched} rays hit at their tangent point");
}

// ---------------------------------------------------------------------------------------
// Tessellation and bounds
// ---------------------------------------------------------------------------------------

#[test]
fn tessellation_is_a_closed_outward_mesh_on_the_surface() {
    let (major, minor) = (1.0, 0.25);
    let torus = default_torus();
    let mesh = torus.tessellate().expect("preview mesh");
    mesh.validate().unwrap();
    let (nu, nv) = (PREVIEW_MAJOR_SEGMENTS as usize, PREVIEW_MINOR_SEGMENTS as usize);
    assert_eq!((nu, nv), (48, 24));
    assert_eq!(mesh.positions.len(), nu * nv);
    assert_eq!(mesh.triangles.len(), 2 * nu * nv);
    for p in &mesh.positions {
        assert!(implicit(major, minor, p.as_dvec3()).abs() < 1e-6, "{p} is off the surface");
    }
    let b = torus.bounds(0);
    let mb = mesh.bounds();
    assert!(mb.min.cmpge(b.min).all() && mb.max.cmple(b.max).all(), "mesh {mb:?} outside bounds {b:?}");
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|i| mesh.positions[i as usize].as_dvec3());
        let face = (b - a).cross(c - a);
        let centroid = (a + b + c) / 3.0;
        let outward = implicit_gradient(major, minor, centroid);
        assert!(face.dot(outward) > 0.0, "triangle {tri:?} faces inwards");
    }
    // Closed: every edge is shared by exactly two triangles, once in each direction.
    let mut edges = std::collections::HashMap::new();
    for tri in &mesh.triangles {
        for k in 0..3 {
            *edges.entry((tri[k], tri[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(i, j), &count) in &edges {
        assert_eq!(count, 1, "edge {i}-{j} used {count} times");
        assert_eq!(edges.get(&(j, i)), Some(&1), "edge {i}-{j} has no twin");
    }
}

#[test]
fn bounds_are_tight() {
    for (major, minor) in TORI {
        let torus = custom_torus(major, minor);
        let b = torus.bounds(0);
        let (outer, r) = (major + minor, minor);
        for (got, want) in [(b.max.x, outer), (b.max.y, r), (b.max.z, outer), (-b.min.x, outer), (-b.min.y, r)] {
            assert!(f64::from(got) >= want, "bound {got} cuts off {want}");
            assert!(f64::from(got) <= want * (1.0 + 1e-6), "bound {got} is loose for {want}");
        }
        // The extreme points are hit, so nothing tighter would do.
        let top =
            torus.intersect(0, Vec3::new(major as f32, 10.0 * outer as f32, 0.0), Vec3::NEG_Y, 0.0, f32::INFINITY);
        let top = top.expect("top of the tube");
        assert!((10.0 * outer - f64::from(top.t) - r).abs() < 1e-5 * outer);
    }
}
