//! The hand-written bindings against the real library: struct sizes and offsets at run
//! time, the library's version, and canary bytes proving Embree writes nothing past the
//! structs it is handed (the bug that rules out the published 4.2 bindings).

use std::mem::{align_of, offset_of, size_of};
use std::sync::Arc;

use grsh_embree::sys::{self, RTCHit, RTCRay, RTCRayHit, RTCRayHit16, RTCRayQueryContext};
use grsh_embree::{EmbreeAccelerator, EmbreeScene};
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{Aabb, CustomGeometry, CustomHit, Geometry, InstanceDesc, SceneGeometry, SphereSet, TriangleMesh};

const CANARY: u8 = 0xA5;
const CANARY_LEN: usize = 128;

/// `T` followed by canary bytes, 64-byte aligned like the library's widest accesses.
#[repr(C, align(64))]
struct Guarded<T> {
    value: T,
    canary: [u8; CANARY_LEN],
}

impl<T> Guarded<T> {
    fn new(value: T) -> Guarded<T> {
        Guarded { value, canary: [CANARY; CANARY_LEN] }
    }

    /// Checks the canary and every padding byte between `value` and it (call
    /// [`Guarded::fill_padding`] first, once the value is in place).
    fn assert_intact(&self, what: &str) {
        let base = self as *const Self as *const u8;
        let start = size_of::<T>();
        let end = offset_of!(Guarded<T>, canary) + CANARY_LEN;
        // Padding between the value and the canary was filled by `fill_padding`.
        for i in start..end {
            // SAFETY: within `self`.
            let b = unsafe { *base.add(i) };
            assert_eq!(b, CANARY, "{what}: byte {i} past the {start}-byte struct was overwritten");
        }
    }

    fn fill_padding(&mut self) {
        let base = self as *mut Self as *mut u8;
        let start = size_of::<T>();
        let canary = offset_of!(Guarded<T>, canary);
        for i in start..canary {
            // SAFETY: padding bytes inside `self`.
            unsafe { *base.add(i) = CANARY };
        }
    }
}

#[test]
fn struct_layouts_match_the_embree_4_4_headers() {
    assert_eq!((size_of::<RTCRay>(), align_of::<RTCRay>()), (48, 16));
    assert_eq!((size_of::<RTCHit>(), align_of::<RTCHit>()), (48, 16));
    assert_eq!((size_of::<RTCRayHit>(), align_of::<RTCRayHit>()), (96, 16));
    assert_eq!((size_of::<RTCRayHit16>(), align_of::<RTCRayHit16>()), (1344, 64));
    assert_eq!(size_of::<sys::RTCRay16>(), 768);
    assert_eq!(size_of::<sys::RTCHit16>(), 576);
    assert_eq!(size_of::<RTCRayQueryContext>(), 8);
    assert_eq!(size_of::<sys::RTCIntersectArguments>(), 32);
    assert_eq!(size_of::<sys::RTCOccludedArguments>(), 32);
    assert_eq!((size_of::<sys::RTCBounds>(), align_of::<sys::RTCBounds>()), (32, 16));
    assert_eq!(size_of::<sys::RTCBoundsFunctionArguments>(), 24);
    assert_eq!(size_of::<sys::RTCIntersectFunctionNArguments>(), 48);
    assert_eq!(size_of::<sys::RTCOccludedFunctionNArguments>(), 48);

    assert_eq!(offset_of!(RTCRay, tnear), 12);
    assert_eq!(offset_of!(RTCRay, dir_x), 16);
    assert_eq!(offset_of!(RTCRay, tfar), 32);
    assert_eq!(offset_of!(RTCRay, mask), 36);
    assert_eq!(offset_of!(RTCRay, flags), 44);
    assert_eq!(offset_of!(RTCHit, primID), 20);
    assert_eq!(offset_of!(RTCHit, geomID), 24);
    assert_eq!(offset_of!(RTCHit, instID), 28);
    assert_eq!(offset_of!(RTCHit, instPrimID), 32);
    assert_eq!(offset_of!(RTCRayHit, hit), 48);
    assert_eq!(offset_of!(RTCRayHit16, hit), 768);
    assert_eq!(offset_of!(sys::RTCHit16, instID), 7 * 64);
    assert_eq!(offset_of!(sys::RTCHit16, instPrimID), 8 * 64);
    assert_eq!(offset_of!(sys::RTCIntersectArguments, context), 8);
    assert_eq!(offset_of!(sys::RTCIntersectArguments, intersect), 24);
    assert_eq!(offset_of!(sys::RTCOccludedArguments, occluded), 24);
    assert_eq!(offset_of!(sys::RTCIntersectFunctionNArguments, rayhit), 32);
    assert_eq!(offset_of!(sys::RTCIntersectFunctionNArguments, N), 40);
    assert_eq!(offset_of!(sys::RTCIntersectFunctionNArguments, geomID), 44);
    assert_eq!(offset_of!(sys::RTCBoundsFunctionArguments, bounds_o), 16);

    // The SOA accessors agree with the fixed-width packet structs.
    let mut p = RTCRayHit16::default();
    let base = &mut p as *mut RTCRayHit16 as *mut sys::RTCRayHitN;
    let ray = sys::RTCRayHitN_RayN(base, 16);
    // SAFETY: `p` is a 16-wide packet and every index is < 16.
    unsafe {
        let hit = sys::RTCRayHitN_HitN(base, 16);
        assert_eq!(sys::RTCRayN_tfar(ray, 16, 5) as usize, &p.ray.tfar[5] as *const f32 as usize);
        assert_eq!(sys::RTCRayN_flags(ray, 16, 15) as usize, &p.ray.flags[15] as *const u32 as usize);
        assert_eq!(sys::RTCHitN_Ng_z(hit, 16, 3) as usize, &p.hit.Ng_z[3] as *const f32 as usize);
        assert_eq!(sys::RTCHitN_geomID(hit, 16, 7) as usize, &p.hit.geomID[7] as *const u32 as usize);
        assert_eq!(sys::RTCHitN_instID(hit, 16, 9, 0) as usize, &p.hit.instID[0][9] as *const u32 as usize);
        assert_eq!(sys::RTCHitN_instPrimID(hit, 16, 2, 0) as usize, &p.hit.instPrimID[0][2] as *const u32 as usize);
    }
}

