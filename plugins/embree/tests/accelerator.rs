//! The accelerator against real Embree: exact hits through instances, occlusion, custom
//! geometry, curves, errors, and multi-threaded tracing.

use std::sync::Arc;

use grsh_embree::{enable_flush_denormals, flush_denormals_enabled, sys, Device, EmbreeAccelerator, EmbreePlugin};
use grsh_engine::glam::{Mat3, Mat4, Quat, Vec3};
use grsh_engine::{
    Aabb, Accelerator, CurveSet, CustomGeometry, CustomHit, EngineError, Geometry, Hit, InstanceDesc, Ray, Registry,
    SceneGeometry, SphereSet, TraceableScene, TriangleMesh,
};
use rayon::prelude::*;

fn ray(origin: Vec3, direction: Vec3) -> Ray {
    Ray { origin, direction }
}

fn instance(prototype: usize, world_from_object: Mat4) -> InstanceDesc {
    InstanceDesc { prototype, world_from_object }
}

fn build(prototypes: Vec<Geometry>, instances: Vec<InstanceDesc>) -> Box<dyn TraceableScene> {
    let accel = EmbreeAccelerator::new();
    accel.prepare_thread();
    accel.build(&SceneGeometry { prototypes, instances }).unwrap()
}

fn assert_parallel(a: Vec3, b: Vec3, tol: f32, what: &str) {
    let (a, b) = (a.normalize(), b.normalize());
    assert!((a - b).length() < tol, "{what}: normal {a} is not {b}");
}

fn unit_sphere() -> Geometry {
    Geometry::Spheres(Arc::new(SphereSet { spheres: vec![(Vec3::ZERO, 1.0)] }))
}

#[test]
fn the_plugin_registers_the_accelerator() {
    let mut registry = Registry::new();
    registry.add(EmbreePlugin).unwrap();
    assert_eq!(registry.plugin_names(), vec!["embree"]);
    let accel = registry.accelerator("embree").unwrap();
    assert_eq!(accel.name(), "embree");
}

#[test]
fn prepare_thread_sets_ftz_and_daz() {
    std::thread::spawn(|| {
        EmbreeAccelerator::new().prepare_thread();
        assert!(flush_denormals_enabled() || !cfg!(target_arch = "x86_64"));
    })
    .join()
    .unwrap();
}

/// An ellipsoid: the unit sphere through a non-uniform scale, a rotation and a translation.
#[test]
fn sphere_hit_distance_and_normal_through_a_non_uniformly_scaled_instance() {
    let scale = Vec3::new(2.0, 1.0, 0.5);
    let rotation = Quat::from_rotation_y(0.3) * Quat::from_rotation_x(-0.2);
    let centre = Vec3::new(0.5, -0.25, -10.0);
    let m = Mat4::from_scale_rotation_translation(scale, rotation, centre);
    let scene = build(vec![unit_sphere()], vec![instance(0, m)]);

    let inv = m.inverse();
    for (o, d) in [
        (Vec3::new(0.5, 0.3, 0.0), Vec3::new(0.02, -0.05, -1.0)),
        (Vec3::new(-3.0, 1.0, -2.0), Vec3::new(0.3, -0.1, -0.9)),
        (Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.05, -0.025, -1.0) * 3.0), // not unit length
    ] {
        // Reference: solve |o' + t d'|² = 1 in object space, in f64.
        let o_obj = inv.transform_point3(o).as_dvec3();
        let d_obj = inv.transform_vector3(d).as_dvec3();
        let (a, b, c) = (d_obj.dot(d_obj), 2.0 * o_obj.dot(d_obj), o_obj.dot(o_obj) - 1.0);
        let disc = b * b - 4.0 * a * c;
        assert!(disc > 0.0, "reference ray must hit");
        let t = ((-b - disc.sqrt()) / (2.0 * a)) as f32;
        let p_obj = o_obj + d_obj * t as f64;
        // World normal of the ellipsoid: inverse transpose times the object normal.
        let n = (Mat3::from_mat4(inv).transpose() * p_obj.as_vec3()).normalize();

        let hit = scene.intersect(&ray(o, d), 0.0, f32::INFINITY).expect("hit");
        assert!((hit.t - t).abs() < 1e-4, "t = {} but expected {t}", hit.t);
        assert_eq!((hit.instance, hit.part), (0, 0));
        assert!((hit.normal.normalize() - n).length() < 1e-4, "normal {} but expected {n}", hit.normal.normalize());
        // Also from the other end of the segment: [t + ε, ∞) finds the far side.
        let far = scene.intersect(&ray(o, d), t + 1e-3, f32::INFINITY).expect("far side");
        assert!(far.t > t + 1e-3);
        assert!(far.normal.normalize().dot(n) < 0.99);
    }
}