#[test]
fn library_is_embree_4() {
    let accel = EmbreeAccelerator::new();
    let device = accel.device().unwrap();
    let version = device.version();
    println!(
        "Embree version property: {version} (major {}, minor {}, patch {}); native ray16: {}; tasking system: {}",
        device.property(sys::RTC_DEVICE_PROPERTY_VERSION_MAJOR),
        device.property(sys::RTC_DEVICE_PROPERTY_VERSION_MINOR),
        device.property(sys::RTC_DEVICE_PROPERTY_VERSION_PATCH),
        device.property(sys::RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED),
        device.property(sys::RTC_DEVICE_PROPERTY_TASKING_SYSTEM),
    );
    assert!(version >= 40000, "linked Embree reports version {version}");
    for (prop, name) in [
        (sys::RTC_DEVICE_PROPERTY_TRIANGLE_GEOMETRY_SUPPORTED, "triangles"),
        (sys::RTC_DEVICE_PROPERTY_CURVE_GEOMETRY_SUPPORTED, "curves"),
        (sys::RTC_DEVICE_PROPERTY_POINT_GEOMETRY_SUPPORTED, "points"),
        (sys::RTC_DEVICE_PROPERTY_USER_GEOMETRY_SUPPORTED, "user geometry"),
    ] {
        assert_eq!(device.property(prop), 1, "this Embree was built without {name}");
    }
    device.check("reading device properties").unwrap();
}

/// An axis-aligned unit cube at the origin, intersected by slabs.
struct UnitBox;

impl CustomGeometry for UnitBox {
    fn part_count(&self) -> usize {
        1
    }
    fn bounds(&self, _: usize) -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::ONE)
    }
    fn intersect(&self, _: usize, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
        let inv = d.recip();
        let t0 = (Vec3::ZERO - o) * inv;
        let t1 = (Vec3::ONE - o) * inv;
        let near = t0.min(t1);
        let far = t0.max(t1);
        let t_enter = near.max_element();
        let t_exit = far.min_element();
        if t_enter > t_exit {
            return None;
        }
        let t = if t_enter >= t_min { t_enter } else { t_exit };
        if t < t_min || t > t_max {
            return None;
        }
        let axis = if t == near.x || t == far.x {
            Vec3::X
        } else if t == near.y || t == far.y {
            Vec3::Y
        } else {
            Vec3::Z
        };
        Some(CustomHit { t, normal: axis * -d.dot(axis).signum() })
    }
}

/// Prototype 0: a triangle (z = 0 plane), 1: a sphere, 2: a custom box; each instanced once,
/// translated along x so that rays along -z hit exactly one of them.
fn scene() -> EmbreeScene {
    let tri = TriangleMesh {
        positions: vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    };
    let geometry = SceneGeometry {
        prototypes: vec![
            Geometry::Triangles(Arc::new(tri)),
            Geometry::Spheres(Arc::new(SphereSet { spheres: vec![(Vec3::ZERO, 1.0)] })),
            Geometry::Custom(Arc::new(UnitBox)),
        ],
        instances: vec![
            InstanceDesc { prototype: 0, world_from_object: Mat4::from_translation(Vec3::new(0.0, 0.0, 0.0)) },
            InstanceDesc { prototype: 1, world_from_object: Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0)) },
            InstanceDesc { prototype: 2, world_from_object: Mat4::from_translation(Vec3::new(19.5, -0.5, -0.5)) },
            // Second, far-away uses of the triangle and the sphere keep them instanced
            // (a prototype used once is placed in the top-level scene, where hits carry
            // no instance ids), so every case below goes through an Embree instance.
            InstanceDesc { prototype: 0, world_from_object: Mat4::from_translation(Vec3::new(0.0, 100.0, 0.0)) },
            InstanceDesc { prototype: 1, world_from_object: Mat4::from_translation(Vec3::new(10.0, 100.0, 0.0)) },
        ],
    };
    EmbreeAccelerator::new().build_scene(&geometry).unwrap()
}

/// (x of the ray, expected instance or None, expected t).
const CASES: [(f32, Option<u32>, f32); 5] =
    [(0.0, Some(0), 5.0), (10.0, Some(1), 4.0), (20.0, Some(2), 4.5), (5.0, None, 0.0), (-30.0, None, 0.0)];