#[test]
fn triangle_hits_report_the_triangle_and_a_world_normal() {
    // A unit cube, rotated 90° about z and moved: the face hit is known exactly.
    let cube = TriangleMesh::cuboid(Vec3::ZERO, Vec3::ONE);
    let m = Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0)) * Mat4::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let scene = build(vec![Geometry::Triangles(Arc::new(cube.clone()))], vec![instance(0, m)]);

    // The cube now spans x in [4, 5], y in [0, 1], z in [0, 1]. Shoot along -z from above.
    let hit = scene.intersect(&ray(Vec3::new(4.3, 0.6, 3.0), Vec3::new(0.0, 0.0, -2.0)), 0.0, 100.0).unwrap();
    assert!((hit.t - 1.0).abs() < 1e-5, "t = {}", hit.t);
    assert_eq!(hit.instance, 0);
    // The top face (z = 1) is triangles 2 and 3 of `cuboid` (quad [4, 5, 6, 7]).
    assert!(hit.part == 2 || hit.part == 3, "part {}", hit.part);
    let [a, b, c] = cube.triangles[hit.part as usize].map(|i| m.transform_point3(cube.positions[i as usize]));
    assert_parallel(hit.normal, (b - a).cross(c - a), 1e-5, "top face");
    assert_parallel(hit.normal, Vec3::Z, 1e-5, "top face");

    // Shoot along +x: the face x = 4 of the world box, which was the y = 0 face... check it is
    // parallel to x whichever triangle it is.
    let hit = scene.intersect(&ray(Vec3::new(0.0, 0.5, 0.5), Vec3::X), 0.0, 100.0).unwrap();
    assert!((hit.t - 4.0).abs() < 1e-5);
    assert_parallel(hit.normal.abs(), Vec3::X, 1e-5, "side face");
    // Misses: beside it, and a segment that ends before it.
    assert!(scene.intersect(&ray(Vec3::new(0.0, 2.5, 0.5), Vec3::X), 0.0, 100.0).is_none());
    assert!(scene.intersect(&ray(Vec3::new(0.0, 0.5, 0.5), Vec3::X), 0.0, 3.9).is_none());
    let bounds = scene.bounds();
    assert!((bounds.min - Vec3::new(4.0, 0.0, 0.0)).abs().max_element() < 1e-5, "{bounds:?}");
    assert!((bounds.max - Vec3::new(5.0, 1.0, 1.0)).abs().max_element() < 1e-5, "{bounds:?}");
}

#[test]
fn occlusion_respects_the_segment() {
    let scene = build(vec![unit_sphere()], vec![instance(0, Mat4::from_translation(Vec3::new(0.0, 0.0, -5.0)))]);
    let r = ray(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0));
    assert!(scene.occluded(&r, 0.0, f32::INFINITY));
    assert!(scene.occluded(&r, 0.0, 4.5));
    assert!(!scene.occluded(&r, 0.0, 3.9), "the sphere starts at t = 4");
    assert!(!scene.occluded(&r, 6.1, 100.0), "the sphere ends at t = 6");
    assert!(scene.occluded(&r, 5.5, 100.0), "inside the sphere, the far side blocks");
    assert!(!scene.occluded(&ray(Vec3::ZERO, Vec3::new(0.0, 1.0, -1.0)), 0.0, f32::INFINITY));
    assert!(!scene.occluded(&ray(Vec3::ZERO, Vec3::Z), 0.0, f32::INFINITY));
    // Degenerate queries are misses, not errors.
    assert!(!scene.occluded(&r, 5.0, 1.0));
    assert!(!scene.occluded(&ray(Vec3::ZERO, Vec3::ZERO), 0.0, 1.0));
    assert!(scene.intersect(&ray(Vec3::NAN, Vec3::Z), 0.0, 1.0).is_none());
}

/// An axis-aligned box, two parts: [0,1]³ and [2,3]×[0,1]², intersected by slabs.
struct Boxes {
    calls: std::sync::atomic::AtomicUsize,
}

impl Boxes {
    fn new() -> Boxes {
        Boxes { calls: Default::default() }
    }
    fn part_box(part: usize) -> Aabb {
        let x = 2.0 * part as f32;
        Aabb::new(Vec3::new(x, 0.0, 0.0), Vec3::new(x + 1.0, 1.0, 1.0))
    }
}

fn slab_hit(b: Aabb, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
    let inv = d.recip();
    let t0 = (b.min - o) * inv;
    let t1 = (b.max - o) * inv;
    let near = t0.min(t1);
    let far = t0.max(t1);
    let (enter, exit) = (near.max_element(), far.min_element());
    if enter > exit {
        return None;
    }
    let (t, planes) = if enter >= t_min { (enter, near) } else { (exit, far) };
    if t < t_min || t > t_max {
        return None;
    }
    let axis = if t == planes.x {
        Vec3::X
    } else if t == planes.y {
        Vec3::Y
    } else {
        Vec3::Z
    };
    // Outward normal: against the ray on entry, along it on exit.
    let sign = if t == enter { -d.dot(axis).signum() } else { d.dot(axis).signum() };
    Some(CustomHit { t, normal: axis * sign })
}

impl CustomGeometry for Boxes {
    fn part_count(&self) -> usize {
        2
    }
    fn bounds(&self, part: usize) -> Aabb {
        Boxes::part_box(part)
    }
    fn intersect(&self, part: usize, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
        self.calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        slab_hit(Boxes::part_box(part), o, d, t_min, t_max)
    }
}

#[test]
fn custom_geometry_hits_through_the_accelerator_with_world_normals() {
    let boxes = Arc::new(Boxes::new());
    // Scale x by 2, rotate 90° about y (object +x goes to world -z), move up by 10.
    let m = Mat4::from_translation(Vec3::new(0.0, 10.0, 0.0))
        * Mat4::from_rotation_y(std::f32::consts::FRAC_PI_2)
        * Mat4::from_scale(Vec3::new(2.0, 1.0, 1.0));
    let scene = build(
        vec![unit_sphere(), Geometry::Custom(boxes.clone())],
        vec![instance(0, Mat4::from_translation(Vec3::new(0.0, -10.0, 0.0))), instance(1, m)],
    );
    // World boxes: part 0 spans x in [0,1], y in [10,11], z in [-2,0]; part 1 z in [-6,-4].
    let down = Vec3::new(0.0, -1.0, 0.0);
    let hit = scene.intersect(&ray(Vec3::new(0.5, 20.0, -1.0), down), 0.0, f32::INFINITY).unwrap();
    assert_eq!((hit.instance, hit.part), (1, 0));
    assert!((hit.t - 9.0).abs() < 1e-5, "t = {}", hit.t);
    assert_parallel(hit.normal, Vec3::Y, 1e-6, "top of part 0");

    let hit = scene.intersect(&ray(Vec3::new(0.5, 20.0, -5.0), down), 0.0, f32::INFINITY).unwrap();
    assert_eq!((hit.instance, hit.part), (1, 1));
    assert_parallel(hit.normal, Vec3::Y, 1e-6, "top of part 1");

    // Along +z into part 1's far end: world normal -z... object face x = 3 has normal +x,
    // which the rotation sends to -z.
    let hit = scene.intersect(&ray(Vec3::new(0.5, 10.5, -20.0), Vec3::Z), 0.0, f32::INFINITY).unwrap();
    assert_eq!((hit.instance, hit.part), (1, 1));
    assert!((hit.t - 14.0).abs() < 1e-5, "t = {}", hit.t);
    assert_parallel(hit.normal, -Vec3::Z, 1e-6, "end of part 1");

    // Between the parts: nothing; beside the boxes, the sphere below.
    let hit = scene.intersect(&ray(Vec3::new(0.5, 20.0, -3.0), down), 0.0, f32::INFINITY);
    assert!(hit.is_none(), "{hit:?}");
    let hit = scene.intersect(&ray(Vec3::new(0.5, 20.0, 0.5), down), 0.0, f32::INFINITY).unwrap();
    assert_eq!(hit.instance, 0);
    assert!((hit.t - (30.0 - 0.5f32.sqrt())).abs() < 1e-4, "t = {}", hit.t);

    // Occlusion goes through the occluded callback.
    assert!(scene.occluded(&ray(Vec3::new(0.5, 20.0, -1.0), down), 0.0, 9.5));
    assert!(!scene.occluded(&ray(Vec3::new(0.5, 20.0, -1.0), down), 0.0, 8.5));
    assert!(boxes.calls.load(std::sync::atomic::Ordering::Relaxed) > 0);
}