fn rtc_ray(x: f32) -> RTCRay {
    RTCRay {
        org_x: x,
        org_y: 0.0,
        org_z: 5.0,
        tnear: 0.0,
        dir_x: 0.0,
        dir_y: 0.0,
        dir_z: -1.0,
        time: 0.0,
        tfar: f32::INFINITY,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

#[test]
fn intersect1_writes_nothing_past_rtc_ray_hit() {
    let scene = scene();
    for (x, instance, t) in CASES {
        let mut g = Guarded::new(RTCRayHit {
            ray: rtc_ray(x),
            hit: RTCHit {
                geomID: sys::RTC_INVALID_GEOMETRY_ID,
                instID: [sys::RTC_INVALID_GEOMETRY_ID],
                instPrimID: [0xDEAD_BEEF],
                ..Default::default()
            },
        });
        g.fill_padding();
        let mut ctx = Guarded::new(RTCRayQueryContext::default());
        ctx.fill_padding();
        let mut args = Guarded::new(sys::RTCIntersectArguments::default());
        args.fill_padding();
        args.value.context = &mut ctx.value;
        // SAFETY: committed scene; correctly laid-out structs.
        unsafe { sys::rtcIntersect1(scene.raw(), &mut g.value, &mut args.value) };
        g.assert_intact("rtcIntersect1 RTCRayHit");
        ctx.assert_intact("rtcIntersect1 RTCRayQueryContext");
        args.assert_intact("rtcIntersect1 RTCIntersectArguments");
        match instance {
            Some(i) => {
                assert_eq!(g.value.hit.instID[0], i, "ray at x = {x}");
                assert_eq!(g.value.hit.geomID, 0);
                assert_eq!(g.value.hit.primID, 0);
                // The library does write `instPrimID` (bytes 80..84 of RTCRayHit): a binding
                // without that field would have been overwritten past its end.
                assert_eq!(g.value.hit.instPrimID[0], 0, "ray at x = {x}");
                assert!((g.value.ray.tfar - t).abs() < 1e-4, "ray at x = {x}: t = {}", g.value.ray.tfar);
            }
            None => {
                assert_eq!(g.value.hit.geomID, sys::RTC_INVALID_GEOMETRY_ID, "ray at x = {x}");
                assert_eq!(g.value.ray.tfar, f32::INFINITY);
            }
        }
    }
    scene.device().check("tracing").unwrap();
}

#[test]
fn occluded1_writes_nothing_past_rtc_ray() {
    let scene = scene();
    for (x, instance, _) in CASES {
        let mut g = Guarded::new(rtc_ray(x));
        g.fill_padding();
        let mut ctx = Guarded::new(RTCRayQueryContext::default());
        ctx.fill_padding();
        let mut args = Guarded::new(sys::RTCOccludedArguments::default());
        args.fill_padding();
        args.value.context = &mut ctx.value;
        // SAFETY: committed scene; correctly laid-out structs.
        unsafe { sys::rtcOccluded1(scene.raw(), &mut g.value, &mut args.value) };
        g.assert_intact("rtcOccluded1 RTCRay");
        ctx.assert_intact("rtcOccluded1 RTCRayQueryContext");
        args.assert_intact("rtcOccluded1 RTCOccludedArguments");
        let occluded = g.value.tfar == f32::NEG_INFINITY;
        assert_eq!(occluded, instance.is_some(), "ray at x = {x}");
    }
}

#[test]
fn intersect16_writes_nothing_past_rtc_ray_hit16() {
    let scene = scene();
    let mut g = Guarded::new(RTCRayHit16::default());
    g.fill_padding();
    let mut valid = [0i32; 16];
    // Lanes 0..10 cycle through the cases; lanes 10..16 stay invalid.
    for lane in 0..10 {
        let (x, _, _) = CASES[lane % CASES.len()];
        let r = rtc_ray(x);
        let p = &mut g.value;
        p.ray.org_x[lane] = r.org_x;
        p.ray.org_y[lane] = r.org_y;
        p.ray.org_z[lane] = r.org_z;
        p.ray.dir_z[lane] = r.dir_z;
        p.ray.tfar[lane] = r.tfar;
        p.ray.mask[lane] = u32::MAX;
        p.hit.geomID[lane] = sys::RTC_INVALID_GEOMETRY_ID;
        valid[lane] = -1;
    }
    let mut ctx = RTCRayQueryContext::default();
    let mut args = sys::RTCIntersectArguments { context: &mut ctx, ..Default::default() };
    // SAFETY: committed scene; 16 valid flags; correctly laid-out structs.
    unsafe { sys::rtcIntersect16(valid.as_ptr(), scene.raw(), &mut g.value, &mut args) };
    g.assert_intact("rtcIntersect16 RTCRayHit16");
    for lane in 0..10 {
        let (x, instance, t) = CASES[lane % CASES.len()];
        let p = &g.value;
        match instance {
            Some(i) => {
                assert_eq!(p.hit.instID[0][lane], i, "lane {lane}, ray at x = {x}");
                assert!((p.ray.tfar[lane] - t).abs() < 1e-4, "lane {lane}: t = {}", p.ray.tfar[lane]);
            }
            None => assert_eq!(p.hit.geomID[lane], sys::RTC_INVALID_GEOMETRY_ID, "lane {lane}"),
        }
    }
    // Invalid lanes are left alone.
    for lane in 10..16 {
        assert_eq!(g.value.ray.tfar[lane], 0.0);
        assert_eq!(g.value.hit.geomID[lane], 0);
    }
}

#[test]
fn occluded16_writes_nothing_past_rtc_ray16() {
    let scene = scene();
    let mut g = Guarded::new(sys::RTCRay16::default());
    g.fill_padding();
    let mut valid = [0i32; 16];
    for lane in 0..12 {
        let (x, _, _) = CASES[lane % CASES.len()];
        let r = &mut g.value;
        (r.org_x[lane], r.org_z[lane], r.dir_z[lane]) = (x, 5.0, -1.0);
        (r.tfar[lane], r.mask[lane]) = (f32::INFINITY, u32::MAX);
        valid[lane] = -1;
    }
    let mut ctx = RTCRayQueryContext::default();
    let mut args = sys::RTCOccludedArguments { context: &mut ctx, ..Default::default() };
    // SAFETY: committed scene; 16 valid flags; correctly laid-out structs.
    unsafe { sys::rtcOccluded16(valid.as_ptr(), scene.raw(), &mut g.value, &mut args) };
    g.assert_intact("rtcOccluded16 RTCRay16");
    for lane in 0..12 {
        let (x, instance, _) = CASES[lane % CASES.len()];
        assert_eq!(g.value.tfar[lane] == f32::NEG_INFINITY, instance.is_some(), "lane {lane}, ray at x = {x}");
    }
    assert!(g.value.tfar[12..].iter().all(|&t| t == 0.0), "invalid lanes are left alone");
}