struct PanickyBounds;

impl CustomGeometry for PanickyBounds {
    fn part_count(&self) -> usize {
        3
    }
    fn bounds(&self, part: usize) -> Aabb {
        assert!(part != 1, "part 1 has no bounds (deliberate test panic)");
        Boxes::part_box(part)
    }
    fn intersect(&self, part: usize, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
        slab_hit(Boxes::part_box(part), o, d, t_min, t_max)
    }
}

struct EmptyAndPanickyIntersect;

impl CustomGeometry for EmptyAndPanickyIntersect {
    fn part_count(&self) -> usize {
        3
    }
    fn bounds(&self, part: usize) -> Aabb {
        if part == 1 {
            Aabb::EMPTY
        } else {
            Boxes::part_box(part)
        }
    }
    fn intersect(&self, part: usize, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
        assert!(part != 2, "deliberate test panic in intersect");
        slab_hit(Boxes::part_box(part), o, d, t_min, t_max)
    }
}

#[test]
fn custom_geometry_failures_never_unwind_into_embree() {
    let accel = EmbreeAccelerator::new();
    let geometry = SceneGeometry {
        prototypes: vec![Geometry::Custom(Arc::new(PanickyBounds))],
        instances: vec![instance(0, Mat4::IDENTITY)],
    };
    let err = accel.build(&geometry).err().expect("bounds panicked");
    match &err {
        EngineError::Backend { backend: "embree", message } => assert!(message.contains("bounds"), "{message}"),
        other => panic!("wrong error: {other}"),
    }

    // An empty part is skipped; a panicking intersection is a miss; the accelerator stays usable.
    let geometry = SceneGeometry {
        prototypes: vec![Geometry::Custom(Arc::new(EmptyAndPanickyIntersect))],
        instances: vec![instance(0, Mat4::IDENTITY)],
    };
    let scene = accel.build(&geometry).unwrap();
    let down = Vec3::new(0.0, -1.0, 0.0);
    assert!(scene.intersect(&ray(Vec3::new(0.5, 5.0, 0.5), down), 0.0, f32::INFINITY).is_some());
    assert!(scene.intersect(&ray(Vec3::new(4.5, 5.0, 0.5), down), 0.0, f32::INFINITY).is_none());
    assert!(!scene.occluded(&ray(Vec3::new(4.5, 5.0, 0.5), down), 0.0, f32::INFINITY));
}

#[test]
fn round_linear_curves_hit_segments_joints_and_caps() {
    // Two strands along +x at y = 0 and y = 5, radius 0.1; the first bends at x = 1.
    let curves = CurveSet {
        points: vec![
            (Vec3::new(0.0, 0.0, 0.0), 0.1),
            (Vec3::new(1.0, 0.0, 0.0), 0.1),
            (Vec3::new(2.0, 0.0, 0.5), 0.1),
            (Vec3::new(0.0, 5.0, 0.0), 0.1),
            (Vec3::new(1.0, 5.0, 0.0), 0.1),
            (Vec3::new(2.0, 5.0, 0.0), 0.1),
        ],
        strand_starts: vec![0, 3],
        strand_colours: vec![[1.0; 4]; 2],
        ..Default::default()
    };
    assert_eq!(curves.segment_count(), 4);
    let scene = build(vec![Geometry::Curves(Arc::new(curves))], vec![instance(0, Mat4::IDENTITY)]);
    let down = Vec3::new(0.0, 0.0, -1.0);

    // Middle of segment 0 and of segment 3 (strand 1's second): exact tube distance.
    let hit = scene.intersect(&ray(Vec3::new(0.5, 0.0, 5.0), down), 0.0, f32::INFINITY).unwrap();
    assert_eq!(hit.part, 0);
    assert!((hit.t - 4.9).abs() < 1e-4, "t = {}", hit.t);
    assert_parallel(hit.normal, Vec3::Z, 1e-3, "top of the tube");
    let hit = scene.intersect(&ray(Vec3::new(1.5, 5.0, 5.0), down), 0.0, f32::INFINITY).unwrap();
    assert_eq!(hit.part, 3);
    assert!((hit.t - 4.9).abs() < 1e-4, "t = {}", hit.t);

    // Right at the bend (x = 1): no gap between segments 0 and 1. The rising segment's
    // tube reaches z = 0.1/cos(atan(0.5)) + 0.5·(x - 1) there, a little above the joint.
    let hit = scene.intersect(&ray(Vec3::new(1.0, 0.0, 5.0), down), 0.0, f32::INFINITY).unwrap();
    assert!(hit.part == 0 || hit.part == 1);
    let top = 0.1 * 1.25f32.sqrt();
    assert!((hit.t - (5.0 - top)).abs() < 1e-4, "t = {}", hit.t);

    // Round caps at strand ends: a ray almost along the axis meets the cap sphere. (Embree
    // misses rays within ~3e-4 rad of parallel to a segment, caps included, so not exactly
    // along it.)
    let (o, d) = (Vec3::new(-5.0, 5.0, 0.0), Vec3::new(1.0, 0.0, 0.002));
    let hit = scene.intersect(&ray(o, d), 0.0, f32::INFINITY).unwrap();
    assert_eq!(hit.part, 2);
    let oc = (o - Vec3::new(0.0, 5.0, 0.0)).as_dvec3();
    let dd = d.as_dvec3();
    let (a, b, c) = (dd.dot(dd), 2.0 * oc.dot(dd), oc.dot(oc) - 0.01);
    let t = ((-b - (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)) as f32;
    assert!((hit.t - t).abs() < 1e-4, "t = {} but the cap is at {t}", hit.t);
    assert_parallel(hit.normal, o + d * t - Vec3::new(0.0, 5.0, 0.0), 1e-3, "end cap");

    // Between the strands: nothing.
    assert!(scene.intersect(&ray(Vec3::new(0.5, 2.5, 5.0), down), 0.0, f32::INFINITY).is_none());
    assert!(scene.occluded(&ray(Vec3::new(0.5, 0.0, 5.0), down), 0.0, f32::INFINITY));

    // Curves are one-sided: a ray starting inside a fibre leaves it unseen, for hits and
    // for occlusion, in every direction; the next fibre along it is still hit.
    for d in [Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 1.0, 0.3).normalize(), Vec3::new(0.3, -1.0, 0.2).normalize()] {
        let inside = ray(Vec3::new(0.5, 0.0, 0.02), d);
        let hit = scene.intersect(&inside, 0.0, f32::INFINITY);
        assert!(hit.is_none() || hit.unwrap().part >= 2, "{d}: {hit:?}");
        if d.y <= 0.0 {
            assert!(!scene.occluded(&inside, 0.0, f32::INFINITY), "{d}");
        }
    }
    let up = ray(Vec3::new(0.5, 0.0, 0.0), Vec3::Y);
    assert_eq!(scene.intersect(&up, 0.0, f32::INFINITY).map(|h| h.part), Some(2), "the strand above is hit");
    assert!(scene.occluded(&up, 0.0, f32::INFINITY));
}

#[test]
fn empty_scenes_and_empty_prototypes_miss_everything() {
    let accel = EmbreeAccelerator::new();
    let scene = accel.build(&SceneGeometry::default()).unwrap();
    let r = ray(Vec3::ZERO, Vec3::Z);
    assert!(scene.intersect(&r, 0.0, f32::INFINITY).is_none());
    assert!(!scene.occluded(&r, 0.0, f32::INFINITY));
    assert!(scene.bounds().is_empty());
    let mut hits = vec![Some(Hit { t: 1.0, instance: 9, part: 9, normal: Vec3::ONE, shading_normal: Vec3::ONE }); 20];
    scene.intersect_many(&[r; 20], 0.0, f32::INFINITY, &mut hits);
    assert!(hits.iter().all(Option::is_none));

    let geometry = SceneGeometry {
        prototypes: vec![
            Geometry::Triangles(Arc::new(TriangleMesh::default())),
            Geometry::Spheres(Arc::new(SphereSet::default())),
            Geometry::Curves(Arc::new(CurveSet {
                points: vec![(Vec3::ZERO, 1.0)],
                strand_starts: vec![0],
                strand_colours: vec![[1.0; 4]],
                ..Default::default()
            })),
        ],
        instances: vec![instance(0, Mat4::IDENTITY), instance(1, Mat4::IDENTITY), instance(2, Mat4::IDENTITY)],
    };
    let scene = accel.build(&geometry).unwrap();
    assert!(scene.intersect(&ray(Vec3::new(0.0, 0.0, -5.0), Vec3::Z), 0.0, f32::INFINITY).is_none());
    assert!(scene.bounds().is_empty());

    // Instances of empty prototypes leave gaps, but hits still name the right instance.
    let mut geometry = geometry;
    geometry.prototypes.push(unit_sphere());
    geometry.instances.push(instance(3, Mat4::from_translation(Vec3::new(0.0, 0.0, 3.0))));
    let scene = accel.build(&geometry).unwrap();
    let hit = scene.intersect(&ray(Vec3::new(0.0, 0.0, -5.0), Vec3::Z), 0.0, f32::INFINITY).unwrap();
    assert_eq!((hit.instance, hit.part), (3, 0));
    assert!((hit.t - 7.0).abs() < 1e-5);
    assert_eq!(scene.bounds(), Aabb::new(Vec3::new(-1.0, -1.0, 2.0), Vec3::new(1.0, 1.0, 4.0)));
}

#[test]
fn invalid_scenes_are_engine_errors() {
    let accel = EmbreeAccelerator::new();
    let bad_mesh = TriangleMesh { positions: vec![Vec3::ZERO; 3], triangles: vec![[0, 1, 3]], ..Default::default() };
    let cases: Vec<(SceneGeometry, &str)> = vec![
        (
            SceneGeometry {
                prototypes: vec![Geometry::Triangles(Arc::new(bad_mesh))],
                instances: vec![instance(0, Mat4::IDENTITY)],
            },
            "uses vertex 3",
        ),
        (
            SceneGeometry { prototypes: vec![unit_sphere()], instances: vec![instance(1, Mat4::IDENTITY)] },
            "prototype 1",
        ),
        (
            SceneGeometry {
                prototypes: vec![unit_sphere()],
                instances: vec![instance(0, Mat4::from_scale(Vec3::new(1.0, 0.0, 1.0)))],
            },
            "singular",
        ),
        (
            SceneGeometry {
                prototypes: vec![Geometry::Spheres(Arc::new(SphereSet { spheres: vec![(Vec3::ZERO, f32::NAN)] }))],
                instances: vec![],
            },
            "radius NaN",
        ),
    ];
    for (geometry, needle) in cases {
        match accel.build(&geometry) {
            Err(EngineError::InvalidScene(message)) => assert!(message.contains(needle), "{message}"),
            Err(other) => panic!("wrong error for {needle}: {other}"),
            Ok(_) => panic!("no error for {needle}"),
        }
    }
    // The accelerator still works afterwards.
    let scene =
        accel.build(&SceneGeometry { prototypes: vec![unit_sphere()], instances: vec![instance(0, Mat4::IDENTITY)] });
    assert!(scene.unwrap().occluded(&ray(Vec3::new(0.0, 0.0, -5.0), Vec3::Z), 0.0, 10.0));
}

/// Embree's own errors (reported through the device's error callback and
/// `rtcGetDeviceError`) come back as `EngineError::Backend { backend: "embree", .. }`.
#[test]
fn embree_errors_become_backend_errors() {
    let accel = EmbreeAccelerator::new();
    let device: Arc<Device> = accel.device().unwrap();
    device.check("nothing yet").unwrap();

    // An invalid geometry type: Embree refuses it and calls the error function.
    // SAFETY: a live device; Embree validates the type and returns NULL.
    let g = unsafe { sys::rtcNewGeometry(device.raw(), 9999) };
    assert!(g.is_null());
    let err = device.check("creating a bogus geometry").unwrap_err();
    match &err {
        EngineError::Backend { backend: "embree", message } => {
            assert!(message.starts_with("creating a bogus geometry: "), "{message}");
            assert!(message.contains("invalid"), "{message}");
        }
        other => panic!("wrong error: {other}"),
    }
    println!("Embree's error, as the engine reports it: {err}");
    // Reading clears it.
    device.check("after the error").unwrap();

    // An unknown device property is an error too.
    assert_eq!(device.property(12345), 0);
    assert!(matches!(device.check("reading property 12345"), Err(EngineError::Backend { backend: "embree", .. })));

    // Errors raised on one thread are not reported on another.
    let d = device.clone();
    std::thread::spawn(move || {
        // SAFETY: as above.
        let g = unsafe { sys::rtcNewGeometry(d.raw(), 9999) };
        assert!(g.is_null());
    })
    .join()
    .unwrap();
    device.check("on this thread").unwrap();

    // And the accelerator builds normally on the same device afterwards.
    let scene =
        accel.build(&SceneGeometry { prototypes: vec![unit_sphere()], instances: vec![instance(0, Mat4::IDENTITY)] });
    assert!(scene.is_ok());
}

/// A scene with every kind of geometry, many instances.
fn busy_scene() -> SceneGeometry {
    let mut spheres = SphereSet::default();
    for i in 0..50 {
        let f = i as f32;
        spheres.spheres.push((Vec3::new((f * 0.37).sin() * 3.0, (f * 0.73).cos() * 3.0, (f * 0.11).sin()), 0.3));
    }
    let mut curves = CurveSet::default();
    for s in 0..30 {
        curves.strand_starts.push(curves.points.len() as u32);
        curves.strand_colours.push([1.0; 4]);
        for k in 0..8 {
            let a = s as f32 * 0.2;
            curves.points.push((Vec3::new(a.cos() * 2.0, a.sin() * 2.0, k as f32 * 0.3 - 1.0), 0.04));
        }
    }
    let prototypes = vec![
        Geometry::Triangles(Arc::new(TriangleMesh::cuboid(Vec3::splat(-0.5), Vec3::ONE))),
        Geometry::Spheres(Arc::new(spheres)),
        Geometry::Curves(Arc::new(curves)),
        Geometry::Custom(Arc::new(Boxes::new())),
    ];
    let mut instances = Vec::new();
    for i in 0..40 {
        let f = i as f32;
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(1.0 + (f * 0.3).sin() * 0.5, 1.0, 0.7),
            Quat::from_rotation_z(f * 0.4) * Quat::from_rotation_x(f * 0.1),
            Vec3::new((i % 8) as f32 * 4.0 - 14.0, (i / 8) as f32 * 4.0 - 8.0, -10.0 - (i % 3) as f32),
        );
        instances.push(instance(i % prototypes.len(), m));
    }
    SceneGeometry { prototypes, instances }
}

fn camera_rays(n: usize) -> Vec<Ray> {
    let side = (n as f32).sqrt() as usize;
    (0..n)
        .map(|i| {
            let (x, y) = ((i % side) as f32 / side as f32 - 0.5, (i / side) as f32 / side as f32 - 0.5);
            ray(Vec3::new(0.0, 0.0, 5.0), Vec3::new(x * 2.5, y * 2.0, -1.0))
        })
        .collect()
}

#[test]
fn multi_threaded_tracing_matches_single_threaded() {
    let accel = Arc::new(EmbreeAccelerator::new());
    accel.prepare_thread();
    let scene: Arc<dyn TraceableScene> = Arc::from(accel.build(&busy_scene()).unwrap());
    let rays = camera_rays(40_000);

    let serial: Vec<(Option<Hit>, bool)> =
        rays.iter().map(|r| (scene.intersect(r, 0.0, f32::INFINITY), scene.occluded(r, 0.0, 30.0))).collect();
    let hits = serial.iter().filter(|(h, _)| h.is_some()).count();
    assert!(hits > rays.len() / 10 && hits < rays.len(), "the scene should be partly covered: {hits} hits");
    let kinds: std::collections::BTreeSet<u32> = serial.iter().filter_map(|(h, _)| h.map(|h| h.instance % 4)).collect();
    assert_eq!(kinds.len(), 4, "every kind of geometry is hit");
    for (h, o) in &serial {
        if let Some(h) = h {
            assert!(h.t > 0.0 && h.normal.is_finite() && h.normal != Vec3::ZERO, "{h:?}");
            assert!(*o || h.t > 30.0, "a hit before t = 30 must occlude");
        }
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .start_handler({
            let accel = accel.clone();
            move |_| accel.prepare_thread()
        })
        .build()
        .unwrap();
    let parallel: Vec<(Option<Hit>, bool)> = pool.install(|| {
        rays.par_iter().map(|r| (scene.intersect(r, 0.0, f32::INFINITY), scene.occluded(r, 0.0, 30.0))).collect()
    });
    assert_eq!(serial, parallel);

    // Packets (rtcIntersect16, also from many threads, with a ragged last chunk) agree too.
    let packets: Vec<Option<Hit>> = pool.install(|| {
        rays.par_chunks(1000 + 3)
            .flat_map_iter(|chunk| {
                let mut out = vec![None; chunk.len()];
                scene.intersect_many(chunk, 0.0, f32::INFINITY, &mut out);
                out
            })
            .collect()
    });
    for (i, (p, (s, _))) in packets.iter().zip(&serial).enumerate() {
        match (p, s) {
            (Some(p), Some(s)) => {
                assert_eq!((p.instance, p.part), (s.instance, s.part), "ray {i}");
                assert!((p.t - s.t).abs() <= 1e-4 * s.t.max(1.0), "ray {i}: {} vs {}", p.t, s.t);
                assert!((p.normal.normalize() - s.normal.normalize()).length() < 1e-3, "ray {i}");
            }
            (None, None) => {}
            _ => panic!("ray {i}: packet {p:?} vs single {s:?}"),
        }
    }
}

#[test]
fn scenes_outlive_their_accelerator_and_are_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>(_: &T) {}
    let scene = {
        let accel = EmbreeAccelerator::new();
        accel
            .build_scene(&SceneGeometry {
                prototypes: vec![unit_sphere()],
                instances: vec![instance(0, Mat4::IDENTITY)],
            })
            .unwrap()
    };
    assert_send_sync(&scene);
    let hit = std::thread::spawn(move || {
        enable_flush_denormals();
        scene.intersect(&ray(Vec3::new(0.0, 0.0, -5.0), Vec3::Z), 0.0, f32::INFINITY)
    })
    .join()
    .unwrap();
    assert!((hit.unwrap().t - 4.0).abs() < 1e-5);
}

#[test]
fn a_prototype_used_once_hits_as_it_does_when_instanced() {
    // The same three prototypes placed once (so the accelerator bakes them into the
    // top-level scene) and twice (so it instances them): every ray must report the
    // same instance, part, distance and normal either way.
    let curves = CurveSet {
        points: vec![
            (Vec3::new(-1.0, 0.0, 0.0), 0.1),
            (Vec3::new(0.0, 0.2, 0.0), 0.08),
            (Vec3::new(1.0, 0.0, 0.3), 0.05),
        ],
        strand_starts: vec![0],
        strand_colours: vec![[1.0; 4]],
        ..Default::default()
    };
    let tri = TriangleMesh {
        positions: vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    };
    let prototypes =
        || vec![Geometry::Curves(Arc::new(curves.clone())), unit_sphere(), Geometry::Triangles(Arc::new(tri.clone()))];
    let rot = Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let placed = vec![
        instance(0, Mat4::from_scale_rotation_translation(Vec3::splat(2.0), rot, Vec3::new(0.0, 0.0, -3.0))),
        instance(1, Mat4::from_scale_rotation_translation(Vec3::splat(0.5), rot, Vec3::new(3.0, 0.0, -2.0))),
        // Triangles take any affine map, shear included.
        instance(
            2,
            Mat4::from_cols_array(&[1.0, 0.0, 0.0, 0.0, 0.5, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -3.0, 0.0, -2.0, 1.0]),
        ),
    ];
    let once = build(prototypes(), placed.clone());
    let mut twice_instances = placed.clone();
    for p in 0..3 {
        twice_instances.push(instance(p, Mat4::from_translation(Vec3::new(0.0, 1000.0, 0.0))));
    }
    let twice = build(prototypes(), twice_instances);
    let mut hits = 0;
    for iy in 0..40 {
        for ix in 0..80 {
            let o = Vec3::new(-5.0 + ix as f32 * 0.125, -2.5 + iy as f32 * 0.125, 10.0);
            let r = ray(o, Vec3::new(0.01, -0.02, -1.0));
            let (a, b) = (once.intersect(&r, 0.0, f32::INFINITY), twice.intersect(&r, 0.0, f32::INFINITY));
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    hits += 1;
                    assert_eq!((a.instance, a.part), (b.instance, b.part), "ray from {o}");
                    assert!((a.t - b.t).abs() < 1e-4 * b.t, "ray from {o}: t {} against {}", a.t, b.t);
                    assert_parallel(a.normal, b.normal, 1e-3, &format!("ray from {o}"));
                }
                (a, b) => panic!("ray from {o}: {a:?} placed once, {b:?} instanced"),
            }
            assert_eq!(once.occluded(&r, 0.0, f32::INFINITY), twice.occluded(&r, 0.0, f32::INFINITY));
        }
    }
    assert!(hits > 300, "only {hits} rays hit: the test scene is not in view");
}
